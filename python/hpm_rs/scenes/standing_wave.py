"""The paper's standing wave (Suzuki & Koshizuka, §3(1)): builder and runnable scene.

:func:`standing_wave_simulation` makes the simulation; ``hpm-rs run standing-wave`` samples
the centre elevation (:mod:`hpm_rs.analysis.surface`) and the diagnostics, compares them
with linear, second-order and fully nonlinear theory (:mod:`hpm_rs.analysis.theory`) and
draws the paper's Figs. 2, 3 and 5 (:mod:`.standing_wave_plots`).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core, geometry, options
from ..analysis import surface
from ..flags import COUNT, FINITE, NON_NEGATIVE, POSITIVE, WHOLE
from ..options import FluidOptions
from . import relaxed_start as kept
from .base import cells
from .fluid import GRAVITY, FluidSceneSpec, fluid_options
from .relaxed_start import relaxed_key, still_options
from .standing_wave_plots import plots
from .standing_wave_summary import RMS_WINDOWS, columns, probe, summary, wave_energy
from .standing_wave_summary import accuracy as _accuracy  # noqa: F401 (tests import it here)

__all__ = [
    "DEFAULTS",
    "PRESETS",
    "RMS_WINDOWS",
    "StandingWave",
    "preset_parameters",
    "relaxed_key",
    "standing_wave_simulation",
    "still_options",
]

SNAPSHOT_TIMES = (0.3, 0.6, 0.9, 1.1, 1.7)
"""Times of the particle snapshots (the paper's Fig. 3), s."""

PRESETS = options.PRESETS
"""Named set-ups of the standing wave (``--preset``; :data:`hpm_rs.options.PRESETS`)."""

RELAXED_START = "relaxed_start.npz"
"""File in the run folder that keeps the relaxed still-water set of ``--lattice relaxed``."""

DENSITY = 1000.0

DEFAULTS: dict[str, Any] = {"skin": 0.15}
"""The standing wave's own defaults of :class:`~hpm_rs.options.FluidOptions`. Its particles
move a few hundredths of a spacing per step, so a thin Verlet skin costs few extra rebuilds
and saves list entries in every pair pass (3–20 % per run; ``docs/method.md``). Fast flows
(the dam break) keep 0.3, which allows 0.375 spacings of travel per step at support 2.5."""


def preset_lattice(name: str) -> str:
    """The start of preset ``name``: ``accurate`` the relaxed still water, ``paper`` the
    square lattice."""
    return "relaxed" if name == "accurate" else "square"


def preset_parameters(name: str, spacing: float, dt: float) -> dict[str, Any]:
    """Support, core repulsion (:func:`hpm_rs.options.preset_options`) and lattice
    (:func:`preset_lattice`) of preset ``name`` at ``spacing`` and step ``dt``."""
    fluid = options.preset_options(name, spacing, dt, DENSITY)
    return {**fluid, "lattice": preset_lattice(name)}


def standing_wave_simulation(
    dim: int = 2,
    spacing: float = 0.01,
    dt: float = 1e-3,
    amplitude: float = 0.1,
    depth: float = 1.0,
    wavelength: float = 2.0,
    *,
    walls: str = "planar",
    density: float = DENSITY,
    slab_layers: int = 8,
    lattice: str = "square",
    relax_time: float = 2.0,
    relaxed_start: str | os.PathLike[str] | None = None,
    relax_progress: Callable[[int, int], None] | None = None,
    relaxed_from: str | os.PathLike[str] | None = None,
    threads: int = 0,
    options: FluidOptions | None = None,
    realisation: int = 0,
    **option_overrides: Any,
) -> _core.Simulation:
    """The paper's standing wave (Suzuki & Koshizuka, §3(1)) as a simulation.

    A periodic box ``−λ/2 ≤ x < λ/2`` (and ``0 ≤ z < slab_layers·dx`` in 3D) of fluid of depth
    ``h`` at rest, with the initial surface ``η0(x) = A cos k(x + λ/2)`` on a square lattice
    of spacing ``dx``, under gravity ``(0, −9.81[, 0])``. The fluid's physics and solver are
    ``options`` (:class:`~hpm_rs.options.FluidOptions`, the scene's :data:`DEFAULTS` when
    not given) or its fields as keyword arguments (``support=4.0``); they are the same for
    the relaxation and the run.

    ``walls="planar"`` replaces the bottom wall particles by a smeared planar wall at
    ``y = −h`` (``ceil(support)`` layers), which keeps the tangential momentum an exact
    symmetry; ``walls="particles"`` keeps ``ceil(support)`` layers of fixed wall particles.

    ``lattice="relaxed"`` starts from a settled particle set instead of the square lattice:
    still water of depth ``h`` on the lattice is relaxed by kinetic damping
    (:meth:`Simulation.relax`) for ``relax_time`` simulated seconds at ``dt``, then every
    column is stretched vertically by ``(h + η0(x))/h`` (masses and volumes with it). The
    square lattice under hydrostatic pressure is not a stable equilibrium of the discrete
    Lagrangian (``docs/method.md``); the relaxed set is much quieter.

    ``relaxed_start`` (the file that keeps the relaxed set), ``relaxed_from`` and
    ``relax_progress`` are those of :func:`~.relaxed_start.relaxed_still_water`.
    """
    opts = fluid_options(options, option_overrides, DEFAULTS)
    if relaxed_from is not None and lattice != "relaxed":
        raise ValueError("relaxed_from needs lattice='relaxed'")
    if lattice not in ("square", "relaxed"):
        raise ValueError(f"lattice must be 'square' or 'relaxed', got {lattice!r}")
    if walls not in ("planar", "particles"):
        raise ValueError(f"walls must be 'planar' or 'particles', got {walls!r}")
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    wall_layers = math.ceil(opts.support)
    scene = geometry.standing_wave_lattice(
        dim, spacing, amplitude, depth, wavelength, density, wall_layers, slab_layers
    )
    ps = scene.particles
    positions, velocities, masses, kinds = ps.positions, ps.velocities, ps.masses, ps.kinds
    planar_walls: list[tuple[int, float, int, int]] | None = None
    if walls == "planar":
        keep = kinds != 1
        positions, velocities, masses, kinds = (
            positions[keep],
            velocities[keep],
            masses[keep],
            kinds[keep],
        )
        planar_walls = [(1, -float(depth), -1, wall_layers)]
    volumes = None
    if lattice == "relaxed":
        if not (math.isfinite(relax_time) and relax_time >= 0.0):
            raise ValueError(f"relax_time must be a non-negative time, got {relax_time}")
        # The still water is relaxed with the reference surface and RATTLE whatever the run
        # uses (still_options; those fields do not enter the key).
        key = relaxed_key(
            opts, dim, spacing, dt, depth, wavelength, walls, density, slab_layers, relax_time
        )
        settled, still_mass = kept.relaxed_still_water(
            key,
            dim,
            math.ceil(relax_time / dt),
            relaxed_start,
            relaxed_from,
            relax_progress,
            lambda: standing_wave_simulation(
                dim,
                spacing,
                dt,
                0.0,
                depth,
                wavelength,
                walls=walls,
                density=density,
                slab_layers=slab_layers,
                threads=threads,
                options=still_options(opts),
            ),
        )
        positions, velocities, masses, kinds, volumes = kept.stretched_start(
            settled, still_mass, positions, masses, kinds, amplitude, depth, wavelength, density
        )
    positions = geometry.realisation(positions, kinds == 0, spacing, realisation)
    return _core.Simulation(
        positions,
        velocities,
        masses,
        kinds,
        volumes=volumes,
        dt=dt,
        spacing=spacing,
        box_lo=scene.box_lo,
        box_hi=scene.box_hi,
        periodic=scene.periodic,
        gravity=[0.0, -GRAVITY] + ([0.0] if dim == 3 else []),
        threads=threads,
        planar_walls=planar_walls,
        options=opts,
    )


def _whole(n: float) -> int:
    """A particle count (``inf`` for a bad spacing becomes a count no machine holds)."""
    return int(min(n, 2.0**62)) + 1


class StandingWave(FluidSceneSpec):
    """The paper's case: depth 1 m, wavelength 2 m, A = 0.1 m, dx 0.01 m, dt 1e-3 s, 5 s."""

    name = "standing-wave"
    description = (
        "standing wave in a periodic box, depth 1 m, wavelength 2 m, A = 0.1 m (paper §3(1))"
    )
    default_dt = 1e-3
    default_t_end = 5.0
    default_output_every = 0.005
    fluid_defaults = DEFAULTS
    preset_help = " from a relaxed start (a square lattice for paper)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--dim", type=int, choices=(2, 3), default=2, help="dimension (2)")
        parser.add_argument("--dx", type=POSITIVE, default=0.01, help="particle spacing, m (0.01)")
        parser.add_argument(
            "--amplitude",
            type=FINITE,
            default=0.1,
            help="wave amplitude A, m, below the depth in size; 0: still water (0.1)",
        )
        parser.add_argument("--depth", type=POSITIVE, default=1.0, help="water depth h, m (1)")
        parser.add_argument("--wavelength", type=POSITIVE, default=2.0, help="wavelength λ, m (2)")
        parser.add_argument(
            "--walls",
            choices=("planar", "particles"),
            default="planar",
            help="bottom wall: smeared planar wall or wall particles (planar)",
        )
        parser.add_argument(
            "--slab-layers",
            type=COUNT,
            default=None,
            help="lattice layers across the 3D slab (default: 8, or the fewest that make the "
            "periodic slab wider than twice the interaction radius)",
        )
        parser.add_argument(
            "--lattice",
            choices=("square", "relaxed"),
            default=None,
            help="initial particles: the paper's square lattice, or still water relaxed by "
            "kinetic damping and stretched to the initial surface (from --preset)",
        )
        parser.add_argument(
            "--relax-time",
            type=NON_NEGATIVE,
            default=2.0,
            help="simulated seconds of relaxation for --lattice relaxed; 0: the stretched "
            "lattice unrelaxed (2)",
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
            "--realisation",
            type=WHOLE,
            default=0,
            help="realisation K: the fluid start displaced by 1e-6-spacing noise of seed K (0)",
        )
        self.add_fluid_arguments(parser)

    def parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        # The preset's fluid options come with the other fluid flags (fluid_from_args).
        fluid = self.fluid_from_args(args, args.dx, getattr(args, "dt", None), DENSITY)
        return {
            "dim": args.dim,
            "dx": args.dx,
            "amplitude": args.amplitude,
            "depth": args.depth,
            "wavelength": args.wavelength,
            **options.to_params(fluid),
            "walls": args.walls,
            # (8 in 2D, where there is no slab: the relaxed starts are keyed with it.)
            "slab_layers": args.slab_layers
            or (geometry.slab_layers(fluid.support, fluid.skin) if args.dim == 3 else 8),
            "preset": args.preset,
            "lattice": preset_lattice(args.preset) if args.lattice is None else args.lattice,
            "relax_time": args.relax_time,
            "realisation": args.realisation,
            "relaxed_from": None if args.relaxed_from is None else str(args.relaxed_from),
        }

    def count_particles(self, params: dict[str, Any]) -> int | None:
        spacing = params["dx"]
        rows = cells(params["depth"] + abs(params["amplitude"]), spacing)
        if params.get("walls") == "particles":
            rows += math.ceil(float(params.get("support", 2.5)))
        layers = float(params.get("slab_layers", 8)) if params.get("dim") == 3 else 1.0
        return _whole(cells(params["wavelength"], spacing) * rows * layers)

    def build(
        self,
        params: dict[str, Any],
        relaxed_start: Path | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> _core.Simulation:
        p = params
        return standing_wave_simulation(
            dim=p["dim"],
            spacing=p["dx"],
            dt=p["dt"],
            amplitude=p["amplitude"],
            depth=p["depth"],
            wavelength=p["wavelength"],
            walls=p["walls"],
            slab_layers=p["slab_layers"],
            lattice=p["lattice"],
            relax_time=p["relax_time"],
            relaxed_start=relaxed_start,
            relax_progress=progress,
            relaxed_from=p.get("relaxed_from"),
            threads=p.get("threads", 0),
            options=self.fluid(p),
            realisation=int(p.get("realisation", 0)),
        )

    def relaxed_key(self, params: dict[str, Any]) -> str:
        """The key of the relaxed still-water set that :meth:`build` looks up for these
        parameters (:func:`relaxed_key`), whether or not they ask for a relaxed start."""
        p = params
        return relaxed_key(
            self.fluid(p),
            p["dim"],
            p["dx"],
            p["dt"],
            p["depth"],
            p["wavelength"],
            p["walls"],
            DENSITY,
            p["slab_layers"],
            p["relax_time"],
        )

    def stored(self, params: dict[str, Any], out: Path) -> dict[str, Any]:
        # A resume reads the relaxed set from its own folder (relaxed_start.npz, written
        # when the run started), never from the path the first run took it from.
        return {**params, "relaxed_from": None}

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
        return probe(sim, params)

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        return columns(int(sim.dim))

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
        return wave_energy(sim, params, DENSITY)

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
        return summary(sim, params, ctx, rows, history, DENSITY)

    def plots(
        self,
        out: Path,
        params: dict[str, Any],
        rows: list[dict[str, float]],
        snapshots: list[dict[str, Any]],
        summary: dict[str, Any],
    ) -> list[str]:
        return plots(out, argparse.Namespace(**params), rows, snapshots, summary)
