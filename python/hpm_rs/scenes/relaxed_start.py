"""The relaxed still-water start of the standing wave, kept in a file under a key of the
parameters that made it: the run folder's ``relaxed_start.npz`` (a resume reads it; a
stopped relaxation goes on from it, saved every :data:`RELAX_SAVE_EVERY` steps), the user's
cache (:mod:`hpm_rs.io.cache`, ``relaxed/<sha256 of the key>.npz``) and the package's
``hpm_rs/data/relaxed/`` (:func:`look_up` gives the order). A file is taken only if its key
is the one asked for (the package's: up to the solver's costs) and its arrays are sound.
The relaxation is deterministic: all paths give the same set bit for bit (same build).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..io import cache
from ..io.checkpoint import state_arrays, state_of, write_npz
from ..io.npz import NpzError, load_npz
from ..options import FluidOptions, to_params
from ..util import log

__all__ = [
    "CACHE_KIND",
    "NOT_IN_KEY",
    "RELAX_SAVE_EVERY",
    "SOLVER_ONLY_KEYS",
    "keep",
    "look_up",
    "read",
    "read_cached",
    "read_from",
    "read_packaged",
    "relax",
    "relaxed_key",
    "relaxed_still_water",
    "still_options",
    "store",
    "stretched_start",
    "write",
]

CACHE_KIND = "relaxed"
"""Folder of the relaxed sets in the user cache and in the package data (``data/relaxed``)."""

RelaxedSet = tuple[np.ndarray, np.ndarray]
"""A relaxed set: the positions ``(n, dim)`` and the masses ``(n,)`` of its fluid."""

RELAX_SAVE_EVERY = 100
"""Relaxation steps between two saves of a relaxation in progress (``relaxed_start``)."""


def relax(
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
            write_npz(
                Path(path),
                key=np.array(key),
                done=np.array(done),
                total=np.array(total),
                **state_arrays(still),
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
        f = load_npz(Path(path))
        if str(f["key"]) != key or "done" not in f or int(f["total"]) != total:
            return None
        done = int(f["done"])
        state = state_of(f)
    except (NpzError, KeyError, ValueError):
        return None
    if not 0 < done < total:
        return None
    return done, state


def read(
    path: str | os.PathLike[str] | None, key: str, dim: int | None = None
) -> RelaxedSet | None:
    """The relaxed set kept in ``path`` if it was made with parameters ``key`` (the stored
    key equal to it, exactly) and its arrays are sound: float64, finite, positive masses,
    one per position, positions of ``dim`` coordinates when given. Else None: a file that
    cannot be read, or a foreign one, is relaxed afresh and overwritten, never an error."""
    try:
        if path is None or not Path(path).is_file():
            return None
        f = load_npz(Path(path))
        stored = f.get("key")
        positions, masses = f.get("positions"), f.get("masses")
    except (NpzError, OSError, ValueError):
        return None
    if stored is None or stored.shape != () or stored.dtype.kind != "U" or stored.item() != key:
        return None
    if positions is None or masses is None or not _sound(positions, masses, dim):
        return None
    return np.array(positions, dtype=np.float64), np.array(masses, dtype=np.float64)


def _sound(positions: np.ndarray, masses: np.ndarray, dim: int | None) -> bool:
    if positions.dtype != np.float64 or masses.dtype != np.float64:
        return False
    if positions.ndim != 2 or positions.shape[0] == 0 or masses.shape != (positions.shape[0],):
        return False
    if dim is not None and positions.shape[1] != dim:
        return False
    return bool(np.isfinite(positions).all() and np.isfinite(masses).all() and (masses > 0).all())


def read_cached(key: str, dim: int | None = None) -> RelaxedSet | None:
    """The relaxed set of parameters ``key`` in the user cache (:mod:`hpm_rs.io.cache`),
    else None (also when the cache is off)."""
    path = cache.entry(CACHE_KIND, key)
    found = read(path, key, dim)
    if found is not None:
        log.info("relaxed start read from the cache: %s", path)
    return found


def _packaged() -> Any:
    """The folder of the relaxed sets shipped with the package (an importlib Traversable)."""
    return resources.files("hpm_rs").joinpath("data").joinpath(CACHE_KIND)


def read_packaged(key: str, dim: int | None = None) -> RelaxedSet | None:
    """The relaxed set of parameters ``key`` shipped with the package
    (``hpm_rs/data/relaxed/<sha256 of the key>.npz``), else one shipped for parameters
    that differ from ``key`` only in the solver's costs (:data:`SOLVER_ONLY_KEYS`: the
    same still water, so a solver lever is measured from the same start), else None."""
    try:
        folder = _packaged()
        resource = folder.joinpath(cache.entry_name(key))
        if resource.is_file():
            with resources.as_file(resource) as path:
                return read(path, key, dim)
        for entry in sorted(folder.iterdir(), key=lambda e: e.name):
            if entry.name.endswith(".npz"):
                with resources.as_file(entry) as path:
                    try:
                        return read_from(path, key)
                    except ValueError:
                        continue
    except OSError:
        return None
    return None


def store(key: str, positions: np.ndarray, masses: np.ndarray) -> bool:
    """Keeps a relaxed set in the user cache; an unwritable cache is skipped with a
    warning. Returns whether it was written."""
    path = cache.entry(CACHE_KIND, key)
    return path is not None and cache.write_entry(path, **_arrays(key, positions, masses))


def look_up(
    key: str,
    dim: int | None,
    relaxed_start: str | os.PathLike[str] | None,
    relaxed_from: str | os.PathLike[str] | None,
) -> RelaxedSet | None:
    """The relaxed set of parameters ``key`` from the first that has it: the run folder's
    ``relaxed_start`` file (a resume); another run's ``relaxed_from`` file (its parameters
    may differ in the solver's costs, :func:`read_from`, which raises otherwise); the user
    cache; the package data. None when none has it: then relax, and :func:`keep` it. A set
    from elsewhere than ``relaxed_start`` is written there, so that a resume reads it from
    the run folder."""
    found = read(relaxed_start, key, dim)
    if found is not None:
        return found
    if relaxed_from is not None:
        found = read_from(relaxed_from, key)
    else:
        found = read_cached(key, dim)
        if found is None:
            found = read_packaged(key, dim)
    if found is not None and relaxed_start is not None:
        write(relaxed_start, key, *found)
    return found


def keep(
    key: str,
    relaxed_start: str | os.PathLike[str] | None,
    positions: np.ndarray,
    masses: np.ndarray,
) -> None:
    """Keeps a set just relaxed in the run folder's ``relaxed_start`` file and the user
    cache."""
    if relaxed_start is not None:
        write(relaxed_start, key, positions, masses)
    store(key, positions, masses)


SOLVER_ONLY_KEYS = frozenset(
    {
        "version",
        "linear_solver",
        "ordering",
        "symbolic_reuse",
        "solve_precision",
        "refactor_newton",
        "skin",
        "projection",
    }
)
"""Parameters of a relaxed set that ``relaxed_from`` may differ in: the solver's costs and
the version that made it."""


def read_from(path: str | os.PathLike[str], key: str) -> tuple[np.ndarray, np.ndarray]:
    """The relaxed set of another run kept in ``path``, whose parameters must match
    ``key`` up to :data:`SOLVER_ONLY_KEYS`."""
    try:
        f = load_npz(Path(path))
        if "key" not in f or "positions" not in f or "masses" not in f:
            raise ValueError(
                f"relaxed_from: {path} holds no finished relaxed set (it needs "
                "the arrays key, positions and masses)"
            )
        theirs = json.loads(str(f["key"]))
        positions, masses = f["positions"], f["masses"]
    except (NpzError, json.JSONDecodeError) as err:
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
    if not _sound(positions, masses, ours.get("dim")):
        raise ValueError(
            f"relaxed_from: {path} holds no sound set (float64 arrays, one finite "
            "position per positive mass, of the run's dimension)"
        )
    return np.array(positions, dtype=np.float64), np.array(masses, dtype=np.float64)


def _arrays(key: str, positions: np.ndarray, masses: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "key": np.array(key),
        "positions": np.asarray(positions, dtype=np.float64),
        "masses": np.asarray(masses, dtype=np.float64),
    }


def write(
    path: str | os.PathLike[str], key: str, positions: np.ndarray, masses: np.ndarray
) -> None:
    """Keeps the relaxed set of parameters ``key`` in ``path`` (atomically)."""
    write_npz(Path(path), **_arrays(key, positions, masses))


NOT_IN_KEY = ("free_surface", "integrator", "rest_density", "max_newton")
"""The :class:`~hpm_rs.options.FluidOptions` fields left out of :func:`relaxed_key`: those
the still water is relaxed with whatever the run uses (:func:`still_options`), and the
Newton iterations' cap, which may end a relaxation but never changes the set it makes."""


def still_options(opts: FluidOptions) -> FluidOptions:
    """The options the still water is relaxed with: the run's, with the reference surface
    (its rest densities the particles' own), and RATTLE."""
    return dataclasses.replace(
        opts, free_surface="reference", integrator="rattle", rest_density=None
    )


def relaxed_key(
    opts: FluidOptions,
    dim: int,
    spacing: float,
    dt: float,
    depth: float,
    wavelength: float,
    walls: str,
    density: float,
    slab_layers: int,
    relax_time: float,
) -> str:
    """The key of the relaxed still-water set of these parameters (the JSON object the
    user cache and the package data file it under): every fluid
    option but those of :data:`NOT_IN_KEY` (the still water is relaxed with the reference
    surface and RATTLE whatever the run uses), the geometry, the step, the relaxation time
    and the package version. Not the amplitude: the set is stretched to the wave
    afterwards."""
    physics = {k: v for k, v in to_params(opts).items() if k not in NOT_IN_KEY}
    return json.dumps(
        {
            **physics,
            "version": _core.__version__,
            "dim": dim,
            "spacing": spacing,
            "dt": dt,
            "depth": depth,
            "wavelength": wavelength,
            "walls": walls,
            "density": density,
            "slab_layers": slab_layers,
            "relax_time": relax_time,
        },
        sort_keys=True,
    )


def relaxed_still_water(
    key: str,
    dim: int,
    steps: int,
    relaxed_start: str | os.PathLike[str] | None,
    relaxed_from: str | os.PathLike[str] | None,
    relax_progress: Callable[[int, int], None] | None,
    still_water: Callable[[], _core.Simulation],
) -> RelaxedSet:
    """The relaxed still-water set of parameters ``key``, from the run folder's
    ``relaxed_start`` file if it holds it, else from another run's ``relaxed_from`` file
    (its parameters must be these but for :data:`SOLVER_ONLY_KEYS`, else a ``ValueError``
    names those that differ), else from the user cache (:mod:`hpm_rs.io.cache`;
    ``HPM_RS_CACHE=off`` turns it off) or the package data (:func:`look_up`). Otherwise the
    fluid of ``still_water()`` (the still water on the lattice) is relaxed for ``steps``
    steps (:func:`relax`: continuing one kept in ``relaxed_start``, reporting
    ``relax_progress(done, total)``) and kept there and in the cache (:func:`keep`)."""
    cached = look_up(key, dim, relaxed_start, relaxed_from)
    if cached is not None:
        return cached
    still = still_water()
    relax(still, steps, relaxed_start, key, relax_progress)
    still_kinds = np.asarray(still.kinds)
    settled = np.asarray(still.positions, dtype=np.float64)[still_kinds == 0]
    still_mass = np.asarray(still.masses, dtype=np.float64)[still_kinds == 0]
    keep(key, relaxed_start, settled, still_mass)
    return settled, still_mass


def stretched_start(
    settled: np.ndarray,
    still_mass: np.ndarray,
    positions: np.ndarray,
    masses: np.ndarray,
    kinds: np.ndarray,
    amplitude: float,
    depth: float,
    wavelength: float,
    density: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The wave's start from the still water ``settled`` (masses ``still_mass``) of depth
    ``depth``: every column stretched vertically by ``(h + η0(x))/h``, with
    ``η0(x) = A cos k(x + λ/2)``, its masses with it, then the wall particles of the
    lattice ``positions``/``masses``/``kinds``. Returns the positions, velocities (zero),
    masses, kinds and volumes (at ``density``); the arrays given are left as they were."""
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
    return positions, velocities, masses, kinds, masses / density
