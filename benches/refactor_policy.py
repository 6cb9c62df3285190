"""Cost of the lagged-factor policies (``refactor_newton``) on the standing wave: a
benchmark script, not a test.

    python benches/refactor_policy.py [--preset accurate] [--dx 0.01] [--steps 100]
        [--values 0,2,4,6] [--relaxed-from RUN/relaxed_start.npz]
        [--relax-time 0.1] [--solve-precision single-factor] [--threads 2]

Builds the standing wave of ``--preset``, then for each value of ``refactor_newton`` (0
refactorises after every step) steps ``--steps`` steps and prints the wall time, the
factorisations, Newton iterations and linear solves, and the phase split.

Every value starts from the same relaxed set: the one of ``--relaxed-from`` (the
``relaxed_start.npz`` of a run of the same preset, e.g. the committed
``benches/results/standing-wave-dx0.01-accurate-single-factor``), or else one relaxed
once for ``--relax-time`` and kept in ``benches/results/tmp-refactor/``. The counts are
deterministic; the times are this machine's.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from hpm_rs.scenes import preset_parameters, standing_wave_simulation

KEEP = Path(__file__).resolve().parent / "results" / "tmp-refactor"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="accurate")
    parser.add_argument("--dx", type=float, default=0.01)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--values", default="0,2,4,6")
    parser.add_argument("--relaxed-from", type=Path, default=None)
    parser.add_argument("--relax-time", type=float, default=0.1)
    parser.add_argument("--solve-precision", default="single-factor")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    preset = preset_parameters(args.preset, args.dx, args.dt)
    common = {
        "spacing": args.dx,
        "dt": args.dt,
        "support": preset["support"],
        "lattice": preset["lattice"],
        "core_radius": preset["core_radius"],
        "core_pressure": preset["core_pressure"],
        "threads": args.threads,
    }
    # Only the precision: the skin stays the function's default, the policy varies below.
    precision = {"solve_precision": args.solve_precision}
    if args.relaxed_from is not None:
        source = args.relaxed_from
        relax_time = 2.0  # the scenes' default, which the preset's runs use
    else:
        KEEP.mkdir(parents=True, exist_ok=True)
        source = KEEP / f"{args.preset}-dx{args.dx:g}-rx{args.relax_time:g}.npz"
        relax_time = args.relax_time
        # Relaxed once, with the default policy; every value below takes this set.
        standing_wave_simulation(**common, **precision, relax_time=relax_time, relaxed_start=source)
    print(
        f"preset {args.preset}, dx {args.dx:g}, dt {args.dt:g}, {args.steps} steps, "
        f"{args.threads} threads, {args.solve_precision}, relaxed set {source}"
    )
    print(
        f"{'refactor_newton':>15} {'wall s':>8} {'factor.':>8} {'Newton':>7} {'solves':>7}"
        f" {'fact. s':>8} {'asm s':>7} {'solve s':>8} {'dens. s':>8}"
    )
    scratch = Path(tempfile.mkdtemp())
    for value in (int(v) for v in args.values.split(",")):
        sim = standing_wave_simulation(
            **common,
            **precision,
            relax_time=relax_time,
            relaxed_from=source,
            relaxed_start=scratch / f"{value}.npz",
            refactor_newton=value,
        )
        f0 = int(dict(sim.info())["factorizations"])
        t0 = time.perf_counter()
        sim.step(args.steps)
        wall = time.perf_counter() - t0
        d = sim.diagnostics()
        t = dict(sim.timers())
        print(
            f"{value:>15} {wall:8.2f} {int(dict(sim.info())['factorizations']) - f0:>8}"
            f" {int(d['newton_iterations'][1:].sum()):>7} {int(d['solver_iterations'][1:].sum()):>7}"
            f" {t['factorization']:8.2f} {t['assembly']:7.2f} {t['solves']:8.2f}"
            f" {t['newton_density']:8.2f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
