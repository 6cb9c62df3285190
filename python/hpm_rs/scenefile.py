"""Scene files: a run described in TOML, ``hpm-rs run scene.toml``.

Two forms share the ``[run]`` and ``[output]`` tables:

* a **built-in** scene with its parameters (what ``hpm-rs scene NAME`` writes; running it
  gives the same result as ``hpm-rs run NAME`` bit for bit)::

      [scene]
      builtin = "dam-break"
      [parameters]          # the scene's own flags, with '_' for '-'
      dx = 0.01

* a **custom** scene assembled from fluid blocks, particle files, wall boxes, planar
  walls and elastic bodies::

      [scene]
      dim = 2
      spacing = 0.01
      [[fluid_block]]
      lo = [0.0, 0.0]
      hi = [0.2, 0.4]
      [[wall_box]]
      lo = [0.0, 0.0]
      hi = [0.8, 0.6]

The full reference is ``docs/scene-files.md``. Unknown keys and values of the wrong type
are :class:`SceneFileError` naming the file, the line and the key; the command line prints
it as one ``hpm-rs: error:`` line and exits with 2.

The file is read with :mod:`tomllib` (Python ≥ 3.11) or the ``tomli`` package (3.9, 3.10).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import geometry, runner
from .standing_wave_scene import FLUID_DEFAULTS, SOLVE_PRECISIONS, solve_options

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.9/3.10 only
    import tomli as tomllib

__all__ = [
    "RUN_DEFAULTS",
    "FileScene",
    "SceneFileError",
    "load_scene",
    "read_particles",
    "scene_toml",
]


class SceneFileError(ValueError):
    """A scene file that cannot be used; the message names the file, line and key."""


RUN_DEFAULTS = {"threads": 0, "checkpoint_every": 0}


# ---- line numbers of keys ----------------------------------------------------------------

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEYLINE = re.compile(
    r"""^\s*((?:[A-Za-z0-9_-]+|"[^"]*"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_-]+|"[^"]*"|'[^']*'))*)\s*="""
)


def _split_key(text: str) -> list[str]:
    parts = re.findall(r"""[A-Za-z0-9_-]+|"[^"]*"|'[^']*'""", text)
    return [p[1:-1] if p[:1] in "\"'" else p for p in parts]


def key_lines(text: str) -> dict[tuple[Any, ...], int]:
    """Line numbers (1-based) of the tables and keys of a TOML text, by path; an element
    of an array of tables is addressed by its index, e.g. ``("fluid_block", 1, "lo")``.
    A light scan of the lines (multi-line strings and arrays are not entered), enough to
    point at a key in an error message."""
    lines: dict[tuple[Any, ...], int] = {}
    table: tuple[Any, ...] = ()
    counts: dict[tuple[Any, ...], int] = {}
    depth = 0  # open brackets of a multi-line value
    in_string = False
    for number, line in enumerate(text.splitlines(), start=1):
        if line.count('"""') % 2 == 1 or line.count("'''") % 2 == 1:
            in_string = not in_string
            continue
        if in_string:
            continue
        if depth > 0:
            depth += line.count("[") - line.count("]")
            continue
        m = _HEADER.match(line)
        if m and "=" not in line.split("#")[0]:
            path = tuple(_split_key(m.group(2)))
            if m.group(1) == "[[":
                k = counts.get(path, -1) + 1
                counts[path] = k
                table = (*path, k)
            else:
                table = path
            lines.setdefault(table, number)
            continue
        m = _KEYLINE.match(line)
        if m:
            lines.setdefault((*table, *_split_key(m.group(1))), number)
            rest = line[m.end() :].split("#")[0]
            depth = max(0, rest.count("[") - rest.count("]"))
    return lines


@dataclass
class _Doc:
    path: Path
    lines: dict[tuple[Any, ...], int]

    def where(self, key: tuple[Any, ...]) -> str:
        probe = key
        while probe:
            if probe in self.lines:
                return f"{self.path}:{self.lines[probe]}"
            probe = probe[:-1]
        return f"{self.path}"

    def fail(self, key: tuple[Any, ...], message: str) -> SceneFileError:
        return SceneFileError(f"{self.where(key)}: {_dotted(key)}: {message}")


def _dotted(key: tuple[Any, ...]) -> str:
    out = ""
    for part in key:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


# ---- value checks ----------------------------------------------------------------------

Check = Callable[[_Doc, tuple[Any, ...], Any], Any]


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def number(doc: _Doc, key: tuple[Any, ...], value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise doc.fail(key, f"must be a number, got {_type_name(value)}")
    if not math.isfinite(value):
        raise doc.fail(key, f"must be finite, got {value}")
    return float(value)


def positive(doc: _Doc, key: tuple[Any, ...], value: Any) -> float:
    v = number(doc, key, value)
    if v <= 0.0:
        raise doc.fail(key, f"must be positive, got {v:g}")
    return v


def non_negative(doc: _Doc, key: tuple[Any, ...], value: Any) -> float:
    v = number(doc, key, value)
    if v < 0.0:
        raise doc.fail(key, f"must be non-negative, got {v:g}")
    return v


def integer(doc: _Doc, key: tuple[Any, ...], value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise doc.fail(key, f"must be an integer, got {_type_name(value)}")
    return int(value)


def count(doc: _Doc, key: tuple[Any, ...], value: Any) -> int:
    v = integer(doc, key, value)
    if v < 0:
        raise doc.fail(key, f"must be non-negative, got {v}")
    return v


def boolean(doc: _Doc, key: tuple[Any, ...], value: Any) -> bool:
    if not isinstance(value, bool):
        raise doc.fail(key, f"must be true or false, got {_type_name(value)}")
    return value


def string(doc: _Doc, key: tuple[Any, ...], value: Any) -> str:
    if not isinstance(value, str):
        raise doc.fail(key, f"must be a string, got {_type_name(value)}")
    return value


def choice(*options: str) -> Check:
    def check(doc: _Doc, key: tuple[Any, ...], value: Any) -> str:
        s = string(doc, key, value)
        if s not in options:
            raise doc.fail(key, f"must be one of {', '.join(map(repr, options))}, got {s!r}")
        return s

    return check


def _array(doc: _Doc, key: tuple[Any, ...], value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise doc.fail(key, f"must be an array, got {_type_name(value)}")
    return value


def vector(doc: _Doc, key: tuple[Any, ...], value: Any, dim: int) -> list[float]:
    items = _array(doc, key, value)
    if len(items) != dim:
        raise doc.fail(key, f"must have {dim} entries (the dimension), got {len(items)}")
    return [number(doc, (*key, k), v) for k, v in enumerate(items)]


def _table(doc: _Doc, key: tuple[Any, ...], value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise doc.fail(key, f"must be a table, got {_type_name(value)}")
    return value


def _array_of_tables(doc: _Doc, key: tuple[Any, ...], value: Any) -> list[dict[str, Any]]:
    items = _array(doc, key, value)
    for k, item in enumerate(items):
        if not isinstance(item, dict):
            raise doc.fail((*key, k), f"must be a table ([[{key[-1]}]]), got {_type_name(item)}")
    return items


def _known(doc: _Doc, key: tuple[Any, ...], table: dict[str, Any], known: Sequence[str]) -> None:
    for name in table:
        if name not in known:
            hint = ", ".join(sorted(known))
            raise doc.fail((*key, name), f"unknown key (known here: {hint})")


# ---- the common tables -------------------------------------------------------------------

RUN_KEYS: dict[str, Check] = {
    "dt": positive,
    "t_end": non_negative,
    "sample_every": positive,
    "threads": integer,
    "checkpoint_every": integer,
}
"""``[run]``: time step, end time, sampling interval of ``timeseries.csv`` (all in s),
worker threads (0 = all) and the checkpoint interval in steps (0 = at the end only)."""

OUTPUT_KEYS: dict[str, Check] = {
    "dir": string,
    "frames_every": non_negative,
    "formats": lambda doc, key, v: _formats(doc, key, v),
}
"""``[output]``: output folder, interval of the particle frames in s (0 = none) and their
formats (``"vtk"``, ``"hdf5"``)."""


def _formats(doc: _Doc, key: tuple[Any, ...], value: Any) -> list[str]:
    from .output import parse_formats

    items = [string(doc, (*key, k), v) for k, v in enumerate(_array(doc, key, value))]
    try:
        return parse_formats(items)
    except ValueError as exc:
        raise doc.fail(key, str(exc)) from None


def _common(
    doc: _Doc, data: dict[str, Any], spec: runner.SceneSpec, base_dir: Path
) -> dict[str, Any]:
    run_t = _table(doc, ("run",), data.get("run", {}))
    _known(doc, ("run",), run_t, list(RUN_KEYS))
    out_t = _table(doc, ("output",), data.get("output", {}))
    _known(doc, ("output",), out_t, list(OUTPUT_KEYS))
    run_v = {k: RUN_KEYS[k](doc, ("run", k), v) for k, v in run_t.items()}
    out_v = {k: OUTPUT_KEYS[k](doc, ("output", k), v) for k, v in out_t.items()}
    if run_v.get("checkpoint_every", 0) < 0:
        raise doc.fail(("run", "checkpoint_every"), "must be non-negative")
    out_dir = out_v.get("dir")
    return {
        "dt": run_v.get("dt"),
        "t_end": run_v.get("t_end", spec.default_t_end),
        "output_every_s": run_v.get("sample_every", spec.default_output_every),
        "threads": run_v.get("threads", 0),
        "checkpoint_every": run_v.get("checkpoint_every", 0),
        "frames_every": out_v.get("frames_every", spec.default_frames_every),
        "frame_formats": out_v.get("formats", ["vtk", "hdf5"]),
        "out": str(Path(out_dir)) if out_dir is not None else None,
    }


# ---- built-in scenes ---------------------------------------------------------------------


def _scene_parser(spec: runner.SceneSpec) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=spec.name, add_help=False)
    spec.add_arguments(parser)
    return parser


def _builtin_params(doc: _Doc, spec: runner.SceneSpec, table: dict[str, Any]) -> dict[str, Any]:
    """The scene's parameters: its flags' defaults overridden by ``[parameters]``, each
    value checked against the flag's type and choices."""
    parser = _scene_parser(spec)
    actions = {a.dest: a for a in parser._actions if a.dest != argparse.SUPPRESS}
    ns = parser.parse_args([])
    _known(doc, ("parameters",), table, list(actions))
    for name, value in table.items():
        key = ("parameters", name)
        action = actions[name]
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            converted: Any = boolean(doc, key, value)
        elif action.type is float:
            converted = number(doc, key, value)
        elif action.type is int:
            converted = integer(doc, key, value)
        else:
            converted = string(doc, key, value)
        if action.choices is not None and converted not in action.choices:
            options = ", ".join(repr(c) for c in action.choices)
            raise doc.fail(key, f"must be one of {options}, got {converted!r}")
        setattr(ns, name, converted)
    try:
        return spec.parameters(ns)
    except (ValueError, TypeError) as exc:
        raise doc.fail(("parameters",), runner.describe(exc)) from None


# ---- custom scenes -----------------------------------------------------------------------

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
SOLVER_KEYS: dict[str, Check] = {
    "free_surface": choice("reference", "unilateral", "reference-unilateral"),
    "kernel": choice("wendland_c2", "wendland_c4", "quintic"),
    "support": positive,
    "linear_solver": choice("cholesky", "cg"),
    "ordering": choice("nested-dissection", "amd"),
    "integrator": choice("rattle", "yoshida4"),
    "tolerance": positive,
    "core_radius": non_negative,
    "core_pressure": non_negative,
    "symbolic_reuse": count,
    "solve_precision": choice(*SOLVE_PRECISIONS),
    "refactor_newton": count,
    "skin": positive,
}
SOLVER_DEFAULTS = {
    "free_surface": "unilateral",
    "kernel": "wendland_c2",
    "support": 2.5,
    "linear_solver": "cholesky",
    "ordering": "nested-dissection",
    "integrator": "rattle",
    "tolerance": 1e-10,
    "core_radius": 0.0,
    "core_pressure": 0.0,
    "symbolic_reuse": 1,
    "solve_precision": FLUID_DEFAULTS["solve_precision"],
    "refactor_newton": 0,
    "skin": FLUID_DEFAULTS["skin"],
}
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


def _custom_params(doc: _Doc, data: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    scene = data.get("scene", {})
    _known(doc, ("scene",), scene, sorted(SCENE_KEYS - {"builtin"}))
    if "dim" not in scene:
        raise doc.fail(("scene",), "a custom scene needs 'dim' (2 or 3)")
    dim = integer(doc, ("scene", "dim"), scene["dim"])
    if dim not in (2, 3):
        raise doc.fail(("scene", "dim"), f"must be 2 or 3, got {dim}")
    if "spacing" not in scene:
        raise doc.fail(("scene",), "a custom scene needs 'spacing' (the particle spacing, m)")
    dx = positive(doc, ("scene", "spacing"), scene["spacing"])
    density = positive(doc, ("scene", "density"), scene.get("density", 1000.0))
    gravity = (
        vector(doc, ("scene", "gravity"), scene["gravity"], dim)
        if "gravity" in scene
        else [0.0, -9.81] + [0.0] * (dim - 2)
    )
    periodic = [False] * dim
    if "periodic" in scene:
        items = _array(doc, ("scene", "periodic"), scene["periodic"])
        if len(items) != dim:
            raise doc.fail(("scene", "periodic"), f"must have {dim} entries, got {len(items)}")
        periodic = [boolean(doc, ("scene", "periodic", k), v) for k, v in enumerate(items)]
    box_lo = vector(doc, ("scene", "box_lo"), scene["box_lo"], dim) if "box_lo" in scene else None
    box_hi = vector(doc, ("scene", "box_hi"), scene["box_hi"], dim) if "box_hi" in scene else None
    if any(periodic) and (box_lo is None or box_hi is None):
        raise doc.fail(("scene", "periodic"), "periodic axes need box_lo and box_hi")

    solver_t = _table(doc, ("solver",), data.get("solver", {}))
    _known(doc, ("solver",), solver_t, list(SOLVER_KEYS))
    solver = {**SOLVER_DEFAULTS}
    solver.update({k: SOLVER_KEYS[k](doc, ("solver", k), v) for k, v in solver_t.items()})
    layers_default = math.ceil(float(solver["support"]))

    blocks = []
    for k, t in enumerate(_array_of_tables(doc, ("fluid_block",), data.get("fluid_block", []))):
        key = ("fluid_block", k)
        _known(doc, key, t, ["lo", "hi", "velocity"])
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
    for k, t in enumerate(_array_of_tables(doc, ("particles",), data.get("particles", []))):
        key = ("particles", k)
        _known(doc, key, t, ["file", "kind", "velocity"])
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
            read_particles(f["file"], dim, spacing=dx, density=density, kind=f["kind"])
        except ValueError as exc:
            raise doc.fail(("particles", k, "file"), str(exc)) from None
    boxes = []
    for k, t in enumerate(_array_of_tables(doc, ("wall_box",), data.get("wall_box", []))):
        key = ("wall_box", k)
        _known(doc, key, t, ["lo", "hi", "layers", "open_top"])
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
    for k, t in enumerate(_array_of_tables(doc, ("planar_wall",), data.get("planar_wall", []))):
        key = ("planar_wall", k)
        _known(doc, key, t, ["axis", "position", "side", "layers"])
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

    materials = _table(doc, ("materials",), data.get("materials", {}))
    bodies = _array_of_tables(doc, ("elastic_body",), data.get("elastic_body", []))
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
        "spacing": dx,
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


def _solids_module() -> Any:
    try:
        from . import solids  # type: ignore[attr-defined]
    except ImportError:
        return None
    return solids


def _elastic(
    doc: _Doc, materials: dict[str, Any], bodies: list[dict[str, Any]], dim: int
) -> list[dict[str, Any]]:
    """Checks the elastic bodies and their materials against the schema; they are built by
    :mod:`hpm_rs.solids`, which this build may not have."""
    mats: dict[str, dict[str, Any]] = {}
    for name, table in materials.items():
        key = ("materials", name)
        t = _table(doc, key, table)
        _known(doc, key, t, list(MATERIAL_KEYS))
        for req in ("density", "young", "poisson"):
            if req not in t:
                raise doc.fail(key, f"needs '{req}'")
        mats[name] = {k: MATERIAL_KEYS[k](doc, (*key, k), v) for k, v in t.items()}
        if not -1.0 < mats[name]["poisson"] < 0.5:
            raise doc.fail((*key, "poisson"), "must lie in (-1, 0.5)")
    out = []
    for k, t in enumerate(bodies):
        key = ("elastic_body", k)
        _known(doc, key, t, list(ELASTIC_KEYS))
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
    if out and _solids_module() is None:
        raise doc.fail(
            ("elastic_body", 0),
            "elastic bodies are not available in this build (the module hpm_rs.solids is missing)",
        )
    return out


# ---- particle files ----------------------------------------------------------------------


def read_particles(
    path: str | Path, dim: int, *, spacing: float, density: float, kind: str = "fluid"
) -> geometry.ParticleSet:
    """Reads a particle file: ``.npz`` with ``positions`` ``(n, dim)`` and optionally
    ``velocities`` and ``masses``, or ``.csv`` with a header naming ``x, y[, z]`` and
    optionally ``vx, vy[, vz]`` and ``mass``. Masses default to ``density · spacing^dim``.
    Raises ``ValueError`` naming the file if it cannot be read or does not fit."""
    p = Path(path)
    try:
        if p.suffix == ".npz":
            with np.load(p, allow_pickle=False) as z:
                data = {k: np.asarray(z[k], dtype=np.float64) for k in z.files}
            if "positions" not in data:
                raise ValueError("no 'positions' array")
            pos = data["positions"]
            vel = data.get("velocities")
            mass = data.get("masses")
        elif p.suffix == ".csv":
            table = np.genfromtxt(p, delimiter=",", names=True, dtype=np.float64)
            names = table.dtype.names or ()
            axes = ["x", "y", "z"][:dim]
            missing = [a for a in axes if a not in names]
            if missing:
                raise ValueError(f"no column {', '.join(missing)} (header: {', '.join(names)})")
            table = np.atleast_1d(table)
            pos = np.stack([table[a] for a in axes], axis=1)
            vaxes = ["vx", "vy", "vz"][:dim]
            vel = np.stack([table[a] for a in vaxes], axis=1) if vaxes[0] in names else None
            mass = table["mass"] if "mass" in names else None
        else:
            raise ValueError("expected a .npz or .csv file")
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"cannot read the particle file {p}: {runner.describe(exc)}") from None
    if pos.ndim != 2 or pos.shape[1] != dim or pos.shape[0] == 0:
        raise ValueError(f"particle file {p}: positions must be (n, {dim}), got {pos.shape}")
    n = pos.shape[0]
    if vel is None:
        vel = np.zeros_like(pos)
    if mass is None:
        mass = np.full(n, density * spacing**dim)
    if vel.shape != pos.shape or mass.shape != (n,):
        raise ValueError(f"particle file {p}: velocities/masses do not match the positions")
    if not (np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(mass).all()):
        raise ValueError(f"particle file {p}: non-finite values")
    kinds = np.full(n, geometry.FLUID if kind == "fluid" else geometry.WALL, dtype=np.int64)
    return geometry.ParticleSet(pos.astype(np.float64), vel.astype(np.float64), mass, kinds)


def custom_particles(params: dict[str, Any]) -> geometry.ParticleSet:
    """The particles of a custom scene: fluid blocks, then particle files, then wall boxes
    (the order the core receives them in)."""
    dim, dx, rho = int(params["dim"]), float(params["spacing"]), float(params["density"])
    parts = []
    for b in params["fluid_blocks"]:
        try:
            parts.append(geometry.block(b["lo"], b["hi"], dx, density=rho, velocity=b["velocity"]))
        except ValueError as exc:
            raise ValueError(f"{b.get('line', 'fluid_block')}: fluid_block: {exc}") from None
    for f in params["particle_files"]:
        ps = read_particles(f["file"], dim, spacing=dx, density=rho, kind=f["kind"])
        if f.get("velocity") is not None:
            ps.velocities[:] = np.asarray(f["velocity"], dtype=np.float64)
        parts.append(ps)
    for w in params["wall_boxes"]:
        try:
            parts.append(
                geometry.wall_box(
                    w["lo"], w["hi"], dx, int(w["layers"]), density=rho, open_top=w["open_top"]
                )
            )
        except ValueError as exc:
            raise ValueError(f"{w.get('line', 'wall_box')}: wall_box: {exc}") from None
    return geometry.ParticleSet.concat(parts)


class FileScene(runner.SceneSpec):
    """A custom scene read from a file (``hpm-rs run scene.toml``). Its parameters are the
    checked contents of the file, so a checkpointed run resumes without the file."""

    name = "file"
    description = "a custom scene from a TOML scene file"
    hidden = True
    default_dt = 1e-3
    default_t_end = 1.0
    default_output_every = 0.01
    default_frames_every = 0.0

    def build(self, params: dict[str, Any]) -> Any:
        from . import scenes

        if params.get("elastic_bodies"):
            solids = _solids_module()
            if solids is None:
                raise ValueError("elastic bodies are not available in this build")
            return solids.scene_simulation(params)  # the solids module's entry point
        particles = custom_particles(params)
        return scenes.particle_simulation(
            particles,
            dt=float(params["dt"]),
            spacing=float(params["spacing"]),
            gravity=params["gravity"],
            box_lo=params["box_lo"],
            box_hi=params["box_hi"],
            periodic=params["periodic"],
            planar_walls=[tuple(w) for w in params["planar_walls"]] or None,
            free_surface=params["free_surface"],
            kernel=params["kernel"],
            support=float(params["support"]),
            linear_solver=params["linear_solver"],
            ordering=params.get("ordering", "nested-dissection"),
            integrator=params["integrator"],
            tolerance=float(params["tolerance"]),
            threads=int(params.get("threads", 0)),
            core_radius=float(params.get("core_radius", 0.0)),
            core_pressure=float(params.get("core_pressure", 0.0)),
            **solve_options(params),
        )

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        axes = "xyz"[: int(sim.dim)]
        if params.get("elastic_bodies"):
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
        return [
            "t",
            "step",
            "e_kinetic",
            "e_potential",
            "e_total",
            *[f"momentum_{a}" for a in axes],
            *[f"fluid_{a}_max" for a in axes],
            "residual_max",
            "newton_iterations",
        ]

    def sample(self, sim: Any, params: dict[str, Any], ctx: Any) -> dict[str, float]:
        row = super().sample(sim, params, ctx)
        if params.get("elastic_bodies"):
            return row
        q = np.asarray(sim.positions)[np.asarray(sim.kinds) == 0]
        for k, a in enumerate("xyz"[: q.shape[1]]):
            row[f"fluid_{a}_max"] = float(np.max(q[:, k])) if q.size else math.nan
        return row


runner.register(FileScene())


# ---- loading -----------------------------------------------------------------------------


@dataclass
class LoadedScene:
    """A checked scene file: the scene to run, its full parameter dict, and the output
    folder it names (``None``: the command line's default)."""

    spec: runner.SceneSpec
    params: dict[str, Any]
    out: str | None


def load_scene(path: str | Path) -> LoadedScene:
    """Reads and checks a scene file. Raises :class:`SceneFileError` (one line naming the
    file, the line and the key) on malformed TOML, unknown keys, wrong types and values."""
    from . import catalog

    catalog.load()
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneFileError(f"cannot read the scene file {p}: {runner.describe(exc)}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"at line (\d+)", msg)
        line = m.group(1) if m else str(max(1, len(text.splitlines())))
        msg = re.sub(r"\s*\(at line \d+, column \d+\)|\s*\(at end of document\)", "", msg)
        raise SceneFileError(f"{p}:{line}: invalid TOML: {msg}") from None
    doc = _Doc(p, key_lines(text))
    scene = _table(doc, ("scene",), data.get("scene", {}))
    builtin = scene.get("builtin")
    if builtin is not None:
        name = string(doc, ("scene", "builtin"), builtin)
        spec = runner.SCENE_SPECS.get(name)
        if spec is None or getattr(spec, "hidden", False):
            known = ", ".join(
                sorted(k for k, s in runner.SCENE_SPECS.items() if not getattr(s, "hidden", False))
            )
            raise doc.fail(("scene", "builtin"), f"unknown scene {name!r} (known: {known})")
        _known(doc, (), data, ["scene", "parameters", "run", "output"])
        _known(doc, ("scene",), scene, ["builtin", "name"])
        params = _builtin_params(
            doc, spec, _table(doc, ("parameters",), data.get("parameters", {}))
        )
    else:
        spec = runner.SCENE_SPECS["file"]
        _known(doc, (), data, sorted(CUSTOM_TABLES))
        params = _custom_params(doc, data, p.parent)
    if "name" in scene:
        params_name = string(doc, ("scene", "name"), scene["name"])
    else:
        params_name = None
    common = _common(doc, data, spec, p.parent)
    out = common.pop("out")
    params = {**params, **common}
    if params["dt"] is None:
        params["dt"] = spec.step_for(params)
    if params_name is not None and builtin is None:
        params["name"] = params_name
    return LoadedScene(spec, params, out)


# ---- writing -----------------------------------------------------------------------------


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def scene_toml(name: str) -> str:
    """The scene file of the built-in scene ``name`` with its default parameters (what
    ``hpm-rs scene NAME`` prints). Running it gives the same result as ``hpm-rs run NAME``."""
    from . import catalog

    catalog.load()
    spec = runner.SCENE_SPECS.get(name)
    if spec is None or getattr(spec, "hidden", False):
        raise ValueError(f"unknown scene {name!r}")
    parser = _scene_parser(spec)
    lines = [
        f"# hpm-rs scene file: the built-in scene '{name}' with its default parameters.",
        f"# {spec.description}",
        "# Run it with `hpm-rs run FILE.toml`; see docs/scene-files.md for every key.",
        "",
        "[scene]",
        f"builtin = {_toml_value(name)}",
        "",
        "[parameters]",
    ]
    for action in parser._actions:
        if action.dest == argparse.SUPPRESS or not action.option_strings:
            continue
        help_text = " ".join(str(action.help or "").split())
        if action.default is None:
            lines.append(f"# {action.dest} =   # {help_text}")
        else:
            lines.append(f"{action.dest} = {_toml_value(action.default)}   # {help_text}")
    lines += [
        "",
        "[run]",
        (
            f"# dt = {_toml_value(float(spec.default_dt))}   # time step, s; when left out, "
            "0.3 dx / c for the spacing and material above"
            if type(spec).step_for is not runner.SceneSpec.step_for
            else f"dt = {_toml_value(float(spec.default_dt))}   # time step, s"
        ),
        f"t_end = {_toml_value(float(spec.default_t_end))}   # simulated time, s",
        f"sample_every = {_toml_value(float(spec.default_output_every))}"
        + "   # interval of timeseries.csv, s",
        "threads = 0   # worker threads, 0 = all",
        "checkpoint_every = 0   # also write checkpoint.npz every N steps (0: only at the end)",
        "",
        "[output]",
        f'dir = "out/{name}"',
        f"frames_every = {_toml_value(float(spec.default_frames_every))}"
        + "   # VTK/HDF5 particle frames every ... s (0: none)",
        'formats = ["vtk", "hdf5"]',
        "",
    ]
    return "\n".join(lines)
