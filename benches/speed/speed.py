"""Milliseconds per step, phase by phase, of the paper's standing wave (issue 30).

    python benches/speed/speed.py [--steps 200] [--threads 2] [--dx 0.01] [--preset paper]
                            [--call 10] [--tolerance T] [--skin S] [--cholmod]
                            [--csv benches/results/speed/speed.csv]

Builds the scene as ``hpm-rs run standing-wave --lattice square`` does (its defaults, or
``--preset``; the relaxed start of the accurate preset is a set-up cost, left out), steps it ``--steps`` steps from the start in calls of ``--call`` (the list rebuilds, the
symbolic analyses and the first factor are all inside the window), and prints the wall
time per step beside the core's own phase timers, the Newton iterations and the linear
solves per step. With ``--cholmod`` (needs ``scikit-sparse``, see ``benches/README.md``) it
also factors the run's last Newton matrix with CHOLMOD (supernodal, ``nesdis``, double
precision; best of 3) as the yardstick. Appends one row to the CSV with the date, the
commit, the CPU model and its cores, and the thread count.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from hpm_rs import scenes
from hpm_rs.run.runner import scene_parameters

BENCHES = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCHES))  # benches/machine.py
from machine import commit, cpu_model

PHASES = (
    "neighbor_search",
    "symbolic_analysis",
    "geometry",
    "assembly",
    "factorization",
    "solves",
    "newton_density",
    "kicks",
    "diagnostics",
)


def cholmod_ms(sim: Any) -> float | None:
    try:
        import scipy.sparse as sp
        from sksparse import cholmod
    except ImportError:
        return None
    indptr, indices, data = sim.newton_matrix()
    a = sp.csc_matrix((data, indices, indptr))
    sym = cholmod.analyze(a, mode="supernodal", ordering_method="nesdis")
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        sym.cholesky(a)
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--call", type=int, default=10, help="steps per call of Simulation.step")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--preset", choices=("paper", "accurate"), default=None)
    ap.add_argument(
        "--tolerance", type=float, default=None, help="Newton tolerance (the default's)"
    )
    ap.add_argument("--skin", type=float, default=None, help="Verlet skin (the default's)")
    ap.add_argument("--cholmod", action="store_true")
    ap.add_argument("--csv", default=str(BENCHES / "results" / "speed" / "speed.csv"))
    args = ap.parse_args()

    # The scene's parameters as `hpm-rs run standing-wave` resolves them (its preset, its
    # Newton tolerance), from the square lattice: a relaxed start is a set-up cost.
    over: dict[str, Any] = {"dx": args.dx, "dt": 1e-3 * args.dx / 0.01, "threads": args.threads}
    over["lattice"] = "square"
    for name in ("preset", "tolerance", "skin"):
        if getattr(args, name) is not None:
            over[name] = getattr(args, name)
    spec = scenes.SCENES["standing-wave"]
    params = scene_parameters(spec, over)
    sim = spec.build(params)
    before = dict(sim.timers())
    t0 = time.perf_counter()
    done = 0
    while done < args.steps:
        n = min(args.call, args.steps - done)
        sim.step(n)
        done += n
    wall = time.perf_counter() - t0
    timers = {k: float(v) - float(before[k]) for k, v in dict(sim.timers()).items()}
    info = dict(sim.info())
    diag = sim.diagnostics()
    per = 1e3 / done
    row: dict[str, Any] = {
        "date": datetime.date.today().isoformat(),
        "commit": commit(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "threads": args.threads,
        "dx": args.dx,
        "preset": params["preset"],
        "tolerance": float(info["tolerance"]),
        "skin": float(info["skin"]),
        "particles": int(info["n_fluid"]),
        "steps": done,
        "ms_per_step": round(wall * per, 2),
    }
    for k in PHASES:
        row[k] = round(timers[k] * per, 2)
    row["other"] = round(wall * per - sum(timers[k] * per for k in PHASES), 2)
    row["newton_per_step"] = round(float(np.mean(diag["newton_iterations"])), 3)
    row["solves_per_step"] = round(float(np.mean(diag["solver_iterations"])), 3)
    row["factorizations"] = int(info["factorizations"])
    row["rebuilds"] = int(info["neighbor_rebuilds"])
    row["factor_nnz"] = int(info["factor_nnz"])
    chol = cholmod_ms(sim) if args.cholmod else None
    row["cholmod_factor_ms"] = "" if chol is None else round(chol, 1)

    width = max(len(k) for k in row)
    for k, v in row.items():
        print(f"{k:<{width}}  {v}")
    path = Path(args.csv)
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)
    print(f"appended to {path}")


if __name__ == "__main__":
    main()
