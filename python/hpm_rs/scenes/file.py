"""A custom scene from a TOML scene file: fluid blocks, particle files, wall boxes, planar
walls and elastic bodies (``docs/scene-files.md``). The file's schema is
:mod:`.file_schema` (:func:`~.file_schema.custom_parameters` checks its tables into the
parameters of :class:`FileScene`, which builds the simulation from them, so a checkpointed
run resumes without the file); a fluid scene is built by :mod:`.file_fluid`, one of elastic
bodies by :mod:`.file_solid`.
"""

from __future__ import annotations

import copy
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..io.npz import member_shapes
from .base import cells
from .file_fluid import custom_particles, fluid_columns, fluid_sample, fluid_simulation
from .file_schema import (
    CUSTOM_TABLES,
    DEFAULT_DT,
    FILE_DEFAULTS,
    FILE_PRESET,
    as_tables,
    custom_parameters,
)
from .file_solid import elastic_columns, elastic_simulation
from .fluid import FluidSceneSpec

__all__ = [
    "CUSTOM_TABLES",
    "FileScene",
    "as_tables",
    "custom_parameters",
    "custom_particles",
    "elastic_simulation",
]

INPUTS = "inputs"
"""The run folder's copy of a scene file's particle files."""


def _rows_in(path: Path, dim: int) -> float:
    """The particles in a particle file, from its header (``.npz``) or its lines (``.csv``)."""
    try:
        if path.suffix == ".npz":
            shape = member_shapes(path).get("positions", ((0,), None))[0]
            return float(shape[0]) if shape else 0.0
        with path.open("rb") as fh:
            return float(sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 20), b"")))
    except (OSError, ValueError):
        return 0.0  # the build names the problem


class FileScene(FluidSceneSpec):
    """A custom scene read from a file (``hpm-rs run scene.toml``). Its parameters are the
    checked contents of the file, so a checkpointed run resumes without the file."""

    name = "file"
    description = "a custom scene from a TOML scene file"
    default_dt = DEFAULT_DT
    default_preset = FILE_PRESET
    default_t_end = 1.0
    default_output_every = 0.01
    default_frames_every = 0.0
    fluid_defaults = FILE_DEFAULTS

    def count_particles(self, params: dict[str, Any]) -> int | None:
        dim, spacing = int(params["dim"]), params["spacing"]

        def volume(lo: list[float], hi: list[float], grow: float = 0.0) -> float:
            n = 1.0
            for a, b in zip(lo, hi):
                n *= cells(b - a + 2 * grow, spacing)
            return n

        n = sum(volume(b["lo"], b["hi"]) for b in params["fluid_blocks"])
        for w in params["wall_boxes"]:
            layer = int(w["layers"]) * float(spacing)
            n += volume(w["lo"], w["hi"], layer) - volume(w["lo"], w["hi"])
        files = [f["file"] for f in params["particle_files"]]
        for b in params.get("elastic_bodies") or []:
            if "file" in b:
                files.append(b["file"])
            else:
                n += volume(b["lo"], b["hi"])
        for f in files:
            n += _rows_in(Path(f), dim)
        return int(min(n, 2.0**62)) + 1

    def prepare(self, params: dict[str, Any], out: Path) -> dict[str, Any]:
        # The particle files are copied into the run folder and named relative to it.
        inputs = Path(out) / INPUTS
        p = copy.deepcopy(params)
        entries = [*p["particle_files"], *[b for b in p.get("elastic_bodies") or [] if "file" in b]]
        for k, entry in enumerate(entries):
            source = Path(entry["file"])
            target = inputs / f"{k:02d}-{source.name}"
            inputs.mkdir(exist_ok=True)
            shutil.copyfile(source, target)
            entry["file"] = target.relative_to(out).as_posix()
        return p

    def stored(self, params: dict[str, Any], out: Path) -> dict[str, Any]:
        root = Path(out).resolve()
        entries = [
            *params["particle_files"],
            *[b for b in params.get("elastic_bodies") or [] if "file" in b],
        ]
        for entry in entries:
            name = Path(str(entry["file"]))
            if name.is_absolute() or not (root / name).resolve().is_relative_to(root):
                raise ValueError(
                    f"the checkpoint names the particle file {name}, outside its run folder "
                    f"{out}: refused (a run's inputs are kept in {INPUTS}/)"
                )
        return params

    def build_in(
        self,
        params: dict[str, Any],
        out: Path,
        progress: Callable[[int, int], None] | None = None,
    ) -> Any:
        p = copy.deepcopy(params)
        entries = [*p["particle_files"], *[b for b in p.get("elastic_bodies") or [] if "file" in b]]
        for entry in entries:
            entry["file"] = str(Path(out) / entry["file"])
        return self.build(p)

    def build(self, params: dict[str, Any]) -> Any:
        if params.get("elastic_bodies"):
            return elastic_simulation(params)
        return fluid_simulation(params, self.fluid(params))

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        axes = "xyz"[: int(sim.dim)]
        if params.get("elastic_bodies"):
            return elastic_columns(axes)
        return fluid_columns(axes)

    def sample(self, sim: Any, params: dict[str, Any], ctx: Any) -> dict[str, float]:
        row = super().sample(sim, params, ctx)
        if params.get("elastic_bodies"):
            return row
        return fluid_sample(sim, row)

    def snapshot(self, sim: Any, params: dict[str, Any], t_nominal: float) -> dict[str, Any]:
        if params.get("elastic_bodies"):
            return super(FluidSceneSpec, self).snapshot(sim, params, t_nominal)
        return super().snapshot(sim, params, t_nominal)
