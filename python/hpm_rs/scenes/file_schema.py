"""The schema of a custom scene's TOML scene file (``docs/scene-files.md``)::

    [scene]
    dim = 2
    spacing = 0.01
    [[fluid_block]]
    lo = [0.0, 0.0]
    hi = [0.2, 0.4]
    [[wall_box]]
    lo = [0.0, 0.0]
    hi = [0.8, 0.6]

:func:`custom_parameters` checks the file's tables (every error names the file, the line and
the key) into the parameters of :class:`~hpm_rs.scenes.file.FileScene`, and
:func:`as_tables` turns such parameters back into tables.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .. import options
from ..io.particles import read_particles
from ..io.scenefile import (
    Check,
    Doc,
    array_of,
    boolean,
    choice,
    integer,
    known_keys,
    number,
    positive,
    run_step,
    string,
    table_of,
    tables_of,
    vector,
)
from ..options import FluidOptions

__all__ = [
    "CUSTOM_TABLES",
    "DEFAULT_DT",
    "FILE_DEFAULTS",
    "FILE_PRESET",
    "as_tables",
    "custom_parameters",
]

SCENE_KEYS = {
    "builtin",
    "name",
    "dim",
    "spacing",
    "density",
    "gravity",
    "periodic",
    "box_lo",
    "box_hi",
}
DEFAULT_DT = 1e-3
"""A custom scene's time step when its ``[run]`` table gives none, s."""
FILE_PRESET = "paper"
"""A custom fluid scene's ``preset`` when ``[solver]`` names none. Its blocks start on a
lattice with the unilateral surface, as the dam break does, where support 4 dx makes
Newton diverge (``docs/results.md``); ``preset = "accurate"`` asks for it."""
FILE_DEFAULTS: dict[str, Any] = {"free_surface": "unilateral"}
"""A custom scene's own defaults of :class:`~hpm_rs.options.FluidOptions` (``[solver]``)."""
CUSTOM_TABLES = {
    "scene",
    "solver",
    "run",
    "output",
    "fluid_block",
    "particles",
    "wall_box",
    "planar_wall",
    "elastic_body",
    "materials",
}


def _solver(
    doc: Doc, table: dict[str, Any], spacing: float, dt: float, density: float, fluid: bool
) -> dict[str, Any]:
    """The ``[solver]`` table: ``preset`` (:data:`~hpm_rs.options.PRESETS`, default
    :data:`FILE_PRESET`) and the fields of
    :class:`~hpm_rs.options.FluidOptions`, each checked where it stands. In a ``fluid``
    scene the preset fills the support and the core repulsion that the table leaves out,
    at ``spacing`` and step ``dt``, and the Newton tolerance is the fluid scenes'
    (:data:`~hpm_rs.options.SCENE_OPTIONS`); elastic bodies take the fields' own defaults."""
    names = ["preset", *FluidOptions.__dataclass_fields__]
    known_keys(doc, ("solver",), table, names)
    fields = dict(table)
    preset = string(doc, ("solver", "preset"), fields.pop("preset", FILE_PRESET))
    if preset not in options.PRESETS:
        allowed = ", ".join(repr(p) for p in options.PRESETS)
        raise doc.fail(("solver", "preset"), f"must be one of {allowed}, got {preset!r}")
    defaults = {**options.SCENE_OPTIONS, **FILE_DEFAULTS} if fluid else FILE_DEFAULTS
    for name, value in fields.items():
        try:
            options.from_params(FluidOptions, {name: value}, defaults)
        except ValueError as exc:
            text = str(exc)
            raise doc.fail(("solver", name), text.removeprefix(f"{name} ")) from None
    if not fluid:
        if "preset" in table:
            raise doc.fail(("solver", "preset"), "a preset sets up a fluid; this scene has none")
        return options.to_params(options.from_params(FluidOptions, fields, FILE_DEFAULTS))
    fill = options.preset_options(preset, spacing, dt, density)
    solver = options.from_params(FluidOptions, {**fill, **fields}, defaults)
    return {**options.to_params(solver), "preset": preset}


def custom_parameters(doc: Doc, data: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    scene = data.get("scene", {})
    known_keys(doc, ("scene",), scene, sorted(SCENE_KEYS - {"builtin"}))
    if "dim" not in scene:
        raise doc.fail(("scene",), "a custom scene needs 'dim' (2 or 3)")
    dim = integer(doc, ("scene", "dim"), scene["dim"])
    if dim not in (2, 3):
        raise doc.fail(("scene", "dim"), f"must be 2 or 3, got {dim}")
    if "spacing" not in scene:
        raise doc.fail(("scene",), "a custom scene needs 'spacing' (the particle spacing, m)")
    spacing = positive(doc, ("scene", "spacing"), scene["spacing"])
    density = positive(doc, ("scene", "density"), scene.get("density", 1000.0))
    gravity = (
        vector(doc, ("scene", "gravity"), scene["gravity"], dim)
        if "gravity" in scene
        else [0.0, -9.81] + [0.0] * (dim - 2)
    )
    periodic = [False] * dim
    if "periodic" in scene:
        items = array_of(doc, ("scene", "periodic"), scene["periodic"])
        if len(items) != dim:
            raise doc.fail(("scene", "periodic"), f"must have {dim} entries, got {len(items)}")
        periodic = [boolean(doc, ("scene", "periodic", k), v) for k, v in enumerate(items)]
    box_lo = vector(doc, ("scene", "box_lo"), scene["box_lo"], dim) if "box_lo" in scene else None
    box_hi = vector(doc, ("scene", "box_hi"), scene["box_hi"], dim) if "box_hi" in scene else None
    if any(periodic) and (box_lo is None or box_hi is None):
        raise doc.fail(("scene", "periodic"), "periodic axes need box_lo and box_hi")

    solver_t = table_of(doc, ("solver",), data.get("solver", {}))
    # The preset's core pressure follows the time step: the [run] table's when it gives a
    # number (the run's checks come later), else the scenes' default.
    run_dt = run_step(data)
    dt = DEFAULT_DT if run_dt is None else run_dt
    fluid = bool(data.get("fluid_block")) or bool(data.get("particles"))
    solver = _solver(doc, solver_t, spacing, dt, density, fluid)
    layers_default = math.ceil(float(solver["support"]))

    blocks = []
    for k, t in enumerate(tables_of(doc, ("fluid_block",), data.get("fluid_block", []))):
        key = ("fluid_block", k)
        known_keys(doc, key, t, ["lo", "hi", "velocity"])
        for req in ("lo", "hi"):
            if req not in t:
                raise doc.fail(key, f"needs '{req}'")
        blocks.append(
            {
                "lo": vector(doc, (*key, "lo"), t["lo"], dim),
                "hi": vector(doc, (*key, "hi"), t["hi"], dim),
                "velocity": vector(doc, (*key, "velocity"), t["velocity"], dim)
                if "velocity" in t
                else [0.0] * dim,
                "line": doc.where(key),
            }
        )
    files = []
    for k, t in enumerate(tables_of(doc, ("particles",), data.get("particles", []))):
        key = ("particles", k)
        known_keys(doc, key, t, ["file", "kind", "velocity"])
        if "file" not in t:
            raise doc.fail(key, "needs 'file' (a .npz or .csv particle file)")
        path = Path(string(doc, (*key, "file"), t["file"]))
        if not path.is_absolute():
            path = (base_dir / path).resolve()
        files.append(
            {
                "file": str(path),
                "kind": choice("fluid", "wall")(doc, (*key, "kind"), t.get("kind", "fluid")),
                "velocity": vector(doc, (*key, "velocity"), t["velocity"], dim)
                if "velocity" in t
                else None,
                "line": doc.where(key),
            }
        )
    for k, f in enumerate(files):
        try:
            read_particles(f["file"], dim, spacing=spacing, density=density, kind=f["kind"])
        except ValueError as exc:
            raise doc.fail(("particles", k, "file"), str(exc)) from None
    boxes = []
    for k, t in enumerate(tables_of(doc, ("wall_box",), data.get("wall_box", []))):
        key = ("wall_box", k)
        known_keys(doc, key, t, ["lo", "hi", "layers", "open_top"])
        for req in ("lo", "hi"):
            if req not in t:
                raise doc.fail(key, f"needs '{req}'")
        layers = integer(doc, (*key, "layers"), t.get("layers", layers_default))
        if layers < 1:
            raise doc.fail((*key, "layers"), f"must be at least 1, got {layers}")
        boxes.append(
            {
                "lo": vector(doc, (*key, "lo"), t["lo"], dim),
                "hi": vector(doc, (*key, "hi"), t["hi"], dim),
                "layers": layers,
                "open_top": boolean(doc, (*key, "open_top"), t.get("open_top", True)),
                "line": doc.where(key),
            }
        )
    planar = []
    for k, t in enumerate(tables_of(doc, ("planar_wall",), data.get("planar_wall", []))):
        key = ("planar_wall", k)
        known_keys(doc, key, t, ["axis", "position", "side", "layers"])
        for req in ("axis", "position", "side"):
            if req not in t:
                raise doc.fail(key, f"needs '{req}'")
        axis = integer(doc, (*key, "axis"), t["axis"])
        if not 0 <= axis < dim:
            raise doc.fail((*key, "axis"), f"must be 0 … {dim - 1}, got {axis}")
        side = integer(doc, (*key, "side"), t["side"])
        if side not in (-1, 1):
            raise doc.fail((*key, "side"), f"must be -1 (wall below) or 1 (above), got {side}")
        layers = integer(doc, (*key, "layers"), t.get("layers", layers_default))
        planar.append([axis, number(doc, (*key, "position"), t["position"]), side, layers])

    materials = table_of(doc, ("materials",), data.get("materials", {}))
    bodies = tables_of(doc, ("elastic_body",), data.get("elastic_body", []))
    elastic = _elastic(doc, materials, bodies, dim)
    if elastic and (blocks or files or boxes):
        raise doc.fail(
            ("elastic_body", 0),
            "a scene holds either a fluid or elastic bodies: coupled fluid-solid scenes are not "
            "supported yet",
        )
    if not blocks and not files and not elastic:
        raise doc.fail(
            ("scene",),
            "nothing to simulate: give a [[fluid_block]], a [[particles]] file or an "
            "[[elastic_body]]",
        )
    return {
        "dim": dim,
        "spacing": spacing,
        "density": density,
        "gravity": gravity,
        "periodic": periodic,
        "box_lo": box_lo,
        "box_hi": box_hi,
        **solver,
        "fluid_blocks": blocks,
        "particle_files": files,
        "wall_boxes": boxes,
        "planar_walls": planar,
        "elastic_bodies": elastic,
    }


MATERIAL_KEYS: dict[str, Check] = {
    "density": positive,
    "young": positive,
    "poisson": number,
    "model": choice("neo_hookean", "st_venant_kirchhoff", "stvk", "incompressible_neo_hookean"),
}
"""``[materials.NAME]``: density (kg/m³), Young's modulus (Pa), Poisson's ratio, model."""

ELASTIC_KEYS = ("material", "lo", "hi", "file", "velocity")
"""``[[elastic_body]]``: a material name and either a block ``lo``/``hi`` or a ``file``."""


def _elastic(
    doc: Doc, materials: dict[str, Any], bodies: list[dict[str, Any]], dim: int
) -> list[dict[str, Any]]:
    """Checks the elastic bodies and their materials against the schema."""
    mats: dict[str, dict[str, Any]] = {}
    for name, table in materials.items():
        key = ("materials", name)
        t = table_of(doc, key, table)
        known_keys(doc, key, t, list(MATERIAL_KEYS))
        for req in ("density", "young", "poisson"):
            if req not in t:
                raise doc.fail(key, f"needs '{req}'")
        mats[name] = {k: MATERIAL_KEYS[k](doc, (*key, k), v) for k, v in t.items()}
        if not -1.0 < mats[name]["poisson"] < 0.5:
            raise doc.fail((*key, "poisson"), "must lie in (-1, 0.5)")
    out = []
    for k, t in enumerate(bodies):
        key = ("elastic_body", k)
        known_keys(doc, key, t, list(ELASTIC_KEYS))
        mat = string(doc, (*key, "material"), t.get("material"))
        if mat not in mats:
            raise doc.fail((*key, "material"), f"no [materials.{mat}] table")
        body: dict[str, Any] = {"material": mats[mat], "material_name": mat}
        if "file" in t:
            body["file"] = string(doc, (*key, "file"), t["file"])
        else:
            for req in ("lo", "hi"):
                if req not in t:
                    raise doc.fail(key, "needs 'lo' and 'hi', or 'file'")
            body["lo"] = vector(doc, (*key, "lo"), t["lo"], dim)
            body["hi"] = vector(doc, (*key, "hi"), t["hi"], dim)
        if "velocity" in t:
            body["velocity"] = vector(doc, (*key, "velocity"), t["velocity"], dim)
        out.append(body)
    return out


def as_tables(params: dict[str, Any]) -> dict[str, Any]:
    """The tables of a scene file that give ``params`` (the inverse of
    :func:`custom_parameters`), so that stored parameters (a checkpoint's) pass the same
    checks as a file. Raises ``ValueError`` on parameters not of that shape."""
    try:
        scene = {k: params[k] for k in ("dim", "spacing", "density", "gravity", "periodic")}
        for k in ("box_lo", "box_hi"):
            if params.get(k) is not None:
                scene[k] = params[k]
        data: dict[str, Any] = {
            "scene": scene,
            "solver": {
                k: params[k] for k in ("preset", *FluidOptions.__dataclass_fields__) if k in params
            },
            "fluid_block": [
                {"lo": b["lo"], "hi": b["hi"], "velocity": b["velocity"]}
                for b in params["fluid_blocks"]
            ],
            "particles": [
                {k: f[k] for k in ("file", "kind", "velocity") if f.get(k) is not None}
                for f in params["particle_files"]
            ],
            "wall_box": [
                {k: w[k] for k in ("lo", "hi", "layers", "open_top")} for w in params["wall_boxes"]
            ],
            "planar_wall": [
                dict(zip(("axis", "position", "side", "layers"), w)) for w in params["planar_walls"]
            ],
        }
        bodies = params.get("elastic_bodies") or []
        if bodies:
            data["materials"] = {b["material_name"]: dict(b["material"]) for b in bodies}
            data["elastic_body"] = [
                {
                    "material": b["material_name"],
                    **{k: b[k] for k in ("lo", "hi", "file", "velocity") if b.get(k) is not None},
                }
                for b in bodies
            ]
    except (KeyError, TypeError) as exc:
        raise ValueError(f"not the parameters of a custom scene: {exc!r}") from None
    return data
