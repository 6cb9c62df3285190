"""The run folder's ``checkpoint.npz``: the simulation's state, the run's parameters, its
per-step history and its snapshots, written atomically (temporary file, fsync, rename) and
read back without pickles."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core
from ..util import atomic_write, jsonable
from .npz import NpzError, load_npz

__all__ = [
    "CHECKPOINT",
    "FORMAT_VERSION",
    "load_checkpoint",
    "state_arrays",
    "state_of",
    "write_checkpoint",
    "write_npz",
]

CHECKPOINT = "checkpoint.npz"
"""File name of the checkpoint in a run folder."""

FORMAT_VERSION = 1
"""Layout of the ``.npz`` file (the state inside carries the core's own format number)."""


def state_arrays(sim: Any) -> dict[str, NDArray[Any]]:
    """``sim.state()`` as arrays named ``state.KEY``, for an ``.npz`` file."""
    return {f"state.{key}": np.asarray(value) for key, value in dict(sim.state()).items()}


def state_of(arrays: Any) -> dict[str, Any]:
    """The state kept by :func:`state_arrays` in ``arrays`` (a dict or an open ``.npz``),
    for ``sim.load_state``."""
    return {k[6:]: arrays[k] for k in arrays if k.startswith("state.")}


def write_npz(path: Path, **arrays: Any) -> None:
    """``np.savez`` to ``path`` atomically."""
    atomic_write(Path(path), lambda fh: np.savez(fh, **arrays))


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
    write_npz(path, **arrays)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Reads a checkpoint: ``meta`` (dict), ``state``, ``history`` (dicts of arrays) and
    ``snapshots`` (a list of dicts). Raises ``ValueError`` if it cannot be read."""
    try:
        data = load_npz(path)
    except NpzError as exc:
        raise ValueError(f"cannot read the checkpoint {path}: {exc.reason}") from None
    if "meta" not in data:
        raise ValueError(f"{path} is not an hpm-rs checkpoint (no 'meta' entry)")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: unreadable metadata: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_VERSION:
        raise ValueError(f"{path}: unsupported checkpoint format {meta!r:.80}")
    _check_meta(path, meta)
    state = state_of(data)
    history = {k[8:]: v for k, v in data.items() if k.startswith("history.")}
    steps = {v.shape[0] if v.ndim else -1 for v in history.values()}
    if len(steps) > 1 or any(
        v.ndim not in (1, 2) or v.dtype.kind not in "biuf" for v in history.values()
    ):
        raise ValueError(f"{path}: the per-step history is not one row per step")
    snapshots: list[dict[str, Any]] = []
    for k in range(int(meta.get("snapshots", 0))):
        prefix = f"snapshot.{k}."
        snap: dict[str, Any] = {}
        for key, value in data.items():
            if key.startswith(prefix):
                name = key[len(prefix) :]
                if value.dtype.kind not in "biuf":
                    raise ValueError(f"{path}: snapshot {k}'s {name!r} is not numbers")
                snap[name] = float(value) if value.ndim == 0 else value
        if not isinstance(snap.get("t"), float) or np.ndim(snap.get("positions")) != 2:
            raise ValueError(f"{path}: snapshot {k} lacks its time or positions")
        snapshots.append(snap)
    return {"meta": meta, "state": state, "history": history, "snapshots": snapshots}


def _check_meta(path: Path, meta: dict[str, Any]) -> None:
    """The metadata's types (a checkpoint is a file like any other): a ``ValueError``,
    like every other flaw of the file."""

    def whole(key: str, limit: int) -> None:
        v = meta.get(key, 0)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= limit:
            raise ValueError(f"{path}: the checkpoint's {key!r} must be a count, got {v!r:.40}")

    whole("step", 2**62)
    whole("snapshots", 100_000)
    if not isinstance(meta.get("scene"), str):
        raise ValueError(f"{path}: the checkpoint names no scene")  # noqa: TRY004
    if not isinstance(meta.get("parameters"), dict):
        raise ValueError(f"{path}: the checkpoint holds no parameters")  # noqa: TRY004
    t = meta.get("time", 0.0)
    if isinstance(t, bool) or not isinstance(t, (int, float)):
        raise ValueError(f"{path}: the checkpoint's time must be a number, got {t!r:.40}")  # noqa: TRY004
