"""Built-in scenes: ready-to-run :class:`hpm_rs.Simulation` objects."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from . import _core

__all__ = ["GRAVITY", "SCENES", "Scene", "standing_wave_simulation"]

GRAVITY = 9.81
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
    tolerance: float = 1e-10,
) -> _core.Simulation:
    """The paper's standing wave (Suzuki & Koshizuka, §3(1)) as a simulation.

    A periodic box ``−λ/2 ≤ x < λ/2`` (and ``0 ≤ z < slab_layers·dx`` in 3D) of fluid of depth
    ``h`` at rest, with the initial surface ``η0(x) = A cos k(x + λ/2)`` on a square lattice
    of spacing ``dx``, under gravity ``(0, −9.81[, 0])``. ``support`` is the kernel support
    radius in spacings.

    ``walls="planar"`` replaces the bottom wall particles by a smeared planar wall at
    ``y = −h`` (``ceil(support)`` layers), which keeps the tangential momentum an exact
    symmetry; ``walls="particles"`` keeps ``ceil(support)`` layers of fixed wall particles.
    """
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
    return _core.Simulation(
        positions,
        velocities,
        masses,
        kinds,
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
        tolerance=tolerance,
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
