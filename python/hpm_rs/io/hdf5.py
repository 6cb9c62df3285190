"""The HDF5 output of a run (:mod:`hpm_rs.io.frames`): the whole run in one file ``run.h5``
(h5py), which grows as ``.run.h5.part`` and becomes ``run.h5`` only when the run ends;
and :func:`load_h5` to read it back. Its layout is in :mod:`hpm_rs.io.frames`."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..util import jsonable
from .frame_data import RunData, frame_bytes
from .space import ensure_room

__all__ = ["H5", "H5_PART", "finish", "load_h5", "start", "write_frame"]

H5 = "run.h5"
H5_PART = ".run.h5.part"


def start(out: Path, start_step: int) -> None:
    """Readies the HDF5 output of a run in folder ``out``: a fresh run (``start_step`` 0)
    deletes an earlier file; a resumed one goes on in its file, cut to the frames up to
    ``start_step``."""
    import h5py  # fails here, before any step, if it is missing

    h5, h5_part = out / H5, out / H5_PART
    if start_step == 0:
        for p in (h5, h5_part):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
        return
    if h5.is_file():
        shutil.move(str(h5), str(h5_part))
    if not h5_part.is_file():
        return
    with h5py.File(h5_part, "a") as f:
        if "frames" not in f:
            return
        steps = np.asarray(f["frames/step"])
        keep = int(np.count_nonzero(steps <= start_step))
        for key in list(f["frames"].keys()):
            f["frames"][key].resize(keep, axis=0)


def write_frame(h5_part: Path, frame: dict[str, Any], meta: dict[str, Any]) -> None:
    """Adds ``frame`` to the unfinished run file ``h5_part`` (made, with the attributes
    ``meta`` and the particles, at the first frame)."""
    import h5py

    # h5py does not survive a write that fails for room (it crashed on a full disk):
    # the room is checked first, and a frame that would not fit is not begun.
    ensure_room(h5_part, frame_bytes(frame))
    with h5py.File(h5_part, "a") as f:
        if "frames" not in f:
            n, dim = frame["positions"].shape
            f.attrs["dim"] = dim
            for key, value in meta.items():
                f.attrs[key] = value
            parts = f.create_group("particles")
            parts.create_dataset("kinds", data=frame["kinds"].astype(np.int8))
            parts.create_dataset("masses", data=frame["masses"])
            g = f.create_group("frames")
            g.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8")
            g.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8")
            for key in ("positions", "velocities"):
                g.create_dataset(
                    key,
                    shape=(0, n, dim),
                    maxshape=(None, n, dim),
                    dtype="f8",
                    chunks=(1, n, dim),
                )
            for key in ("pressure", "pressure_smoothed", "density"):
                g.create_dataset(key, shape=(0, n), maxshape=(None, n), dtype="f8", chunks=(1, n))
        g = f["frames"]
        k = g["time"].shape[0]
        for key in g:
            g[key].resize(k + 1, axis=0)
        g["time"][k] = frame["time"]
        g["step"][k] = frame["step"]
        for key in ("positions", "velocities", "pressure", "pressure_smoothed", "density"):
            g[key][k] = frame[key]


def finish(
    out: Path,
    *,
    history: dict[str, NDArray[np.float64]],
    rows: list[dict[str, float]],
    summary: dict[str, Any],
    meta: dict[str, Any],
    complete: bool,
) -> None:
    """Adds the diagnostics, the time series and the summary to the unfinished run file of
    folder ``out`` and gives it its final name ``run.h5``."""
    import h5py

    h5_part = out / H5_PART
    extra = sum(np.asarray(v).nbytes for v in history.values()) + 64 * len(rows) * 40
    ensure_room(h5_part, extra)
    with h5py.File(h5_part, "a") as f:
        for group, data in (
            ("diagnostics", history),
            ("timeseries", _columns(rows)),
        ):
            if group in f:
                del f[group]
            g = f.create_group(group)
            for key, value in data.items():
                g.create_dataset(key, data=np.asarray(value, dtype=np.float64))
        for key, value in meta.items():
            f.attrs[key] = value
        f.attrs["summary"] = json.dumps(jsonable(summary), allow_nan=False)
        f.attrs["complete"] = bool(complete)
    os.replace(h5_part, out / H5)


def _columns(rows: list[dict[str, float]]) -> dict[str, NDArray[np.float64]]:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    return {k: np.array([r.get(k, math.nan) for r in rows], dtype=np.float64) for k in keys}


def _json_attr(attrs: Any, key: str) -> dict[str, Any]:
    raw = attrs.get(key)
    if raw is None:
        return {}
    value = json.loads(raw if isinstance(raw, str) else bytes(raw).decode())
    return value if isinstance(value, dict) else {}


def load_h5(path: Path) -> RunData:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"cannot read {path} as HDF5: {exc}") from exc
    with f:
        if "frames" not in f or "particles" not in f:
            raise ValueError(f"{path} is not an hpm-rs run file (no /frames or /particles)")
        g = f["frames"]
        scene = f.attrs.get("scene")
        complete = f.attrs.get("complete")
        return RunData(
            time=np.asarray(g["time"]),
            step=np.asarray(g["step"]),
            positions=np.asarray(g["positions"]),
            velocities=np.asarray(g["velocities"]),
            pressure=np.asarray(g["pressure"]),
            pressure_smoothed=np.asarray(g["pressure_smoothed"]),
            density=np.asarray(g["density"]),
            kinds=np.asarray(f["particles/kinds"]),
            masses=np.asarray(f["particles/masses"]),
            diagnostics={k: np.asarray(v) for k, v in f.get("diagnostics", {}).items()},
            timeseries={k: np.asarray(v) for k, v in f.get("timeseries", {}).items()},
            parameters=_json_attr(f.attrs, "parameters"),
            summary=_json_attr(f.attrs, "summary"),
            scene=None if scene is None else str(scene),
            complete=None if complete is None else bool(complete),
        )
