"""The built-in scenes, each one module (its parameters, builder, reference comparison and
plots), and the one registry of them (:data:`SCENES`):

* fluids: ``standing-wave`` (:mod:`.standing_wave`), ``dam-break`` (:mod:`.dam_break`);
* solids: ``oscillating-plate``, ``colliding-rings``, ``spinning-plate``,
  ``incompressible-block``;
* custom scenes from TOML scene files (:mod:`.file`, :func:`load_scene`).

The builders make ready-to-step simulations, e.g.
``hpm_rs.scenes.standing_wave_simulation(spacing=0.02)``.
"""

from .base import SceneSpec
from .colliding_rings import colliding_rings_simulation
from .dam_break import dam_break_particles, dam_break_simulation
from .fluid import GRAVITY, particle_simulation
from .incompressible_block import incompressible_block_simulation
from .loader import LoadedScene, SceneFileError, check_stored, load_scene, scene_toml
from .oscillating_plate import oscillating_plate_simulation
from .registry import FILE_SCENE, SCENES, get
from .spinning_plate import spinning_plate_simulation
from .standing_wave import preset_parameters, standing_wave_simulation

__all__ = [
    "FILE_SCENE",
    "GRAVITY",
    "SCENES",
    "LoadedScene",
    "SceneFileError",
    "SceneSpec",
    "check_stored",
    "colliding_rings_simulation",
    "dam_break_particles",
    "dam_break_simulation",
    "get",
    "incompressible_block_simulation",
    "load_scene",
    "oscillating_plate_simulation",
    "particle_simulation",
    "preset_parameters",
    "scene_toml",
    "spinning_plate_simulation",
    "standing_wave_simulation",
]
