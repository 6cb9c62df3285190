"""The one list of built-in scenes: ``hpm-rs list`` names them, ``hpm-rs run NAME`` runs
them, scene files and sweeps find them here. Add a scene by writing its module and adding
one line to :data:`SCENES`."""

from __future__ import annotations

from .base import SceneSpec
from .colliding_rings import CollidingRings
from .dam_break import DamBreak
from .file import FileScene
from .incompressible_block import IncompressibleBlock
from .oscillating_plate import OscillatingPlate
from .spinning_plate import SpinningPlate
from .standing_wave import StandingWave

__all__ = ["FILE_SCENE", "SCENES", "get"]

SCENES: dict[str, SceneSpec] = {
    spec.name: spec
    for spec in (
        StandingWave(),
        DamBreak(),
        OscillatingPlate(),
        CollidingRings(),
        SpinningPlate(),
        IncompressibleBlock(),
    )
}
"""The built-in scenes by name."""

FILE_SCENE = FileScene()
"""The custom scene of scene files (its parameters are the file's checked contents)."""


def get(name: str) -> SceneSpec | None:
    """The scene named ``name`` — a built-in one, or ``"file"`` for a custom scene file's
    run (a checkpoint or summary names it so) — or ``None``."""
    if name == FILE_SCENE.name:
        return FILE_SCENE
    return SCENES.get(name)
