"""What a scene is: :class:`SceneSpec`, the contract between a scene module and the run loop
(:mod:`hpm_rs.run.runner`), the command line and scene files.

A scene declares its own command-line flags and turns them into a JSON-able parameter dict,
builds a simulation from that dict, and says what to sample and how to summarise and plot a
run. The run options every scene shares (time step, end time, sampling, threads, checkpoints,
frames) are :class:`hpm_rs.options.RunOptions`; a scene only sets their defaults.
"""

from __future__ import annotations

import argparse
import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import flags, options
from ..util import describe, error

__all__ = ["SceneSpec", "cells", "draw", "series"]


def cells(extent: float, spacing: Any) -> float:
    """How many lattice cells of ``spacing`` fit in ``extent`` (``inf`` for a spacing that
    is not a positive number, so that a bad value cannot pass for a small run)."""
    try:
        d = float(spacing)
    except (TypeError, ValueError):
        return math.inf
    return max(0.0, float(extent)) / d if d > 0 and math.isfinite(d) else math.inf


class SceneSpec:
    """A built-in scene. Subclasses override what differs; the defaults fit any simulation
    with the fluid's verbs (``step``, ``time``, ``step_count``, ``dt``, ``diagnostics`` …)."""

    name: str = ""
    description: str = ""
    default_dt: float = 1e-3
    default_t_end: float = 1.0
    default_output_every: float = 0.01
    default_frames_every: float = 0.0
    """Default interval of the particle frames (``--output-every``), s; 0: no frames."""

    # ---- parameters ---------------------------------------------------------------------

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """The scene's own flags (the run options are added by :meth:`parser`)."""

    def parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        """The scene's own parameters from the parsed flags (JSON-able)."""
        return {}

    def run_defaults(self) -> dict[str, Any]:
        """The scene's defaults of :class:`~hpm_rs.options.RunOptions`."""
        return {
            "t_end": self.default_t_end,
            "output_every_s": self.default_output_every,
            "frames_every": self.default_frames_every,
            "frame_formats": options.FRAME_FORMATS,
        }

    def dt_help(self) -> str:
        scaled = type(self).step_for is not SceneSpec.step_for
        tail = "; scaled with the spacing when not given" if scaled else ""
        return f"{self.default_dt:.3g} s at the defaults{tail}"

    def parser(self, prog: str | None = None, *, run: bool = True) -> argparse.ArgumentParser:
        """The argument parser of ``hpm-rs run NAME``: the scene's flags, then (``run``) the
        run options with this scene's defaults."""
        parser = flags.Parser(prog=prog or f"hpm-rs run {self.name}", description=self.description)
        self.add_arguments(parser)
        if run:
            group = parser.add_argument_group("run options")
            options.add_arguments(group, options.RunOptions, self.run_defaults())
            for action in group._group_actions:
                if action.dest == "dt":
                    action.help = f"time step, s ({self.dt_help()})"
        return parser

    def run_parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        """The full parameter dict of a run from the flags of :meth:`parser`: the scene's
        own, then the run options, with ``dt`` resolved. Each numeric flag's value is
        checked as itself first (:func:`hpm_rs.flags.check_namespace`; ``ValueError``
        naming the flag), whether argparse read it or a script or a sweep set it, before
        anything (a preset, the step) is derived from it."""
        flags.check_namespace(self.parser(), args)
        params = self.parameters(args)
        for name in (f.name for f in fields(options.RunOptions)):
            value = getattr(args, name, None)
            params[name] = list(value) if isinstance(value, (tuple, list)) else value
        if params.get("dt") is None:
            params["dt"] = self.step_for(params)
        return params

    def defaults(self) -> dict[str, Any]:
        """The parameters of a run with every flag at its default."""
        return self.run_parameters(self.parser().parse_args([]))

    # ---- the run ------------------------------------------------------------------------

    def build(self, params: dict[str, Any]) -> Any:
        """A fresh simulation at ``t = 0`` from the full parameter dict."""
        raise NotImplementedError

    def build_in(
        self,
        params: dict[str, Any],
        out: Path,
        progress: Callable[[int, int], None] | None = None,
    ) -> Any:
        """:meth:`build` for a run in folder ``out``, where a scene may keep what is costly to
        make again (the standing wave's relaxed start), so that a resume need not redo it.
        A scene whose set-up takes steps of its own (a relaxation) reports them as
        ``progress(done, total)``."""
        return self.build(params)

    def prepare(self, params: dict[str, Any], out: Path) -> dict[str, Any]:
        """The parameters of a fresh run in folder ``out``, with what the run reads from
        outside (a scene file's particle files) copied into the folder, so that the folder
        alone resumes it."""
        return params

    def stored(self, params: dict[str, Any], out: Path) -> dict[str, Any]:
        """The parameters kept in the checkpoint of ``out``, for its resume: what they name
        must lie inside ``out`` (raises ``ValueError`` otherwise)."""
        return params

    def start(self, sim: Any, params: dict[str, Any]) -> Any:
        """Per-run context made from the initial state (e.g. a calibrated probe).

        Called on the freshly built simulation also when resuming, before the checkpoint is
        loaded, so it must depend on the initial state only."""
        return None

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        """Columns of ``timeseries.csv``."""
        return ["t", "step", "e_kinetic", "e_potential", "e_total"]

    def sample(self, sim: Any, params: dict[str, Any], ctx: Any) -> dict[str, float]:
        """One row of the time series for the current state."""
        d = dict(sim.last_diagnostics())
        row = {k: float(v) for k, v in d.items()}
        row["t"] = float(sim.time)
        row["step"] = float(sim.step_count)
        return row

    def count_particles(self, params: dict[str, Any]) -> int | None:
        """How many particles the run will have, from its parameters alone (before anything
        is built: :mod:`hpm_rs.run.budget` refuses what will not fit); ``None`` when the
        scene cannot say."""
        return None

    def step_for(self, params: dict[str, Any]) -> float:
        """The time step when none is given: ``default_dt`` unless the scene scales it with
        its parameters (the explicit solids: a CFL fraction of the spacing)."""
        return self.default_dt

    def energy_scale(self, sim: Any, params: dict[str, Any]) -> float:
        """The energy that energy errors are relative to (NaN: none defined)."""
        return math.nan

    def snapshot_times(self, params: dict[str, Any]) -> Sequence[float]:
        """Simulated times at which :meth:`snapshot` is taken."""
        return ()

    def snapshot(self, sim: Any, params: dict[str, Any], t_nominal: float) -> dict[str, Any]:
        """Arrays kept for the plots (saved in checkpoints, so a resumed run has them)."""
        return {
            "t": float(sim.time),
            "t_nominal": float(t_nominal),
            "positions": np.array(sim.positions, dtype=np.float64, copy=True),
        }

    def summarize(
        self,
        sim: Any,
        params: dict[str, Any],
        ctx: Any,
        rows: list[dict[str, float]],
        history: dict[str, NDArray[np.float64]],
    ) -> dict[str, Any]:
        """Scene-specific entries of ``summary.json`` (errors against theory, …)."""
        return {}

    def plots(
        self,
        out: Path,
        params: dict[str, Any],
        rows: list[dict[str, float]],
        snapshots: list[dict[str, Any]],
        summary: dict[str, Any],
    ) -> list[str]:
        """Writes the scene's PNGs into ``out``; returns the file names written."""
        return []


def series(rows: list[dict[str, float]], key: str) -> NDArray[np.float64]:
    """Column ``key`` of the sampled rows (NaN where a row lacks it)."""
    return np.array([r.get(key, math.nan) for r in rows], dtype=np.float64)


def draw(out: Path, figures: Sequence[tuple[str, Callable[[Path], bool]]]) -> list[str]:
    """Draws each ``(name, fn)`` into ``out / name`` (``fn`` returns whether it drew);
    a figure that fails is reported and skipped. Returns the names written."""
    written: list[str] = []
    for name, fn in figures:
        try:
            if fn(out / name):
                written.append(name)
        except (ValueError, RuntimeError, OSError) as exc:
            error(f"could not draw {name}: {describe(exc)}")
            # No half-written picture is left behind (a full disk leaves 0-byte PNGs).
            with contextlib.suppress(OSError):
                (out / name).unlink()
    return written
