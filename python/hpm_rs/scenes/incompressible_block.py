"""An incompressible neo-Hookean square released at rest from a volume-preserving stretch:
RATTLE holds ``J = 1`` at every particle every step (``residual_max`` is the
volume-constraint residual) while the block oscillates about its reference shape."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .._core import ElasticSimulation
from ..flags import POSITIVE, Number
from ..solids import Material, rectangle, simulation
from .base import cells
from .oscillating_plate import plate_material
from .solid import SolidSceneSpec, line_plot, series, whole

__all__ = ["IncompressibleBlock", "incompressible_block_simulation"]

STRETCH = Number(float, 0.5, high=2.0)
"""The initial stretches the block is released from."""


def incompressible_block_simulation(
    dx: float = 0.005,
    side: float = 0.1,
    stretch: float = 1.2,
    dt: float | None = None,
    material: str = "incompressible_neo_hookean",
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    """A square of side ``side`` whose reference is the lattice, released at rest from the
    volume-preserving stretch ``x → s x``, ``y → y / s`` about its centre (``J = 1``)."""
    STRETCH.check("stretch", stretch)
    mat = plate_material(material)
    h = 0.5 * side
    body = rectangle((-h, -h), (h, h), dx)
    sim = simulation(body, mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads)
    state = dict(sim.state())
    q = np.array(state["positions"], dtype=np.float64)
    q[:, 0] *= stretch
    q[:, 1] /= stretch
    state["positions"] = q
    sim.load_state(state)
    return sim


class IncompressibleBlock(SolidSceneSpec):
    name = "incompressible-block"
    description = (
        "an incompressible neo-Hookean square released from a volume-preserving stretch "
        "(J = 1 held by RATTLE every step)"
    )
    title = "incompressible block"
    default_t_end = 0.03
    samples = 300
    own: ClassVar[dict[str, Any]] = {
        "dx": 0.005,
        "side": 0.1,
        "stretch": 1.2,
        "material": "incompressible_neo_hookean",
        "hourglass": 0.1,
        "integrator": "rattle",
    }
    help: ClassVar[dict[str, str]] = {
        "dx": "particle spacing, m",
        "side": "edge length of the square, m",
        "stretch": "initial stretch s along x (y by 1/s), released at rest",
    }
    checks: ClassVar[dict[str, Number]] = {"side": POSITIVE, "stretch": STRETCH}
    extra_columns: ClassVar[list[str]] = ["width"]

    def material(self, params: dict[str, Any]) -> Material:
        return plate_material(params["material"])

    def count_particles(self, params: dict[str, Any]) -> int | None:
        return whole(cells(params["side"], params["dx"]) ** 2)

    def make(self, **options: Any) -> ElasticSimulation:
        return incompressible_block_simulation(**options)

    def context(self, sim: ElasticSimulation, params: dict[str, Any]) -> dict[str, Any]:
        return {"side": float(params["side"]), "stretch": float(params["stretch"])}

    def row(self, sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
        x = sim.positions[:, 0]
        return {"width": float(x.max() - x.min())}

    def summary(
        self, sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
    ) -> dict[str, Any]:
        w = series(rows, "width")
        return {
            "stretch": ctx["stretch"],
            "width_initial": float(w[0]),
            "width_min": float(w.min()),
            "width_max": float(w.max()),
        }

    def figures(
        self, out: Path, rows: list[dict[str, float]], summary: dict[str, Any]
    ) -> list[str]:
        t, w = series(rows, "t"), series(rows, "width")
        return [line_plot(out, "width.png", t, {"width": w}, "t (s)", "m", "block width")]
