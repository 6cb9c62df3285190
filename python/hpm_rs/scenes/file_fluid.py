"""The fluid of a custom scene file: its particles (fluid blocks, particle files, wall
boxes), its simulation and its time series (:class:`~hpm_rs.scenes.file.FileScene`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import geometry
from ..io.particles import read_particles
from ..options import FluidOptions
from .fluid import particle_simulation

__all__ = ["custom_particles", "fluid_columns", "fluid_sample", "fluid_simulation"]


def custom_particles(params: dict[str, Any]) -> geometry.ParticleSet:
    """The particles of a custom scene: fluid blocks, then particle files, then wall boxes
    (the order the core receives them in)."""
    dim, spacing, rho = int(params["dim"]), float(params["spacing"]), float(params["density"])
    parts = []
    for b in params["fluid_blocks"]:
        try:
            parts.append(
                geometry.block(b["lo"], b["hi"], spacing, density=rho, velocity=b["velocity"])
            )
        except ValueError as exc:
            raise ValueError(f"{b.get('line', 'fluid_block')}: fluid_block: {exc}") from None
    for f in params["particle_files"]:
        ps = read_particles(f["file"], dim, spacing=spacing, density=rho, kind=f["kind"])
        if f.get("velocity") is not None:
            ps.velocities[:] = np.asarray(f["velocity"], dtype=np.float64)
        parts.append(ps)
    for w in params["wall_boxes"]:
        try:
            parts.append(
                geometry.wall_box(
                    w["lo"], w["hi"], spacing, int(w["layers"]), density=rho, open_top=w["open_top"]
                )
            )
        except ValueError as exc:
            raise ValueError(f"{w.get('line', 'wall_box')}: wall_box: {exc}") from None
    return geometry.ParticleSet.concat(parts)


def fluid_simulation(params: dict[str, Any], opts: FluidOptions) -> Any:
    """The fluid simulation of a checked scene file's parameters, with fluid options
    ``opts``."""
    return particle_simulation(
        custom_particles(params),
        dt=float(params["dt"]),
        spacing=float(params["spacing"]),
        gravity=params["gravity"],
        box_lo=params["box_lo"],
        box_hi=params["box_hi"],
        periodic=params["periodic"],
        planar_walls=[tuple(w) for w in params["planar_walls"]] or None,
        threads=int(params.get("threads", 0)),
        options=opts,
    )


def fluid_columns(axes: str) -> list[str]:
    """The time-series columns of a custom fluid scene with ``axes``."""
    return [
        "t",
        "step",
        "e_kinetic",
        "e_potential",
        "e_total",
        *[f"momentum_{a}" for a in axes],
        *[f"fluid_{a}_max" for a in axes],
        "residual_max",
        "constraint_energy",
        "newton_iterations",
    ]


def fluid_sample(sim: Any, row: dict[str, float]) -> dict[str, float]:
    """``row`` with the fluid's highest coordinate along each axis."""
    q = np.asarray(sim.positions)[np.asarray(sim.kinds) == 0]
    for k, a in enumerate("xyz"[: q.shape[1]]):
        row[f"fluid_{a}_max"] = float(np.max(q[:, k])) if q.size else math.nan
    return row
