"""Single-step energy jumps of a standing-wave run and the particles behind them: a
diagnostic script, not a test.

    python benches/energy_jumps.py RUN_FOLDER FIRST LAST [--threshold 1.5e-5] [--threads 1]

RUN_FOLDER is an `hpm-rs run standing-wave` folder (its `summary.json` gives the
parameters; with `--lattice relaxed` its `relaxed_start.npz` is copied to a temporary folder
first, so it is never rewritten). The run is replayed from its start, which gives the same
trajectory bit for bit for any thread count, to step FIRST; then each step to LAST is taken
alone. For every step whose total energy changes by more than the threshold (a fraction of
the wave energy ρgA²λ/4) it prints the six particles whose acceleration changed most from the
step before, with their nearest-neighbour distance before and after the step, their height
above the bottom and their pressure.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from hpm_rs import scenes
from saved_runs import run_parameters


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("first", type=int)
    parser.add_argument("last", type=int)
    parser.add_argument("--threshold", type=float, default=1.5e-5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    params = run_parameters(json.loads((args.folder / "summary.json").read_text())["parameters"])
    params["threads"] = args.threads
    tmp = Path(tempfile.mkdtemp())
    kept = args.folder / "relaxed_start.npz"
    if kept.is_file():
        shutil.copy(kept, tmp / kept.name)
    sim = scenes.SCENES["standing-wave"].build_in(params, tmp)
    e_wave = 1000.0 * 9.81 * params["amplitude"] ** 2 * params["wavelength"] / 4.0
    dx, dt, depth = params["dx"], params["dt"], params["depth"]
    box = float(params["wavelength"])
    t0 = time.perf_counter()
    sim.step(args.first)
    print(f"replayed {args.first} steps in {time.perf_counter() - t0:.0f} s", flush=True)

    def nearest(q: np.ndarray, i: int) -> tuple[float, int]:
        d = q - q[i]
        d[:, 0] -= box * np.round(d[:, 0] / box)
        r = np.hypot(d[:, 0], d[:, 1])
        r[i] = np.inf
        j = int(np.argmin(r))
        return float(r[j]), j

    q0, v0, lam0 = (np.array(a) for a in (sim.positions, sim.velocities, sim.pressure))
    a_prev = None
    for step in range(args.first, args.last):
        sim.step(1)
        q1, v1, lam1 = (np.array(a) for a in (sim.positions, sim.velocities, sim.pressure))
        d = sim.diagnostics()
        e = np.asarray(d["e_total"])
        jump = (e[-1] - e[-2]) / e_wave
        a = (v1 - v0) / dt
        if a_prev is not None and abs(jump) > args.threshold:
            jerk = np.linalg.norm(a - a_prev, axis=1)
            print(
                f"step {step + 1}: ΔE/E_wave {jump:+.2e}, Newton {d['newton_iterations'][-1]:.0f}, "
                f"jerk median {np.median(jerk):.3g} m/s²"
            )
            for i in np.argsort(-jerk)[:6]:
                r0, j = nearest(q0, int(i))
                r1, _ = nearest(q1, int(i))
                print(
                    f"  particle {i}: jerk {jerk[i]:.3g} m/s², speed {np.linalg.norm(v1[i]):.3f} m/s, "
                    f"nearest {r0 / dx:.3f} -> {r1 / dx:.3f} dx (particle {j}), "
                    f"height {(q0[i, 1] + depth) / dx:.1f} dx, λ {lam0[i]:.0f} -> {lam1[i]:.0f} Pa"
                )
        a_prev, q0, v0, lam0 = a, q1, v1, lam1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
