"""Scene files into runs: :func:`load_scene` reads a TOML scene file (a built-in scene
with its ``[parameters]``, or a custom scene, :mod:`.file`) into the scene and its full
parameter dict; :func:`scene_toml` writes a built-in scene's defaults as a scene file
(``hpm-rs scene NAME``), which runs bit for bit like ``hpm-rs run NAME``.

Two forms share the ``[run]`` and ``[output]`` tables::

    [scene]
    builtin = "dam-break"
    [parameters]          # the scene's own flags, with '_' for '-'
    dx = 0.01
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..flags import Number
from ..io.scenefile import (
    Doc,
    SceneFileError,
    boolean,
    common_tables,
    integer,
    known_keys,
    number,
    parse,
    run_step,
    string,
    table_of,
    toml_value,
)
from ..options import FluidOptions
from ..util import describe
from .base import SceneSpec
from .file_schema import CUSTOM_TABLES, as_tables, custom_parameters
from .registry import FILE_SCENE, SCENES

__all__ = ["LoadedScene", "SceneFileError", "check_stored", "load_scene", "scene_toml"]


def _builtin_params(
    doc: Doc, spec: SceneSpec, table: dict[str, Any], dt: float | None = None
) -> dict[str, Any]:
    """The scene's parameters: its flags' defaults overridden by ``[parameters]``, each
    value checked against the flag's type and choices; ``dt`` is the run's step (the
    ``[run]`` table's), from which a preset derives the core's pressure as ``--dt`` does."""
    actions = _flags(spec)
    ns = spec.parser(run=False).parse_args([])
    ns.dt = dt
    known_keys(doc, ("parameters",), table, list(actions))
    for name, value in table.items():
        key = ("parameters", name)
        action = actions[name]
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            converted: Any = boolean(doc, key, value)
        elif isinstance(action.type, Number):
            check = action.type
            converted = (integer if check.kind is int else number)(doc, key, value)
            problem = check.problem(converted)
            if problem is not None:
                raise doc.fail(key, problem)
        elif action.type is float:
            converted = number(doc, key, value)
        elif action.type is int:
            converted = integer(doc, key, value)
        else:
            converted = string(doc, key, value)
        if action.choices is not None and converted not in action.choices:
            allowed = ", ".join(repr(c) for c in action.choices)
            raise doc.fail(key, f"must be one of {allowed}, got {converted!r}")
        setattr(ns, name, converted)
    try:
        return spec.parameters(ns)
    except (ValueError, TypeError) as exc:
        raise doc.fail(("parameters",), describe(exc)) from None


# ---- loading -----------------------------------------------------------------------------


@dataclass
class LoadedScene:
    """A checked scene file: the scene to run, its full parameter dict, and the output
    folder it names (``None``: the command line's default)."""

    spec: SceneSpec
    params: dict[str, Any]
    out: str | None


def _flags(spec: SceneSpec) -> dict[str, argparse.Action]:
    """The scene's own flags (``hpm-rs run NAME``, not the run options) by destination."""
    parser = spec.parser(run=False)
    return {a.dest: a for a in parser._actions if a.option_strings and a.dest != "help"}


def _overridden(data: dict[str, Any], overrides: Mapping[str, Any], spec: SceneSpec | None) -> None:
    """Puts the parameters in ``overrides`` that others are derived from into the file's
    tables, so that they are derived from the new values (a preset's support and core
    pressure from the spacing and the step): for a built-in scene (``spec``) each of its
    flags into ``[parameters]``; for a custom scene the spacing into ``[scene]`` and the
    preset and fluid options into ``[solver]``; the step into ``[run]`` for both."""

    def table(name: str) -> dict[str, Any]:
        t = data.get(name)
        if not isinstance(t, dict):
            t = data[name] = {}
        return t

    if "dt" in overrides:
        table("run")["dt"] = overrides["dt"]
    if spec is not None:
        own = _flags(spec)
        table("parameters").update({k: v for k, v in overrides.items() if k in own})
        return
    if "spacing" in overrides:
        table("scene")["spacing"] = overrides["spacing"]
    solver_keys = {"preset", *FluidOptions.__dataclass_fields__}
    solver = {k: v for k, v in overrides.items() if k in solver_keys}
    if solver:
        table("solver").update(solver)


def load_scene(path: str | Path, overrides: Mapping[str, Any] | None = None) -> LoadedScene:
    """Reads and checks a scene file. Raises :class:`SceneFileError` (one line naming the
    file, the line and the key) on malformed TOML, unknown keys, wrong types and values.

    ``overrides`` (a sweep's configuration) replace the file's values of the parameters
    that others derive from before those are derived (:func:`_overridden`); the caller
    puts all of them over the result as well."""
    p = Path(path)
    doc, data = parse(p)
    scene = table_of(doc, ("scene",), data.get("scene", {}))
    builtin = scene.get("builtin")
    if overrides:
        base = SCENES.get(builtin) if isinstance(builtin, str) else None
        _overridden(data, overrides, base)
    if builtin is not None:
        name = string(doc, ("scene", "builtin"), builtin)
        spec = SCENES.get(name)
        if spec is None:
            known = ", ".join(sorted(SCENES))
            raise doc.fail(("scene", "builtin"), f"unknown scene {name!r} (known: {known})")
        known_keys(doc, (), data, ["scene", "parameters", "run", "output"])
        known_keys(doc, ("scene",), scene, ["builtin", "name"])
        params = _builtin_params(
            doc, spec, table_of(doc, ("parameters",), data.get("parameters", {})), run_step(data)
        )
    else:
        spec = FILE_SCENE
        known_keys(doc, (), data, sorted(CUSTOM_TABLES))
        params = custom_parameters(doc, data, p.parent)
    if "name" in scene:
        params_name = string(doc, ("scene", "name"), scene["name"])
    else:
        params_name = None
    common = common_tables(doc, data, spec.run_defaults())
    out = _output_dir(doc, common.pop("out"), p)
    params = {**params, **common}
    if params["dt"] is None:
        params["dt"] = spec.step_for(params)
    if params_name is not None and builtin is None:
        params["name"] = params_name
    return LoadedScene(spec, params, out)


# ---- writing -----------------------------------------------------------------------------


def scene_toml(name: str) -> str:
    """The scene file of the built-in scene ``name`` with its default parameters (what
    ``hpm-rs scene NAME`` prints). Running it gives the same result as ``hpm-rs run NAME``."""
    spec = SCENES.get(name)
    if spec is None:
        raise ValueError(f"unknown scene {name!r}")
    parser = spec.parser(run=False)
    lines = [
        f"# hpm-rs scene file: the built-in scene '{name}' with its default parameters.",
        f"# {spec.description}",
        "# Run it with `hpm-rs run FILE.toml`; see docs/scene-files.md for every key.",
        "",
        "[scene]",
        f"builtin = {toml_value(name)}",
        "",
        "[parameters]",
    ]
    for action in parser._actions:
        if action.dest in (argparse.SUPPRESS, "help") or not action.option_strings:
            continue
        help_text = " ".join(str(action.help or "").split())
        if action.default is None:
            lines.append(f"# {action.dest} =   # {help_text}")
        else:
            lines.append(f"{action.dest} = {toml_value(action.default)}   # {help_text}")
    lines += [
        "",
        "[run]",
        (
            f"# dt = {toml_value(float(spec.default_dt))}   # time step, s; when left out, "
            "0.3 dx / c for the spacing and material above"
            if type(spec).step_for is not SceneSpec.step_for
            else f"dt = {toml_value(float(spec.default_dt))}   # time step, s"
        ),
        f"t_end = {toml_value(float(spec.default_t_end))}   # simulated time, s",
        f"sample_every = {toml_value(float(spec.default_output_every))}"
        + "   # interval of timeseries.csv, s",
        "threads = 0   # worker threads, 0 = all",
        "checkpoint_every = 0   # also write checkpoint.npz every N steps (0: only at the end)",
        "",
        "[output]",
        f'dir = "out/{name}"',
        f"frames_every = {toml_value(float(spec.default_frames_every))}"
        + "   # VTK/HDF5 particle frames every ... s (0: none)",
        'formats = ["vtk", "hdf5"]',
        "",
    ]
    return "\n".join(lines)


def check_stored(spec: SceneSpec, params: dict[str, Any], where: Path, folder: Path) -> None:
    """Passes parameters kept in a checkpoint (``where``) through the checks a scene file's
    go through — a checkpoint is a file like any other. Raises :class:`SceneFileError`
    naming the file and the parameter."""
    doc = Doc(Path(where), {})
    if not isinstance(params, dict):
        raise doc.fail(("parameters",), "must be a table")
    if spec is FILE_SCENE:
        custom_parameters(doc, as_tables(params), folder)
    else:
        own = _flags(spec)
        checked = _builtin_params(
            doc,
            spec,
            {k: v for k, v in params.items() if k in own and v is not None},
            params.get("dt") if isinstance(params.get("dt"), (int, float)) else None,
        )
        missing = sorted(k for k in (*checked, "dt", "t_end", "output_every_s") if k not in params)
        if missing:
            raise doc.fail(("parameters",), f"lack {', '.join(map(repr, missing))}")
        changed = sorted(k for k in checked if k in params and checked[k] != params[k])
        if changed:
            shown = ", ".join(
                f"{k} ({params[k]!r} stored, {checked[k]!r} checked)" for k in changed
            )
            raise doc.fail(("parameters",), f"do not check out: {shown}")
    common_tables(doc, {"run": _run_table(params)}, spec.run_defaults())


def _run_table(params: dict[str, Any]) -> dict[str, Any]:
    names = {
        "dt": "dt",
        "t_end": "t_end",
        "output_every_s": "sample_every",
        "threads": "threads",
        "checkpoint_every": "checkpoint_every",
        "max_memory": "max_memory",
    }
    return {key: params[name] for name, key in names.items() if params.get(name) is not None}


def _output_dir(doc: Doc, name: str | None, path: Path) -> str | None:
    """``[output] dir``, resolved against the scene file's folder; empty, absolute and
    escaping names are refused (a scene file must not aim a run anywhere on the disk:
    give such a folder on the command line with ``--out``)."""
    if name is None:
        return None
    key = ("output", "dir")
    if not name.strip():
        raise doc.fail(key, "must name a folder (empty)")
    given = Path(name)
    if given.is_absolute():
        raise doc.fail(
            key, f"must be relative to the scene file's folder, got {name!r} (use --out)"
        )
    base = path.parent.resolve()
    target = (base / given).resolve()
    if not target.is_relative_to(base) or target == base:
        raise doc.fail(
            key, f"must be a folder inside the scene file's folder, got {name!r} (use --out)"
        )
    return str(target)
