"""A free elastic square (3D: cube) spinning without gravity: angular momentum, momentum and
energy are exact invariants of the discrete Lagrangian, kept to round-off and to the
integrator's bounded energy error."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .._core import ElasticSimulation
from ..flags import FINITE, POSITIVE, Number
from ..solids import Material, box, rectangle, simulation
from .base import cells
from .oscillating_plate import plate_material
from .solid import SolidSceneSpec, line_plot, series, whole

__all__ = ["SpinningPlate", "spinning_plate_simulation"]


def spinning_plate_simulation(
    dx: float = 0.005,
    dim: int = 2,
    side: float = 0.1,
    omega: float = 50.0,
    dt: float | None = None,
    material: str = "neo_hookean",
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    """A square (cube) of the plate's material spinning at ``omega`` about z."""
    mat = plate_material(material)
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    h = 0.5 * side
    body = rectangle((-h, -h), (h, h), dx) if int(dim) == 2 else box((-h, -h, -h), (h, h, h), dx)

    def spin(q: NDArray[np.float64]) -> NDArray[np.float64]:
        v = np.zeros_like(q)
        v[:, 0], v[:, 1] = -omega * q[:, 1], omega * q[:, 0]
        return v

    body = body.with_velocity(spin)
    return simulation(body, mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads)


class SpinningPlate(SolidSceneSpec):
    name = "spinning-plate"
    description = "a free elastic square spinning without gravity (angular momentum and energy)"
    title = "spinning plate"
    default_t_end = 0.05
    samples = 400
    own: ClassVar[dict[str, Any]] = {
        "dx": 0.005,
        "dim": 2,
        "side": 0.1,
        "omega": 50.0,
        "material": "neo_hookean",
        "hourglass": 0.1,
        "integrator": "rattle",
    }
    help: ClassVar[dict[str, str]] = {
        "dx": "particle spacing, m",
        "side": "edge length of the square (3D: cube), m",
        "omega": "angular velocity about z, rad/s, either sense; 0: at rest",
        "dim": "2 (plane strain square) or 3 (cube)",
    }
    checks: ClassVar[dict[str, Number]] = {"side": POSITIVE, "omega": FINITE}
    """``omega``: either sense of rotation; 0 leaves the plate at rest."""

    def material(self, params: dict[str, Any]) -> Material:
        return plate_material(params["material"])

    def count_particles(self, params: dict[str, Any]) -> int | None:
        return whole(cells(params["side"], params["dx"]) ** int(params.get("dim", 2)))

    def make(self, **options: Any) -> ElasticSimulation:
        return spinning_plate_simulation(**options)

    def context(self, sim: ElasticSimulation, params: dict[str, Any]) -> dict[str, Any]:
        return {"omega": float(params["omega"])}

    def summary(
        self, sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
    ) -> dict[str, Any]:
        lz = series(rows, "angular_momentum_z")
        p = np.column_stack([series(rows, "momentum_x"), series(rows, "momentum_y")])
        return {
            "omega": ctx["omega"],
            "angular_momentum_initial": float(lz[0]),
            "angular_momentum_drift_rel": float(np.max(np.abs(lz - lz[0])) / abs(lz[0])),
            "momentum_drift_abs": float(np.max(np.abs(p - p[0]))),
        }

    def figures(
        self, out: Path, rows: list[dict[str, float]], summary: dict[str, Any]
    ) -> list[str]:
        t, lz = series(rows, "t"), series(rows, "angular_momentum_z")
        ys = {"(L - L0)/L0": (lz - lz[0]) / lz[0]}
        return [
            line_plot(
                out, "angular_momentum.png", t, ys, "t (s)", "relative change", "angular momentum"
            )
        ]
