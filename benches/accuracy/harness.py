"""Run time against error (issue 4): a benchmark harness, not a test.

    python benches/accuracy/harness.py [--preset quick|full] [--t-end 5] [--force] [--plot-only]

Sweeps the standing wave one factor at a time around a base configuration: particle
spacing, time step, kernel and support radius, linear solver, free-surface mode and
integrator. Every run goes through the same code path as ``hpm-rs run standing-wave``
(into ``benches/results/harness/<id>/``; finished runs are reused unless ``--force``), and
for each it records wall time, particles × steps per second, the RMS error of the centre
elevation against the fully nonlinear reference over three periods (0–3.4 s) and over
0–5 s, the energy error relative to the wave energy, and Newton and solver iterations.
It writes ``harness.csv``, ``pareto.png`` (error against wall time, log–log, the
non-dominated front marked) and ``machine.json``, and prints a markdown table. Peer codes
measured by ``benches/peer/`` (``benches/results/peer/*/summary.json``) go on the same plot.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from hpm_rs import cli

ROOT = Path(__file__).resolve().parents[1]  # benches/
OUT = ROOT / "results" / "harness"

BASE: dict[str, Any] = {
    "dx": 0.04,
    "dt": 2e-3,
    "kernel": "wendland_c2",
    "support": 2.5,
    "solver": "cholesky",
    "free_surface": "reference",
    "integrator": "rattle",
}

SWEEPS: dict[str, dict[str, list[Any]]] = {
    "quick": {
        "dx": [0.04, 0.02],
        "dt": [4e-3, 2e-3, 1e-3],
        "kernel": ["wendland_c2", "wendland_c4", "quintic"],
        "support": [2.5, 3.0],
        "solver": ["cholesky", "cg"],
        "free_surface": ["reference", "unilateral"],
        "integrator": ["rattle", "yoshida4"],
    },
    "full": {
        "dx": [0.04, 0.02, 0.01, 0.005],
        "dt": [4e-3, 2e-3, 1e-3, 5e-4],
        "kernel": ["wendland_c2", "wendland_c4", "quintic"],
        "support": [2.0, 2.5, 3.0],
        "solver": ["cholesky", "cg"],
        "free_surface": ["reference", "unilateral"],
        "integrator": ["rattle", "yoshida4"],
    },
}

COLUMNS = [
    "id",
    "code",
    *BASE,
    "t_end",
    "particles",
    "steps",
    "wall_time_s",
    "particle_steps_per_s",
    "rms_0_3.4s",
    "rms_0_5s",
    "energy_error_max",
    "newton_mean",
    "newton_max",
    "solver_iterations_mean",
    "error",
]


def configurations(preset: str) -> list[dict[str, Any]]:
    """The base and every one-factor variation of it (duplicates removed)."""
    seen: set[tuple[Any, ...]] = set()
    out = []
    for key, values in SWEEPS[preset].items():
        for v in values:
            cfg = {**BASE, key: v}
            if key == "dx":  # keep dt/dx as in the base: the CFL-like ratio of the sweep
                cfg["dt"] = BASE["dt"] * v / BASE["dx"]
            sig = tuple(cfg[k] for k in BASE)
            if sig not in seen:
                seen.add(sig)
                out.append(cfg)
    return out


def config_id(cfg: dict[str, Any]) -> str:
    return (
        f"dx{cfg['dx']:g}-dt{cfg['dt']:g}-{cfg['kernel']}-s{cfg['support']:g}-{cfg['solver']}-"
        f"{cfg['free_surface']}-{cfg['integrator']}"
    )


def run_one(cfg: dict[str, Any], t_end: float, force: bool) -> dict[str, Any]:
    folder = OUT / config_id(cfg)
    summary_path = folder / "summary.json"
    done = summary_path.is_file() and json.loads(summary_path.read_text()).get("error") is None
    if force or not done or json.loads(summary_path.read_text())["parameters"]["t_end"] != t_end:
        argv = [
            "run", "standing-wave", "--dx", f"{cfg['dx']!r}", "--dt", f"{cfg['dt']!r}",
            "--kernel", cfg["kernel"], "--support", f"{cfg['support']!r}",
            "--solver", cfg["solver"], "--free-surface", cfg["free_surface"],
            "--integrator", cfg["integrator"], "--t-end", f"{t_end!r}", "--quiet",
            "--out", str(folder),
        ]  # fmt: skip
        t0 = time.perf_counter()
        code = cli.main(argv)
        print(f"  {config_id(cfg)}: exit {code} in {time.perf_counter() - t0:.0f} s", flush=True)
    return row_from(json.loads(summary_path.read_text()), cfg, config_id(cfg))


def _rms(s: dict[str, Any], window: str) -> float | None:
    rms = s.get("rms_error_over_amplitude") or {}
    entry = rms.get(window) or {}
    return entry.get("nonlinear")


def row_from(s: dict[str, Any], cfg: dict[str, Any], ident: str) -> dict[str, Any]:
    import numpy as np

    steps = s.get("steps") or 0
    wall = s.get("wall_time_s") or float("nan")
    particles = s.get("fluid_particles") or s.get("particles") or 0
    solver_mean = None
    ts = OUT / ident / "timeseries.csv"
    if ts.is_file():
        with ts.open(newline="") as fh:
            vals = [float(r["solver_iterations"]) for r in csv.DictReader(fh)][1:]
        solver_mean = float(np.mean(vals)) if vals else None
    return {
        "id": ident,
        "code": "hpm_rs",
        **cfg,
        "t_end": s["parameters"]["t_end"],
        "particles": particles,
        "steps": steps,
        "wall_time_s": wall,
        "particle_steps_per_s": particles * steps / wall if wall and wall > 0 else None,
        "rms_0_3.4s": _rms(s, "0-3.4s"),
        "rms_0_5s": _rms(s, "0-5s"),
        "energy_error_max": s.get("energy_error_max"),
        "newton_mean": s.get("newton_iterations_mean"),
        "newton_max": s.get("newton_iterations_max"),
        "solver_iterations_mean": solver_mean,
        "error": s.get("error"),
    }


def peer_rows() -> list[dict[str, Any]]:
    rows = []
    for f in sorted((ROOT / "results" / "peer").glob("*/summary.json")):
        s = json.loads(f.read_text())
        rms = s.get("rms_error_over_amplitude") or {}
        rows.append(
            {
                "id": f.parent.name,
                "code": s.get("code", f.parent.name.split("-")[0]),
                "dx": s.get("dx"),
                "particles": s.get("particles"),
                "steps": s.get("sub_steps"),
                "t_end": s.get("t_end"),
                "wall_time_s": s.get("wall_time_s"),
                "rms_0_3.4s": rms.get("0-3.4s"),
                "rms_0_5s": rms.get("0-5s"),
                "energy_error_max": s.get("energy_error_max"),
            }
        )
    return rows


def pareto_front(rows: list[dict[str, Any]], key: str) -> list[dict[str, Any]]:
    pts = [r for r in rows if r.get(key) is not None and r.get("wall_time_s")]
    front = []
    for r in sorted(pts, key=lambda r: (r["wall_time_s"], r[key])):
        if not front or r[key] < front[-1][key]:
            front.append(r)
    return front


def plot(rows: list[dict[str, Any]], path: Path, machine: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax = fig.add_subplot()
    key = "rms_0_5s"
    ours = [r for r in rows if r["code"] == "hpm_rs" and r.get(key) is not None]
    peers = [r for r in rows if r["code"] != "hpm_rs" and r.get(key) is not None]
    ax.scatter(
        [r["wall_time_s"] for r in ours],
        [r[key] for r in ours],
        s=22,
        color="tab:blue",
        label="hpm_rs configurations",
    )
    for r in ours:
        label = (
            f"dx{r['dx']:g} dt{r['dt']:g} {r['kernel'].replace('wendland_', 'W')} "
            f"s{r['support']:g} {r['solver']} {r['free_surface'][:3]} {r['integrator'][:4]}"
        )
        ax.annotate(
            label,
            (r["wall_time_s"], r[key]),
            fontsize=5.5,
            xytext=(3, 2),
            textcoords="offset points",
            color="0.3",
        )
    front = pareto_front(ours, key)
    ax.plot(
        [r["wall_time_s"] for r in front],
        [r[key] for r in front],
        "-",
        color="tab:blue",
        lw=1.2,
        label="hpm_rs Pareto front",
    )
    if peers:
        ax.scatter(
            [r["wall_time_s"] for r in peers],
            [r[key] for r in peers],
            marker="s",
            s=30,
            color="tab:red",
            label="peer (SPlisHSPlasH)",
        )
        for r in peers:
            ax.annotate(
                f"{r['id']}",
                (r["wall_time_s"], r[key]),
                fontsize=6,
                xytext=(3, -8),
                textcoords="offset points",
                color="tab:red",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("RMS(η_centre − η_nonlinear) / A over 0–5 s")
    ax.set_title(f"Standing wave: error against run time ({machine})", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper right")
    fig.savefig(path, dpi=140)


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| id | particles | steps | wall [s] | particle·steps/s | RMS/A 0–3.4 s | "
        "RMS/A 0–5 s | max abs(E−E0)/E_wave | Newton mean/max |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]

    def f(v: Any, fmt: str) -> str:
        return "—" if v is None else format(v, fmt)

    for r in rows:
        lines.append(
            f"| {r['id']} | {r.get('particles')} | {r.get('steps')} | "
            f"{f(r.get('wall_time_s'), '.0f')} | {f(r.get('particle_steps_per_s'), '.3g')} | "
            f"{f(r.get('rms_0_3.4s'), '.4f')} | {f(r.get('rms_0_5s'), '.4f')} | "
            f"{f(r.get('energy_error_max'), '.2e')} | {f(r.get('newton_mean'), '.1f')}/"
            f"{r.get('newton_max', '—')} |"
        )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", choices=sorted(SWEEPS), default="quick")
    parser.add_argument("--t-end", type=float, default=5.0)
    parser.add_argument("--force", action="store_true", help="rerun finished configurations")
    parser.add_argument("--plot-only", action="store_true", help="only gather and plot")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    machine = (
        f"{os.cpu_count()}-core {platform.machine()} {platform.system()}, "
        f"Python {platform.python_version()}"
    )
    rows = []
    for cfg in configurations(args.preset):
        if args.plot_only:
            s = OUT / config_id(cfg) / "summary.json"
            if s.is_file():
                rows.append(row_from(json.loads(s.read_text()), cfg, config_id(cfg)))
            continue
        rows.append(run_one(cfg, args.t_end, args.force))
    rows += peer_rows()
    with (OUT / "harness.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow(r)
    (OUT / "machine.json").write_text(
        json.dumps(
            {
                "machine": machine,
                "node": platform.node(),
                "preset": args.preset,
                "t_end": args.t_end,
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            },
            indent=2,
        )
        + "\n"
    )
    plot(rows, OUT / "pareto.png", machine)
    print(table(rows))
    front = pareto_front([r for r in rows if r["code"] == "hpm_rs"], "rms_0_5s")
    print("\nPareto front (wall time, RMS/A 0–5 s):")
    for r in front:
        print(f"  {r['wall_time_s']:.0f} s  {r['rms_0_5s']:.4f}  {r['id']}")
    print(f"\nwrote {OUT / 'harness.csv'} and {OUT / 'pareto.png'} ({machine})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
