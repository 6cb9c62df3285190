"""Built-in scenes: ready-to-run :class:`hpm_rs.Simulation` objects."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from . import _core, geometry, runner

__all__ = [
    "GRAVITY",
    "SCENES",
    "Scene",
    "dam_break_particles",
    "dam_break_simulation",
    "particle_simulation",
    "standing_wave_simulation",
]

GRAVITY = 9.81

DEFAULT_SKIN = 0.3
"""The Verlet skin of the scene builders, in support radii: the core's default, and the skin of
runs written before it was a parameter."""
"""Magnitude of gravity, m/s², pointing along −y."""


def standing_wave_simulation(
    dim: int = 2,
    spacing: float = 0.01,
    dt: float = 1e-3,
    amplitude: float = 0.1,
    depth: float = 1.0,
    wavelength: float = 2.0,
    free_surface: str = "reference",
    kernel: str = "wendland_c2",
    support: float = 2.5,
    threads: int = 0,
    linear_solver: str = "cholesky",
    walls: str = "planar",
    *,
    density: float = 1000.0,
    slab_layers: int = 8,
    integrator: str = "rattle",
    ordering: str = "nested-dissection",
    tolerance: float = 1e-10,
    lattice: str = "square",
    relax_time: float = 2.0,
    core_radius: float = 0.0,
    core_pressure: float = 0.0,
    core_shape: str = "cusp",
    relaxed_start: str | os.PathLike[str] | None = None,
    symbolic_reuse: int = 1,
    single_precision_solves: bool = True,
    single_precision_factor: bool = True,
    refactor_newton: int = 0,
    skin: float = DEFAULT_SKIN,
    relax_progress: Callable[[int, int], None] | None = None,
    relaxed_from: str | os.PathLike[str] | None = None,
) -> _core.Simulation:
    """The paper's standing wave (Suzuki & Koshizuka, §3(1)) as a simulation.

    A periodic box ``−λ/2 ≤ x < λ/2`` (and ``0 ≤ z < slab_layers·dx`` in 3D) of fluid of depth
    ``h`` at rest, with the initial surface ``η0(x) = A cos k(x + λ/2)`` on a square lattice
    of spacing ``dx``, under gravity ``(0, −9.81[, 0])``. ``support`` is the kernel support
    radius in spacings.

    ``walls="planar"`` replaces the bottom wall particles by a smeared planar wall at
    ``y = −h`` (``ceil(support)`` layers), which keeps the tangential momentum an exact
    symmetry; ``walls="particles"`` keeps ``ceil(support)`` layers of fixed wall particles.

    ``lattice="relaxed"`` starts from a settled particle set instead of the square lattice:
    still water of depth ``h`` on the lattice is relaxed by kinetic damping
    (:meth:`Simulation.relax`) for ``relax_time`` simulated seconds at ``dt``, then every
    column is stretched vertically by ``(h + η0(x))/h`` (masses and volumes with it). The
    square lattice under hydrostatic pressure is not a stable equilibrium of the discrete
    Lagrangian (``docs/method.md``); the relaxed set is much quieter (its round-off grows
    an order of magnitude less), though not strictly stable either.

    ``core_radius`` (spacings) and ``core_pressure`` (Pa) switch on the short-range repulsion
    against particle pairing, ``core_shape`` picks its profile (:class:`Simulation`;
    ``docs/method.md``), for the relaxation and the run alike.

    ``symbolic_reuse``, ``single_precision_solves``, ``single_precision_factor`` and
    ``refactor_newton`` set the Cholesky solver's costs, and ``skin`` the Verlet skin (:class:`Simulation`), for the relaxation
    and the run alike.

    ``relaxed_start`` names a ``.npz`` file that keeps the relaxed still-water set: if it holds
    the set for these parameters, the relaxation is skipped and the set is read from it;
    otherwise the relaxation runs and the file is (re)written. The relaxation is deterministic,
    so both give the same simulation bit for bit (``hpm-rs resume`` relies on it). While
    the relaxation runs, the file keeps its state every :data:`RELAX_SAVE_EVERY` steps, and a
    relaxation that was stopped continues from there, to the same set bit for bit.
    ``relax_progress(done, total)`` is called after each of those stretches of steps.

    ``relaxed_from`` names the ``relaxed_start`` file of another run to take the set from
    instead of relaxing, when ``relaxed_start`` does not hold it already. Its parameters
    must be these except for the solver's costs (:data:`SOLVER_ONLY_KEYS`: they change
    how the relaxation was computed, not what it computes, beyond round-off), else a
    ``ValueError`` names the ones that differ. The set is then written to
    ``relaxed_start`` under this simulation's parameters, so a resume reads it there.
    """
    if relaxed_from is not None and lattice != "relaxed":
        raise ValueError("relaxed_from needs lattice='relaxed'")
    if lattice not in ("square", "relaxed"):
        raise ValueError(f"lattice must be 'square' or 'relaxed', got {lattice!r}")
    if walls not in ("planar", "particles"):
        raise ValueError(f"walls must be 'planar' or 'particles', got {walls!r}")
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    if not (math.isfinite(support) and support > 0.0):
        raise ValueError(f"support must be positive, got {support}")
    wall_layers = math.ceil(support)
    scene = _core.standing_wave(
        dim=dim,
        spacing=spacing,
        amplitude=amplitude,
        depth=depth,
        wavelength=wavelength,
        density=density,
        wall_layers=wall_layers,
        slab_layers=slab_layers,
    )
    positions = np.asarray(scene["positions"], dtype=np.float64)
    velocities = np.asarray(scene["velocities"], dtype=np.float64)
    masses = np.asarray(scene["masses"], dtype=np.float64)
    kinds = np.asarray(scene["kinds"])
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
    gravity = [0.0, -GRAVITY] + ([0.0] if dim == 3 else [])
    volumes = None
    if lattice == "relaxed":
        if not (math.isfinite(relax_time) and relax_time >= 0.0):
            raise ValueError(f"relax_time must be a non-negative time, got {relax_time}")
        solve_options: dict[str, Any] = {}
        # Only settings off their defaults enter the key, so that sets kept before these
        # options existed are still found.
        if symbolic_reuse != 1:
            solve_options["symbolic_reuse"] = symbolic_reuse
        if not single_precision_solves:
            solve_options["single_precision_solves"] = False
        if single_precision_factor:
            solve_options["single_precision_factor"] = True
        if refactor_newton != 0:
            solve_options["refactor_newton"] = refactor_newton
        if skin != DEFAULT_SKIN:
            solve_options["skin"] = skin
        # The core's profile is physics, not a solver cost: it enters the key as it is.
        if core_shape != "cusp":
            solve_options["core_shape"] = core_shape
        key = json.dumps(
            {
                **solve_options,
                "version": _core.__version__,
                "dim": dim,
                "spacing": spacing,
                "dt": dt,
                "depth": depth,
                "wavelength": wavelength,
                "kernel": kernel,
                "support": support,
                "linear_solver": linear_solver,
                "walls": walls,
                "density": density,
                "slab_layers": slab_layers,
                "ordering": ordering,
                "tolerance": tolerance,
                "relax_time": relax_time,
                "core_radius": core_radius,
                "core_pressure": core_pressure,
            },
            sort_keys=True,
        )
        cached = _read_relaxed_start(relaxed_start, key)
        if cached is None and relaxed_from is not None:
            cached = _read_relaxed_from(relaxed_from, key)
            if relaxed_start is not None:
                _write_relaxed_start(relaxed_start, key, *cached)
        if cached is not None:
            settled, still_mass = cached
        else:
            still = standing_wave_simulation(
                dim,
                spacing,
                dt,
                0.0,
                depth,
                wavelength,
                "reference",
                kernel,
                support,
                threads,
                linear_solver,
                walls,
                density=density,
                slab_layers=slab_layers,
                ordering=ordering,
                tolerance=tolerance,
                core_radius=core_radius,
                core_pressure=core_pressure,
                core_shape=core_shape,
                symbolic_reuse=symbolic_reuse,
                single_precision_solves=single_precision_solves,
                single_precision_factor=single_precision_factor,
                refactor_newton=refactor_newton,
                skin=skin,
            )
            _relax(still, math.ceil(relax_time / dt), relaxed_start, key, relax_progress)
            still_kinds = np.asarray(still.kinds)
            settled = np.asarray(still.positions, dtype=np.float64)[still_kinds == 0]
            still_mass = np.asarray(still.masses, dtype=np.float64)[still_kinds == 0]
            if relaxed_start is not None:
                _write_relaxed_start(relaxed_start, key, settled, still_mass)
        k = 2.0 * math.pi / wavelength
        stretch = (depth + amplitude * np.cos(k * (settled[:, 0] + 0.5 * wavelength))) / depth
        settled = settled.copy()  # the set read or relaxed above is left as it was
        settled[:, 1] = -depth + (settled[:, 1] + depth) * stretch
        fluid_mass = still_mass * stretch
        wall = kinds == 1
        positions = np.vstack([settled, positions[wall]])
        velocities = np.zeros_like(positions)
        masses = np.concatenate([fluid_mass, masses[wall]])
        kinds = np.concatenate([np.zeros(len(settled), dtype=kinds.dtype), kinds[wall]])
        volumes = masses / density
    return _core.Simulation(
        positions,
        velocities,
        masses,
        kinds,
        volumes=volumes,
        dt=dt,
        spacing=float(np.asarray(scene.get("spacing", spacing), dtype=np.float64)),
        box_lo=[float(v) for v in np.asarray(scene["box_lo"], dtype=np.float64)],
        box_hi=[float(v) for v in np.asarray(scene["box_hi"], dtype=np.float64)],
        periodic=[bool(p) for p in np.asarray(scene["periodic"], dtype=bool)],
        gravity=gravity,
        kernel=kernel,
        support=support,
        free_surface=free_surface,
        linear_solver=linear_solver,
        threads=threads,
        planar_walls=planar_walls,
        integrator=integrator,
        ordering=ordering,
        tolerance=tolerance,
        core_radius=core_radius,
        core_pressure=core_pressure,
        core_shape=core_shape,
        symbolic_reuse=symbolic_reuse,
        single_precision_solves=single_precision_solves,
        single_precision_factor=single_precision_factor,
        refactor_newton=refactor_newton,
        skin=skin,
    )


RELAX_SAVE_EVERY = 100
"""Relaxation steps between two saves of a relaxation in progress (``relaxed_start``)."""


def _relax(
    still: _core.Simulation,
    total: int,
    path: str | os.PathLike[str] | None,
    key: str,
    progress: Callable[[int, int], None] | None,
) -> None:
    """``still.relax(total)`` in stretches of :data:`RELAX_SAVE_EVERY` steps, continuing a
    relaxation kept in ``path`` and keeping its state there after each stretch.

    The stretches give the same set bit for bit as one call: the kinetic damping compares
    each step's kinetic energy with the last one's, which a new call takes from the state
    (zero after a reset), and a restored state continues bit for bit."""
    done = 0
    kept = _read_relaxation_in_progress(path, key, total)
    if kept is not None:
        done, state = kept
        still.load_state(state)
    while done < total:
        n = min(RELAX_SAVE_EVERY, total - done)
        still.relax(n)
        done += n
        if path is not None and done < total:
            _write_npz(
                path,
                key=np.array(key),
                done=np.array(done),
                total=np.array(total),
                **runner.state_arrays(still),
            )
        if progress is not None:
            progress(done, total)


def _read_relaxation_in_progress(
    path: str | os.PathLike[str] | None, key: str, total: int
) -> tuple[int, dict[str, Any]] | None:
    """The steps done and the state of a relaxation with parameters ``key`` kept in
    ``path``, else None."""
    if path is None or not Path(path).is_file():
        return None
    try:
        with np.load(Path(path), allow_pickle=False) as f:
            if str(f["key"]) != key or "done" not in f.files or int(f["total"]) != total:
                return None
            done = int(f["done"])
            state = runner.state_of({k: f[k] for k in f.files})
    except (OSError, KeyError, ValueError):
        return None
    if not 0 < done < total:
        return None
    return done, state


def _read_relaxed_start(
    path: str | os.PathLike[str] | None, key: str
) -> tuple[np.ndarray, np.ndarray] | None:
    """The relaxed set kept in ``path`` if it was made with parameters ``key``, else None."""
    if path is None or not Path(path).is_file():
        return None
    try:
        with np.load(Path(path), allow_pickle=False) as f:
            if str(f["key"]) != key or "positions" not in f.files:
                return None
            positions = np.array(f["positions"], dtype=np.float64)
            masses = np.array(f["masses"], dtype=np.float64)
    except (OSError, KeyError, ValueError):
        return None  # unreadable or foreign: relax afresh and overwrite it
    if positions.ndim != 2 or masses.shape != (positions.shape[0],):
        return None
    return positions, masses


SOLVER_ONLY_KEYS = frozenset(
    {
        "version",
        "linear_solver",
        "ordering",
        "symbolic_reuse",
        "single_precision_solves",
        "single_precision_factor",
        "refactor_newton",
        "skin",
    }
)
"""Parameters of a relaxed set that ``relaxed_from`` may differ in: the solver's costs and
the version that made it."""


def _read_relaxed_from(path: str | os.PathLike[str], key: str) -> tuple[np.ndarray, np.ndarray]:
    """The relaxed set of another run kept in ``path``, whose parameters must match
    ``key`` up to :data:`SOLVER_ONLY_KEYS`."""
    try:
        with np.load(Path(path), allow_pickle=False) as f:
            if "key" not in f.files or "positions" not in f.files or "masses" not in f.files:
                raise ValueError(
                    f"relaxed_from: {path} holds no finished relaxed set (it needs "
                    "the arrays key, positions and masses)"
                )
            theirs = json.loads(str(f["key"]))
            positions = np.array(f["positions"], dtype=np.float64)
            masses = np.array(f["masses"], dtype=np.float64)
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"relaxed_from: cannot read {path}: {err}") from err
    ours = json.loads(key)
    if not isinstance(theirs, dict):
        raise ValueError(f"relaxed_from: {path} has no parameters")  # noqa: TRY004 (bad file, not a bad argument type)
    differ = sorted(
        name
        for name in set(ours) | set(theirs)
        if name not in SOLVER_ONLY_KEYS and ours.get(name) != theirs.get(name)
    )
    if differ:
        shown = ", ".join(f"{n} ({theirs.get(n)!r} there, {ours.get(n)!r} here)" for n in differ)
        raise ValueError(f"relaxed_from: {path} was relaxed with other parameters: {shown}")
    if positions.ndim != 2 or masses.shape != (positions.shape[0],):
        raise ValueError(f"relaxed_from: {path} has arrays of mismatched shapes")
    return positions, masses


def _write_relaxed_start(
    path: str | os.PathLike[str], key: str, positions: np.ndarray, masses: np.ndarray
) -> None:
    _write_npz(path, key=np.array(key), positions=positions, masses=masses)


def _write_npz(path: str | os.PathLike[str], **arrays: Any) -> None:
    runner._atomic_write(Path(path), lambda fh: np.savez(fh, **arrays))


def particle_simulation(
    particles: geometry.ParticleSet,
    *,
    dt: float,
    spacing: float,
    gravity: Sequence[float] | None = None,
    box_lo: Sequence[float] | None = None,
    box_hi: Sequence[float] | None = None,
    periodic: Sequence[bool] | None = None,
    planar_walls: Sequence[tuple[int, float, int, int]] | None = None,
    free_surface: str = "reference",
    kernel: str = "wendland_c2",
    support: float = 2.5,
    linear_solver: str = "cholesky",
    integrator: str = "rattle",
    ordering: str = "nested-dissection",
    tolerance: float = 1e-10,
    core_radius: float = 0.0,
    core_pressure: float = 0.0,
    core_shape: str = "cusp",
    threads: int = 0,
    symbolic_reuse: int = 1,
    single_precision_solves: bool = True,
    single_precision_factor: bool = True,
    refactor_newton: int = 0,
    skin: float = DEFAULT_SKIN,
) -> _core.Simulation:
    """A simulation of an arbitrary :class:`~hpm_rs.geometry.ParticleSet` (the path of
    scene files and of the dam break). ``gravity`` defaults to ``(0, −9.81[, 0])``."""
    dim = particles.dim
    if gravity is None:
        gravity = [0.0, -GRAVITY] + ([0.0] if dim == 3 else [])
    return _core.Simulation(
        particles.positions,
        particles.velocities,
        particles.masses,
        particles.kinds,
        dt=dt,
        spacing=spacing,
        box_lo=None if box_lo is None else [float(v) for v in box_lo],
        box_hi=None if box_hi is None else [float(v) for v in box_hi],
        periodic=None if periodic is None else [bool(p) for p in periodic],
        gravity=[float(g) for g in gravity],
        kernel=kernel,
        support=support,
        free_surface=free_surface,
        linear_solver=linear_solver,
        threads=threads,
        volumes=particles.volumes,
        planar_walls=None if planar_walls is None else list(planar_walls),
        integrator=integrator,
        ordering=ordering,
        tolerance=tolerance,
        core_radius=core_radius,
        core_pressure=core_pressure,
        core_shape=core_shape,
        symbolic_reuse=symbolic_reuse,
        single_precision_solves=single_precision_solves,
        single_precision_factor=single_precision_factor,
        refactor_newton=refactor_newton,
        skin=skin,
    )


def dam_break_particles(
    dim: int = 2,
    width: float = 0.2,
    spacing: float = 0.01,
    *,
    height_ratio: float = 2.0,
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
    free_surface: str = "unilateral",
    kernel: str = "wendland_c2",
    support: float = 2.5,
    linear_solver: str = "cholesky",
    integrator: str = "rattle",
    ordering: str = "nested-dissection",
    tolerance: float = 1e-10,
    threads: int = 0,
    depth: float | None = None,
    density: float = 1000.0,
    tank_ratio: float = 4.0,
    wall_ratio: float = 3.0,
    symbolic_reuse: int = 1,
    single_precision_solves: bool = True,
    single_precision_factor: bool = True,
    refactor_newton: int = 0,
    skin: float = DEFAULT_SKIN,
) -> _core.Simulation:
    """The dam break of :func:`dam_break_particles` (``ceil(support)`` wall layers) under
    gravity ``−9.81 ŷ``, unilateral free surface by default."""
    fluid, walls = dam_break_particles(
        dim,
        width,
        spacing,
        tank_ratio=tank_ratio,
        wall_ratio=wall_ratio,
        depth=depth,
        wall_layers=math.ceil(support),
        density=density,
    )
    return particle_simulation(
        geometry.ParticleSet.concat([fluid, walls]),
        dt=dt,
        spacing=spacing,
        free_surface=free_surface,
        kernel=kernel,
        support=support,
        linear_solver=linear_solver,
        integrator=integrator,
        ordering=ordering,
        tolerance=tolerance,
        threads=threads,
        symbolic_reuse=symbolic_reuse,
        single_precision_solves=single_precision_solves,
        single_precision_factor=single_precision_factor,
        refactor_newton=refactor_newton,
        skin=skin,
    )


class Scene(NamedTuple):
    """A registered scene: a factory and a one-line description."""

    build: Callable[..., Any]
    description: str


SCENES: dict[str, Scene] = {
    "standing-wave": Scene(
        standing_wave_simulation,
        "standing wave in a periodic box, depth 1 m, wavelength 2 m, A = 0.1 m (paper §3(1))",
    ),
}
"""Scenes known to ``hpm-rs list`` / ``hpm-rs run``."""
