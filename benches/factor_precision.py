"""Cost of the standing wave's steps with the Cholesky factorisation in double or single
precision (``--solve-precision single`` against ``single-factor``), alternating, from the
same start.

    python benches/factor_precision.py --dx 0.01 --support 4 --steps 100 --threads 2
    python benches/factor_precision.py --relaxed benches/results/standing-wave-dx0.00833-support4-relaxed-core/relaxed_start.npz --dx 0.008333333333333333 --support 4 --core 0.5 --steps 50

With ``--relaxed FILE`` the wave starts from the relaxed still-water set kept in FILE
(whatever the parameters it was made with), stretched under the initial surface as
``--lattice relaxed`` does; otherwise from the square lattice. ``--core`` switches on the
core repulsion at the accurate preset's pressure for ``--dx``. Prints one row per run:
wall time of the steps, factorisation time, Newton and projection iterations, the
single-precision factorisations redone in double, and the energy error at the end.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from hpm_rs import scenes
from hpm_rs.scenes import relaxed_start
from hpm_rs.scenes.standing_wave import DEFAULTS, preset_parameters


def build(args: argparse.Namespace, single_factor: bool) -> Any:
    core: dict[str, Any] = {}
    if args.core > 0.0:
        p = preset_parameters("accurate", args.dx, args.dt)
        core = {"core_radius": args.core, "core_pressure": p["core_pressure"]}
    relaxed: dict[str, Any] = {}
    if args.relaxed:
        with np.load(args.relaxed, allow_pickle=False) as f:
            kept = np.array(f["positions"]), np.array(f["masses"])
        # Whatever parameters the set was made with: the start is the same for both runs.
        original = relaxed_start.read
        relaxed_start.read = lambda path, key: kept  # type: ignore[assignment]
        relaxed = {"lattice": "relaxed", "relaxed_start": args.relaxed}
    try:
        return scenes.standing_wave_simulation(
            spacing=args.dx,
            dt=args.dt,
            support=args.support,
            threads=args.threads,
            skin=args.skin,
            solve_precision="single-factor" if single_factor else "single",
            **core,
            **relaxed,
        )
    finally:
        if args.relaxed:
            relaxed_start.read = original  # type: ignore[assignment]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--support", type=float, default=2.5)
    ap.add_argument("--core", type=float, default=0.0, help="core radius in spacings (0: off)")
    ap.add_argument("--relaxed", default=None, help="relaxed_start.npz to start from")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--skin", type=float, default=DEFAULTS["skin"])
    ap.add_argument("--repeat", type=int, default=2, help="runs of each precision, alternating")
    args = ap.parse_args()
    print(
        "| factor | steps | wall [s] | factorisation [s] | factorisations | Newton/step "
        "| projection it./step | fallbacks | abs(E - E0)/E_wave |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    wave_energy = 1000.0 * 9.81 * 0.1**2 * 2.0 / 4.0
    for _ in range(args.repeat):
        for single in (False, True):
            sim = build(args, single)
            e0 = sim.last_diagnostics()["e_total"]
            t0 = time.perf_counter()
            sim.step(args.steps)
            wall = time.perf_counter() - t0
            d = sim.diagnostics()
            info = sim.info()
            newton = float(np.mean(d["newton_iterations"][1:]))
            solver = float(np.mean(d["solver_iterations"][1:]))
            de = abs(sim.last_diagnostics()["e_total"] - e0) / wave_energy
            print(
                f"| {'single' if single else 'double'} | {args.steps} | {wall:.1f} "
                f"| {sim.timers()['factorization']:.1f} | {info['factorizations']} "
                f"| {newton:.2f} | {solver:.2f} | {info['single_factor_fallbacks']} | {de:.1e} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
