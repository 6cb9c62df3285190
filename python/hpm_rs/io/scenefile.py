"""The reading side of scene files (``hpm-rs run scene.toml``): TOML with line numbers, the
checks of every value, and the ``[run]`` and ``[output]`` tables all scene files share.

What a scene's own tables mean is the scene's business: the custom scene's schema is
:mod:`hpm_rs.scenes.file`, and :func:`hpm_rs.scenes.load_scene` puts the pieces together.
Unknown keys and values of the wrong type are :class:`SceneFileError` naming the file, the
line and the key; the command line prints it as one ``hpm-rs: error:`` line and exits with
2. The full reference is ``docs/scene-files.md``.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..options import parse_formats
from ..util import describe

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.9/3.10 only
    import tomli as tomllib

__all__ = [
    "OUTPUT_KEYS",
    "RUN_KEYS",
    "Check",
    "Doc",
    "SceneFileError",
    "array_of",
    "boolean",
    "choice",
    "common_tables",
    "count",
    "integer",
    "key_lines",
    "known_keys",
    "non_negative",
    "number",
    "parse",
    "positive",
    "run_step",
    "string",
    "table_of",
    "tables_of",
    "toml_value",
    "vector",
]


class SceneFileError(ValueError):
    """A scene file that cannot be used; the message names the file, line and key."""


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
class Doc:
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

Check = Callable[[Doc, tuple[Any, ...], Any], Any]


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


def number(doc: Doc, key: tuple[Any, ...], value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise doc.fail(key, f"must be a number, got {_type_name(value)}")
    if not math.isfinite(value):
        raise doc.fail(key, f"must be finite, got {value}")
    return float(value)


def positive(doc: Doc, key: tuple[Any, ...], value: Any) -> float:
    v = number(doc, key, value)
    if v <= 0.0:
        raise doc.fail(key, f"must be positive, got {v:g}")
    return v


def non_negative(doc: Doc, key: tuple[Any, ...], value: Any) -> float:
    v = number(doc, key, value)
    if v < 0.0:
        raise doc.fail(key, f"must be non-negative, got {v:g}")
    return v


def integer(doc: Doc, key: tuple[Any, ...], value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise doc.fail(key, f"must be an integer, got {_type_name(value)}")
    return int(value)


def count(doc: Doc, key: tuple[Any, ...], value: Any) -> int:
    v = integer(doc, key, value)
    if v < 0:
        raise doc.fail(key, f"must be non-negative, got {v}")
    return v


def boolean(doc: Doc, key: tuple[Any, ...], value: Any) -> bool:
    if not isinstance(value, bool):
        raise doc.fail(key, f"must be true or false, got {_type_name(value)}")
    return value


def string(doc: Doc, key: tuple[Any, ...], value: Any) -> str:
    if not isinstance(value, str):
        raise doc.fail(key, f"must be a string, got {_type_name(value)}")
    return value


def choice(*options: str) -> Check:
    def check(doc: Doc, key: tuple[Any, ...], value: Any) -> str:
        s = string(doc, key, value)
        if s not in options:
            raise doc.fail(key, f"must be one of {', '.join(map(repr, options))}, got {s!r}")
        return s

    return check


def array_of(doc: Doc, key: tuple[Any, ...], value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise doc.fail(key, f"must be an array, got {_type_name(value)}")
    return value


def vector(doc: Doc, key: tuple[Any, ...], value: Any, dim: int) -> list[float]:
    items = array_of(doc, key, value)
    if len(items) != dim:
        raise doc.fail(key, f"must have {dim} entries (the dimension), got {len(items)}")
    return [number(doc, (*key, k), v) for k, v in enumerate(items)]


def table_of(doc: Doc, key: tuple[Any, ...], value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise doc.fail(key, f"must be a table, got {_type_name(value)}")
    return value


def tables_of(doc: Doc, key: tuple[Any, ...], value: Any) -> list[dict[str, Any]]:
    items = array_of(doc, key, value)
    for k, item in enumerate(items):
        if not isinstance(item, dict):
            raise doc.fail((*key, k), f"must be a table ([[{key[-1]}]]), got {_type_name(item)}")
    return items


def known_keys(doc: Doc, key: tuple[Any, ...], table: dict[str, Any], known: Sequence[str]) -> None:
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
    "max_memory": positive,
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


def _formats(doc: Doc, key: tuple[Any, ...], value: Any) -> list[str]:
    items = [string(doc, (*key, k), v) for k, v in enumerate(array_of(doc, key, value))]
    try:
        return parse_formats(items)
    except ValueError as exc:
        raise doc.fail(key, str(exc)) from None


def run_step(data: dict[str, Any]) -> float | None:
    """The ``[run]`` table's step when it gives a positive number (checked later, by
    :func:`common_tables`), else None: what a preset derives its core pressure from."""
    run = data.get("run")
    dt = run.get("dt") if isinstance(run, dict) else None
    return float(dt) if isinstance(dt, (int, float)) and dt > 0 else None


def common_tables(doc: Doc, data: dict[str, Any], defaults: Mapping[str, Any]) -> dict[str, Any]:
    """The checked ``[run]`` and ``[output]`` tables as run parameters; what they leave out
    comes from ``defaults`` (the scene's :class:`~hpm_rs.options.RunOptions`)."""
    run_t = table_of(doc, ("run",), data.get("run", {}))
    known_keys(doc, ("run",), run_t, list(RUN_KEYS))
    out_t = table_of(doc, ("output",), data.get("output", {}))
    known_keys(doc, ("output",), out_t, list(OUTPUT_KEYS))
    run_v = {k: RUN_KEYS[k](doc, ("run", k), v) for k, v in run_t.items()}
    out_v = {k: OUTPUT_KEYS[k](doc, ("output", k), v) for k, v in out_t.items()}
    if run_v.get("checkpoint_every", 0) < 0:
        raise doc.fail(("run", "checkpoint_every"), "must be non-negative")
    if run_v.get("threads", 0) < 0:
        raise doc.fail(("run", "threads"), "must be 0 (all cores) or positive")
    out_dir = out_v.get("dir")
    return {
        "dt": run_v.get("dt"),
        "t_end": run_v.get("t_end", defaults["t_end"]),
        "output_every_s": run_v.get("sample_every", defaults["output_every_s"]),
        "threads": run_v.get("threads", 0),
        "checkpoint_every": run_v.get("checkpoint_every", 0),
        "max_memory": run_v.get("max_memory"),
        "frames_every": out_v.get("frames_every", defaults["frames_every"]),
        "frame_formats": out_v.get("formats", list(defaults["frame_formats"])),
        "out": str(Path(out_dir)) if out_dir is not None else None,
    }


def parse(path: str | Path) -> tuple[Doc, dict[str, Any]]:
    """Reads the TOML of a scene file: the document (for line numbers) and its tables.
    Raises :class:`SceneFileError` on an unreadable file or malformed TOML."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneFileError(f"cannot read the scene file {p}: {describe(exc)}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"at line (\d+)", msg)
        line = m.group(1) if m else str(max(1, len(text.splitlines())))
        msg = re.sub(r"\s*\(at line \d+, column \d+\)|\s*\(at end of document\)", "", msg)
        raise SceneFileError(f"{p}:{line}: invalid TOML: {msg}") from None
    return Doc(p, key_lines(text)), data


def toml_value(value: Any) -> str:
    """A value written as TOML."""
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
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")
