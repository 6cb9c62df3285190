"""``hpm-rs run TARGET [flags]`` (a built-in scene or a TOML scene file) and ``hpm-rs resume
DIR``.

``run`` takes the target first and hands the rest of the command line to the target's own
parser: a scene's flags are those of its :class:`~hpm_rs.scenes.SceneSpec` and of
:class:`~hpm_rs.options.RunOptions` (``hpm-rs run NAME --help`` lists them); a scene file
takes ``--out``, ``--threads`` and ``--quiet``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

from .. import flags, scenes
from ..run import runner
from ..util import describe, error, setup_logging

__all__ = ["RunRequest", "add", "parse_run", "resume_command", "run_command", "scene_parser"]


def _targets() -> str:
    width = max(len(n) for n in scenes.SCENES)
    lines = [f"  {n:<{width}}  {s.description}" for n, s in sorted(scenes.SCENES.items())]
    return "scenes:\n" + "\n".join(lines) + "\n\nor a scene file: hpm-rs run FILE.toml"


def add(sub: Any) -> None:
    """Adds ``run`` and ``resume`` to the subcommands."""
    run = sub.add_parser(
        "run",
        help="run a built-in scene (or a scene file: hpm-rs run FILE.toml) and write its results",
        description="Run a built-in scene (hpm-rs run NAME --help lists its flags) or a TOML "
        "scene file (docs/scene-files.md), and write timeseries.csv, summary.json, plots, "
        "frames and checkpoint.npz into the output folder.",
        epilog=_targets(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("target", metavar="SCENE|FILE", help="a built-in scene or a .toml file")
    run.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)

    res = sub.add_parser("resume", help="continue a run from the checkpoint in its folder")
    res.add_argument("folder", type=Path, help="the run folder (holds checkpoint.npz)")
    res.add_argument("--t-end", type=flags.NON_NEGATIVE, default=None, help="new end time, s")
    res.add_argument("--threads", type=flags.THREADS, default=None, help="worker threads, 0 = all")
    res.add_argument(
        "--checkpoint-every",
        type=flags.WHOLE,
        default=None,
        metavar="N",
        help="checkpoint interval in steps (0: only when the run ends)",
    )
    res.add_argument("--quiet", action="store_true", help="no progress on stderr")


def scene_parser(spec: scenes.SceneSpec, command: str = "run") -> argparse.ArgumentParser:
    """The parser of ``hpm-rs run NAME``: the scene's flags, the run options, ``--out`` and
    ``--quiet``."""
    parser = spec.parser(prog=f"hpm-rs {command} {spec.name}")
    parser.add_argument("--out", type=Path, default=None, help=f"output folder (out/{spec.name})")
    _common_flags(parser)
    return parser


def _common_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace another run's outputs in the output folder (refused without it)",
    )


def is_scene_file(target: str) -> bool:
    return target.endswith(".toml") or Path(target).is_file()


class RunRequest(NamedTuple):
    """What ``hpm-rs run`` was asked."""

    spec: scenes.SceneSpec
    params: dict[str, Any]
    out: Path
    quiet: bool
    force: bool


def parse_run(target: str, rest: Sequence[str]) -> RunRequest:
    """``hpm-rs run TARGET REST…`` as a :class:`RunRequest`. Raises
    :class:`~hpm_rs.scenes.SceneFileError` for a bad scene file and ``SystemExit`` (through
    argparse) for bad flags or an unknown scene."""
    spec = scenes.SCENES.get(target)
    if spec is not None:
        args = scene_parser(spec).parse_args(list(rest))
        out = args.out if args.out is not None else Path("out") / spec.name
        params = {**spec.run_parameters(args), "out": str(out)}
        return RunRequest(spec, params, out, args.quiet, args.force)
    if not is_scene_file(target):
        known = ", ".join(sorted(scenes.SCENES))
        raise argparse.ArgumentError(
            None, f"unknown scene {target!r} (a scene file FILE.toml or one of: {known})"
        )
    parser = flags.Parser(prog=f"hpm-rs run {target}", description="run a scene file")
    parser.add_argument("--out", type=Path, default=None, help="output folder ([output] dir)")
    parser.add_argument(
        "--threads", type=flags.THREADS, default=None, help="worker threads, 0 = all"
    )
    _common_flags(parser)
    args = parser.parse_args(list(rest))
    loaded = scenes.load_scene(target)
    stem = Path(target).stem
    out = (
        args.out
        if args.out is not None
        else Path(loaded.out)
        if loaded.out is not None
        else Path("out") / stem
    )
    params = {**loaded.params, "out": str(out)}
    if args.threads is not None:
        params["threads"] = args.threads
    return RunRequest(loaded.spec, params, out, args.quiet, args.force)


def run_command(args: argparse.Namespace) -> int:
    try:
        req = parse_run(args.target, args.rest)
    except (scenes.SceneFileError, argparse.ArgumentError, ValueError) as exc:
        # A scene file's error names its file and line; a flag's its name and value.
        error(str(exc))
        return 2
    except Exception as exc:  # noqa: BLE001 - set-up from the flags ends in one line too
        error(f"cannot set up the run: {describe(exc)}")
        return 2
    setup_logging(req.quiet)
    return runner.run(
        req.spec,
        req.params,
        req.out,
        quiet=req.quiet,
        checkpoint_every=int(req.params.get("checkpoint_every") or 0),
        force=req.force,
    )


def resume_command(args: argparse.Namespace) -> int:
    setup_logging(args.quiet)
    return runner.resume(
        args.folder,
        t_end=args.t_end,
        threads=args.threads,
        quiet=args.quiet,
        checkpoint_every=args.checkpoint_every,
    )
