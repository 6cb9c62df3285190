"""The stepping loop of one run and its ending: samples, snapshots, frames and checkpoints
as the schedule says; Ctrl-C, SIGTERM, a failed step, a full disk and any other error stop
it between steps, and the folder then gets the last good state and the summary first."""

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
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from .. import _core
from ..io.checkpoint import CHECKPOINT, write_checkpoint
from ..io.frames import FrameWriter
from ..io.space import is_disk_full
from ..io.timeseries import TIMESERIES, csv_value, read_rows
from ..scenes import SceneSpec
from ..util import atomic_write, describe, error, jsonable, log
from .progress import Progress
from .schedule import Event, Schedule

__all__ = ["Terminated", "step_through", "write_summary"]


class Terminated(Exception):
    """Raised from the SIGTERM handler between steps."""


def write_summary(out: Path, summary: dict[str, Any]) -> None:
    text = json.dumps(jsonable(summary), indent=2, allow_nan=False)
    atomic_write(out / "summary.json", lambda fh: fh.write(text.encode() + b"\n"))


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
def _sigterm(handler: Any) -> Iterator[None]:
    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated(f"terminated by signal {signum}")


class _Series:
    """``timeseries.csv``, written row by row; a write that fails leaves it closed."""

    def __init__(self, path: Path, columns: list[str], rows: list[dict[str, float]]) -> None:
        self.columns = columns
        self.fh: IO[str] | None = path.open("w", newline="", encoding="utf-8")
        self.writer = csv.DictWriter(self.fh, fieldnames=columns, extrasaction="ignore")
        self.writer.writeheader()
        for row in rows:
            self.write(row, flush=False)
        self.fh.flush()

    def write(self, row: dict[str, float], flush: bool = True) -> None:
        if self.fh is None:
            return
        self.writer.writerow({k: csv_value(row.get(k, math.nan)) for k in self.columns})
        if flush:
            self.fh.flush()

    def close(self) -> None:
        fh, self.fh = self.fh, None
        if fh is not None:
            with contextlib.suppress(OSError):  # a full disk: what was flushed stays
                fh.close()


def step_through(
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
    """Steps ``sim`` to the end time and ends the run; returns the exit code."""
    dt = float(sim.dt)
    start_step = int(sim.step_count)
    n_total = max(round(float(params["t_end"]) / dt), start_step)
    frames_every = float(params.get("frames_every") or 0.0)
    schedule = Schedule(
        n_total,
        sample_every=max(1, round(float(params["output_every_s"]) / dt)),
        frame_every=max(1, round(frames_every / dt)) if frames_every > 0.0 else 0,
        checkpoint_every=checkpoint_every,
        snapshots={
            round(ts / dt): ts for ts in spec.snapshot_times(params) if round(ts / dt) <= n_total
        },
    )
    taken = {round(float(s["t_nominal"]) / dt) for s in snapshots if "t_nominal" in s}
    ck_path = out / CHECKPOINT
    frames: FrameWriter | None = None
    if schedule.frame_every:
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
            summary["error"] = f"cannot start the frame output: {describe(exc)}"
            write_summary(out, summary)
            error(summary["error"])
            return 2
        log.info("frames every %g s (%s) into %s", frames_every, ", ".join(frames.formats), out)

    def history() -> dict[str, NDArray[np.float64]]:
        return _merge_history(prior_history, _history_of(sim))

    def checkpoint() -> None:
        write_checkpoint(ck_path, spec.name, params, sim, history(), snapshots)

    rows = read_rows(out / TIMESERIES, start_step) if resumed else []
    code, disk_full = 0, False
    progress = Progress(float(params["t_end"]), n_total, start_step, quiet)
    series: _Series | None = None

    def handle(event: Event) -> None:
        if event.sample and series is not None:
            row = spec.sample(sim, params, ctx)
            rows.append(row)
            series.write(row)
        if event.snapshot is not None and event.step not in taken:
            snapshots.append(spec.snapshot(sim, params, event.snapshot))
            taken.add(event.step)
        if event.frame and frames is not None:
            frames.write(sim)
        if event.checkpoint:
            checkpoint()

    start = time.perf_counter()
    try:
        with _sigterm(_raise_terminated):
            series = _Series(out / TIMESERIES, spec.columns(sim, params), rows)
            if not resumed:
                handle(schedule.at(0))
            for event in schedule.after(start_step):
                n = event.step - int(sim.step_count)
                if n > 0:
                    sim.step(n)
                handle(event)
                progress.update(float(sim.time), int(sim.step_count))
    except (KeyboardInterrupt, Terminated) as exc:
        code = 1
        summary["error"] = (
            "interrupted by the user (KeyboardInterrupt)"
            if isinstance(exc, KeyboardInterrupt)
            else f"stopped: {exc}"
        )
    except SystemExit:
        raise
    except BaseException as exc:  # noqa: BLE001 - every failure ends the run the same way
        # A failed step, a full disk, a MemoryError, a panic in the core (a pyo3
        # PanicException is a BaseException): the state is the last good one.
        code = 2
        disk_full = is_disk_full(exc)
        summary["error"] = f"the disk is full ({describe(exc)})" if disk_full else describe(exc)
    finally:
        wall = time.perf_counter() - start
        progress.close()
        if series is not None:
            series.close()
    return _finish(
        spec, params, out, sim, ctx, summary, rows, snapshots, frames, history, checkpoint,
        code=code, disk_full=disk_full, wall=wall, start_step=start_step, resumed=resumed,
        quiet=quiet,
    )  # fmt: skip


def _finish(
    spec: SceneSpec,
    params: dict[str, Any],
    out: Path,
    sim: Any,
    ctx: Any,
    summary: dict[str, Any],
    rows: list[dict[str, float]],
    snapshots: list[dict[str, Any]],
    frames: FrameWriter | None,
    history: Any,
    checkpoint: Any,
    *,
    code: int,
    disk_full: bool,
    wall: float,
    start_step: int,
    resumed: bool,
    quiet: bool,
) -> int:
    """The end of every run: the checkpoint and the summary first (small), then the plots
    and the frames' last writes, unless the disk is full."""
    kept: list[str] = []
    dropped: list[str] = []
    # The interrupt handler stays off while the last good state is written.
    with _sigterm(signal.SIG_IGN):
        for attempt in range(2):
            try:
                checkpoint()
                kept.append(CHECKPOINT)
                break
            except OSError as exc:
                if attempt == 0 and is_disk_full(exc) and frames is not None:
                    # Room for the last good state before the frames: drop the unfinished
                    # HDF5 file (its frames are in the VTK series, if any) and try again.
                    dropped += frames.abandon_hdf5()
                    disk_full = True
                    continue
                error(f"could not write the checkpoint: {describe(exc)}")
                code = code or 2
                disk_full = disk_full or is_disk_full(exc)
                break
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
    except Exception as exc:  # noqa: BLE001 - a summary that fails must not lose the run
        summary["summary_error"] = describe(exc)
    summary.setdefault("error", None)
    summary["outputs"] = [TIMESERIES, "summary.json", *kept]
    if disk_full:
        if frames is not None:
            dropped += frames.abandon_hdf5()
        summary["dropped"] = dropped
    try:
        write_summary(out, summary)
    except OSError as exc:
        error(f"could not write summary.json: {describe(exc)}")
        code = code or 2
    if disk_full:
        what = ", ".join(n for n in (*kept, TIMESERIES, "summary.json") if (out / n).exists())
        gone = f"; dropped {', '.join(dropped)}" if dropped else ""
        error(f"{summary['error']}: the run stopped at step {steps}; kept {what}{gone}")
        return 2
    try:
        summary["outputs"] += spec.plots(out, params, rows, snapshots, summary)
    except Exception as exc:  # noqa: BLE001 - plots are a convenience, never the run's end
        error(f"could not draw the plots: {describe(exc)}")
    if frames is not None:
        try:
            summary["outputs"] += frames.finish(
                history=hist, rows=rows, summary=summary, complete=code == 0
            )
        except (OSError, ValueError) as exc:
            error(f"could not finish the frame output: {describe(exc)}")
            code = code or 2
    with contextlib.suppress(OSError):
        write_summary(out, summary)
    if code == 1:
        error(f"{summary['error']}; the last good state was written to {out / CHECKPOINT}")
    elif code == 2:
        error(str(summary["error"]))
    elif not quiet:
        print(f"hpm-rs: wrote {out}", file=sys.stderr)
    return code
