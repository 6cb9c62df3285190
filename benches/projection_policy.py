"""The deferred momentum projection (SHAKE form) and the lagged factor on the paper's case:
ms per step, per phase, Newton iterations and factorisations, interleaved rounds.

    python benches/projection_policy.py [--dx 0.01] [--steps 60] [--rounds 2] [--threads 2]

Prints one row per configuration and round; run on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import subprocess
import time

import numpy as np
from hpm_rs import scenes
from machine import cpu_model

CONFIGS = [
    ("every-step", 0),
    ("deferred", 0),
    ("deferred", 4),
    ("deferred", 6),
    ("every-step", 6),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(
        f"# {cpu_model()}, {args.threads} threads, commit {commit}, dx {args.dx}, {args.steps} steps"
    )
    print("round projection refactor ms/step factor solves density newton factorisations")
    for r in range(args.rounds):
        for projection, refactor in CONFIGS:
            sim = scenes.standing_wave_simulation(
                spacing=args.dx,
                dt=1e-3,
                projection=projection,
                refactor_newton=refactor,
                threads=args.threads,
            )
            sim.step(5)
            before = dict(sim.timers())
            f0 = sim.info()["factorizations"]
            t0 = time.perf_counter()
            # Chunks of 5 steps: the standing wave's sampling interval (0.005 s).
            for _ in range(args.steps // 5):
                sim.step(5)
            wall = time.perf_counter() - t0
            after = dict(sim.timers())
            per = {k: 1000 * (after[k] - before.get(k, 0.0)) / args.steps for k in after}
            d = sim.diagnostics()
            newton = float(np.mean(d["newton_iterations"][-args.steps :]))
            print(
                f"{r} {projection:10s} {refactor:2d} {1000 * wall / args.steps:8.1f} "
                f"{per['factorization']:7.1f} {per['solves']:7.1f} {per['newton_density']:7.1f} "
                f"{newton:5.2f} {sim.info()['factorizations'] - f0:4d}",
                flush=True,
            )


if __name__ == "__main__":
    main()
