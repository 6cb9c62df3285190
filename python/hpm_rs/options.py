"""One place for every option a run shares, and its default.

* :class:`FluidOptions` — the fluid Lagrangian (free surface, kernel, support, rest
  density, core repulsion) and the constraint solver (linear solver, ordering, integrator,
  Newton tolerance and iteration cap, the Cholesky factor's cost settings, the Verlet
  skin): the ``options`` of :class:`hpm_rs.Simulation`, which the core reads field by field.
* :class:`ElasticOptions` — the integrator and Newton iteration of an
  :class:`hpm_rs.ElasticSimulation` (its ``options``).
* :class:`RunOptions` — what the run loop needs: time step, end time, sampling, threads,
  checkpoints and particle frames.

The defaults of :class:`FluidOptions` and :class:`ElasticOptions` are the core's own
(``hpm_rs._core.fluid_defaults()``, ``hpm_rs._core.elastic_defaults()``: the Rust
``Config::new`` and ``SolverOptions::default``, under these fields' names), so a simulation
built without options and one built with the defaults are the same. Each field carries its
help text and choices, and the command-line flags are generated from the fields
(:func:`add_arguments`), so a default is written once. A scene that wants another default
(the dam break's unilateral surface) passes it as an override. Parameters travel as plain
JSON-able dicts (run folders, checkpoints, scene files); :func:`from_params` turns such a
dict back into checked options.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

from . import _core
from .flags import COUNT, NON_NEGATIVE, POSITIVE, THREADS, WHOLE, Number
from .presets import (
    DEFAULT_PRESET,
    PRESET_FIELDS,
    PRESETS,
    SCENE_OPTIONS,
    SCENE_TOLERANCE,
    preset_options,
)

__all__ = [
    "DEFAULT_PRESET",
    "FRAME_FORMATS",
    "FREE_SURFACES",
    "KERNELS",
    "PRESETS",
    "PRESET_FIELDS",
    "SCENE_OPTIONS",
    "SCENE_TOLERANCE",
    "SOLVE_PRECISIONS",
    "ElasticOptions",
    "FluidOptions",
    "RunOptions",
    "add_arguments",
    "from_namespace",
    "from_params",
    "parse_formats",
    "preset_options",
    "to_params",
]

_FLUID = _core.fluid_defaults()
"""The core's defaults of the :class:`FluidOptions` fields (``Config::new``)."""
_ELASTIC = _core.elastic_defaults()
"""The core's defaults of the :class:`ElasticOptions` fields (``SolverOptions::default``)."""

FREE_SURFACES = ("reference", "unilateral", "reference-unilateral")
KERNELS = ("wendland_c2", "wendland_c4", "quintic")
SOLVE_PRECISIONS = ("double", "single", "single-factor")
"""Values of ``solve_precision``: the precision of the Cholesky solves, and of the
factorisation too for ``single-factor``."""
PROJECTIONS = ("deferred", "every-step")
"""Values of ``projection``: the momentum projection only where a step call ends (the SHAKE
form), or at every step."""
INTEGRATORS = ("rattle", "yoshida4")
"""Values of ``integrator``: RATTLE and its fourth-order Yoshida composition."""
FRAME_FORMATS = ("vtk", "hdf5")


def _opt(
    default: Any,
    help: str,
    *,
    choices: tuple[Any, ...] | None = None,
    check: Number | None = None,
    **extra: Any,
) -> Any:
    """A dataclass field with its command-line help, and its choices or its valid range
    (:class:`~hpm_rs.flags.Number`, which every numeric field declares: the flag's type,
    and the check of the field however it is given)."""
    return field(
        default=default, metadata={"help": help, "choices": choices, "check": check, **extra}
    )


@dataclass(frozen=True)
class FluidOptions:
    """The fluid Lagrangian and its constraint solver (every fluid scene's shared flags)."""

    free_surface: str = _opt(
        _FLUID["free_surface"], "free-surface treatment", choices=FREE_SURFACES
    )
    kernel: str = _opt(_FLUID["kernel"], "smoothing kernel", choices=KERNELS)
    support: float = _opt(_FLUID["support"], "kernel support radius in spacings", check=POSITIVE)
    rest_density: float | None = _opt(
        _FLUID["rest_density"],
        "rest density of the unilateral surface, kg/m³ (default: the largest initial fluid "
        "density)",
        check=POSITIVE,
    )
    core_radius: float = _opt(
        _FLUID["core_radius"],
        "radius of the short-range repulsion against particle pairing, in spacings (0: off)",
        check=NON_NEGATIVE,
    )
    core_pressure: float = _opt(
        _FLUID["core_pressure"],
        "pressure scale of the short-range repulsion, Pa (0: off)",
        check=NON_NEGATIVE,
    )
    core_shape: str = _opt(
        _FLUID["core_shape"],
        "profile of the short-range repulsion: (1 − r/r_c)⁴, a cone at r = 0, or "
        "(1 − r²/r_c²)⁴, smooth there",
        choices=("cusp", "smooth"),
    )
    linear_solver: str = _opt(
        _FLUID["linear_solver"], "linear solver", choices=("cholesky", "cg"), aliases=("--solver",)
    )
    ordering: str = _opt(
        _FLUID["ordering"],
        "fill-reducing ordering of the Cholesky factor",
        choices=("nested-dissection", "amd"),
    )
    integrator: str = _opt(
        _FLUID["integrator"],
        "RATTLE (2nd order) or its Yoshida triple-jump composition (4th order)",
        choices=INTEGRATORS,
    )
    tolerance: float = _opt(_FLUID["tolerance"], "Newton tolerance on max|g|/V", check=POSITIVE)
    max_newton: int = _opt(
        _FLUID["max_newton"],
        "Newton iterations a stage may take before the step fails",
        check=COUNT,
    )
    symbolic_reuse: int = _opt(
        _FLUID["symbolic_reuse"],
        "neighbour-list rebuilds across which the Cholesky pattern and symbolic analysis are "
        "kept (0: analysed anew at every rebuild)",
        check=WHOLE,
    )
    solve_precision: str = _opt(
        _FLUID["solve_precision"],
        "precision of the Cholesky solver: 'double', 'single' (triangular solves in single "
        "precision on a double factor) or 'single-factor' (the factorisation too, redone in "
        "double where a pivot fails); residuals and tolerances stay double",
        choices=SOLVE_PRECISIONS,
    )
    refactor_newton: int = _opt(
        _FLUID["refactor_newton"],
        "keep the Cholesky factor until a step needs more Newton iterations than this "
        "(0: refactorise after every step)",
        check=WHOLE,
    )
    projection: str = _opt(
        _FLUID["projection"],
        "momentum projection: 'deferred' projects only where the run samples, checkpoints or "
        "ends (the SHAKE form: RATTLE's positions with fewer solves), 'every-step' at every "
        "step (per-step energies)",
        choices=PROJECTIONS,
    )
    skin: float = _opt(
        _FLUID["skin"],
        "Verlet skin of the neighbour lists, in support radii; a step may move a particle "
        "at most half of it",
        check=POSITIVE,
    )

    def __post_init__(self) -> None:
        _check(self)


@dataclass(frozen=True)
class ElasticOptions:
    """The integrator and the Newton iteration of an elastic simulation (the ``options``
    of :class:`hpm_rs.ElasticSimulation`; the Newton tolerance applies to ``max|J − 1|``
    of the incompressible material)."""

    integrator: str = _opt(
        _ELASTIC["integrator"],
        "RATTLE (Störmer–Verlet for compressible materials) or its Yoshida composition",
        choices=INTEGRATORS,
    )
    tolerance: float = _opt(_ELASTIC["tolerance"], "Newton tolerance on max|J − 1|", check=POSITIVE)
    max_newton: int = _opt(
        _ELASTIC["max_newton"],
        "Newton iterations a stage may take before the step fails",
        check=COUNT,
    )
    exact_newton_after: int = _opt(
        _ELASTIC["exact_newton_after"],
        "Newton iterations after which the exact (nonsymmetric) Jacobian is used",
        check=WHOLE,
    )
    anderson: int = _opt(
        _ELASTIC["anderson"],
        "Anderson-acceleration window of the Newton iteration (0: plain quasi-Newton)",
        check=WHOLE,
    )
    projection: str = _opt(
        _ELASTIC["projection"],
        "momentum projection: 'deferred' only where a step call ends, or 'every-step'",
        choices=PROJECTIONS,
    )

    def __post_init__(self) -> None:
        _check(self)


@dataclass(frozen=True)
class RunOptions:
    """The run loop's options (``hpm-rs run``, resume, sweeps, scene files' ``[run]``)."""

    dt: float | None = _opt(None, "time step, s", check=POSITIVE)
    t_end: float = _opt(1.0, "simulated time, s (0: the initial state only)", check=NON_NEGATIVE)
    output_every_s: float = _opt(
        0.01,
        "sampling interval of the time series in simulated seconds",
        flag="--output-every-s",
        check=POSITIVE,
    )
    threads: int = _opt(0, "worker threads, 0 = all", check=THREADS)
    checkpoint_every: int = _opt(
        0,
        "also write checkpoint.npz every N steps (0: only when the run ends)",
        metavar="N",
        check=WHOLE,
    )
    frames_every: float = _opt(
        0.0,
        "write particle frames (VTK .vtu + frames.pvd, HDF5 run.h5) every S simulated seconds; "
        "0: none",
        flag="--output-every",
        metavar="S",
        check=NON_NEGATIVE,
    )
    max_memory: float | None = _opt(
        None,
        "refuse a run whose estimated memory exceeds this many GiB (default: the memory available)",
        metavar="GIB",
        check=POSITIVE,
    )
    frame_formats: tuple[str, ...] = _opt(
        FRAME_FORMATS,
        "frame formats, comma-separated: vtk, hdf5",
        flag="--format",
        metavar="LIST",
        type=lambda text: parse_formats(text),
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "frame_formats", tuple(parse_formats(self.frame_formats)))
        _check(self, by_flag=True)


def parse_formats(text: str | tuple[str, ...] | list[str]) -> list[str]:
    """``"vtk,hdf5"`` (or a list) → the list of formats; raises ``ValueError`` on an
    unknown one. ``"none"`` or an empty string gives ``[]``."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out: list[str] = []
    for raw in items:
        name = str(raw).strip().lower()
        if name in ("", "none"):
            continue
        if name not in FRAME_FORMATS:
            raise ValueError(
                f"unknown frame format {raw!r} (choose from {', '.join(FRAME_FORMATS)})"
            )
        if name not in out:
            out.append(name)
    return out


T = TypeVar("T", FluidOptions, ElasticOptions, RunOptions)


def _check(options: Any, *, by_flag: bool = False) -> None:
    """Types, choices and ranges of every field (a scene file or a checkpoint may hold
    anything); an error names the field, or its flag (``by_flag``)."""
    for f in fields(options):
        value = getattr(options, f.name)
        default = f.default
        name = flag(f) if by_flag else f.name
        if value is None and default is None:
            continue
        if isinstance(default, bool) or isinstance(value, bool):
            ok = isinstance(value, bool) and isinstance(default, bool)
        elif isinstance(default, int):
            ok = isinstance(value, int)
        elif isinstance(default, float) or default is None:
            ok = isinstance(value, (int, float))
        elif isinstance(default, str):
            ok = isinstance(value, str)
        else:
            ok = True
        if not ok:
            raise ValueError(f"{name} must be {_kind(default)}, got {value!r}")
        choices = f.metadata.get("choices")
        if choices is not None and value not in choices:
            raise ValueError(
                f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}"
            )
        check: Number | None = f.metadata.get("check")
        if check is not None:
            object.__setattr__(options, f.name, check.check(name, value))
        elif isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")


def _kind(default: Any) -> str:
    if isinstance(default, int) and not isinstance(default, bool):
        return "a whole number"
    if isinstance(default, (float, type(None))):
        return "a number"
    return "a string"


def flag(f: dataclasses.Field[Any]) -> str:
    """The command-line flag of a field."""
    return str(f.metadata.get("flag") or "--" + f.name.replace("_", "-"))


def add_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type[FluidOptions | RunOptions],
    overrides: Mapping[str, Any] | None = None,
    *,
    leave: tuple[str, ...] = (),
) -> None:
    """Adds a flag for every field of ``cls`` with its default (``overrides`` replace the
    class's defaults). Flags named in ``leave`` default to ``None``: the scene fills them
    (the standing wave's ``--preset``)."""
    over = dict(overrides or {})
    for f in fields(cls):
        default = over.get(f.name, f.default)
        shown = (
            ",".join(default)
            if isinstance(default, tuple)
            else f"{default:g}"
            if isinstance(default, float)
            else str(default)
        )
        kind = f.metadata.get("check") or f.metadata.get("type") or type(f.default)
        kw: dict[str, Any] = {
            "dest": f.name,
            "default": None if f.name in leave else default,
            "help": f"{f.metadata['help']} ({'from --preset' if f.name in leave else shown})",
        }
        if f.metadata.get("choices") is not None:
            kw["choices"] = f.metadata["choices"]
        else:
            kw["type"] = kind
        if f.metadata.get("metavar"):
            kw["metavar"] = f.metadata["metavar"]
        parser.add_argument(flag(f), *f.metadata.get("aliases", ()), **kw)


def from_namespace(cls: type[T], args: argparse.Namespace, **fill: Any) -> T:
    """The options of ``cls`` from parsed flags; ``fill`` gives the values of flags left to
    the scene (``None`` in ``args``)."""
    values = {}
    for f in fields(cls):
        value = getattr(args, f.name, None)
        values[f.name] = fill.get(f.name, f.default) if value is None else value
    return cls(**values)


def from_params(
    cls: type[T], params: Mapping[str, Any], overrides: Mapping[str, Any] | None = None
) -> T:
    """The options of ``cls`` held in a parameter dict (missing keys take the defaults,
    ``overrides`` first)."""
    defaults = {f.name: f.default for f in fields(cls)}
    defaults.update(overrides or {})
    values = {name: params.get(name, default) for name, default in defaults.items()}
    if cls is RunOptions and values.get("frame_formats") is None:
        values["frame_formats"] = FRAME_FORMATS
    return cls(**values)


def to_params(options: FluidOptions | ElasticOptions | RunOptions) -> dict[str, Any]:
    """The options as a JSON-able dict (tuples as lists)."""
    return {
        k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(options).items()
    }
