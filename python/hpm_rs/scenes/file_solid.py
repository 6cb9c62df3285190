"""The elastic bodies of a custom scene file: their simulation and their time series
(:class:`~hpm_rs.scenes.file.FileScene`)."""

from __future__ import annotations

from typing import Any

from .._core import ElasticSimulation
from ..io.particles import read_particles
from ..solids import Body, Material, box, rectangle, simulation

__all__ = ["elastic_columns", "elastic_simulation"]


def elastic_columns(axes: str) -> list[str]:
    """The time-series columns of a custom scene of elastic bodies with ``axes``."""
    return [
        "t",
        "step",
        "e_kinetic",
        "e_strain",
        "e_potential",
        "e_total",
        *[f"momentum_{a}" for a in axes],
        *[f"angular_momentum_{a}" for a in ("z" if len(axes) == 2 else axes)],
        "residual_max",
        "newton_iterations",
    ]


_FILE_MODELS = {"st_venant_kirchhoff": "stvk"}


def elastic_simulation(params: dict[str, Any]) -> ElasticSimulation:
    """The :class:`ElasticSimulation` of a checked scene file's ``elastic_bodies``
    (:mod:`hpm_rs.scenefile`): blocks ``lo``/``hi`` or particle files, each with its
    material and an optional initial velocity; ``planar_wall`` tables become contact walls.
    One material per scene (the core takes one constitutive model per simulation)."""
    dim, spacing = int(params["dim"]), float(params["spacing"])
    specs = params["elastic_bodies"]
    materials = {
        (
            _FILE_MODELS.get(
                b["material"].get("model", "neo_hookean"), b["material"].get("model", "neo_hookean")
            ),
            float(b["material"]["density"]),
            float(b["material"]["young"]),
            float(b["material"]["poisson"]),
        )
        for b in specs
    }
    if len(materials) != 1:
        names = sorted({b["material_name"] for b in specs})
        raise ValueError(
            f"elastic bodies with different materials ({', '.join(names)}): one material per "
            "scene is supported"
        )
    model, density, young, poisson = materials.pop()
    mat = Material(model, density, young, poisson)
    bodies = []
    for b in specs:
        if "file" in b:
            ps = read_particles(b["file"], dim, spacing=spacing, density=density)
            body = Body(ps.positions, spacing, velocities=ps.velocities)
        else:
            body = (rectangle if dim == 2 else box)(b["lo"], b["hi"], spacing)
        if b.get("velocity") is not None:
            body = body.with_velocity(b["velocity"])
        bodies.append(body)
    walls = []
    for axis, position, side, _layers in params.get("planar_walls", []):
        normal = [0.0] * dim
        normal[int(axis)] = 1.0 if int(side) < 0 else -1.0
        walls.append((normal, float(position) if int(side) < 0 else -float(position)))
    return simulation(
        bodies,
        mat,
        dt=float(params["dt"]),
        gravity=list(params["gravity"]),
        walls=walls or None,
        support=float(params["support"]),
        kernel=str(params["kernel"]),
        tolerance=float(params["tolerance"]),
        threads=int(params.get("threads", 0)),
    )
