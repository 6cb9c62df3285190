"""The workflow subcommands of ``hpm-rs``: ``scene NAME [-o FILE]`` (a built-in scene as a
scene file), ``plot DIR`` (re-draw a run's plots) and ``animate DIR`` (its frames as a GIF
or MP4)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .. import flags, plotting, scenes
from ..util import atomic_write, describe, error

__all__ = ["add", "animate_command", "plot_command", "scene_command"]


def add(sub: Any) -> None:
    """Adds ``scene``, ``plot`` and ``animate`` to the subcommands."""
    sc = sub.add_parser("scene", help="print a built-in scene as a TOML scene file")
    sc.add_argument("name", help="the scene (hpm-rs list)")
    sc.add_argument("-o", "--output", type=Path, default=None, help="write to FILE, not stdout")

    pl = sub.add_parser("plot", help="re-draw the plots of a run folder")
    pl.add_argument("folder", type=Path, help="the run folder")

    an = sub.add_parser("animate", help="animate the frames of a run (GIF, or MP4 with ffmpeg)")
    an.add_argument("folder", type=Path, help="the run folder (with run.h5 or frames.pvd)")
    an.add_argument(
        "-o", "--output", type=Path, default=None, help="FILE.gif or FILE.mp4 (DIR/animation.gif)"
    )
    an.add_argument("--fps", type=flags.COUNT, default=15, help="frames per second (15)")
    an.add_argument(
        "--field",
        choices=("pressure", "pressure-raw", "speed", "density"),
        default="pressure",
        help="colour of the fluid particles: pressure (smoothed), pressure-raw (the multipliers λ), "
        "speed or density (pressure)",
    )
    an.add_argument("--quiet", action="store_true", help="no messages")


def scene_command(args: argparse.Namespace) -> int:
    try:
        text = scenes.scene_toml(args.name)
    except ValueError as exc:
        error(str(exc))
        return 2
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        atomic_write(Path(args.output), lambda fh: fh.write(text.encode()))
    except OSError as exc:
        error(f"cannot write {args.output}: {describe(exc)}")
        return 2
    return 0


def plot_command(args: argparse.Namespace) -> int:
    try:
        written = plotting.redraw(args.folder)
    except ValueError as exc:
        error(str(exc))
        return 2
    for name in written:
        print(Path(args.folder) / name)
    return 0


def animate_command(args: argparse.Namespace) -> int:
    try:
        path = plotting.animate(args.folder, args.output, fps=args.fps, field=args.field)
    except (ValueError, OSError, RuntimeError) as exc:
        error(describe(exc) if not isinstance(exc, ValueError) else str(exc))
        return 2
    print(path)
    return 0
