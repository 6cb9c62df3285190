"""Cost per step against particle count, and the speed-up from a second thread (issue 4):
a benchmark script, not a test.

    python benches/speed/scaling.py [--dxs 0.02,0.01,0.005,0.0025] [--rebuilds 2] [--steps 6]

For each spacing it builds the paper's standing wave (2D, dt = 0.1·dx s, i.e. the paper's
1e-3 s at dx 0.01 and the same dt/dx elsewhere, as in the harness), takes ``warmup``
steps (lists, symbolic analysis and the first factor) and steps on to the next rebuild of
the neighbour lists. It then times whole rebuild cycles: at least ``steps`` steps and at
least ``rebuilds`` list rebuilds, ending with the step that rebuilt, so that the list
rebuilds and the symbolic analyses they bring (kept across one rebuild by default) are
paid for in their share. It reports seconds per step, Newton iterations per step and the
phase split. The fitted
exponent of cost per step against N (log–log, least squares) is printed, and, for the
spacing given by ``--threads-dx``, the ratio of the 1-thread to the 2-thread time.
Writes ``benches/results/scaling/scaling.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
from hpm_rs.scenes import standing_wave_simulation

OUT = Path(__file__).resolve().parents[1] / "results" / "scaling"


MAX_STEPS = 400
"""Most steps a measurement takes while waiting for list rebuilds."""


def _rebuilds(sim: Any) -> int:
    return int(dict(sim.info())["neighbor_rebuilds"])


def measure(dx: float, steps: int, warmup: int, threads: int, rebuilds: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    sim = standing_wave_simulation(spacing=dx, dt=0.1 * dx, threads=threads)
    setup = time.perf_counter() - t0
    sim.step(warmup)
    start = _rebuilds(sim)
    while _rebuilds(sim) == start and sim.step_count < MAX_STEPS:
        sim.step(1)
    before = dict(sim.timers())
    info0 = dict(sim.info())
    h0 = len(sim.diagnostics()["newton_iterations"])
    first = sim.step_count
    r0 = int(info0["neighbor_rebuilds"])
    t0 = time.perf_counter()
    # Whole cycles: at least `steps` steps and `rebuilds` rebuilds, ending with a step that
    # rebuilt the lists.
    rebuilt = False
    while sim.step_count - first < MAX_STEPS and not (
        sim.step_count - first >= steps and _rebuilds(sim) - r0 >= rebuilds and rebuilt
    ):
        r = _rebuilds(sim)
        sim.step(1)
        rebuilt = _rebuilds(sim) > r
    wall = time.perf_counter() - t0
    steps = sim.step_count - first
    info1 = dict(sim.info())
    after = dict(sim.timers())
    newton = np.asarray(sim.diagnostics()["newton_iterations"])[h0:]
    phases = {k: (after[k] - before.get(k, 0.0)) / steps for k in after}
    return {
        "dx": dx,
        "dt": 0.1 * dx,
        "threads": threads,
        "particles": int(sim.n_fluid),
        "setup_s": setup,
        "seconds_per_step": wall / steps,
        "newton_per_step": float(np.mean(newton)),
        "phases_per_step": phases,
        "steps_timed": steps,
        "list_rebuilds": int(info1["neighbor_rebuilds"]) - r0,
        "symbolic_analyses": int(info1["symbolic_analyses"]) - int(info0["symbolic_analyses"]),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dxs", default="0.02,0.01,0.005,0.0025")
    parser.add_argument("--steps", type=int, default=6, help="fewest steps timed (6)")
    parser.add_argument(
        "--rebuilds", type=int, default=2, help="fewest list rebuilds in the timed window (2)"
    )
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--threads-dx", type=float, default=0.01)
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    rows = []
    for dx in (float(x) for x in args.dxs.split(",")):
        r = measure(dx, args.steps, args.warmup, 2, args.rebuilds)
        rows.append(r)
        print(
            f"dx {dx:<7g} N {r['particles']:>7d}  {r['seconds_per_step']:.3f} s/step  "
            f"{1e6 * r['seconds_per_step'] / r['particles']:.1f} µs/particle-step  "
            f"Newton {r['newton_per_step']:.1f}  ({r['steps_timed']} steps, "
            f"{r['list_rebuilds']} rebuilds, {r['symbolic_analyses']} analyses)",
            flush=True,
        )
    n = np.array([r["particles"] for r in rows], dtype=float)
    c = np.array([r["seconds_per_step"] / max(r["newton_per_step"], 1.0) for r in rows])
    c_raw = np.array([r["seconds_per_step"] for r in rows])
    expo_raw = float(np.polyfit(np.log(n), np.log(c_raw), 1)[0]) if len(rows) > 1 else None
    expo = float(np.polyfit(np.log(n), np.log(c), 1)[0]) if len(rows) > 1 else None
    one = measure(args.threads_dx, args.steps, args.warmup, 1, args.rebuilds)
    two = measure(args.threads_dx, args.steps, args.warmup, 2, args.rebuilds)
    speedup = one["seconds_per_step"] / two["seconds_per_step"]
    result = {
        "machine": f"{os.cpu_count()}-core {platform.machine()}, {platform.node()}",
        "rows": rows,
        "exponent_cost_per_step": expo_raw,
        "exponent_cost_per_newton_iteration": expo,
        "threads": {"one": one, "two": two, "speedup": speedup},
    }
    (OUT / "scaling.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"cost per step ∝ N^{expo_raw:.2f} (per Newton iteration: N^{expo:.2f})")
    print(
        f"dx {args.threads_dx:g}: 1 thread {one['seconds_per_step']:.3f} s/step, 2 threads "
        f"{two['seconds_per_step']:.3f} s/step: speed-up {speedup:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
