"""What the frame formats share: the arrays of one frame of a simulation
(:func:`frame_of`, :func:`frame_bytes`) and of a run read back (:class:`RunData`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["RunData", "frame_bytes", "frame_of"]


def frame_bytes(frame: dict[str, Any]) -> int:
    return sum(np.asarray(v).nbytes for v in frame.values())


SOLID_KIND = 2
"""The kind of an elastic body's particles in frames (0 fluid, 1 wall)."""


def frame_of(sim: Any) -> dict[str, Any]:
    if not hasattr(sim, "pressure"):
        return _solid_frame(sim)
    pressure = np.asarray(sim.pressure, dtype=np.float64)
    return {
        "time": float(sim.time),
        "step": int(sim.step_count),
        "positions": np.asarray(sim.positions, dtype=np.float64),
        "velocities": np.asarray(sim.velocities, dtype=np.float64),
        "pressure": pressure,
        # The field to look at (hpm_rs.Simulation.pressure_smoothed); a system without one
        # (the solids' multipliers) writes its raw multipliers in both.
        "pressure_smoothed": np.asarray(
            getattr(sim, "pressure_smoothed", pressure), dtype=np.float64
        ),
        "density": np.asarray(sim.density, dtype=np.float64),
        "kinds": np.asarray(sim.kinds),
        "masses": np.asarray(sim.masses, dtype=np.float64),
    }


def _solid_frame(sim: Any) -> dict[str, Any]:
    """A frame of elastic bodies: no pressure field (zero), the density ``m/V`` of the
    reference configuration over ``J``, and kind 2."""
    masses = np.asarray(sim.masses, dtype=np.float64)
    n = masses.shape[0]
    density = masses / np.asarray(sim.volumes, dtype=np.float64) / np.asarray(sim.jacobians)
    return {
        "time": float(sim.time),
        "step": int(sim.step_count),
        "positions": np.asarray(sim.positions, dtype=np.float64),
        "velocities": np.asarray(sim.velocities, dtype=np.float64),
        "pressure": np.zeros(n),
        "pressure_smoothed": np.zeros(n),
        "density": density.astype(np.float64),
        "kinds": np.full(n, SOLID_KIND, dtype=np.int8),
        "masses": masses,
    }


@dataclass
class RunData:
    """A run read back by :func:`load`. Per-frame arrays have the frame as first axis:
    ``positions`` and ``velocities`` ``(F, N, dim)``, ``pressure`` (the raw multipliers λ,
    speckled by the force-free mode), ``pressure_smoothed`` (their kernel average, the field
    to look at; ``docs/method.md``) and ``density`` ``(F, N)``; ``time`` and ``step`` ``(F,)``; ``kinds`` ``(N,)`` (0 fluid, 1 wall, 2 elastic body).
    ``diagnostics`` (one entry per step) and ``timeseries`` (one per sample) are dicts of
    1-D arrays; ``parameters`` and ``summary`` the run's JSON; ``complete`` whether the run
    reached its end time (``None`` when read from VTK, which does not record it)."""

    time: NDArray[np.float64]
    step: NDArray[np.int64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    pressure: NDArray[np.float64]
    density: NDArray[np.float64]
    kinds: NDArray[np.int8]
    pressure_smoothed: NDArray[np.float64] | None = None
    masses: NDArray[np.float64] | None = None
    diagnostics: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    timeseries: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    scene: str | None = None
    complete: bool | None = None

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])
