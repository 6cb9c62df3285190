"""The ``hpm-rs`` command line: list the built-in scenes, run one and write its results.

``hpm-rs run standing-wave`` steps the simulation in chunks, samples the centre elevation
and the diagnostics every ``--output-every-s`` of simulated time, and writes into ``--out``:

* ``timeseries.csv`` — one row per sample (written as it goes);
* ``summary.json`` — parameters, sizes, timings, errors against theory, conservation;
* ``eta_centre.png``, ``energy.png``, ``snapshots.png`` — the paper's Figs. 2, 5 and 3.

Exit codes: 0 success, 1 interrupted (Ctrl-C), 2 invalid input or a failed step (whatever
was gathered up to the failure is still written, with ``"error"`` in ``summary.json``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from . import _core, scenes, surface, theory

__all__ = ["build_parser", "main"]

SNAPSHOT_TIMES = (0.3, 0.6, 0.9, 1.1, 1.7)
"""Times of the particle snapshots (the paper's Fig. 3), s."""

RMS_WINDOWS = (3.4, 5.0)
"""Upper ends of the windows ``[0, t_max]`` of the RMS errors against theory, s."""

DENSITY = 1000.0


class _Failure(Exception):
    """A run stopped early; carries the exit code and the message for summary.json."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hpm-rs``."""
    parser = argparse.ArgumentParser(
        prog="hpm-rs",
        description="Hamiltonian particle method (Suzuki & Koshizuka) for incompressible "
        "free-surface flow.",
    )
    parser.add_argument("--version", action="version", version=f"hpm-rs {_core.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sub.add_parser("list", help="name the built-in scenes")

    run = sub.add_parser("run", help="run a built-in scene and write its results")
    run.add_argument("scene", choices=sorted(scenes.SCENES), help="the scene to run")
    run.add_argument("--dim", type=int, choices=(2, 3), default=2, help="dimension (2)")
    run.add_argument("--dx", type=float, default=0.01, help="particle spacing, m (0.01)")
    run.add_argument("--dt", type=float, default=1e-3, help="time step, s (1e-3)")
    run.add_argument("--t-end", type=float, default=5.0, help="simulated time, s (5)")
    run.add_argument("--amplitude", type=float, default=0.1, help="wave amplitude A, m (0.1)")
    run.add_argument("--depth", type=float, default=1.0, help="water depth h, m (1)")
    run.add_argument("--wavelength", type=float, default=2.0, help="wavelength λ, m (2)")
    run.add_argument(
        "--free-surface",
        choices=("reference", "unilateral"),
        default="reference",
        help="free-surface treatment (reference)",
    )
    run.add_argument(
        "--kernel",
        default="wendland_c2",
        help="kernel: wendland_c2, wendland_c4 or quintic (wendland_c2)",
    )
    run.add_argument(
        "--support", type=float, default=2.5, help="kernel support radius in spacings (2.5)"
    )
    run.add_argument(
        "--solver", choices=("cholesky", "cg"), default="cholesky", help="linear solver"
    )
    run.add_argument(
        "--integrator",
        choices=("rattle", "yoshida4"),
        default="rattle",
        help="RATTLE (2nd order) or its Yoshida triple-jump composition (4th order)",
    )
    run.add_argument(
        "--tolerance", type=float, default=1e-10, help="Newton tolerance on max|g|/V (1e-10)"
    )
    run.add_argument(
        "--walls",
        choices=("planar", "particles"),
        default="planar",
        help="bottom wall: smeared planar wall or wall particles (planar)",
    )
    run.add_argument(
        "--slab-layers", type=int, default=8, help="lattice layers across the 3D slab (8)"
    )
    run.add_argument("--threads", type=int, default=0, help="worker threads, 0 = all (0)")
    run.add_argument("--out", type=Path, default=None, help="output folder (out/<scene>)")
    run.add_argument(
        "--output-every-s",
        type=float,
        default=0.005,
        help="sampling interval of the time series in simulated seconds (0.005)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hpm-rs`` and ``python -m hpm_rs``; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.command == "list":
        return _cmd_list()
    return _cmd_run(args)


def _cmd_list() -> int:
    width = max(len(name) for name in scenes.SCENES)
    for name, scene in sorted(scenes.SCENES.items()):
        print(f"{name:<{width}}  {scene.description}")
    return 0


def _error(message: str) -> None:
    print(f"hpm-rs: error: {' '.join(message.split())}", file=sys.stderr)


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _jsonable(value: Any) -> Any:
    """Plain JSON types; NaN and infinities become ``None``."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    return str(value)


def _columns(dim: int) -> list[str]:
    cols = [
        "t",
        "step",
        "eta_centre",
        "eta_centre_raw",
        "e_kinetic",
        "e_potential",
        "e_total",
        "momentum_x",
        "momentum_y",
    ]
    if dim == 3:
        cols.append("momentum_z")
    cols.append("angular_momentum")
    if dim == 3:
        cols += ["angular_momentum_x", "angular_momentum_y"]
    cols += [
        "residual_max",
        "residual_rms",
        "newton_iterations",
        "solver_iterations",
        "active_set_sweeps",
        "active_constraints",
        "rebuilt",
    ]
    return cols


class _Progress:
    """A carriage-return progress line on stderr."""

    def __init__(self, t_end: float, n_total: int, quiet: bool, stream: IO[str]) -> None:
        self.t_end = t_end
        self.n_total = n_total
        self.quiet = quiet
        self.stream = stream
        self.start = time.perf_counter()
        self.last = -math.inf
        self.shown = False

    def update(self, t: float, steps: int, force: bool = False) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if not force and now - self.last < 0.5:
            return
        self.last = now
        elapsed = now - self.start
        rate = steps / elapsed if elapsed > 0 else 0.0
        eta = (self.n_total - steps) / rate if rate > 0 else math.inf
        eta_s = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "--:--:--"
        line = (
            f"\r  t = {t:7.3f} / {self.t_end:.3f} s  |  step {steps}/{self.n_total}  |  "
            f"{rate:8.1f} steps/s  |  ETA {eta_s} "
        )
        self.stream.write(line)
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()


def _cmd_run(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out is not None else Path("out") / args.scene
    params = {
        "scene": args.scene,
        "dim": args.dim,
        "dx": args.dx,
        "dt": args.dt,
        "t_end": args.t_end,
        "amplitude": args.amplitude,
        "depth": args.depth,
        "wavelength": args.wavelength,
        "free_surface": args.free_surface,
        "kernel": args.kernel,
        "support": args.support,
        "solver": args.solver,
        "integrator": args.integrator,
        "tolerance": args.tolerance,
        "walls": args.walls,
        "slab_layers": args.slab_layers,
        "threads": args.threads,
        "output_every_s": args.output_every_s,
        "out": str(out),
    }
    summary: dict[str, Any] = {"parameters": params, "version": _core.__version__}
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _error(f"cannot create {out}: {exc}")
        return 2
    for name, value in (("--dt", args.dt), ("--output-every-s", args.output_every_s)):
        if not (math.isfinite(value) and value > 0.0):
            _error(f"{name} must be positive, got {value}")
            return 2
    if not (math.isfinite(args.t_end) and args.t_end >= 0.0):
        _error(f"--t-end must be non-negative, got {args.t_end}")
        return 2

    try:
        sim = scenes.SCENES[args.scene].build(
            dim=args.dim,
            spacing=args.dx,
            dt=args.dt,
            amplitude=args.amplitude,
            depth=args.depth,
            wavelength=args.wavelength,
            free_surface=args.free_surface,
            kernel=args.kernel,
            support=args.support,
            threads=args.threads,
            linear_solver=args.solver,
            walls=args.walls,
            slab_layers=args.slab_layers,
            integrator=args.integrator,
            tolerance=args.tolerance,
        )
    except KeyboardInterrupt:
        summary["error"] = "interrupted while setting up"
        _write_summary(out, summary)
        _error("interrupted (Ctrl-C) while setting up; nothing was run")
        return 1
    except (ValueError, _core.SimulationError) as exc:
        summary["error"] = _describe(exc)
        _write_summary(out, summary)
        _error(_describe(exc))
        return 2

    return _run_simulation(sim, args, out, summary)


def _info_float(info: dict[str, Any], key: str, default: float) -> float:
    value = info.get(key)
    return default if value is None else float(value)


def _probe_range(args: argparse.Namespace, support_radius: float) -> tuple[float, float]:
    half = 1.5 * abs(args.amplitude) + 2.0 * support_radius
    return max(-half, -args.depth + 0.5 * support_radius), half


def _run_simulation(
    sim: _core.Simulation, args: argparse.Namespace, out: Path, summary: dict[str, Any]
) -> int:
    info = dict(sim.info())
    dx = _info_float(info, "spacing", args.dx)
    support_radius = _info_float(info, "support_radius", args.support * dx)
    dim = int(sim.dim)
    dt = float(sim.dt)
    summary.update(
        {
            "info": info,
            "particles": int(sim.n_particles),
            "fluid_particles": int(sim.n_fluid),
        }
    )

    n_total = round(args.t_end / dt)
    every = max(1, round(args.output_every_s / dt))
    sample_steps = set(range(every, n_total + 1, every)) | {n_total}
    snapshot_steps = {round(ts / dt): ts for ts in SNAPSHOT_TIMES if round(ts / dt) <= n_total}
    events = sorted((sample_steps | set(snapshot_steps)) - {0})

    columns = _columns(dim)
    rows: list[dict[str, float]] = []
    snapshots: list[dict[str, Any]] = []
    code = 0
    wall = 0.0
    probe: surface.SurfaceProbe | None = None
    progress = _Progress(args.t_end, n_total, args.quiet, sys.stderr)
    ts_path = out / "timeseries.csv"
    with ts_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()

        def sample() -> None:
            assert probe is not None
            raw = probe.raw(sim)
            row = _sample_row(sim, raw, raw - probe.offset)
            rows.append(row)
            writer.writerow({k: _csv_value(row.get(k, math.nan)) for k in columns})
            fh.flush()

        start = time.perf_counter()
        try:
            y_lo, y_hi = _probe_range(args, support_radius)
            probe = surface.SurfaceProbe(sim, args.depth, y_lo, y_hi, spacing=dx)
            sample()
            for target in events:
                n = target - int(sim.step_count)
                if n > 0:
                    sim.step(n)
                if target in sample_steps:
                    sample()
                if target in snapshot_steps:
                    snapshots.append(_snapshot(sim, snapshot_steps[target]))
                progress.update(float(sim.time), int(sim.step_count))
            progress.update(float(sim.time), int(sim.step_count), force=True)
        except KeyboardInterrupt:
            code = 1
            summary["error"] = "interrupted by the user (KeyboardInterrupt)"
        except (ValueError, _core.SimulationError) as exc:
            code = 2
            summary["error"] = _describe(exc)
        finally:
            wall = time.perf_counter() - start
            progress.close()

    steps = int(sim.step_count)
    summary.update(
        {
            "steps": steps,
            "t_reached": float(sim.time),
            "wall_time_s": wall,
            "steps_per_second": steps / wall if wall > 0 else None,
            "timers": dict(sim.timers()),
            "surface_estimator": probe.as_dict() if probe is not None else None,
            "snapshot_times": [s["t"] for s in snapshots],
        }
    )
    summary.update(_accuracy(args, rows))
    summary.update(_conservation(sim, args, info, rows, dim))
    summary.setdefault("error", None)
    summary["outputs"] = ["timeseries.csv", "summary.json"]
    summary["outputs"] += _plots(out, args, rows, snapshots, summary)
    _write_summary(out, summary)

    if code == 1:
        _error("interrupted (Ctrl-C); the results gathered so far were written to " + str(out))
    elif code == 2:
        _error(str(summary["error"]))
    elif not args.quiet:
        print(f"hpm-rs: wrote {out}", file=sys.stderr)
    return code


def _sample_row(sim: _core.Simulation, raw: float, eta: float) -> dict[str, float]:
    d = dict(sim.last_diagnostics())
    row = {k: float(v) for k, v in d.items()}
    row["t"] = float(sim.time)
    row["step"] = float(sim.step_count)
    row["eta_centre"] = eta
    row["eta_centre_raw"] = raw
    row["angular_momentum"] = float(d.get("angular_momentum_z", math.nan))
    return row


def _csv_value(v: float) -> str:
    if isinstance(v, bool):
        return str(int(v))
    fv = float(v)
    if math.isfinite(fv) and fv == int(fv) and abs(fv) < 2**53:
        return str(int(fv))
    return repr(fv)


def _snapshot(sim: _core.Simulation, t_nominal: float) -> dict[str, Any]:
    return {
        "t": float(sim.time),
        "t_nominal": t_nominal,
        "positions": np.array(sim.positions, dtype=np.float64, copy=True),
        "kinds": np.array(sim.kinds, copy=True),
        "pressure": np.array(sim.pressure, dtype=np.float64, copy=True),
    }


def _write_summary(out: Path, summary: dict[str, Any]) -> None:
    text = json.dumps(_jsonable(summary), indent=2, allow_nan=False)
    (out / "summary.json").write_text(text + "\n", encoding="utf-8")


def _series(rows: list[dict[str, float]], key: str) -> NDArray[np.float64]:
    return np.array([r.get(key, math.nan) for r in rows], dtype=np.float64)


def _accuracy(args: argparse.Namespace, rows: list[dict[str, float]]) -> dict[str, Any]:
    """RMS errors of ``eta_centre/A`` against the theories over ``[0, t_max]``."""
    t = _series(rows, "t")
    eta = _series(rows, "eta_centre")
    amp, h, lam = args.amplitude, args.depth, args.wavelength
    if t.size == 0 or amp == 0.0:
        return {"rms_error_over_amplitude": None}
    nonlinear = theory.nonlinear_reference(amp, h, lam)
    out: dict[str, Any] = {}
    for window in RMS_WINDOWS:
        t_max = min(window, float(t[-1]))
        entry: dict[str, Any] = {"t_max": t_max}
        entry["linear"] = (
            theory.rms_error(t, eta, t, theory.linear_eta(0.0, t, amp, h, lam), t_max) / amp
        )
        entry["second_order"] = (
            theory.rms_error(t, eta, t, theory.second_order_eta(0.0, t, amp, h, lam), t_max) / amp
        )
        if nonlinear is not None:
            entry["nonlinear"] = theory.rms_error(t, eta, *nonlinear, min(t_max, 5.0)) / amp
        else:
            entry["nonlinear"] = None
        out[f"0-{window:g}s"] = entry
    return {"rms_error_over_amplitude": out}


def _slab_thickness(info: dict[str, Any], args: argparse.Namespace, dim: int) -> float:
    if dim != 3:
        return 1.0
    if info.get("slab_thickness") is not None:
        return _info_float(info, "slab_thickness", 1.0)
    return args.slab_layers * _info_float(info, "spacing", args.dx)


def _history(sim: _core.Simulation) -> dict[str, NDArray[np.float64]]:
    try:
        hist = {k: np.asarray(v, dtype=np.float64) for k, v in sim.diagnostics().items()}
    except (AttributeError, TypeError, ValueError):
        return {}
    if "e_total" not in hist or hist["e_total"].size == 0:
        return {}
    return hist


def _conservation(
    sim: _core.Simulation,
    args: argparse.Namespace,
    info: dict[str, Any],
    rows: list[dict[str, float]],
    dim: int,
) -> dict[str, Any]:
    """Energy, momentum, residual and Newton statistics over every step (or every sample)."""
    hist = _history(sim)
    source = "steps" if hist else "samples"
    if not hist:
        hist = {k: _series(rows, k) for k in _columns(dim)}
    e_wave = theory.wave_energy(args.amplitude, args.wavelength, DENSITY)
    e_wave *= _slab_thickness(info, args, dim)
    res: dict[str, Any] = {"statistics_over": source, "wave_energy": e_wave}
    e = hist.get("e_total", np.empty(0))
    if e.size and e_wave > 0:
        rel = (e - e[0]) / e_wave
        res["energy_error_max"] = float(np.nanmax(np.abs(rel)))
        res["energy_error_final"] = float(rel[-1])
    else:
        res["energy_error_max"] = None
    for key, name in (("momentum_x", "momentum_x_max"), ("residual_max", "residual_max_max")):
        v = hist.get(key, np.empty(0))
        res[name] = float(np.nanmax(np.abs(v))) if v.size else None
    newton = hist.get("newton_iterations", np.empty(0))
    step = hist.get("step", np.arange(newton.size, dtype=np.float64))
    newton = newton[step > 0] if step.shape == newton.shape else newton
    res["newton_iterations_mean"] = float(np.mean(newton)) if newton.size else None
    res["newton_iterations_max"] = int(np.max(newton)) if newton.size else None
    return res


def _plots(
    out: Path,
    args: argparse.Namespace,
    rows: list[dict[str, float]],
    snapshots: list[dict[str, Any]],
    summary: dict[str, Any],
) -> list[str]:
    written: list[str] = []
    for name, fn in (
        ("eta_centre.png", lambda p: _plot_eta(p, args, rows)),
        ("energy.png", lambda p: _plot_energy(p, rows, summary)),
        ("snapshots.png", lambda p: _plot_snapshots(p, args, snapshots)),
    ):
        try:
            if fn(out / name):
                written.append(name)
        except (ValueError, RuntimeError, OSError) as exc:
            _error(f"could not draw {name}: {_describe(exc)}")
    return written


def _plot_eta(path: Path, args: argparse.Namespace, rows: list[dict[str, float]]) -> bool:
    from matplotlib.figure import Figure

    t = _series(rows, "t")
    if t.size == 0:
        return False
    eta = _series(rows, "eta_centre")
    amp, h, lam = args.amplitude, args.depth, args.wavelength
    tt = np.linspace(0.0, max(float(t[-1]), 1e-9), 2001)
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(tt, theory.linear_eta(0.0, tt, amp, h, lam), "--", lw=1, color="0.5", label="linear")
    ax.plot(
        tt,
        theory.second_order_eta(0.0, tt, amp, h, lam),
        ":",
        lw=1.5,
        color="tab:green",
        label="second order (Wu & Eatock Taylor)",
    )
    ref = theory.nonlinear_reference(amp, h, lam)
    if ref is not None:
        m = ref[0] <= t[-1] + 1e-12
        ax.plot(ref[0][m], ref[1][m], "-", lw=1, color="k", label="fully nonlinear potential flow")
    ax.plot(t, eta, "-", lw=1.5, color="tab:red", label="HPM")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("η at x = 0 [m]")
    ax.set_title(f"Standing wave, centre elevation (dx = {args.dx:g} m, dt = {args.dt:g} s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.savefig(path, dpi=120)
    return True


def _plot_energy(path: Path, rows: list[dict[str, float]], summary: dict[str, Any]) -> bool:
    from matplotlib.figure import Figure

    t = _series(rows, "t")
    e = _series(rows, "e_total")
    e_wave = summary.get("wave_energy")
    if t.size == 0 or not e_wave or not np.isfinite(e).any():
        return False
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, (e - e[0]) / e_wave, "-", lw=1.2, color="tab:blue")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("(E(t) − E(0)) / (ρ g A² λ / 4)")
    ax.set_title("Total energy error relative to the wave energy")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    return True


def _plot_snapshots(path: Path, args: argparse.Namespace, snapshots: list[dict[str, Any]]) -> bool:
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    if not snapshots:
        return False
    fluid_p = [s["pressure"][s["kinds"] == 0] for s in snapshots]
    finite = np.concatenate([p[np.isfinite(p)] for p in fluid_p])
    vmax = float(np.max(finite)) if finite.size else 1.0
    vmin = min(0.0, float(np.min(finite))) if finite.size else 0.0
    norm = Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1.0)
    n = len(snapshots)
    lam, h, dx = args.wavelength, args.depth, args.dx
    y_top = 2.0 * abs(args.amplitude) + 2.0 * dx
    y_bot = -h - (math.ceil(args.support) + 1) * dx
    width_in = 7.0
    panel_h = width_in * 0.8 * (y_top - y_bot) / lam + 0.4
    fig = Figure(figsize=(width_in + 1.2, panel_h * n + 0.3), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    pts_per_m = 0.8 * width_in * 72.0 / lam
    size = max(0.05, (0.9 * dx * pts_per_m) ** 2)
    mappable = None
    for ax, snap in zip(axes, snapshots):
        pos, kinds, p = snap["positions"], snap["kinds"], snap["pressure"]
        if pos.shape[1] == 3:  # one lattice row of the slab: the x–y section
            z = pos[:, 2]
            sel = np.abs(z - np.min(z[kinds == 0])) < 0.5 * dx
            pos, kinds, p = pos[sel], kinds[sel], p[sel]
        wall = kinds != 0
        if wall.any():
            ax.scatter(pos[wall, 0], pos[wall, 1], s=size, c="0.6", marker="s", linewidths=0)
        fl = ~wall
        mappable = ax.scatter(
            pos[fl, 0], pos[fl, 1], s=size, c=p[fl], cmap="viridis", norm=norm, linewidths=0
        )
        ax.set_xlim(-0.5 * lam, 0.5 * lam)
        ax.set_ylim(y_bot, y_top)
        ax.set_aspect("equal")
        ax.set_ylabel("y [m]")
        ax.set_title(f"t = {snap['t']:.3f} s", fontsize="small", loc="left")
    axes[-1].set_xlabel("x [m]")
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes), label="pressure [Pa]", shrink=0.6)
    fig.savefig(path, dpi=110)
    return True
