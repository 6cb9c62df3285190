"""The standing wave on a family of waves, not one case (issue 32): a benchmark script, not
part of the test suite.

    python benches/accuracy/wave_family.py [--dxs 0.04,0.02] [--preset paper|accurate]
                                  [--t-end 3.4] [--threads 1] [--no-small]
                                  [--out benches/results/wave_family]

Runs ``standing-wave`` through the real run loop (:func:`hpm_rs.run_scene`, the loop of
``hpm-rs run``) for every case with a tabulated fully nonlinear solution
(:data:`hpm_rs.analysis.theory.REFERENCES`: h = 1 m with A = 0.1 and 0.025 m, h = 0.75 m
with A = 0.075 m; λ = 2 m) and, unless ``--no-small``, a small wave (h = 1 m, A = 0.01 m)
where second-order theory is the truth, at each spacing of ``--dxs``, with the scene's
defaults (dt 1e-3 s, …) or ``--preset`` and its implied parameters, as
``hpm-rs run standing-wave --preset`` sets them. Each run goes to
``OUT/dx{dx}-h{h}-A{A}-{preset}/`` (replacing an earlier run there); the numbers are read
from its ``summary.json``.

Prints one markdown table row per run: the RMS of ``η − η_nonlinear`` and of
``η − η_second-order`` at the centre over ``[0, min(3.4 s, t_end)]`` divided by A, the
largest energy error and the largest constraint energy (``Σ|λ g|``, what the residuals
leave), both relative to the wave energy ρgA²λ/4, the wall time of the stepping (not the
set-up) and the milliseconds per step. The same rows go to ``OUT/wave_family.csv``, where
a row replaces an earlier one of the same dx, A, h, preset and t_end.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import sys
import time
from pathlib import Path
from typing import Any, NamedTuple

import hpm_rs
from hpm_rs.analysis import theory
from hpm_rs.scenes.standing_wave import PRESETS, RMS_WINDOWS

BENCHES = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCHES))  # benches/machine.py
from machine import commit

WINDOW = f"0-{RMS_WINDOWS[0]:g}s"
"""The summary's first RMS window (0–3.4 s), clipped there to the run's end."""
KEY = ("dx", "amplitude", "depth", "preset", "t_end")
"""The columns that name a run in the CSV."""


class Case(NamedTuple):
    amplitude: float
    depth: float
    wavelength: float


SMALL = Case(0.01, 1.0, 2.0)
"""A wave small enough for second-order theory to be the truth (kA = 0.031)."""


def cases(small: bool) -> list[Case]:
    family = [Case(c.amplitude, c.depth, c.wavelength) for c in theory.REFERENCES]
    return family + ([SMALL] if small else [])


def run_case(
    case: Case, dx: float, preset: str | None, t_end: float, threads: int, out: Path
) -> dict[str, Any]:
    """One run into its folder under ``out``; the CSV row of its ``summary.json``."""
    name = preset or "defaults"
    folder = out / f"dx{dx:g}-h{case.depth:g}-A{case.amplitude:g}-{name}"
    extra: dict[str, Any] = {} if preset is None else {"preset": preset}
    t0 = time.perf_counter()
    summary = hpm_rs.run_scene(
        "standing-wave",
        folder,
        force=True,
        dx=dx,
        amplitude=case.amplitude,
        depth=case.depth,
        wavelength=case.wavelength,
        t_end=t_end,
        threads=threads,
        **extra,
    )
    elapsed = time.perf_counter() - t0
    rms = (summary.get("rms_error_over_amplitude") or {}).get(WINDOW) or {}
    steps = int(summary["steps"])
    wall = float(summary["wall_time_s"])
    return {
        "dx": dx,
        "amplitude": case.amplitude,
        "depth": case.depth,
        "wavelength": case.wavelength,
        "preset": name,
        "t_end": t_end,
        "rms_window_s": rms.get("t_max"),
        "particles": summary.get("fluid_particles"),
        "steps": steps,
        "rms_nonlinear": rms.get("nonlinear"),
        "rms_second_order": rms.get("second_order"),
        "rms_linear": rms.get("linear"),
        "energy_error_max": summary.get("energy_error_max"),
        "constraint_energy_max": summary.get("constraint_energy_max"),
        "newton_iterations_mean": summary.get("newton_iterations_mean"),
        "wall_time_s": wall,
        "setup_time_s": summary.get("setup_time_s"),
        "total_time_s": elapsed,
        "ms_per_step": 1e3 * wall / steps if steps else None,
        "threads": threads,
        "commit": commit(),
        "date": datetime.date.today().isoformat(),
        "folder": shown(folder),
    }


def shown(path: Path) -> str:
    """``path`` relative to the repository when it lies inside it."""
    try:
        return str(path.resolve().relative_to(BENCHES.parent))
    except ValueError:
        return str(path)


def fmt(value: Any, spec: str) -> str:
    return "—" if value is None else format(value, spec)


HEADER = (
    "| dx | A | h | preset | RMS/A nonlinear | RMS/A 2nd order | energy error max "
    "| constraint energy max | wall s | ms/step |\n"
    "|---|---|---|---|---|---|---|---|---|---|"
)


def markdown(row: dict[str, Any]) -> str:
    cells = [
        f"{row['dx']:g}",
        f"{row['amplitude']:g}",
        f"{row['depth']:g}",
        row["preset"],
        fmt(row["rms_nonlinear"], ".4f"),
        fmt(row["rms_second_order"], ".4f"),
        fmt(row["energy_error_max"], ".2e"),
        fmt(row["constraint_energy_max"], ".2e"),
        fmt(row["wall_time_s"], ".1f"),
        fmt(row["ms_per_step"], ".1f"),
    ]
    return "| " + " | ".join(cells) + " |"


def _key(row: dict[str, Any]) -> tuple[str, ...]:
    return tuple(f"{float(row[k]):g}" if k != "preset" else str(row[k]) for k in KEY)


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Writes ``rows`` into ``path``, replacing the earlier rows of the same runs."""
    kept: list[dict[str, Any]] = []
    if path.exists():
        with path.open(newline="") as f:
            new = {_key(r) for r in rows}
            kept = [r for r in csv.DictReader(f) if _key(r) not in new]
    fields = list(rows[0])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in kept + rows:
            w.writerow({k: "" if r.get(k) is None else r.get(k) for k in fields})
    tmp.replace(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dxs", default="0.04,0.02", help="spacings, comma-separated (0.04,0.02)")
    ap.add_argument("--preset", choices=PRESETS, default=None, help="the scene's --preset")
    ap.add_argument("--t-end", type=float, default=3.4, help="simulated seconds (3.4)")
    ap.add_argument("--threads", type=int, default=1, help="worker threads per run (1)")
    ap.add_argument("--no-small", action="store_true", help="skip the A = 0.01 m wave")
    ap.add_argument("--out", type=Path, default=BENCHES / "results" / "wave_family")
    args = ap.parse_args()
    dxs = [float(v) for v in args.dxs.split(",") if v.strip()]

    print(HEADER, flush=True)
    rows: list[dict[str, Any]] = []
    for dx in dxs:
        for case in cases(not args.no_small):
            try:
                row = run_case(case, dx, args.preset, args.t_end, args.threads, args.out)
            except hpm_rs.RunFailed as exc:
                print(f"dx {dx:g}, A {case.amplitude:g}, h {case.depth:g}: {exc}", file=sys.stderr)
                continue
            rows.append(row)
            print(markdown(row), flush=True)
    if rows:
        path = args.out / "wave_family.csv"
        write_csv(path, rows)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
