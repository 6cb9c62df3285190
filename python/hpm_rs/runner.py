"""The scene registry and the generic run loop behind ``hpm-rs run``, ``resume`` and ``stress``.

A scene is a :class:`SceneSpec`: it declares its command-line flags, turns them into a
JSON-able parameter dict, builds a simulation from it, and says what to sample and how to
summarise and plot a run. :func:`run` does the rest for every scene alike:

* steps the simulation in chunks between sampling events (the GIL is released while
  stepping; Ctrl-C and SIGTERM stop between steps);
* writes ``timeseries.csv`` as it goes (one row per sample) and ``summary.json`` at the end;
* writes ``checkpoint.npz`` every ``checkpoint_every`` steps and always when the run ends
  (finished, interrupted, failed: the folder holds the last good state), atomically
  (write to a temporary file, then rename);
* writes particle frames (VTK ``.vtu`` + ``.pvd`` and/or one HDF5 file, see
  :mod:`hpm_rs.output`) every ``frames_every`` simulated seconds when that is positive;
* :func:`resume` continues from that checkpoint; the continuation is bitwise identical to
  the uninterrupted run (the core restores the neighbour lists and the lagged
  preconditioner exactly as they were built).

Exit codes: 0 success, 1 interrupted (Ctrl-C or SIGTERM), 2 invalid input or a failed step.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from . import _core

log = logging.getLogger("hpm_rs")
__all__ = [
    "CHECKPOINT",
    "SCENE_SPECS",
    "RunFailure",
    "SceneSpec",
    "Terminated",
    "jsonable",
    "load_checkpoint",
    "register",
    "resume",
    "run",
    "write_checkpoint",
]

CHECKPOINT = "checkpoint.npz"
"""File name of the checkpoint in a run folder."""

FORMAT_VERSION = 1


class Terminated(Exception):
    """Raised from the SIGTERM handler between steps."""


class RunFailure(Exception):
    """Set-up failed before any step (bad parameters); carries the exit code."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def describe(exc: BaseException) -> str:
    """``Type: message`` on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def error(message: str) -> None:
    """The one-line error message of the command line."""
    print(f"hpm-rs: error: {' '.join(message.split())}", file=sys.stderr)


def jsonable(value: Any) -> Any:
    """Plain JSON types; NaN and infinities become ``None``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    return str(value)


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

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Scene-specific flags (the common ones are added by the command line)."""

    def parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        """The scene's parameters from the parsed flags (JSON-able)."""
        return {}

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


SCENE_SPECS: dict[str, SceneSpec] = {}
"""The scenes ``hpm-rs list`` names and ``hpm-rs run NAME`` runs."""


def register(spec: SceneSpec) -> SceneSpec:
    """Adds ``spec`` to :data:`SCENE_SPECS` (by its ``name``)."""
    SCENE_SPECS[spec.name] = spec
    return spec


# ---- progress -----------------------------------------------------------------------------


class Progress:
    """Simulated time, steps per second and ETA on stderr (tqdm where installed)."""

    def __init__(self, t_end: float, n_total: int, start_step: int, quiet: bool) -> None:
        self.quiet = quiet
        self.n_total = n_total
        self.start_step = start_step
        self.t_end = t_end
        self.started = time.perf_counter()
        self.last = -math.inf
        self.bar: Any = None
        self.shown = False
        self.stream: IO[str] = sys.stderr
        if quiet:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            return
        self.bar = tqdm(
            total=n_total,
            initial=start_step,
            unit="step",
            dynamic_ncols=True,
            file=sys.stderr,
            leave=True,
        )

    def update(self, t: float, steps: int, force: bool = False) -> None:
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.n = steps
            self.bar.set_postfix_str(f"t = {t:.3f}/{self.t_end:g} s", refresh=False)
            self.bar.refresh()
            return
        now = time.perf_counter()
        if not force and now - self.last < 0.5:
            return
        self.last = now
        elapsed = now - self.started
        done = steps - self.start_step
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.n_total - steps) / rate if rate > 0 else math.inf
        self.stream.write(
            f"\r  t = {t:7.3f} / {self.t_end:.3f} s  |  step {steps}/{self.n_total}  |  "
            f"{rate:8.1f} steps/s  |  ETA {_eta_text(eta)} "
        )
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.shown and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()


def _eta_text(seconds: float) -> str:
    return time.strftime("%H:%M:%S", time.gmtime(seconds)) if math.isfinite(seconds) else "--:--:--"


class SetupProgress:
    """Steps of a scene's set-up (the relaxation of a relaxed start) and their ETA, on one
    stderr line."""

    def __init__(self, what: str, quiet: bool) -> None:
        self.what = what
        self.quiet = quiet
        self.started = time.perf_counter()
        self.first: int | None = None
        self.shown = False

    def update(self, done: int, total: int) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if self.first is None:
            # A set-up that continues a kept one starts its clock at the first report.
            self.first, self.started = done, now
            rate = math.nan
        else:
            rate = (done - self.first) / (now - self.started) if now > self.started else math.nan
        eta = (total - done) / rate if rate > 0 else math.inf
        sys.stderr.write(f"\r  {self.what}: step {done}/{total}  |  ETA {_eta_text(eta)} ")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


# ---- checkpoints ------------------------------------------------------------------------


def _atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with tmp.open("wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def state_arrays(sim: Any) -> dict[str, NDArray[Any]]:
    """``sim.state()`` as arrays named ``state.KEY``, for an ``.npz`` file."""
    return {f"state.{key}": np.asarray(value) for key, value in dict(sim.state()).items()}


def state_of(arrays: Any) -> dict[str, Any]:
    """The state kept by :func:`state_arrays` in ``arrays`` (a dict or an open ``.npz``),
    for ``sim.load_state``."""
    return {k[6:]: arrays[k] for k in arrays if k.startswith("state.")}


def write_checkpoint(
    path: Path,
    scene: str,
    params: dict[str, Any],
    sim: Any,
    history: dict[str, NDArray[np.float64]],
    snapshots: list[dict[str, Any]],
) -> None:
    """Writes ``sim``'s state, the run's parameters, its per-step history and its
    snapshots to ``path`` atomically."""
    arrays: dict[str, Any] = state_arrays(sim)
    for key, value in history.items():
        arrays[f"history.{key}"] = np.asarray(value, dtype=np.float64)
    for k, snap in enumerate(snapshots):
        for key, value in snap.items():
            arrays[f"snapshot.{k}.{key}"] = np.asarray(value)
    meta = {
        "format": FORMAT_VERSION,
        "version": _core.__version__,
        "scene": scene,
        "parameters": params,
        "snapshots": len(snapshots),
        "step": int(sim.step_count),
        "time": float(sim.time),
    }
    arrays["meta"] = np.array(json.dumps(jsonable(meta)))
    _atomic_write(path, lambda fh: np.savez(fh, **arrays))


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Reads a checkpoint: ``meta`` (dict), ``state``, ``history`` (dicts of arrays) and
    ``snapshots`` (a list of dicts). Raises ``ValueError`` if it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"cannot read the checkpoint {path}: {describe(exc)}") from exc
    if "meta" not in data:
        raise ValueError(f"{path} is not an hpm-rs checkpoint (no 'meta' entry)")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: unreadable metadata: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_VERSION:
        raise ValueError(f"{path}: unsupported checkpoint format {meta!r:.80}")
    state = state_of(data)
    history = {k[8:]: v for k, v in data.items() if k.startswith("history.")}
    snapshots: list[dict[str, Any]] = []
    for k in range(int(meta.get("snapshots", 0))):
        prefix = f"snapshot.{k}."
        snap: dict[str, Any] = {}
        for key, value in data.items():
            if key.startswith(prefix):
                name = key[len(prefix) :]
                snap[name] = float(value) if value.ndim == 0 else value
        snapshots.append(snap)
    return {"meta": meta, "state": state, "history": history, "snapshots": snapshots}


# ---- the run loop ------------------------------------------------------------------------


def _csv_value(v: float) -> str:
    if isinstance(v, bool):
        return str(int(v))
    fv = float(v)
    if math.isfinite(fv) and fv == int(fv) and abs(fv) < 2**53:
        return str(int(fv))
    return repr(fv)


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


def _read_rows(path: Path, upto_step: int) -> list[dict[str, float]]:
    rows: list[dict[str, float]] = []
    if not path.is_file():
        return rows
    with path.open(newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            row = {k: float(v) if v not in ("", None) else math.nan for k, v in r.items()}
            if row.get("step", math.inf) <= upto_step:
                rows.append(row)
    return rows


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
    for name in ("dt", "output_every_s"):
        value = params.get(name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            return _setup_failed(
                out, summary, f"--{name.replace('_', '-')} must be positive, got {value}"
            )
    t_end = params.get("t_end")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end >= 0.0):
        return _setup_failed(out, summary, f"--t-end must be non-negative, got {t_end}")
    if checkpoint_every < 0:
        return _setup_failed(out, summary, "--checkpoint-every must be non-negative")
    frames_every = params.get("frames_every", 0.0)
    if frames_every is None:
        frames_every = 0.0
    if not (
        isinstance(frames_every, (int, float))
        and math.isfinite(frames_every)
        and frames_every >= 0.0
    ):
        return _setup_failed(
            out, summary, f"--output-every must be non-negative, got {frames_every}"
        )
    try:
        from .output import parse_formats

        parse_formats(params.get("frame_formats", ["vtk", "hdf5"]))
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
    _atomic_write(out / "summary.json", lambda fh: fh.write(text.encode() + b"\n"))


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
        from .output import FrameWriter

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
    rows = _read_rows(ts_path, start_step) if resumed else []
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
            writer.writerow({k: _csv_value(row.get(k, math.nan)) for k in columns})

        def sample() -> None:
            row = spec.sample(sim, params, ctx)
            rows.append(row)
            writer.writerow({k: _csv_value(row.get(k, math.nan)) for k in columns})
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
                progress.update(float(sim.time), int(sim.step_count), force=True)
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
    spec = SCENE_SPECS.get(str(name))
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
