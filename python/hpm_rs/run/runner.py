"""The run loop behind ``hpm-rs run``, ``resume``, scene files and sweeps — the one place
a simulation is stepped to its end time and its folder written.

:func:`run` does the same for every scene (:class:`hpm_rs.scenes.SceneSpec`):

* steps the simulation in chunks between sampling events (the GIL is released while
  stepping; Ctrl-C and SIGTERM stop between steps);
* writes ``timeseries.csv`` as it goes (one row per sample) and ``summary.json`` at the end;
* writes ``checkpoint.npz`` every ``checkpoint_every`` steps and always when the run ends
  (finished, interrupted, failed: the folder holds the last good state), atomically;
* writes particle frames (VTK ``.vtu`` + ``.pvd`` and/or one HDF5 file,
  :mod:`hpm_rs.io.frames`) every ``frames_every`` simulated seconds when that is positive.

:func:`resume` continues from that checkpoint; the continuation is bitwise identical to the
uninterrupted run. :func:`run_scene` is the same loop for a script or a notebook.

Exit codes: 0 success, 1 interrupted (Ctrl-C or SIGTERM), 2 invalid input or a failed step.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core, options, scenes
from ..io.checkpoint import CHECKPOINT, load_checkpoint, write_checkpoint
from ..io.frames import FrameWriter
from ..io.timeseries import csv_value, read_rows
from ..scenes import SceneSpec
from ..util import atomic_write, describe, error, jsonable, log
from .progress import Progress, SetupProgress

__all__ = ["RunFailed", "Terminated", "resume", "run", "run_scene"]


class Terminated(Exception):
    """Raised from the SIGTERM handler between steps."""


class RunFailed(RuntimeError):
    """:func:`run_scene`: the run ended with a non-zero exit code; ``summary`` is what
    its ``summary.json`` holds."""

    def __init__(self, code: int, summary: dict[str, Any]) -> None:
        super().__init__(f"the run failed (exit {code}): {summary.get('error')}")
        self.code = code
        self.summary = summary


def _history_of(sim: Any) -> dict[str, NDArray[np.float64]]:
    try:
        return {k: np.asarray(v, dtype=np.float64) for k, v in sim.diagnostics().items()}
    except (AttributeError, TypeError, ValueError):
        return {}


def _merge_history(
    before: dict[str, NDArray[np.float64]], now: dict[str, NDArray[np.float64]]
) -> dict[str, NDArray[np.float64]]:
    if not before:
        return now
    keys = set(before) & set(now)
    return {k: np.concatenate([before[k], now[k]]) for k in sorted(keys)}


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` (the core checks signals between steps)."""

    def handler(signum: int, frame: Any) -> None:
        raise Terminated(f"terminated by signal {signum}")

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(
    spec: SceneSpec,
    params: dict[str, Any],
    out: Path,
    *,
    quiet: bool = False,
    checkpoint_every: int = 0,
    resume_from: dict[str, Any] | None = None,
    sim: Any = None,
) -> int:
    """Runs ``spec`` with ``params`` (which hold ``dt``, ``t_end``, ``output_every_s`` and
    the scene's own entries) into ``out``; returns the exit code. ``resume_from`` is a
    loaded checkpoint to continue from; ``sim`` an already built simulation."""
    summary: dict[str, Any] = {
        "scene": spec.name,
        "parameters": params,
        "version": _core.__version__,
    }
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe_file = out / ".write-test"
        probe_file.write_text("")
        probe_file.unlink()
    except OSError as exc:
        error(f"cannot write to the output folder {out}: {describe(exc)}")
        return 2
    try:
        options.from_params(options.RunOptions, {**params, "checkpoint_every": checkpoint_every})
    except ValueError as exc:
        return _setup_failed(out, summary, str(exc))

    setup_start = time.perf_counter()
    try:
        if sim is None:
            setup = SetupProgress("relaxing", quiet)
            try:
                sim = spec.build_in(params, out, setup.update)
            finally:
                setup.close()
        ctx = spec.start(sim, params)
        prior_history: dict[str, NDArray[np.float64]] = {}
        snapshots: list[dict[str, Any]] = []
        if resume_from is not None:
            sim.load_state(resume_from["state"])
            prior_history = resume_from["history"]
            snapshots = list(resume_from["snapshots"])
    except KeyboardInterrupt:
        return _setup_failed(out, summary, "interrupted while setting up", code=1)
    except (ValueError, TypeError, _core.SimulationError) as exc:
        return _setup_failed(out, summary, describe(exc))
    # Building the scene (for a relaxed lattice, the relaxation run); not in wall_time_s.
    summary["setup_time_s"] = time.perf_counter() - setup_start

    return _loop(
        spec,
        params,
        out,
        sim,
        ctx,
        summary,
        prior_history,
        snapshots,
        quiet=quiet,
        checkpoint_every=checkpoint_every,
        resumed=resume_from is not None,
    )


def _setup_failed(out: Path, summary: dict[str, Any], message: str, code: int = 2) -> int:
    summary["error"] = message
    _write_summary(out, summary)
    error(message)
    return code


def _write_summary(out: Path, summary: dict[str, Any]) -> None:
    text = json.dumps(jsonable(summary), indent=2, allow_nan=False)
    atomic_write(out / "summary.json", lambda fh: fh.write(text.encode() + b"\n"))


def _loop(
    spec: SceneSpec,
    params: dict[str, Any],
    out: Path,
    sim: Any,
    ctx: Any,
    summary: dict[str, Any],
    prior_history: dict[str, NDArray[np.float64]],
    snapshots: list[dict[str, Any]],
    *,
    quiet: bool,
    checkpoint_every: int,
    resumed: bool,
) -> int:
    dt = float(sim.dt)
    start_step = int(sim.step_count)
    n_total = max(round(float(params["t_end"]) / dt), start_step)
    every = max(1, round(float(params["output_every_s"]) / dt))
    sample_steps = set(range(every, n_total + 1, every)) | {n_total}
    snapshot_steps = {
        round(ts / dt): ts for ts in spec.snapshot_times(params) if round(ts / dt) <= n_total
    }
    checkpoint_steps = (
        set(range(checkpoint_every, n_total + 1, checkpoint_every)) if checkpoint_every else set()
    )
    events = sorted(
        s for s in (sample_steps | set(snapshot_steps) | checkpoint_steps) if s > start_step
    )
    taken = {round(float(s["t_nominal"]) / dt) for s in snapshots if "t_nominal" in s}

    frames_every = float(params.get("frames_every") or 0.0)
    frame_steps: set[int] = set()
    frames: Any = None
    if frames_every > 0.0:
        fe = max(1, round(frames_every / dt))
        frame_steps = set(range(0, n_total + 1, fe))
        try:
            frames = FrameWriter(
                out,
                params.get("frame_formats", ["vtk", "hdf5"]),
                start_step=start_step if resumed else 0,
                meta={
                    "scene": spec.name,
                    "version": _core.__version__,
                    "parameters": json.dumps(jsonable(params), allow_nan=False),
                },
            )
        except (ImportError, OSError, ValueError) as exc:
            return _setup_failed(out, summary, f"cannot start the frame output: {describe(exc)}")
        log.info("frames every %g s (%s) into %s", fe * dt, ", ".join(frames.formats), out)
    events = sorted(set(events) | {s for s in frame_steps if s > start_step})

    columns = spec.columns(sim, params)
    ts_path = out / "timeseries.csv"
    rows = read_rows(ts_path, start_step) if resumed else []
    code = 0
    ck_path = out / CHECKPOINT
    progress = Progress(float(params["t_end"]), n_total, start_step, quiet)

    def history() -> dict[str, NDArray[np.float64]]:
        return _merge_history(prior_history, _history_of(sim))

    def checkpoint() -> None:
        write_checkpoint(ck_path, spec.name, params, sim, history(), snapshots)

    wall = 0.0
    with ts_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: csv_value(row.get(k, math.nan)) for k in columns})

        def sample() -> None:
            row = spec.sample(sim, params, ctx)
            rows.append(row)
            writer.writerow({k: csv_value(row.get(k, math.nan)) for k in columns})
            fh.flush()

        start = time.perf_counter()
        try:
            with _sigterm_raises():
                if not resumed:
                    sample()
                    if 0 in snapshot_steps and 0 not in taken:
                        snapshots.append(spec.snapshot(sim, params, snapshot_steps[0]))
                        taken.add(0)
                    if frames is not None and 0 in frame_steps:
                        frames.write(sim)
                for target in events:
                    n = target - int(sim.step_count)
                    if n > 0:
                        sim.step(n)
                    if target in sample_steps:
                        sample()
                    if target in snapshot_steps and target not in taken:
                        snapshots.append(spec.snapshot(sim, params, snapshot_steps[target]))
                        taken.add(target)
                    if frames is not None and target in frame_steps:
                        frames.write(sim)
                    if target in checkpoint_steps:
                        checkpoint()
                    progress.update(float(sim.time), int(sim.step_count))
                progress.update(float(sim.time), int(sim.step_count))
        except (KeyboardInterrupt, Terminated) as exc:
            code = 1
            summary["error"] = (
                "interrupted by the user (KeyboardInterrupt)"
                if isinstance(exc, KeyboardInterrupt)
                else f"stopped: {exc}"
            )
        except (ValueError, OSError, _core.SimulationError) as exc:
            code = 2
            summary["error"] = describe(exc)
        finally:
            wall = time.perf_counter() - start
            progress.close()
    # The folder always ends with the last good state; the interrupt handler stays off
    # while it is written so that it cannot be cut in half.
    with _sigterm_ignored():
        try:
            checkpoint()
        except OSError as exc:
            error(f"could not write the checkpoint: {describe(exc)}")
            code = code or 2

    hist = history()
    steps = int(sim.step_count)
    summary.update(
        {
            "steps": steps,
            "t_reached": float(sim.time),
            "resumed_from_step": start_step if resumed else None,
            "wall_time_s": wall,
            "steps_per_second": (steps - start_step) / wall if wall > 0 else None,
            "timers": dict(sim.timers()),
            "info": dict(sim.info()),
            "particles": int(sim.n_particles),
            "snapshot_times": [s["t"] for s in snapshots],
        }
    )
    try:
        summary.update(spec.summarize(sim, params, ctx, rows, hist))
    except (ValueError, ArithmeticError) as exc:
        summary["summary_error"] = describe(exc)
    summary.setdefault("error", None)
    summary["outputs"] = ["timeseries.csv", "summary.json", CHECKPOINT]
    try:
        summary["outputs"] += spec.plots(out, params, rows, snapshots, summary)
    except (ValueError, RuntimeError, OSError) as exc:
        error(f"could not draw the plots: {describe(exc)}")
    if frames is not None:
        try:
            summary["outputs"] += frames.finish(
                history=hist, rows=rows, summary=summary, complete=code == 0
            )
        except (OSError, ValueError) as exc:
            error(f"could not finish the frame output: {describe(exc)}")
            code = code or 2
    _write_summary(out, summary)

    if code == 1:
        error(f"{summary['error']}; the last good state was written to {ck_path}")
    elif code == 2:
        error(str(summary["error"]))
    elif not quiet:
        print(f"hpm-rs: wrote {out}", file=sys.stderr)
    return code


@contextlib.contextmanager
def _sigterm_ignored() -> Iterator[None]:
    try:
        previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    except ValueError:
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def resume(
    out: Path,
    *,
    t_end: float | None = None,
    threads: int | None = None,
    quiet: bool = False,
    checkpoint_every: int | None = None,
) -> int:
    """Continues the run in folder ``out`` from its ``checkpoint.npz``."""
    path = Path(out) / CHECKPOINT
    if not path.is_file():
        error(f"no checkpoint in {out} ({CHECKPOINT} not found)")
        return 2
    try:
        loaded = load_checkpoint(path)
    except ValueError as exc:
        error(str(exc))
        return 2
    meta = loaded["meta"]
    name = meta.get("scene")
    spec = scenes.get(str(name))
    if spec is None:
        error(f"the checkpoint's scene {name!r} is not a known scene")
        return 2
    params = dict(meta["parameters"])
    if t_end is not None:
        params["t_end"] = t_end
    if threads is not None:
        params["threads"] = threads
    every = params.get("checkpoint_every", 0) if checkpoint_every is None else checkpoint_every
    params["checkpoint_every"] = every
    return run(
        spec,
        params,
        Path(out),
        quiet=quiet,
        checkpoint_every=int(every or 0),
        resume_from=loaded,
    )


def run_scene(
    name: str, out: str | Path, *, quiet: bool = True, **parameters: Any
) -> dict[str, Any]:
    """Runs the built-in scene ``name`` into folder ``out`` exactly as ``hpm-rs run`` does
    (the same loop and outputs) and returns its ``summary.json``. ``parameters`` replace
    the scene's defaults (its flags' names with ``_``, e.g. ``dx=0.01``, ``t_end=0.1``,
    ``output_every_s=1e-3``); ``dt`` is scaled with them when not given. Raises
    ``ValueError`` for an unknown scene or parameter and :class:`RunFailed` when the run
    does not finish."""
    spec = scenes.SCENES.get(name)
    if spec is None:
        raise ValueError(f"unknown scene {name!r}; expected one of {', '.join(scenes.SCENES)}")
    params = spec.defaults()
    unknown = sorted(set(parameters) - set(params))
    if unknown:
        raise ValueError(f"unknown parameter(s) of {name}: {', '.join(unknown)}")
    if "dt" not in parameters:
        params.pop("dt")
    params.update(parameters)
    if params.get("dt") is None:
        params["dt"] = spec.step_for(params)
    folder = Path(out)
    params["out"] = str(folder)
    code = run(spec, params, folder, quiet=quiet, checkpoint_every=params["checkpoint_every"])
    summary: dict[str, Any] = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    if code != 0:
        raise RunFailed(code, summary)
    return summary
