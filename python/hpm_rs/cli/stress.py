"""``hpm-rs stress TARGET [flags]``: the numerical-stability battery
(:mod:`hpm_rs.run.stress`) of a built-in scene or a scene file."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

from .. import _core, flags, scenes
from ..run import stress
from ..run.folder import FolderRefused, claim
from ..util import describe, error

__all__ = ["add", "add_battery_arguments", "stress_command"]


def add(sub: Any) -> None:
    st = sub.add_parser(
        "stress",
        help="reversibility, energy drift, dt limit and residuals of a scene",
        description="Run the stability battery of a built-in scene (hpm-rs stress NAME --help "
        "lists its flags) or a scene file, and write stress.json and stress.txt.",
    )
    st.add_argument("target", metavar="SCENE|FILE", help="a built-in scene or a .toml file")
    st.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def add_battery_arguments(parser: argparse.ArgumentParser) -> None:
    """The battery's own flags."""
    parser.add_argument(
        "--reverse-steps", type=flags.COUNT, default=1000, help="steps forward and back (1000)"
    )
    parser.add_argument(
        "--long-t",
        type=flags.POSITIVE,
        default=10.0,
        help="simulated time of the drift run, s (10)",
    )
    parser.add_argument(
        "--probe-t",
        type=flags.POSITIVE,
        default=0.5,
        help="simulated time of each dt probe, s (0.5)",
    )
    parser.add_argument(
        "--energy-threshold",
        type=flags.POSITIVE,
        default=0.1,
        help="energy error (of the scale) that counts as unstable in a probe (0.1)",
    )
    parser.add_argument(
        "--skip",
        action="append",
        default=[],
        choices=("reversibility", "energy", "dt"),
        help="leave out a part of the battery (repeatable)",
    )


def _parser(prog: str, spec: scenes.SceneSpec | None) -> argparse.ArgumentParser:
    if spec is not None:
        parser = spec.parser(prog=prog, run=False)
        parser.add_argument(
            "--dt", type=flags.POSITIVE, default=None, help=f"time step, s ({spec.dt_help()})"
        )
        default_threads: int | None = 0
    else:
        parser = flags.Parser(prog=prog, description="stress a scene file")
        default_threads = None
    add_battery_arguments(parser)
    parser.add_argument(
        "--threads", type=flags.THREADS, default=default_threads, help="worker threads, 0 = all"
    )
    parser.add_argument("--out", type=Path, default=None, help="output folder (out/stress-NAME)")
    parser.add_argument("--quiet", action="store_true", help="no report on stdout")
    parser.add_argument(
        "--force", action="store_true", help="replace another run's outputs in the folder"
    )
    return parser


def stress_command(args: argparse.Namespace) -> int:
    target = args.target
    spec = scenes.SCENES.get(target)
    if spec is not None:
        a = _parser(f"hpm-rs stress {target}", spec).parse_args(args.rest)
        params = {**spec.parameters(a), "dt": a.dt, "threads": a.threads}
        if params["dt"] is None:
            params["dt"] = spec.step_for(params)
        name = target
    elif target.endswith(".toml") or Path(target).is_file():
        a = _parser(f"hpm-rs stress {target}", None).parse_args(args.rest)
        try:
            loaded = scenes.load_scene(target)
        except scenes.SceneFileError as exc:
            error(str(exc))
            return 2
        spec, params, name = loaded.spec, dict(loaded.params), Path(target).stem
        if a.threads is not None:
            params["threads"] = a.threads
    else:
        error(
            f"unknown scene {target!r} (a scene file or one of: {', '.join(sorted(scenes.SCENES))})"
        )
        return 2
    out = a.out if a.out is not None else Path("out") / f"stress-{name}"
    dt = params.get("dt")
    if not flags.POSITIVE.accepts(dt):  # a scene file's step, or one a scene derived
        error(f"--dt must be {flags.POSITIVE.describe()}, got {dt}")
        return 2
    try:
        created = claim(out, force=a.force)
    except FolderRefused as exc:
        error(str(exc))
        return 2
    code = _run_battery(spec, params, out, a)
    if code != 0 and created is not None:
        # The battery writes only when it is done: a failed one made only the folder.
        shutil.rmtree(created, ignore_errors=True)
    return code


def _run_battery(
    spec: scenes.SceneSpec, params: dict[str, Any], out: Path, args: argparse.Namespace
) -> int:
    try:
        result = stress.stress(
            spec,
            params,
            out,
            reverse_steps=args.reverse_steps,
            long_t=args.long_t,
            probe_t=args.probe_t,
            energy_threshold=args.energy_threshold,
            skip=tuple(args.skip),
        )
    except KeyboardInterrupt:
        error("interrupted (Ctrl-C)")
        return 1
    except (ValueError, _core.SimulationError, OSError) as exc:
        error(describe(exc))
        return 2
    if not args.quiet:
        print(stress.report(result), end="")
    return 0
