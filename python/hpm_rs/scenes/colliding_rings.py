"""Two rubber rings (radii 0.03–0.04 m, E 1e7 Pa) colliding head on: the momentum they
exchange through the contact potential, their rebound and how close they come."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .._core import ElasticSimulation
from ..flags import NON_NEGATIVE, POSITIVE, Number
from ..solids import Material, ring, simulation
from .base import cells
from .solid import SolidSceneSpec, line_plot, series, whole

__all__ = ["RINGS", "CollidingRings", "colliding_rings_simulation", "rings_material"]

RINGS = {"inner": 0.03, "outer": 0.04, "density": 1200.0, "youngs": 1.0e7, "poisson": 0.3975}


def rings_material(material: str) -> Material:
    return Material(material, RINGS["density"], RINGS["youngs"], RINGS["poisson"])


def colliding_rings_simulation(
    dx: float = 0.002,
    dt: float | None = None,
    material: str = "neo_hookean",
    speed: float | None = None,
    gap: float | None = None,
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    """Two rings approaching each other at ``speed`` each (0.059 c0 by default), ``gap``
    apart (2 dx by default)."""
    mat = rings_material(material)
    c0 = math.sqrt(mat.bulk_modulus / mat.density)
    v0 = 0.059 * c0 if speed is None else speed
    if not (math.isfinite(v0) and v0 > 0):
        raise ValueError(f"speed must be positive, got {v0}")
    g = 2.0 * dx if gap is None else gap
    if not (math.isfinite(g) and g >= 0):
        raise ValueError(f"gap must be non-negative, got {g}")
    xc = RINGS["outer"] + 0.5 * g
    r0 = ring((-xc, 0.0), RINGS["inner"], RINGS["outer"], dx).with_velocity((v0, 0.0))
    r1 = ring((xc, 0.0), RINGS["inner"], RINGS["outer"], dx).with_velocity((-v0, 0.0))
    return simulation(
        [r0, r1], mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads
    )


class CollidingRings(SolidSceneSpec):
    name = "colliding-rings"
    description = "two rubber rings (radii 0.03-0.04 m, E 1e7 Pa) colliding head on"
    title = "colliding rings"
    default_t_end = 0.012
    samples = 400
    own: ClassVar[dict[str, Any]] = {
        "dx": 0.002,
        "material": "neo_hookean",
        "speed": None,
        "gap": None,
        "hourglass": 0.1,
        "integrator": "rattle",
    }
    help: ClassVar[dict[str, str]] = {
        "dx": "spacing through the ring wall, m (0.002: 5 layers)",
        "speed": "approach speed of each ring, m/s (0.059 c0)",
        "gap": "initial gap between the rings, m; 0: touching (2 dx)",
    }
    checks: ClassVar[dict[str, Number]] = {"speed": POSITIVE, "gap": NON_NEGATIVE}
    """The rings approach each other; a gap of 0 starts them touching."""
    extra_columns: ClassVar[list[str]] = [
        "vx_ring0",
        "vx_ring1",
        "min_distance",
        "x_gap",
        "contact_pairs",
    ]

    def material(self, params: dict[str, Any]) -> Material:
        return rings_material(params["material"])

    def count_particles(self, params: dict[str, Any]) -> int | None:
        area = 2.0 * math.pi * (RINGS["outer"] ** 2 - RINGS["inner"] ** 2)
        return whole(cells(area, params["dx"]) / float(params["dx"]))

    def make(self, **options: Any) -> ElasticSimulation:
        return colliding_rings_simulation(**options)

    def context(self, sim: ElasticSimulation, params: dict[str, Any]) -> dict[str, Any]:
        mat = self.material(params)
        n0 = int(np.count_nonzero(sim.body == 0))
        return {
            "n0": n0,
            "v0": float(sim.velocities[:n0, 0].mean()),
            "c0": math.sqrt(mat.bulk_modulus / mat.density),
            "dx": float(sim.info()["spacing"]),
        }

    def row(self, sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
        n0 = ctx["n0"]
        v, m, q = sim.velocities, sim.masses, sim.positions
        # Closest approach between the rings (only near the contact zone matters).
        a, b = q[:n0], q[n0:]
        a = a[a[:, 0] > a[:, 0].max() - 3 * ctx["dx"]]
        b = b[b[:, 0] < b[:, 0].min() + 3 * ctx["dx"]]
        return {
            "vx_ring0": float(np.dot(m[:n0], v[:n0, 0]) / m[:n0].sum()),
            "vx_ring1": float(np.dot(m[n0:], v[n0:, 0]) / m[n0:].sum()),
            "min_distance": float(np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2))),
            # The collision is head on, so the rings interpenetrate exactly when their x
            # ranges overlap (ring 0's rightmost particle passes ring 1's leftmost).
            "x_gap": float(q[n0:, 0].min() - q[:n0, 0].max()),
            "contact_pairs": float(sim.last_diagnostics()["contact_pairs"]),
        }

    def summary(
        self, sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
    ) -> dict[str, Any]:
        v0, v1 = series(rows, "vx_ring0"), series(rows, "vx_ring1")
        return {
            "approach_speed": ctx["v0"],
            "c0": ctx["c0"],
            "vx_ring0_final": float(v0[-1]),
            "vx_ring1_final": float(v1[-1]),
            "restitution": float((v1[-1] - v0[-1]) / (2.0 * ctx["v0"])),
            "bounced": bool(v0[-1] < 0 < v1[-1]),
            "min_distance_over_dx": float(series(rows, "min_distance").min() / ctx["dx"]),
            "x_gap_min_over_dx": float(series(rows, "x_gap").min() / ctx["dx"]),
            "contact_pairs_max": int(series(rows, "contact_pairs").max()),
        }

    def figures(
        self, out: Path, rows: list[dict[str, float]], summary: dict[str, Any]
    ) -> list[str]:
        t = series(rows, "t")
        ys = {"vx_ring0": series(rows, "vx_ring0"), "vx_ring1": series(rows, "vx_ring1")}
        return [
            line_plot(
                out, "velocity.png", t, ys, "t (s)", "centre-of-mass vx (m/s)", "colliding rings"
            )
        ]
