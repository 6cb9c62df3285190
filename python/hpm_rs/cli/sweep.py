"""``hpm-rs sweep SCENE --param K=V1,V2 … --out DIR``: a parameter grid on Dask distributed
(:mod:`hpm_rs.run.sweep`), gathered into ``DIR/sweep.csv``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .. import flags
from ..run import sweep
from ..util import error

__all__ = ["add", "sweep_command"]


def add(sub: Any) -> None:
    sw = sub.add_parser(
        "sweep",
        help="run a parameter grid on Dask distributed and gather sweep.csv",
        description="Runs every combination of the --param values of SCENE (a built-in scene "
        "or a scene file) on a Dask cluster, each in a worker process through the same code "
        "as `hpm-rs run`, and writes DIR/sweep.csv (parameters, exit code, wall time, errors).",
    )
    sw.add_argument("scene", help="a built-in scene name or a scene file (.toml)")
    sw.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="a parameter and its values (repeat for a grid), e.g. dx=0.04,0.02",
    )
    sw.add_argument("--out", type=Path, required=True, help="output folder")
    sw.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a running Dask scheduler, e.g. tcp://host:8786 (default: a local cluster)",
    )
    sw.add_argument(
        "--workers",
        type=flags.Number(int, 0, note="0: one per core"),
        default=0,
        help="local cluster: worker processes (0: one per core)",
    )
    sw.add_argument(
        "--threads-per-run",
        type=flags.THREADS,
        default=1,
        help="core threads of each run, 0 = all (1)",
    )
    sw.add_argument(
        "--connect-timeout",
        type=flags.POSITIVE,
        default=10.0,
        metavar="S",
        help="give up on a scheduler that does not answer within S seconds (10)",
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument(
        "--force", action="store_true", help="replace the sweep already in the output folder"
    )


def sweep_command(args: argparse.Namespace) -> int:
    try:
        grid = sweep.parse_grid(args.param)
        return sweep.sweep(
            args.scene,
            grid,
            args.out,
            scheduler=args.scheduler,
            workers=args.workers,
            threads=args.threads_per_run,
            connect_timeout=args.connect_timeout,
            quiet=args.quiet,
            force=args.force,
        )
    except sweep.SweepError as exc:
        error(str(exc))
        return 2
