"""Plots from a run folder: ``hpm-rs plot DIR`` and ``hpm-rs animate DIR``.

:func:`redraw` draws a finished (or interrupted) run's comparison plots again from what
the folder holds (``summary.json``, ``timeseries.csv`` and the snapshots in
``checkpoint.npz``), with the scene's own plotting code. :func:`animate` turns the particle
frames (``run.h5`` or ``frames.pvd``) into a GIF (Pillow) or an MP4 (where ffmpeg exists)
with matplotlib's animation writers.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from . import scenes
from .io.checkpoint import CHECKPOINT, load_checkpoint
from .io.frames import load
from .io.timeseries import read_rows
from .scenes.drawing import bounds, marker_size
from .util import describe

__all__ = ["animate", "redraw"]


def redraw(folder: str | os.PathLike[str]) -> list[str]:
    """Draws the plots of the run in ``folder`` again; returns the file names written.
    Raises ``ValueError`` if the folder is not a run folder."""
    out = Path(folder)
    summary_path = out / "summary.json"
    if not summary_path.is_file():
        raise ValueError(f"{out} is not a run folder (no summary.json)")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read {summary_path}: {describe(exc)}") from None
    name = summary.get("scene")
    spec = scenes.SCENES.get(str(name))
    if spec is None:
        raise ValueError(f"{summary_path}: unknown scene {name!r}")
    params = dict(summary.get("parameters") or {})
    rows = read_rows(out / "timeseries.csv")
    snapshots: list[dict[str, Any]] = []
    ck = out / CHECKPOINT
    if ck.is_file():
        snapshots = load_checkpoint(ck)["snapshots"]
    try:
        return spec.plots(out, params, rows, snapshots, summary)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"cannot draw the plots of {out}: {describe(exc)}") from None


def animate(
    folder: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    fps: int = 15,
    field: str = "pressure",
    dpi: int = 90,
) -> Path:
    """Animates the particle frames of the run in ``folder`` into ``output`` (``.gif``
    with Pillow, ``.mp4`` with ffmpeg; default ``folder/animation.gif``). Fluid particles
    are coloured by ``field`` (``pressure``: the smoothed field; ``pressure-raw``: the
    multipliers λ; ``speed`` or ``density``), wall particles
    grey. Returns the path written; raises ``ValueError`` when there are no frames or no
    writer for the format."""
    from matplotlib import animation
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    data = load(folder)
    if data.n_frames == 0:
        raise ValueError(f"{folder} has no frames to animate")
    target = Path(output) if output is not None else Path(folder) / "animation.gif"
    suffix = target.suffix.lower()
    if suffix == ".gif":
        writer: Any = animation.PillowWriter(fps=fps)
    elif suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError("MP4 needs ffmpeg, which was not found; write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ValueError(f"unknown animation format {target.suffix!r} (use .gif or .mp4)")
    if fps < 1:
        raise ValueError(f"--fps must be at least 1, got {fps}")

    kinds = np.asarray(data.kinds)
    fluid = kinds == 0
    if field == "pressure":
        values = data.pressure if data.pressure_smoothed is None else data.pressure_smoothed
        label = "pressure (smoothed) [Pa]"
    elif field == "pressure-raw":
        values = data.pressure
        label = "pressure λ (raw multipliers) [Pa]"
    elif field == "density":
        values = data.density
        label = "density [kg/m³]"
    elif field == "speed":
        values = np.linalg.norm(data.velocities, axis=2)
        label = "speed [m/s]"
    else:
        raise ValueError(f"unknown field {field!r}")
    fv = values[:, fluid]
    finite = fv[np.isfinite(fv)]
    vmin = float(np.percentile(finite, 1.0)) if finite.size else 0.0
    vmax = float(np.percentile(finite, 99.0)) if finite.size else 1.0
    norm = Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1.0)

    pos = data.positions
    x0, x1, y0, y1 = bounds(list(pos))
    params = data.parameters
    dx = float(params.get("dx", params.get("spacing", (x1 - x0) / 100.0)))
    width_in = 6.0
    height_in = max(2.0, width_in * (y1 - y0) / max(x1 - x0, 1e-12) + 0.6)
    fig = Figure(figsize=(width_in + 1.2, height_in), layout="constrained")
    ax = fig.add_subplot()
    size = marker_size(width_in, x1 - x0, dx)
    ax.scatter(pos[0, ~fluid, 0], pos[0, ~fluid, 1], s=size, c="0.6", marker="s", linewidths=0)
    sc = ax.scatter(
        pos[0, fluid, 0],
        pos[0, fluid, 1],
        s=size,
        c=values[0, fluid],
        cmap="viridis",
        norm=norm,
        linewidths=0,
    )
    fig.colorbar(sc, ax=ax, label=label, shrink=0.8)
    ax.set_xlim(x0 - dx, x1 + dx)
    ax.set_ylim(y0 - dx, y1 + dx)
    ax.set_aspect("equal")
    title = ax.set_title("")

    tmp = target.with_name(f".{target.stem}.tmp{os.getpid()}{target.suffix}")
    try:
        with writer.saving(fig, str(tmp), dpi):
            for k in range(data.n_frames):
                sc.set_offsets(pos[k, fluid, :2])
                sc.set_array(values[k, fluid])
                title.set_text(f"t = {float(data.time[k]):.3f} s")
                writer.grab_frame()
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return target
