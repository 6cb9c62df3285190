"""The relaxed still-water start of the standing wave, kept in a file.

Relaxing the lattice takes thousands of steps, so the relaxed set is kept in a ``.npz`` file
(the run folder's ``relaxed_start.npz``) under a key of the parameters that made it: a run
that finds it there (a resume) reads it instead of relaxing, and a relaxation that was
stopped goes on from the state kept there every :data:`RELAX_SAVE_EVERY` steps. The
relaxation is deterministic, so all paths give the same set bit for bit.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..io.checkpoint import state_arrays, state_of, write_npz
from ..io.npz import NpzError, load_npz

__all__ = ["RELAX_SAVE_EVERY", "SOLVER_ONLY_KEYS", "read", "read_from", "relax", "write"]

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


def read(path: str | os.PathLike[str] | None, key: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The relaxed set kept in ``path`` if it was made with parameters ``key``, else None."""
    if path is None or not Path(path).is_file():
        return None
    try:
        f = load_npz(Path(path))
        if str(f["key"]) != key or "positions" not in f:
            return None
        positions = np.array(f["positions"], dtype=np.float64)
        masses = np.array(f["masses"], dtype=np.float64)
    except (NpzError, KeyError, ValueError):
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
        positions = np.array(f["positions"], dtype=np.float64)
        masses = np.array(f["masses"], dtype=np.float64)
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
    if positions.ndim != 2 or masses.shape != (positions.shape[0],):
        raise ValueError(f"relaxed_from: {path} has arrays of mismatched shapes")
    return positions, masses


def write(
    path: str | os.PathLike[str], key: str, positions: np.ndarray, masses: np.ndarray
) -> None:
    write_npz(Path(path), key=np.array(key), positions=positions, masses=masses)
