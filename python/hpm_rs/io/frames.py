"""Particle frames for the tools users already have, and :func:`load` to read them back.

A run with ``--output-every S`` (``frames_every`` in the parameters) writes a frame every
``S`` simulated seconds, each holding per particle its position, velocity, the raw
pressure λ (the multipliers, exact but speckled) and its smoothed field ``pressure_smoothed``, density and kind (0 fluid,
1 wall):

* **VTK** (``"vtk"``): ``frames/frame_<step>.vtu`` (VTK XML unstructured grids of vertex
  cells, through meshio) and ``frames.pvd``, the time series that ParaView opens directly
  (File → Open → ``frames.pvd``);
* **HDF5** (``"hdf5"``): the whole run in one file ``run.h5`` (h5py): every frame, the
  per-step diagnostics, the sampled time series, the parameters and the summary.

Nothing half-written looks complete: each ``.vtu`` is written under a temporary name and
renamed, ``frames.pvd`` is rewritten atomically after each frame (it lists only finished
frames), and the HDF5 file grows as ``.run.h5.part`` and becomes ``run.h5`` only when the
run ends (its attribute ``complete`` says whether the run reached its end time).

Layout of ``run.h5``::

    /            attrs: scene, version, dim, parameters (JSON), summary (JSON), complete
    /particles   kinds (N,), masses (N,)
    /frames      time (F,), step (F,), positions (F, N, dim), velocities (F, N, dim),
                 pressure (F, N), pressure_smoothed (F, N), density (F, N)
    /diagnostics one array per diagnostic, one entry per step
    /timeseries  one array per column of timeseries.csv
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..options import FRAME_FORMATS as FORMATS
from ..options import parse_formats
from ..util import jsonable
from .space import ensure_room

__all__ = ["FORMATS", "FrameWriter", "RunData", "load", "parse_formats"]


PVD = "frames.pvd"
FRAMES_DIR = "frames"
H5 = "run.h5"
H5_PART = ".run.h5.part"
_FRAME_RE = re.compile(r"^frame_(\d+)\.vtu$")


def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def _replace_atomically(tmp: Path, path: Path) -> None:
    try:
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _padded(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """2D points as 3D (z = 0): VTK points have three coordinates."""
    if points.shape[1] == 3:
        return np.ascontiguousarray(points, dtype=np.float64)
    return np.hstack([points, np.zeros((points.shape[0], 3 - points.shape[1]))])


def _write_vtu(path: Path, frame: dict[str, NDArray[Any]]) -> None:
    import meshio

    pos = np.asarray(frame["positions"], dtype=np.float64)
    n = pos.shape[0]
    mesh = meshio.Mesh(
        _padded(pos),
        [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
        point_data={
            "velocity": _padded(np.asarray(frame["velocities"], dtype=np.float64)),
            "pressure": np.asarray(frame["pressure"], dtype=np.float64),
            "pressure_smoothed": np.asarray(frame["pressure_smoothed"], dtype=np.float64),
            "density": np.asarray(frame["density"], dtype=np.float64),
            "kind": np.asarray(frame["kinds"], dtype=np.int32),
        },
    )
    tmp = _tmp(path)
    try:
        meshio.write(str(tmp), mesh, file_format="vtu", binary=True)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    _replace_atomically(tmp, path)


def _write_pvd(path: Path, entries: Iterable[tuple[float, str]]) -> None:
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
    ]
    for t, name in entries:
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file="{name}"/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    tmp = _tmp(path)
    tmp.write_text("\n".join(lines), encoding="utf-8")
    _replace_atomically(tmp, path)


def _read_pvd(path: Path) -> list[tuple[float, str]]:
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ValueError(f"cannot read {path}: {exc}") from exc
    out: list[tuple[float, str]] = []
    base = path.parent.resolve()
    for ds in root.iter("DataSet"):
        name = str(ds.get("file"))
        if Path(name).is_absolute() or not (base / name).resolve().is_relative_to(base):
            raise ValueError(f"{path} names a frame outside its folder ({name!r}): refused")
        out.append((float(ds.get("timestep", "nan")), name))
    return out


def _frame_bytes(frame: dict[str, Any]) -> int:
    return sum(np.asarray(v).nbytes for v in frame.values())


def _frame(sim: Any) -> dict[str, Any]:
    pressure = np.asarray(sim.pressure, dtype=np.float64)
    return {
        "time": float(sim.time),
        "step": int(sim.step_count),
        "positions": np.asarray(sim.positions, dtype=np.float64),
        "velocities": np.asarray(sim.velocities, dtype=np.float64),
        "pressure": pressure,
        # The field to look at (hpm_rs.Simulation.pressure_smoothed); a system without one
        # (the solids' multipliers) writes its raw multipliers in both.
        "pressure_smoothed": np.asarray(
            getattr(sim, "pressure_smoothed", pressure), dtype=np.float64
        ),
        "density": np.asarray(sim.density, dtype=np.float64),
        "kinds": np.asarray(sim.kinds),
        "masses": np.asarray(sim.masses, dtype=np.float64),
    }


class FrameWriter:
    """Writes the frames of one run into its folder ``out`` (see the module docstring).

    ``start_step`` > 0 continues a resumed run: frames after that step (written by the
    interrupted run past its checkpoint) are dropped and the series goes on."""

    def __init__(
        self,
        out: Path,
        formats: Sequence[str],
        *,
        start_step: int = 0,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.out = Path(out)
        self.formats = parse_formats(formats)
        self.meta = dict(meta or {})
        self.entries: list[tuple[float, str]] = []
        self.frames_dir = self.out / FRAMES_DIR
        self.pvd = self.out / PVD
        self.h5_part = self.out / H5_PART
        self.h5 = self.out / H5
        if "vtk" in self.formats:
            self._start_vtk(start_step)
        if "hdf5" in self.formats:
            self._start_hdf5(start_step)

    # -- VTK --------------------------------------------------------------------------

    def _start_vtk(self, start_step: int) -> None:
        if self.frames_dir.is_symlink():
            raise ValueError(
                f"{self.frames_dir} is a symbolic link: frames are not written through one"
            )
        if start_step == 0:
            if self.frames_dir.is_dir():
                for p in self.frames_dir.iterdir():
                    if _FRAME_RE.match(p.name):
                        p.unlink()
            with contextlib.suppress(FileNotFoundError):
                self.pvd.unlink()
        else:
            old = _read_pvd(self.pvd) if self.pvd.is_file() else []
            for t, name in old:
                m = _FRAME_RE.match(Path(name).name)
                if m and int(m.group(1)) <= start_step and (self.out / name).is_file():
                    self.entries.append((t, name))
            keep = {Path(name).name for _, name in self.entries}
            if self.frames_dir.is_dir():
                for p in self.frames_dir.iterdir():
                    if _FRAME_RE.match(p.name) and p.name not in keep:
                        p.unlink()
        self.frames_dir.mkdir(parents=True, exist_ok=True)

    def _vtk(self, frame: dict[str, Any]) -> None:
        name = f"{FRAMES_DIR}/frame_{frame['step']:08d}.vtu"
        ensure_room(self.frames_dir, _frame_bytes(frame))
        _write_vtu(self.out / name, frame)
        self.entries = [e for e in self.entries if e[1] != name] + [(frame["time"], name)]
        _write_pvd(self.pvd, self.entries)

    # -- HDF5 -------------------------------------------------------------------------

    def _start_hdf5(self, start_step: int) -> None:
        import h5py  # fails here, before any step, if it is missing

        if start_step == 0:
            for p in (self.h5, self.h5_part):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
            return
        if self.h5.is_file():
            shutil.move(str(self.h5), str(self.h5_part))
        if not self.h5_part.is_file():
            return
        with h5py.File(self.h5_part, "a") as f:
            if "frames" not in f:
                return
            steps = np.asarray(f["frames/step"])
            keep = int(np.count_nonzero(steps <= start_step))
            for key in list(f["frames"].keys()):
                f["frames"][key].resize(keep, axis=0)

    def _hdf5(self, frame: dict[str, Any]) -> None:
        import h5py

        # h5py does not survive a write that fails for room (it crashed on a full disk):
        # the room is checked first, and a frame that would not fit is not begun.
        ensure_room(self.h5_part, _frame_bytes(frame))
        with h5py.File(self.h5_part, "a") as f:
            if "frames" not in f:
                n, dim = frame["positions"].shape
                f.attrs["dim"] = dim
                for key, value in self.meta.items():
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
                    g.create_dataset(
                        key, shape=(0, n), maxshape=(None, n), dtype="f8", chunks=(1, n)
                    )
            g = f["frames"]
            k = g["time"].shape[0]
            for key in g:
                g[key].resize(k + 1, axis=0)
            g["time"][k] = frame["time"]
            g["step"][k] = frame["step"]
            for key in ("positions", "velocities", "pressure", "pressure_smoothed", "density"):
                g[key][k] = frame[key]

    # -- both -------------------------------------------------------------------------

    def write(self, sim: Any) -> None:
        """Writes the current state of ``sim`` as a frame in every format."""
        if not self.formats:
            return
        frame = _frame(sim)
        if "vtk" in self.formats:
            self._vtk(frame)
        if "hdf5" in self.formats:
            self._hdf5(frame)

    def abandon_hdf5(self) -> list[str]:
        """Stops the HDF5 output and deletes its unfinished file (to make room for the
        last good state on a full disk); returns what was dropped."""
        if "hdf5" not in self.formats:
            return []
        self.formats = [f for f in self.formats if f != "hdf5"]
        if self.h5_part.is_file() and not self.h5_part.is_symlink():
            self.h5_part.unlink()
            return [f"{H5} (unfinished; deleted to make room)"]
        return []

    def finish(
        self,
        *,
        history: dict[str, NDArray[np.float64]],
        rows: list[dict[str, float]],
        summary: dict[str, Any],
        complete: bool,
    ) -> list[str]:
        """Closes the run: adds the diagnostics, the time series and the summary to the
        HDF5 file and gives it its final name. Returns the names of the outputs."""
        written: list[str] = []
        if "vtk" in self.formats and self.pvd.is_file():
            written.append(PVD)
        if "hdf5" in self.formats and self.h5_part.is_file():
            import h5py

            extra = sum(np.asarray(v).nbytes for v in history.values()) + 64 * len(rows) * 40
            ensure_room(self.h5_part, extra)
            with h5py.File(self.h5_part, "a") as f:
                for group, data in (
                    ("diagnostics", history),
                    ("timeseries", _columns(rows)),
                ):
                    if group in f:
                        del f[group]
                    g = f.create_group(group)
                    for key, value in data.items():
                        g.create_dataset(key, data=np.asarray(value, dtype=np.float64))
                for key, value in self.meta.items():
                    f.attrs[key] = value
                f.attrs["summary"] = json.dumps(jsonable(summary), allow_nan=False)
                f.attrs["complete"] = bool(complete)
            os.replace(self.h5_part, self.h5)
            written.append(H5)
        return written


def _columns(rows: list[dict[str, float]]) -> dict[str, NDArray[np.float64]]:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    return {k: np.array([r.get(k, math.nan) for r in rows], dtype=np.float64) for k in keys}


# ---- reading back -----------------------------------------------------------------------


@dataclass
class RunData:
    """A run read back by :func:`load`. Per-frame arrays have the frame as first axis:
    ``positions`` and ``velocities`` ``(F, N, dim)``, ``pressure`` (the raw multipliers λ,
    speckled by the force-free mode), ``pressure_smoothed`` (their kernel average, the field
    to look at; ``docs/method.md``) and ``density`` ``(F, N)``; ``time`` and ``step`` ``(F,)``; ``kinds`` ``(N,)`` (0 fluid, 1 wall).
    ``diagnostics`` (one entry per step) and ``timeseries`` (one per sample) are dicts of
    1-D arrays; ``parameters`` and ``summary`` the run's JSON; ``complete`` whether the run
    reached its end time (``None`` when read from VTK, which does not record it)."""

    time: NDArray[np.float64]
    step: NDArray[np.int64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    pressure: NDArray[np.float64]
    density: NDArray[np.float64]
    kinds: NDArray[np.int8]
    pressure_smoothed: NDArray[np.float64] | None = None
    masses: NDArray[np.float64] | None = None
    diagnostics: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    timeseries: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    scene: str | None = None
    complete: bool | None = None

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])


def load(path: str | os.PathLike[str]) -> RunData:
    """Reads a run back as numpy arrays.

    ``path`` is a run folder (its ``run.h5`` if there is one, else its ``frames.pvd``), an
    HDF5 file written by a run, or a ``.pvd`` time series. Raises ``ValueError`` if there is
    nothing to read or the file is not a run's output."""
    p = Path(path)
    if p.is_dir():
        if (p / H5).is_file():
            return _load_h5(p / H5)
        if (p / PVD).is_file():
            return _load_pvd(p / PVD)
        raise ValueError(f"{p} holds no frames ({H5} or {PVD}); run with --output-every > 0")
    if not p.is_file():
        raise ValueError(f"{p}: no such file or folder")
    if p.suffix == ".pvd":
        return _load_pvd(p)
    return _load_h5(p)


def _json_attr(attrs: Any, key: str) -> dict[str, Any]:
    raw = attrs.get(key)
    if raw is None:
        return {}
    value = json.loads(raw if isinstance(raw, str) else bytes(raw).decode())
    return value if isinstance(value, dict) else {}


def _load_h5(path: Path) -> RunData:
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


def _load_pvd(path: Path) -> RunData:
    import meshio

    entries = _read_pvd(path)
    if not entries:
        raise ValueError(f"{path} lists no frames")
    frames = []
    for _, name in entries:
        try:
            frames.append(meshio.read(path.parent / name))
        except Exception as exc:  # meshio raises many kinds
            raise ValueError(f"cannot read the frame {name} of {path}: {exc}") from exc
    summary_path = path.parent / "summary.json"
    summary: dict[str, Any] = {}
    if summary_path.is_file():
        with contextlib.suppress(ValueError):
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
    params = summary.get("parameters", {}) if isinstance(summary, dict) else {}
    dim = int(params.get("dim", 3 if np.any([np.any(m.points[:, 2]) for m in frames]) else 2))
    steps = []
    for _, name in entries:
        m = _FRAME_RE.match(Path(name).name)
        steps.append(int(m.group(1)) if m else -1)
    return RunData(
        time=np.array([t for t, _ in entries], dtype=np.float64),
        step=np.array(steps, dtype=np.int64),
        positions=np.stack([m.points[:, :dim] for m in frames]),
        velocities=np.stack([m.point_data["velocity"][:, :dim] for m in frames]),
        pressure=np.stack([m.point_data["pressure"] for m in frames]),
        pressure_smoothed=np.stack([m.point_data["pressure_smoothed"] for m in frames]),
        density=np.stack([m.point_data["density"] for m in frames]),
        kinds=np.asarray(frames[0].point_data["kind"]).astype(np.int8),
        parameters=params,
        summary=summary,
        scene=summary.get("scene"),
    )
