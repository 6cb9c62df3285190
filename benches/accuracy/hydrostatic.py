"""The hydrostatic tank: pressure against ρ g depth, point by point (issue 32).

    python benches/accuracy/hydrostatic.py [--dxs 0.04,0.02] [--presets accurate,paper] [--steps 200]

The standing-wave tank (depth 1 m, width 2 m, periodic in x, planar bottom) with a flat
surface (``--amplitude 0``), built as ``hpm-rs run standing-wave --amplitude 0 --dx DX
--preset P`` builds it (the accurate preset relaxes first, or reads its relaxed start from
the user cache), stepped ``--steps`` steps. For the particles more than two support radii
below the surface and above the wall's layers it prints the error of the raw multipliers
λ and of the kernel-smoothed pressure against ρ g (0 − y), largest and RMS, relative to
ρ g h at the bottom, and the kinetic energy left (relative to the paper's wave energy).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
from hpm_rs import scenes
from hpm_rs.run.runner import scene_parameters

RHO, G, DEPTH = 1000.0, 9.81, 1.0
WAVE_ENERGY = RHO * G * 0.1**2 * 2.0 / 4.0


def measure(dx: float, preset: str, steps: int, threads: int) -> dict[str, float]:
    spec = scenes.SCENES["standing-wave"]
    params = scene_parameters(
        spec, {"dx": dx, "amplitude": 0.0, "preset": preset, "threads": threads}
    )
    t0 = time.perf_counter()
    with TemporaryDirectory() as tmp:
        sim = spec.build_in(params, Path(tmp))
    built = time.perf_counter() - t0
    sim.step(steps)
    fluid = np.asarray(sim.kinds) == 0
    y = np.asarray(sim.positions)[fluid, 1]
    v = np.asarray(sim.velocities)[fluid]
    m = np.asarray(sim.masses)[fluid]
    raw = np.asarray(sim.pressure)[fluid]
    smooth = np.asarray(sim.pressure_smoothed)[fluid]
    reach = float(params["support"]) * dx
    inner = (y < -2.0 * reach) & (y > -DEPTH + 2.0 * reach)
    want = RHO * G * (0.0 - y[inner])
    scale = RHO * G * DEPTH
    row = {"dx": dx, "preset": preset, "particles": int(fluid.sum()), "inner": int(inner.sum())}
    for name, p in (("raw", raw), ("smoothed", smooth)):
        err = (p[inner] - want) / scale
        row[f"{name}_max"] = float(np.max(np.abs(err)))
        row[f"{name}_rms"] = float(np.sqrt(np.mean(err**2)))
    row["kinetic"] = float(0.5 * np.sum(m[:, None] * v**2)) / WAVE_ENERGY
    row["build_s"] = built
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dxs", default="0.04,0.02")
    ap.add_argument("--presets", default="accurate,paper")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    print(
        "| dx | preset | particles (inner) | raw λ: max, RMS / ρgh | smoothed: max, RMS / ρgh "
        "| kinetic energy / wave energy |"
    )
    print("|---|---|---|---|---|---|")
    for dx in (float(v) for v in args.dxs.split(",")):
        for preset in args.presets.split(","):
            r = measure(dx, preset, args.steps, args.threads)
            print(
                f"| {dx:g} | {preset} | {r['particles']} ({r['inner']}) "
                f"| {r['raw_max']:.3f}, {r['raw_rms']:.3f} "
                f"| {r['smoothed_max']:.3f}, {r['smoothed_rms']:.3f} | {r['kinetic']:.2e} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
