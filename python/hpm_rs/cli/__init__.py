"""The ``hpm-rs`` command line (also ``python -m hpm_rs``).

* ``hpm-rs list`` — the built-in scenes;
* ``hpm-rs run NAME [flags]`` — run one (``timeseries.csv``, ``summary.json``, PNG plots,
  ``checkpoint.npz``; ``hpm-rs run NAME --help`` lists its flags); ``hpm-rs run FILE.toml``
  runs a scene file (:mod:`hpm_rs.scenes.loader`);
* ``hpm-rs resume DIR [--t-end T]`` — continue a run from its checkpoint, bit for bit;
* ``hpm-rs stress NAME|FILE`` — the numerical-stability battery;
* ``hpm-rs scene NAME`` — print a built-in scene as a scene file;
* ``hpm-rs plot DIR`` / ``hpm-rs animate DIR`` — re-draw a run's plots, animate its frames;
* ``hpm-rs sweep SCENE --param K=V1,V2 … --out DIR`` — a parameter grid on Dask.

Exit codes: 0 success, 1 interrupted (Ctrl-C or SIGTERM; the last good state is written),
2 invalid input or a failed step (whatever was gathered up to the failure is written, with
``"error"`` in ``summary.json``; a run refused before its first step, by a flag, the size
estimate or its scene's set-up, leaves nothing behind).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .. import flags, scenes
from .._core import __version__
from . import run, stress, sweep, workflow

__all__ = ["build_parser", "main"]

EPILOG = (
    "exit codes: 0 success; 1 interrupted (Ctrl-C or SIGTERM; the last good state is "
    "written); 2 invalid input or a failed step"
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hpm-rs`` (the subcommands; a scene's own flags are parsed
    by its parser, :func:`hpm_rs.cli.run.scene_parser`)."""
    parser = flags.Parser(
        prog="hpm-rs",
        description="Hamiltonian particle method (Suzuki & Koshizuka): incompressible "
        "free-surface flow and elastic solids.",
        epilog=EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"hpm-rs {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("list", help="name the built-in scenes")
    run.add(sub)
    stress.add(sub)
    workflow.add(sub)
    sweep.add(sub)
    return parser


COMMANDS = {
    "run": run.run_command,
    "resume": run.resume_command,
    "stress": stress.stress_command,
    "scene": workflow.scene_command,
    "plot": workflow.plot_command,
    "animate": workflow.animate_command,
    "sweep": sweep.sweep_command,
}


def _list(args: argparse.Namespace) -> int:
    width = max(len(name) for name in scenes.SCENES)
    for name, spec in sorted(scenes.SCENES.items()):
        print(f"{name:<{width}}  {spec.description}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hpm-rs`` and ``python -m hpm_rs``; returns the exit code (2 for a
    flag refused while the command line is read, after its one error line; 0 after
    ``--help``)."""
    try:
        args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
        if args.command == "list":
            return _list(args)
        return COMMANDS[args.command](args)
    except SystemExit as exc:  # argparse: --help, --version, or a refused flag
        return exc.code if isinstance(exc.code, int) else 2
