"""The oscillating plate of Gray, Monaghan & Swift (2001): a cantilever (L 0.2 m, H 0.02 m)
clamped over L/4, started in its first bending mode; its period against thin-plate theory
(:mod:`hpm_rs.analysis.plate`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .._core import ElasticSimulation
from ..analysis.plate import measured_period, plate_mode_velocity, plate_period_theory
from ..flags import FINITE, Number
from ..solids import Material, rectangle, simulation
from .base import cells
from .solid import SolidSceneSpec, line_plot, series, whole

__all__ = ["PLATE", "OscillatingPlate", "oscillating_plate_simulation", "plate_material"]

PLATE = {"length": 0.2, "thickness": 0.02, "density": 1000.0, "youngs": 2.0e6, "poisson": 0.3975}
"""The plate of Gray, Monaghan & Swift: size (m), density (kg/m³), E (Pa), ν."""


def plate_material(material: str) -> Material:
    """The plate's material constants under constitutive model ``material``."""
    return Material(material, PLATE["density"], PLATE["youngs"], PLATE["poisson"])


def _layers(dx: float) -> int:
    H = PLATE["thickness"]
    n = round(H / dx)
    if n < 2 or abs(n * dx - H) > 1e-6 * H:
        raise ValueError(
            f"dx = {dx} must divide the plate thickness {H} m into at least 2 layers "
            "(e.g. 0.002 for 10 particles through the thickness)"
        )
    return n


def oscillating_plate_simulation(
    dx: float = 0.002,
    dt: float | None = None,
    material: str = "neo_hookean",
    v_f: float = 0.05,
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    """The clamped plate with the first bending mode's velocity ``V_f c0`` at the tip."""
    L, H = PLATE["length"], PLATE["thickness"]
    _layers(dx)
    mat = plate_material(material)
    body = rectangle((-0.25 * L, -0.5 * H), (L, 0.5 * H), dx)
    x = body.positions[:, 0]
    c0 = math.sqrt(mat.bulk_modulus / mat.density)
    vy = plate_mode_velocity(x, L, c0, v_f)
    body = body.with_velocity(np.column_stack([np.zeros_like(vy), vy])).with_prescribed(x < 0)
    return simulation(body, mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads)


def _theory(mat: Material) -> tuple[float, float, float]:
    """(ρ, E, ν) for the thin-plate formula; the incompressible model has E = 3μ, ν = ½."""
    if mat.name == "incompressible_neo_hookean":
        return mat.density, 3.0 * mat.shear_modulus, 0.5
    return mat.density, mat.youngs_modulus, mat.poisson_ratio


class OscillatingPlate(SolidSceneSpec):
    name = "oscillating-plate"
    description = (
        "Gray-Monaghan-Swift cantilever (L 0.2 m, H 0.02 m) clamped over L/4, first bending mode"
    )
    title = "oscillating plate"
    default_t_end = 0.6
    samples = 600
    own: ClassVar[dict[str, Any]] = {
        "dx": 0.002,
        "material": "neo_hookean",
        "v_f": 0.05,
        "hourglass": 0.1,
        "integrator": "rattle",
    }
    help: ClassVar[dict[str, str]] = {
        "dx": "particle spacing, m; H/dx particles through the thickness (0.002: 10)",
        "v_f": "initial tip velocity over c0 = sqrt(K/rho), either sign; 0: at rest",
    }
    checks: ClassVar[dict[str, Number]] = {"v_f": FINITE}
    """``v_f``: either sign (the mode's two directions); 0 leaves the plate at rest."""
    extra_columns: ClassVar[list[str]] = ["tip_x", "tip_y"]

    def material(self, params: dict[str, Any]) -> Material:
        return plate_material(params["material"])

    def count_particles(self, params: dict[str, Any]) -> int | None:
        dx = params["dx"]
        return whole(cells(1.25 * PLATE["length"], dx) * cells(PLATE["thickness"], dx))

    def make(self, **options: Any) -> ElasticSimulation:
        return oscillating_plate_simulation(**options)

    def context(self, sim: ElasticSimulation, params: dict[str, Any]) -> dict[str, Any]:
        mat = self.material(params)
        x = sim.positions[:, 0]
        return {
            "tip": np.nonzero(np.isclose(x, x.max()))[0],
            "c0": math.sqrt(mat.bulk_modulus / mat.density),
            "v_f": float(params["v_f"]),
            "layers": _layers(float(sim.info()["spacing"])),
            "period_theory": plate_period_theory(
                PLATE["length"], PLATE["thickness"], *_theory(mat)
            ),
        }

    def row(self, sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
        tip = sim.positions[ctx["tip"]].mean(axis=0)
        return {"tip_x": float(tip[0]), "tip_y": float(tip[1])}

    def summary(
        self, sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
    ) -> dict[str, Any]:
        y = series(rows, "tip_y")
        period = measured_period(series(rows, "t"), y)
        return {
            "layers_through_thickness": ctx["layers"],
            "c0": ctx["c0"],
            "v_f": ctx["v_f"],
            "tip_velocity_initial": ctx["v_f"] * ctx["c0"],
            "tip_y_amplitude": float(0.5 * (y.max() - y.min())),
            "period_measured": period,
            "period_theory": ctx["period_theory"],
            "period_ratio": period / ctx["period_theory"],
            "theory": "omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)), kL = 1.875 (plane strain)",
        }

    def figures(
        self, out: Path, rows: list[dict[str, float]], summary: dict[str, Any]
    ) -> list[str]:
        title = (
            f"tip: T = {summary.get('period_measured', math.nan):.4f} s, "
            f"theory {summary.get('period_theory', math.nan):.4f} s"
        )
        t, y = series(rows, "t"), series(rows, "tip_y")
        return [line_plot(out, "tip.png", t, {"tip_y": y}, "t (s)", "tip y (m)", title)]
