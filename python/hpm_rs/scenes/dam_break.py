"""The dam break of Martin & Moyce (1952) and Koshizuka & Oka (1996) as a runnable scene.

A water column of width ``a`` and height ``2a`` (n² = 2) collapses in a tank ``4a`` long
made of wall particles, with the unilateral free surface (density at most the rest
density, pressure non-negative). ``hpm-rs run dam-break`` samples the surge front
``front_x`` and the residual column height ``column_height`` into ``timeseries.csv``,
compares the front with the experiment in the dimensionless form ``Z = z/a`` against
``T = t·√(2g/a)`` (``summary.json`` → ``front_vs_experiment``) and draws ``front.png``,
``height.png`` and ``snapshots.png``. It writes ParaView frames every ``--output-every``
seconds by default.
"""

from __future__ import annotations

import argparse
import csv
import math
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core, geometry, options
from ..flags import POSITIVE, Number
from ..options import FluidOptions
from .base import cells, draw
from .base import series as _series
from .drawing import particle_panels
from .fluid import GRAVITY, FluidSceneSpec, fluid_options, particle_simulation

__all__ = [
    "DEFAULTS",
    "DamBreak",
    "dam_break_particles",
    "dam_break_simulation",
    "front_comparison",
    "martin_moyce",
]

DEFAULTS: dict[str, Any] = {"free_surface": "unilateral"}
"""The dam break's own defaults of :class:`~hpm_rs.options.FluidOptions`: the unilateral
free surface (density at most the rest density, pressure non-negative)."""

HEIGHT_RATIO = 2.0
"""The column's height in widths (n² = 2)."""

SNAPSHOT_T = (0.0, 1.0, 2.0, 3.0)
"""Dimensionless times T = t√(2g/a) of the particle snapshots."""


@cache
def _martin_moyce() -> dict[str, tuple[tuple[float, ...], tuple[float, ...]]]:
    text = (
        resources.files("hpm_rs")
        .joinpath("data/martin_moyce_1952_n2_2.csv")
        .read_text(encoding="utf-8")
    )
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    series: dict[str, tuple[list[float], list[float]]] = {}
    for row in csv.DictReader(lines):
        t_list, z_list = series.setdefault(row["series"], ([], []))
        t_list.append(float(row["T"]))
        z_list.append(float(row["Z"]))
    return {k: (tuple(v[0]), tuple(v[1])) for k, v in series.items()}


def martin_moyce() -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The experimental surge front for n² = 2: ``{series: (T, Z)}`` for the column widths
    ``a=1.125in`` and ``a=2.25in`` (see ``hpm_rs/data/README.md`` for the source)."""
    return {k: (np.array(t), np.array(z)) for k, (t, z) in _martin_moyce().items()}


def front_comparison(
    t_sim: NDArray[np.float64], z_sim: NDArray[np.float64], z_max: float
) -> dict[str, Any]:
    """RMS and largest difference of the simulated front ``Z(T)`` (linearly interpolated)
    against each experimental series, at the experimental ``T`` within the simulated range
    and before the simulated front reaches ``z_max`` (the far wall)."""
    out: dict[str, Any] = {}
    ok = np.isfinite(t_sim) & np.isfinite(z_sim)
    t_sim, z_sim = t_sim[ok], z_sim[ok]
    if t_sim.size < 2:
        return out
    reach = np.nonzero(z_sim >= z_max)[0]
    t_stop = float(t_sim[reach[0]]) if reach.size else float(t_sim[-1])
    for name, (t_exp, z_exp) in martin_moyce().items():
        m = (t_exp >= t_sim[0]) & (t_exp <= t_stop)
        if not m.any():
            out[name] = {"points": 0}
            continue
        diff = np.interp(t_exp[m], t_sim, z_sim) - z_exp[m]
        out[name] = {
            "points": int(m.sum()),
            "T_max": float(t_exp[m][-1]),
            "rms_dZ": float(np.sqrt(np.mean(diff**2))),
            "max_abs_dZ": float(np.max(np.abs(diff))),
            "mean_dZ": float(np.mean(diff)),
            "dZ": [float(d) for d in diff],
        }
    return out


def dam_break_particles(
    dim: int = 2,
    width: float = 0.2,
    spacing: float = 0.01,
    *,
    height_ratio: float = HEIGHT_RATIO,
    tank_ratio: float = 4.0,
    wall_ratio: float = 3.0,
    depth: float | None = None,
    wall_layers: int = 3,
    density: float = 1000.0,
) -> tuple[geometry.ParticleSet, geometry.ParticleSet]:
    """The fluid column and the tank walls of the dam break (Martin & Moyce 1952).

    A water column of width ``a = width`` and height ``height_ratio·a`` stands against the
    left wall (``0 ≤ x ≤ a``, ``0 ≤ y ≤ 2a``) of a tank ``tank_ratio·a`` long whose walls
    rise to ``wall_ratio·a`` (open at the top); in 3D the column and the tank are ``depth``
    deep along z (walls on both sides; ``a`` by default). Returns ``(fluid, walls)``."""
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    if not (math.isfinite(width) and width > 0.0):
        raise ValueError(f"the column width must be positive, got {width}")
    a = width
    if wall_ratio < height_ratio:
        raise ValueError("the tank walls must be at least as high as the column")
    if tank_ratio <= 1.0:
        raise ValueError("the tank must be longer than the column is wide")
    col_hi = [a, height_ratio * a]
    tank_hi = [tank_ratio * a, wall_ratio * a]
    if dim == 3:
        b = a if depth is None else depth
        col_hi.append(b)
        tank_hi.append(b)
    lo = [0.0] * dim
    fluid = geometry.block(lo, col_hi, spacing, density=density)
    walls = geometry.wall_box(lo, tank_hi, spacing, wall_layers, density=density, open_top=True)
    return fluid, walls


def dam_break_simulation(
    dim: int = 2,
    width: float = 0.2,
    spacing: float = 0.01,
    dt: float = 1e-3,
    *,
    depth: float | None = None,
    density: float = 1000.0,
    tank_ratio: float = 4.0,
    wall_ratio: float = 3.0,
    threads: int = 0,
    options: FluidOptions | None = None,
    **option_overrides: Any,
) -> _core.Simulation:
    """The dam break of :func:`dam_break_particles` (``ceil(support)`` wall layers) under
    gravity ``−9.81 ŷ``. The fluid options are the scene's :data:`DEFAULTS` (the unilateral
    free surface) unless ``options`` or keyword arguments named like its fields say
    otherwise."""
    opts = fluid_options(options, option_overrides, DEFAULTS)
    fluid, walls = dam_break_particles(
        dim,
        width,
        spacing,
        tank_ratio=tank_ratio,
        wall_ratio=wall_ratio,
        depth=depth,
        wall_layers=math.ceil(opts.support),
        density=density,
    )
    return particle_simulation(
        geometry.ParticleSet.concat([fluid, walls]),
        dt=dt,
        spacing=spacing,
        threads=threads,
        options=opts,
    )


def _timescale(params: dict[str, Any]) -> float:
    """√(2g/a): multiplies t to give T."""
    return math.sqrt(2.0 * GRAVITY / float(params["a"]))


class DamBreak(FluidSceneSpec):
    """Martin & Moyce's n² = 2 column: width a, height 2a, tank 4a, unilateral surface."""

    name = "dam-break"
    description = (
        "dam break: water column a wide, 2a high in a 4a tank of wall particles, unilateral "
        "free surface (Martin & Moyce 1952)"
    )
    default_dt = 5e-4
    default_t_end = 0.3
    default_output_every = 0.005
    default_frames_every = 0.01
    fluid_defaults = DEFAULTS
    default_preset = "paper"
    """Support 4 dx fails here: Newton diverges within 0.15 s with or without the core, at
    dt 5e-4 and 2.5e-4; support 3 follows Martin & Moyce less closely than 2.5 and the core
    changes nothing (``docs/results.md``, *The accurate set-up as the default*)."""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--dim", type=int, choices=(2, 3), default=2, help="dimension (2)")
        parser.add_argument(
            "--a", type=POSITIVE, default=0.2, help="column width a, m (0.2; height 2a)"
        )
        parser.add_argument("--dx", type=POSITIVE, default=0.01, help="particle spacing, m (0.01)")
        parser.add_argument(
            "--tank-ratio",
            type=Number(float, 1.0, strict=True),
            default=4.0,
            help="tank length in column widths, above 1 (4)",
        )
        parser.add_argument(
            "--wall-ratio",
            type=Number(float, HEIGHT_RATIO),
            default=3.0,
            help=f"wall height in column widths, at least the column's {HEIGHT_RATIO:g} (3)",
        )
        parser.add_argument(
            "--depth", type=POSITIVE, default=None, help="3D: column and tank depth, m (a)"
        )
        self.add_fluid_arguments(parser)

    def parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        return {
            "dim": args.dim,
            "a": args.a,
            "dx": args.dx,
            "tank_ratio": args.tank_ratio,
            "wall_ratio": args.wall_ratio,
            "depth": args.depth,
            **options.to_params(self.fluid_from_args(args, args.dx, getattr(args, "dt", None))),
            "preset": args.preset,
        }

    def count_particles(self, params: dict[str, Any]) -> int | None:
        a, spacing, dim = float(params["a"]), params["dx"], int(params["dim"])
        d = float(params.get("depth") or a)
        layer = math.ceil(float(params.get("support", 2.5))) * float(spacing)
        length, height = float(params["tank_ratio"]) * a, float(params["wall_ratio"]) * a
        if dim == 2:
            fluid = cells(a, spacing) * cells(2 * a, spacing)
            walls = cells(length + 2 * layer, spacing) * cells(height + layer, spacing)
            walls -= cells(length, spacing) * cells(height, spacing)
        else:
            fluid = cells(a, spacing) * cells(2 * a, spacing) * cells(d, spacing)
            walls = (
                cells(length + 2 * layer, spacing)
                * cells(height + layer, spacing)
                * cells(d + 2 * layer, spacing)
            ) - cells(length, spacing) * cells(height, spacing) * cells(d, spacing)
        return int(min(fluid + walls, 2.0**62)) + 1

    def build(self, params: dict[str, Any]) -> Any:
        p = params
        return dam_break_simulation(
            dim=p["dim"],
            width=p["a"],
            spacing=p["dx"],
            dt=p["dt"],
            depth=p.get("depth"),
            tank_ratio=p["tank_ratio"],
            wall_ratio=p["wall_ratio"],
            threads=p.get("threads", 0),
            options=self.fluid(p),
        )

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        return [
            "t",
            "step",
            "T",
            "front_x",
            "column_height",
            "Z",
            "H",
            "e_kinetic",
            "e_potential",
            "e_total",
            "residual_max",
            "constraint_energy",
            "newton_iterations",
            "active_constraints",
        ]

    def sample(self, sim: Any, params: dict[str, Any], ctx: Any) -> dict[str, float]:
        row = super().sample(sim, params, ctx)
        a, spacing = float(params["a"]), float(params["dx"])
        q = np.asarray(sim.positions)[np.asarray(sim.kinds) == 0]
        # A particle stands for its lattice cell: the front is half a spacing beyond the
        # outermost centre, so that Z = 1 and H = 2 at T = 0.
        front = float(np.max(q[:, 0])) + 0.5 * spacing
        near_wall = q[:, 0] < spacing
        height = float(np.max(q[near_wall, 1])) + 0.5 * spacing if near_wall.any() else 0.0
        row.update(
            {
                "T": row["t"] * _timescale(params),
                "front_x": front,
                "column_height": height,
                "Z": front / a,
                "H": height / a,
            }
        )
        return row

    def snapshot_times(self, params: dict[str, Any]) -> tuple[float, ...]:
        return tuple(t / _timescale(params) for t in SNAPSHOT_T)

    def summarize(
        self,
        sim: Any,
        params: dict[str, Any],
        ctx: Any,
        rows: list[dict[str, float]],
        history: dict[str, NDArray[np.float64]],
    ) -> dict[str, Any]:
        t_dimless = np.array([r.get("T", math.nan) for r in rows])
        z = np.array([r.get("Z", math.nan) for r in rows])
        q = np.asarray(sim.positions)
        fluid = q[np.asarray(sim.kinds) == 0]
        spacing = float(params["dx"])
        res = np.asarray(history.get("residual_max", np.empty(0)))
        return {
            "fluid_particles": int(sim.n_fluid),
            "front_vs_experiment": front_comparison(
                t_dimless, z, float(params["tank_ratio"]) - 0.5 * spacing / float(params["a"])
            ),
            "front_Z_final": float(z[-1]) if z.size else None,
            "fluid_min": [float(v) for v in fluid.min(axis=0)],
            "fluid_max": [float(v) for v in fluid.max(axis=0)],
            "residual_max_max": float(np.max(res)) if res.size else None,
        }

    def plots(
        self,
        out: Path,
        params: dict[str, Any],
        rows: list[dict[str, float]],
        snapshots: list[dict[str, Any]],
        summary: dict[str, Any],
    ) -> list[str]:
        return draw(
            out,
            [
                ("front.png", lambda p: _plot_front(p, params, rows)),
                ("height.png", lambda p: _plot_height(p, params, rows)),
                ("snapshots.png", lambda p: particle_panels(p, snapshots, params)),
            ],
        )


def _plot_front(path: Path, params: dict[str, Any], rows: list[dict[str, float]]) -> bool:
    from matplotlib.figure import Figure

    t, z = _series(rows, "T"), _series(rows, "Z")
    if t.size == 0:
        return False
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.add_subplot()
    markers = iter(("o", "s", "^", "v"))
    for name, (te, ze) in martin_moyce().items():
        ax.plot(te, ze, next(markers), mfc="none", color="k", label=f"Martin & Moyce, {name}")
    ax.plot(
        t, z, "-", color="tab:red", lw=1.8, label=f"HPM (dx = a/{params['a'] / params['dx']:.0f})"
    )
    ax.axhline(float(params["tank_ratio"]), color="0.6", lw=0.8, ls="--", label="far wall")
    ax.set_xlim(0.0, max(float(t[-1]), 1.0) * 1.05)
    ax.set_ylim(0.8, float(params["tank_ratio"]) + 0.5)
    ax.set_xlabel("T = t √(2g/a)")
    ax.set_ylabel("Z = z / a")
    ax.set_title(f"Dam break, surge front ({params['dim']}D, a = {params['a']:g} m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize="small")
    fig.savefig(path, dpi=120)
    return True


def _plot_height(path: Path, params: dict[str, Any], rows: list[dict[str, float]]) -> bool:
    from matplotlib.figure import Figure

    t, h = _series(rows, "T"), _series(rows, "H")
    if t.size == 0:
        return False
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, h, "-", color="tab:blue", lw=1.8, label="HPM")
    ax.set_xlabel("T = t √(2g/a)")
    ax.set_ylabel("H = (column height) / a")
    ax.set_title("Dam break, residual column height at the back wall")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.savefig(path, dpi=120)
    return True
