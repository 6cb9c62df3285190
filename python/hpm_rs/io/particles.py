"""Particle files (``.npz`` or ``.csv``) of scene files and of :func:`hpm_rs.solids`
bodies."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from .. import geometry
from ..util import describe
from .npz import load_npz

__all__ = ["read_particles"]


def read_particles(
    path: str | Path, dim: int, *, spacing: float, density: float, kind: str = "fluid"
) -> geometry.ParticleSet:
    """Reads a particle file: ``.npz`` with ``positions`` ``(n, dim)`` and optionally
    ``velocities`` and ``masses``, or ``.csv`` with a header naming ``x, y[, z]`` and
    optionally ``vx, vy[, vz]`` and ``mass``. Masses default to ``density · spacing^dim``.
    Raises ``ValueError`` naming the file if it cannot be read or does not fit."""
    p = Path(path)
    try:
        if p.suffix == ".npz":
            data = {k: np.asarray(v, dtype=np.float64) for k, v in load_npz(p).items()}
            if "positions" not in data:
                raise ValueError("no 'positions' array")
            pos = data["positions"]
            vel = data.get("velocities")
            mass = data.get("masses")
        elif p.suffix == ".csv":
            table = np.genfromtxt(p, delimiter=",", names=True, dtype=np.float64)
            names = table.dtype.names or ()
            axes = ["x", "y", "z"][:dim]
            missing = [a for a in axes if a not in names]
            if missing:
                raise ValueError(f"no column {', '.join(missing)} (header: {', '.join(names)})")
            table = np.atleast_1d(table)
            pos = np.stack([table[a] for a in axes], axis=1)
            vaxes = ["vx", "vy", "vz"][:dim]
            vel = np.stack([table[a] for a in vaxes], axis=1) if vaxes[0] in names else None
            mass = table["mass"] if "mass" in names else None
        else:
            raise ValueError("expected a .npz or .csv file")
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"cannot read the particle file {p}: {describe(exc)}") from None
    if pos.ndim != 2 or pos.shape[1] != dim or pos.shape[0] == 0:
        raise ValueError(f"particle file {p}: positions must be (n, {dim}), got {pos.shape}")
    n = pos.shape[0]
    if vel is None:
        vel = np.zeros_like(pos)
    if mass is None:
        mass = np.full(n, density * spacing**dim)
    if vel.shape != pos.shape or mass.shape != (n,):
        raise ValueError(f"particle file {p}: velocities/masses do not match the positions")
    if not (np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(mass).all()):
        raise ValueError(f"particle file {p}: non-finite values")
    kinds = np.full(n, geometry.FLUID if kind == "fluid" else geometry.WALL, dtype=np.int64)
    return geometry.ParticleSet(pos.astype(np.float64), vel.astype(np.float64), mass, kinds)
