"""The VTK frames of a run (:mod:`hpm_rs.io.frames`): ``frames/frame_<step>.vtu`` (VTK XML
unstructured grids of vertex cells, through meshio) and ``frames.pvd``, the time series that
ParaView opens directly; and :func:`load_pvd` to read them back. Each ``.vtu`` is written
under a temporary name and renamed, and ``frames.pvd`` is rewritten atomically after each
frame (it lists only finished frames)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .frame_data import RunData, frame_bytes
from .space import ensure_room

__all__ = ["FRAMES_DIR", "FRAME_RE", "PVD", "load_pvd", "read_pvd", "start", "write_frame"]

PVD = "frames.pvd"
FRAMES_DIR = "frames"
FRAME_RE = re.compile(r"^frame_(\d+)\.vtu$")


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


def write_vtu(path: Path, frame: dict[str, NDArray[Any]]) -> None:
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


def write_pvd(path: Path, entries: Iterable[tuple[float, str]]) -> None:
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


def read_pvd(path: Path) -> list[tuple[float, str]]:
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


def start(out: Path, start_step: int) -> list[tuple[float, str]]:
    """Readies the VTK output of a run in folder ``out``: a fresh run (``start_step`` 0)
    deletes earlier frames; a resumed one keeps the frames up to ``start_step`` and
    returns their ``frames.pvd`` entries."""
    frames_dir, pvd = out / FRAMES_DIR, out / PVD
    entries: list[tuple[float, str]] = []
    if frames_dir.is_symlink():
        raise ValueError(f"{frames_dir} is a symbolic link: frames are not written through one")
    if start_step == 0:
        if frames_dir.is_dir():
            for p in frames_dir.iterdir():
                if FRAME_RE.match(p.name):
                    p.unlink()
        with contextlib.suppress(FileNotFoundError):
            pvd.unlink()
    else:
        old = read_pvd(pvd) if pvd.is_file() else []
        for t, name in old:
            m = FRAME_RE.match(Path(name).name)
            if m and int(m.group(1)) <= start_step and (out / name).is_file():
                entries.append((t, name))
        keep = {Path(name).name for _, name in entries}
        if frames_dir.is_dir():
            for p in frames_dir.iterdir():
                if FRAME_RE.match(p.name) and p.name not in keep:
                    p.unlink()
    frames_dir.mkdir(parents=True, exist_ok=True)
    return entries


def write_frame(
    out: Path, entries: list[tuple[float, str]], frame: dict[str, Any]
) -> list[tuple[float, str]]:
    """Writes ``frame`` as a ``.vtu`` file of run folder ``out`` and rewrites ``frames.pvd``
    with it added to ``entries``; returns the new entries."""
    name = f"{FRAMES_DIR}/frame_{frame['step']:08d}.vtu"
    ensure_room(out / FRAMES_DIR, frame_bytes(frame))
    write_vtu(out / name, frame)
    entries = [e for e in entries if e[1] != name] + [(frame["time"], name)]
    write_pvd(out / PVD, entries)
    return entries


def load_pvd(path: Path) -> RunData:
    import meshio

    entries = read_pvd(path)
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
        m = FRAME_RE.match(Path(name).name)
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
