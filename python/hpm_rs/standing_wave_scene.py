"""The paper's standing wave (Suzuki & Koshizuka, §3(1)) as a runnable scene.

``hpm-rs run standing-wave`` samples the centre elevation (:mod:`hpm_rs.surface`) and the
diagnostics, compares them with linear, second-order and fully nonlinear theory
(:mod:`hpm_rs.theory`) and draws the paper's Figs. 2, 3 and 5:
``eta_centre.png``, ``snapshots.png``, ``energy.png``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core, runner, scenes, surface, theory

__all__ = [
    "FLUID_DEFAULTS",
    "FluidSceneSpec",
    "StandingWave",
    "add_fluid_arguments",
    "fluid_parameters",
    "solve_options",
]

SNAPSHOT_TIMES = (0.3, 0.6, 0.9, 1.1, 1.7)
"""Times of the particle snapshots (the paper's Fig. 3), s."""

RMS_WINDOWS = (3.4, 5.0)
"""Upper ends of the windows ``[0, t_max]`` of the RMS errors against theory, s."""

PRESETS = ("paper", "accurate")
"""Named set-ups of the standing wave (``--preset``)."""


def preset_parameters(name: str, dx: float, dt: float) -> dict[str, Any]:
    """Support, lattice and core repulsion of preset ``name`` at spacing ``dx`` and step
    ``dt``. ``accurate``: support 4 dx, a relaxed start, and a core of radius 0.5 dx whose
    pressure ``ρ (dx/2)² / (100 dt²)`` puts its pair frequency at ``ω·dt ≈ 0.5``
    (``ω² = 24 P/(ρ r_c²)``; 250 Pa at dx 0.01 and 1000 Pa at dx 0.02, dt 1e-3)."""
    if name == "paper":
        return {"support": 2.5, "lattice": "square", "core_radius": 0.0, "core_pressure": 0.0}
    if name == "accurate":
        pressure = DENSITY * (0.5 * dx) ** 2 / (100.0 * dt * dt)
        return {
            "support": 4.0,
            "lattice": "relaxed",
            "core_radius": 0.5,
            "core_pressure": pressure,
        }
    raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {name!r}")


RELAXED_START = "relaxed_start.npz"
"""File in the run folder that keeps the relaxed still-water set of ``--lattice relaxed``."""

DENSITY = 1000.0

FLUID_DEFAULTS: dict[str, Any] = {
    "free_surface": "reference",
    "kernel": "wendland_c2",
    "support": 2.5,
    "solver": "cholesky",
    "ordering": "nested-dissection",
    "integrator": "rattle",
    "tolerance": 1e-10,
    "symbolic_reuse": 1,
    "solve_precision": "single-factor",
    "refactor_newton": 0,
    "skin": scenes.DEFAULT_SKIN,
}

SOLVE_PRECISIONS = ("double", "single", "single-factor")
"""Values of ``solve_precision``: the precision of the Cholesky solves, and of the
factorisation too for ``single-factor``."""

STANDING_WAVE_SKIN = 0.15
"""The standing wave's Verlet skin, in support radii: its particles move a few hundredths of
a spacing per step, so a thin skin costs few extra rebuilds and saves list entries in every
pair pass (3–20 % per run; ``docs/method.md``). Fast flows (the dam break) keep 0.3, which
allows 0.375 spacings of travel per step at support 2.5 instead of 0.19."""


def add_fluid_arguments(
    parser: argparse.ArgumentParser, defaults: dict[str, Any] | None = None
) -> None:
    """The flags every fluid scene shares: free surface, kernel, support, solver,
    integrator, Newton tolerance."""
    d = {**FLUID_DEFAULTS, **(defaults or {})}
    parser.add_argument(
        "--free-surface",
        choices=("reference", "unilateral", "reference-unilateral"),
        default=d["free_surface"],
        help=f"free-surface treatment ({d['free_surface']})",
    )
    parser.add_argument(
        "--kernel",
        default=d["kernel"],
        help=f"kernel: wendland_c2, wendland_c4 or quintic ({d['kernel']})",
    )
    parser.add_argument(
        "--support",
        type=float,
        default=d["support"],
        help=f"kernel support radius in spacings ({d['support']:g})",
    )
    parser.add_argument(
        "--solver", choices=("cholesky", "cg"), default=d["solver"], help="linear solver"
    )
    parser.add_argument(
        "--ordering",
        choices=("nested-dissection", "amd"),
        default=d["ordering"],
        help=f"fill-reducing ordering of the Cholesky factor ({d['ordering']})",
    )
    parser.add_argument(
        "--integrator",
        choices=("rattle", "yoshida4"),
        default=d["integrator"],
        help="RATTLE (2nd order) or its Yoshida triple-jump composition (4th order)",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=d["tolerance"],
        help=f"Newton tolerance on max|g|/V ({d['tolerance']:g})",
    )
    parser.add_argument(
        "--symbolic-reuse",
        type=int,
        default=d["symbolic_reuse"],
        help="neighbour-list rebuilds across which the Cholesky pattern and symbolic "
        f"analysis are kept ({d['symbolic_reuse']})",
    )
    parser.add_argument(
        "--solve-precision",
        choices=SOLVE_PRECISIONS,
        default=d["solve_precision"],
        help="precision of the Cholesky solver: 'double', 'single' (triangular solves in "
        "single precision on a double factor) or 'single-factor' (the factorisation too, "
        "redone in double where a pivot fails); residuals and tolerances stay double "
        f"({d['solve_precision']})",
    )
    parser.add_argument(
        "--refactor-newton",
        type=int,
        default=d["refactor_newton"],
        help="keep the Cholesky factor until a step needs more Newton iterations than this "
        f"(0: refactorise after every step) ({d['refactor_newton']})",
    )
    parser.add_argument(
        "--skin",
        type=float,
        default=d["skin"],
        help="Verlet skin of the neighbour lists, in support radii; a step may move a "
        f"particle at most half of it ({d['skin']:g})",
    )


def fluid_parameters(args: argparse.Namespace) -> dict[str, Any]:
    """The shared fluid flags as parameters."""
    return {
        "free_surface": args.free_surface,
        "kernel": args.kernel,
        "support": args.support,
        "solver": args.solver,
        "ordering": args.ordering,
        "integrator": args.integrator,
        "tolerance": args.tolerance,
        "symbolic_reuse": args.symbolic_reuse,
        "solve_precision": args.solve_precision,
        "refactor_newton": args.refactor_newton,
        "skin": args.skin,
    }


def solve_options(params: dict[str, Any]) -> dict[str, Any]:
    """The Cholesky cost settings and the Verlet skin of ``params`` as keyword arguments of
    the scene builders (defaults for parameters written before they existed, so that their
    checkpoints still resume: the skin of those runs was :data:`~hpm_rs.scenes.DEFAULT_SKIN`)."""
    counts = {}
    for name, default in (("symbolic_reuse", 1), ("refactor_newton", 0)):
        v = params.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"{name} must be a non-negative whole number, got {v!r}")
        counts[name] = v
    # Parameters saved before solve_precision existed ran with "single".
    precision = params.get("solve_precision", "single")
    if precision not in SOLVE_PRECISIONS:
        raise ValueError(
            f"solve_precision must be one of {', '.join(map(repr, SOLVE_PRECISIONS))}, "
            f"got {precision!r}"
        )
    skin = params.get("skin", scenes.DEFAULT_SKIN)
    if isinstance(skin, bool) or not isinstance(skin, (int, float)) or not math.isfinite(skin):
        raise ValueError(f"skin must be a finite number of support radii, got {skin!r}")
    return {
        **counts,
        "single_precision_solves": precision != "double",
        "single_precision_factor": precision == "single-factor",
        "skin": float(skin),
    }


class FluidSceneSpec(runner.SceneSpec):
    """A fluid scene: its snapshots also keep the particle kinds and the pressure."""

    def snapshot(self, sim: Any, params: dict[str, Any], t_nominal: float) -> dict[str, Any]:
        snap = super().snapshot(sim, params, t_nominal)
        snap["kinds"] = np.array(sim.kinds, copy=True)
        snap["pressure"] = np.array(sim.pressure, dtype=np.float64, copy=True)
        return snap


class StandingWave(FluidSceneSpec):
    """The paper's case: depth 1 m, wavelength 2 m, A = 0.1 m, dx 0.01 m, dt 1e-3 s, 5 s."""

    name = "standing-wave"
    description = (
        "standing wave in a periodic box, depth 1 m, wavelength 2 m, A = 0.1 m (paper §3(1))"
    )
    default_dt = 1e-3
    default_t_end = 5.0
    default_output_every = 0.005

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--dim", type=int, choices=(2, 3), default=2, help="dimension (2)")
        parser.add_argument("--dx", type=float, default=0.01, help="particle spacing, m (0.01)")
        parser.add_argument(
            "--amplitude", type=float, default=0.1, help="wave amplitude A, m (0.1)"
        )
        parser.add_argument("--depth", type=float, default=1.0, help="water depth h, m (1)")
        parser.add_argument("--wavelength", type=float, default=2.0, help="wavelength λ, m (2)")
        add_fluid_arguments(parser, {"skin": STANDING_WAVE_SKIN})
        parser.add_argument(
            "--walls",
            choices=("planar", "particles"),
            default="planar",
            help="bottom wall: smeared planar wall or wall particles (planar)",
        )
        parser.add_argument(
            "--slab-layers", type=int, default=8, help="lattice layers across the 3D slab (8)"
        )
        parser.add_argument(
            "--lattice",
            choices=("square", "relaxed"),
            default="square",
            help="initial particles: the paper's square lattice, or still water relaxed by "
            "kinetic damping and stretched to the initial surface (square)",
        )
        parser.add_argument(
            "--relax-time",
            type=float,
            default=2.0,
            help="simulated seconds of relaxation for --lattice relaxed (2)",
        )
        parser.add_argument(
            "--relaxed-from",
            type=Path,
            default=None,
            help="take the relaxed still-water set from this relaxed_start.npz of another "
            "run instead of relaxing; its parameters must be these up to the solver's "
            "costs (precision, refactorisation, skin, ordering)",
        )
        parser.add_argument(
            "--core-radius",
            type=float,
            default=0.0,
            help="radius of the short-range repulsion against particle pairing, in "
            "spacings (0: off)",
        )
        parser.add_argument(
            "--core-pressure",
            type=float,
            default=0.0,
            help="pressure scale of the short-range repulsion, Pa (0: off)",
        )
        parser.add_argument(
            "--core-shape",
            choices=("cusp", "smooth"),
            default="cusp",
            help="profile of the short-range repulsion: (1 − r/r_c)⁴, a cone at r = 0, or "
            "(1 − r²/r_c²)⁴, smooth there (cusp)",
        )
        parser.add_argument(
            "--preset",
            choices=tuple(PRESETS),
            default="paper",
            help="paper: the paper's set-up (square lattice, support 2.5); accurate: support "
            "4, relaxed start, core repulsion of radius 0.5 dx and pressure ρ(dx/2)²/(100 dt²), "
            "which comes closest to the accuracy targets at dx 0.01 (README). Flags given "
            "explicitly override the preset (paper)",
        )
        # None marks a flag left to the preset.
        parser.set_defaults(support=None, lattice=None, core_radius=None, core_pressure=None)

    def parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        preset = preset_parameters(
            getattr(args, "preset", "paper"),
            args.dx,
            self.default_dt if getattr(args, "dt", None) is None else args.dt,
        )

        def pick(name: str) -> Any:
            value = getattr(args, name, None)
            return preset[name] if value is None else value

        fluid = fluid_parameters(args)
        fluid["support"] = pick("support")
        return {
            "dim": args.dim,
            "dx": args.dx,
            "amplitude": args.amplitude,
            "depth": args.depth,
            "wavelength": args.wavelength,
            **fluid,
            "walls": args.walls,
            "slab_layers": args.slab_layers,
            "preset": getattr(args, "preset", "paper"),
            "lattice": pick("lattice"),
            "relax_time": args.relax_time,
            "relaxed_from": None
            if getattr(args, "relaxed_from", None) is None
            else str(args.relaxed_from),
            "core_radius": pick("core_radius"),
            "core_pressure": pick("core_pressure"),
            "core_shape": getattr(args, "core_shape", "cusp"),
        }

    def build(
        self,
        params: dict[str, Any],
        relaxed_start: Path | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> _core.Simulation:
        p = params
        return scenes.standing_wave_simulation(
            dim=p["dim"],
            spacing=p["dx"],
            dt=p["dt"],
            amplitude=p["amplitude"],
            depth=p["depth"],
            wavelength=p["wavelength"],
            free_surface=p["free_surface"],
            kernel=p["kernel"],
            support=p["support"],
            threads=p.get("threads", 0),
            linear_solver=p["solver"],
            walls=p["walls"],
            slab_layers=p["slab_layers"],
            integrator=p["integrator"],
            ordering=p.get("ordering", "nested-dissection"),
            tolerance=p["tolerance"],
            lattice=p.get("lattice", "square"),
            relax_time=p.get("relax_time", 2.0),
            core_radius=p.get("core_radius", 0.0),
            core_pressure=p.get("core_pressure", 0.0),
            core_shape=p.get("core_shape", "cusp"),
            relaxed_start=relaxed_start,
            relax_progress=progress,
            relaxed_from=p.get("relaxed_from"),
            **solve_options(p),
        )

    def build_in(
        self,
        params: dict[str, Any],
        out: Path,
        progress: Callable[[int, int], None] | None = None,
    ) -> _core.Simulation:
        # The relaxed still-water set is kept in the run folder: a resume reads it back
        # instead of relaxing again (bit for bit the same set; the checkpoint's
        # fingerprint check guards the rest), and a relaxation that was stopped goes on
        # from the state kept there.
        if params.get("lattice", "square") == "relaxed":
            return self.build(params, out / RELAXED_START, progress)
        return self.build(params)

    def start(self, sim: Any, params: dict[str, Any]) -> surface.SurfaceProbe:
        info = dict(sim.info())
        dx = _info_float(info, "spacing", params["dx"])
        support_radius = _info_float(info, "support_radius", params["support"] * dx)
        half = 1.5 * abs(params["amplitude"]) + 2.0 * support_radius
        y_lo = max(-half, -params["depth"] + 0.5 * support_radius)
        level = None
        if params.get("lattice", "square") == "relaxed":
            # Stretched columns hold exactly the volume under η0: the level at x = 0 is η0(0).
            level = float(
                theory.linear_eta(
                    0.0, 0.0, params["amplitude"], params["depth"], params["wavelength"]
                )
            )
        return surface.SurfaceProbe(
            sim, params["depth"], y_lo, half, spacing=dx, column_level=level
        )

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        return _columns(int(sim.dim))

    def sample(
        self, sim: Any, params: dict[str, Any], ctx: surface.SurfaceProbe
    ) -> dict[str, float]:
        raw = ctx.raw(sim)
        row = super().sample(sim, params, ctx)
        row["eta_centre"] = raw - ctx.offset
        row["eta_centre_raw"] = raw
        row["angular_momentum"] = row.get("angular_momentum_z", math.nan)
        return row

    def energy_scale(self, sim: Any, params: dict[str, Any]) -> float:
        """The wave energy ρgA²λ/4 (times the slab thickness in 3D)."""
        e = theory.wave_energy(params["amplitude"], params["wavelength"], DENSITY)
        info = dict(sim.info())
        return e * _slab_thickness(info, argparse.Namespace(**params), int(sim.dim))

    def snapshot_times(self, params: dict[str, Any]) -> tuple[float, ...]:
        return SNAPSHOT_TIMES

    def summarize(
        self,
        sim: Any,
        params: dict[str, Any],
        ctx: Any,
        rows: list[dict[str, float]],
        history: dict[str, NDArray[np.float64]],
    ) -> dict[str, Any]:
        args = argparse.Namespace(**params)
        info = dict(sim.info())
        out: dict[str, Any] = {
            "fluid_particles": int(sim.n_fluid),
            "surface_estimator": ctx.as_dict() if ctx is not None else None,
        }
        out.update(_accuracy(args, rows))
        out.update(_conservation(history, args, info, rows, int(sim.dim)))
        return out

    def plots(
        self,
        out: Path,
        params: dict[str, Any],
        rows: list[dict[str, float]],
        snapshots: list[dict[str, Any]],
        summary: dict[str, Any],
    ) -> list[str]:
        return _plots(out, argparse.Namespace(**params), rows, snapshots, summary)


runner.register(StandingWave())


def _info_float(info: dict[str, Any], key: str, default: float) -> float:
    value = info.get(key)
    return default if value is None else float(value)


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


def _conservation(
    hist: dict[str, NDArray[np.float64]],
    args: argparse.Namespace,
    info: dict[str, Any],
    rows: list[dict[str, float]],
    dim: int,
) -> dict[str, Any]:
    """Energy, momentum, residual and Newton statistics over every step (or every sample)."""
    source = "steps" if hist.get("e_total", np.empty(0)).size else "samples"
    if source == "samples":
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
            runner.error(f"could not draw {name}: {runner.describe(exc)}")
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
