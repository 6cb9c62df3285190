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
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core, options, scenes
from ..io.checkpoint import CHECKPOINT, load_checkpoint
from ..scenes import SceneSpec
from ..util import describe, error
from .budget import check
from .folder import RUN_OUTPUTS, claim
from .loop import Terminated, step_through, write_summary
from .progress import SetupProgress

__all__ = ["RunFailed", "Terminated", "attempt", "resume", "run", "run_scene"]


class RunFailed(RuntimeError):
    """:func:`run_scene`: the run ended with a non-zero exit code; ``summary`` is what
    its ``summary.json`` holds (only ``"error"`` for a run refused before it wrote one)."""

    def __init__(self, code: int, summary: dict[str, Any]) -> None:
        super().__init__(f"the run failed (exit {code}): {summary.get('error')}")
        self.code = code
        self.summary = summary


def run(
    spec: SceneSpec,
    params: dict[str, Any],
    out: Path,
    *,
    quiet: bool = False,
    checkpoint_every: int = 0,
    resume_from: dict[str, Any] | None = None,
    sim: Any = None,
    force: bool = False,
) -> int:
    """Runs ``spec`` with ``params`` (which hold ``dt``, ``t_end``, ``output_every_s`` and
    the scene's own entries) into ``out``; returns the exit code. ``resume_from`` is a
    loaded checkpoint to continue from; ``sim`` an already built simulation; ``force``
    lets a fresh run replace another run's outputs in ``out``.

    Before anything is built or written the run options are checked, the folder claimed
    (:func:`~hpm_rs.run.folder.claim`) and the run's size estimated against the machine
    (:func:`~hpm_rs.run.budget.check`); any of them refuses with one line and exit 2. A
    fresh run refused while its scene is built (a value the builder refuses, as a
    spacing that does not divide the wavelength) leaves nothing behind either: what it
    made, the folder included, is removed."""
    return attempt(
        spec,
        params,
        out,
        quiet=quiet,
        checkpoint_every=checkpoint_every,
        resume_from=resume_from,
        sim=sim,
        force=force,
    )[0]


def attempt(
    spec: SceneSpec,
    params: dict[str, Any],
    out: Path,
    *,
    quiet: bool = False,
    checkpoint_every: int = 0,
    resume_from: dict[str, Any] | None = None,
    sim: Any = None,
    force: bool = False,
) -> tuple[int, str | None]:
    """:func:`run`, returning the exit code and, for a run refused before it wrote a
    ``summary.json``, the refusal's line (``None`` otherwise)."""
    out = Path(out)
    resumed = resume_from is not None
    try:
        run_options = options.from_params(
            options.RunOptions, {**params, "checkpoint_every": checkpoint_every}
        )
        created = claim(out, resume=resumed, force=force)
        present = {n for n in RUN_OUTPUTS if (out / n).exists()}
        try:
            start_step = int(resume_from["meta"].get("step", 0)) if resume_from else 0
            check(spec, params, out, max_memory=run_options.max_memory, start_step=start_step)
            if not resumed:
                params = spec.prepare(params, out)
        except (ValueError, OSError, TypeError, KeyError):
            _undo(out, created, present)  # refused before anything was written
            raise
    except (ValueError, OSError, TypeError, KeyError) as exc:
        # FolderRefused, BudgetRefused, a bad option: nothing was written.
        return _refuse(str(exc) if isinstance(exc, ValueError) else describe(exc))
    summary: dict[str, Any] = {
        "scene": spec.name,
        "parameters": params,
        "version": _core.__version__,
    }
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
            # (Checked against the fresh simulation's first entry, before the state
            # replaces it.)
            _check_history(resume_from["history"], sim)
            sim.load_state(resume_from["state"])
            prior_history = resume_from["history"]
            snapshots = list(resume_from["snapshots"])
    except KeyboardInterrupt:
        # What the set-up kept (a relaxation's progress) stays for the next try.
        return _setup_failed(out, summary, "interrupted while setting up", code=1), None
    except SystemExit:
        raise
    except BaseException as exc:  # noqa: BLE001 - a MemoryError or a core panic included
        if resumed:
            return _setup_failed(out, summary, describe(exc)), None
        # A fresh run refused at set-up: nothing of it is worth keeping.
        _undo(out, created, present)
        return _refuse(describe(exc))
    # Building the scene (for a relaxed lattice, the relaxation run); not in wall_time_s.
    summary["setup_time_s"] = time.perf_counter() - setup_start
    code = step_through(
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
        resumed=resumed,
    )
    return code, None


def _refuse(message: str) -> tuple[int, str]:
    error(message)
    return 2, " ".join(message.split())


def _undo(out: Path, created: Path | None, present: set[str]) -> None:
    """Removes what a refused run made: the folders it created (``created``, the topmost),
    or in a folder that was there before, the run outputs that were not (``present``)."""
    if created is not None:
        shutil.rmtree(created, ignore_errors=True)
        return
    for name in RUN_OUTPUTS:
        path = out / name
        if name in present or path.is_symlink() or not path.exists():
            continue
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()


def _check_history(prior: dict[str, NDArray[np.float64]], sim: Any) -> None:
    """The checkpoint's per-step history must continue the simulation's columns."""
    now = {k: np.asarray(v) for k, v in sim.diagnostics().items()}
    for key, before in prior.items():
        if key in now and (before.ndim != now[key].ndim or before.shape[1:] != now[key].shape[1:]):
            raise ValueError(f"the checkpoint's history column {key!r} has the wrong shape")


def _setup_failed(out: Path, summary: dict[str, Any], message: str, code: int = 2) -> int:
    summary["error"] = message
    try:
        write_summary(out, summary)
    except OSError as exc:
        message += f" (and summary.json could not be written: {describe(exc)})"
    error(message)
    return code


def resume(
    out: Path,
    *,
    t_end: float | None = None,
    threads: int | None = None,
    quiet: bool = False,
    checkpoint_every: int | None = None,
) -> int:
    """Continues the run in folder ``out`` from its ``checkpoint.npz``. The checkpoint is
    read like any untrusted file: its arrays' headers are checked before they are read, its
    parameters go through the checks of a scene file and the size estimate, and what they
    name must lie inside ``out``."""
    folder = Path(out)
    path = folder / CHECKPOINT
    if not path.is_file():
        error(f"no checkpoint in {out} ({CHECKPOINT} not found)")
        return 2
    try:
        loaded = load_checkpoint(path)
        meta = loaded["meta"]
        name = meta.get("scene")
        spec = scenes.get(str(name))
        if spec is None:
            raise ValueError(f"the checkpoint's scene {name!r} is not a known scene")
        params = meta.get("parameters")
        if not isinstance(params, dict):
            raise ValueError(f"{path}: the checkpoint holds no parameters")  # noqa: TRY004 (a bad file)
        scenes.check_stored(spec, params, path, folder)
        params = spec.stored(dict(params), folder)
    except (ValueError, TypeError, KeyError) as exc:
        # A checkpoint is untrusted input: whatever is wrong with it is one line.
        error(str(exc) if isinstance(exc, ValueError) else f"{path}: {describe(exc)}")
        return 2
    if t_end is not None:
        params["t_end"] = t_end
    if threads is not None:
        params["threads"] = threads
    every = params.get("checkpoint_every", 0) if checkpoint_every is None else checkpoint_every
    params["checkpoint_every"] = every
    return run(
        spec,
        params,
        folder,
        quiet=quiet,
        checkpoint_every=int(every or 0),
        resume_from=loaded,
    )


def scene_parameters(spec: scenes.SceneSpec, parameters: dict[str, Any]) -> dict[str, Any]:
    """The full parameter dict of a run of ``spec`` with ``parameters`` in place of its
    flags' defaults, resolved as ``hpm-rs run`` resolves its flags: a ``preset`` (and
    ``dx``, ``dt``) fill the parameters derived from them unless given. Raises
    ``ValueError`` for a name that is not one of the scene's parameters."""
    namespace = spec.parser().parse_args([])
    flags = set(vars(namespace))
    unknown = sorted(set(parameters) - flags - set(spec.defaults()))
    if unknown:
        raise ValueError(f"unknown parameter(s) of {spec.name}: {', '.join(unknown)}")
    for key, value in parameters.items():
        if key in flags:
            setattr(namespace, key, value)
    params = spec.run_parameters(namespace)
    params.update({k: v for k, v in parameters.items() if k not in flags})
    return params


def run_scene(
    name: str, out: str | Path, *, quiet: bool = True, force: bool = False, **parameters: Any
) -> dict[str, Any]:
    """Runs the built-in scene ``name`` into folder ``out`` exactly as ``hpm-rs run`` does
    (the same loop and outputs) and returns its ``summary.json``. ``parameters`` replace
    the scene's defaults (its flags' names with ``_``, e.g. ``dx=0.01``, ``t_end=0.1``,
    ``output_every_s=1e-3``); ``dt`` is scaled with them when not given; ``force`` replaces
    another run's outputs in ``out``. Raises
    ``ValueError`` for an unknown scene or parameter or a value its flag refuses
    (:mod:`hpm_rs.flags`) and :class:`RunFailed` when the run does not finish."""
    spec = scenes.SCENES.get(name)
    if spec is None:
        raise ValueError(f"unknown scene {name!r}; expected one of {', '.join(scenes.SCENES)}")
    params = scene_parameters(spec, parameters)
    folder = Path(out)
    params["out"] = str(folder)
    code, refused = attempt(
        spec, params, folder, quiet=quiet, checkpoint_every=params["checkpoint_every"], force=force
    )
    if refused is not None:
        raise RunFailed(code, {"error": refused})
    summary: dict[str, Any] = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    if code != 0:
        raise RunFailed(code, summary)
    return summary
