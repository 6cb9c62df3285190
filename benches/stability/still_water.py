"""Still water on the lattice, and on a relaxed particle set: is the rest state stable?

A benchmark script (not a test); prints a Markdown table.

    python benches/stability/still_water.py [--dx 0.04] [--t-end 0.6]

The standing-wave tank (depth 1 m, width 2 m, periodic in x, planar bottom wall) at rest with
a flat surface, for several kernels and supports. The square lattice is an exact
equilibrium, so any motion starts from round-off; the table gives the kinetic energy at a
few times, its growth rate (a straight-line fit of ln KE over the interval where it rises
from 1e-16 J to 1e-2 J) and, for scale, the paper's wave energy ρgA²λ/4 = 49.05 J. The last
rows start from the relaxed set of ``lattice="relaxed"``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from hpm_rs.scenes import standing_wave_simulation

WAVE_ENERGY = 1000.0 * 9.81 * 0.1**2 * 2.0 / 4.0


def run(dx: float, kernel: str, support: float, lattice: str, t_end: float) -> dict:
    dt = 1e-3
    t0 = time.perf_counter()
    sim = standing_wave_simulation(
        spacing=dx,
        dt=dt,
        amplitude=0.0,
        kernel=kernel,
        support=support,
        threads=1,
        lattice=lattice,
        relax_time=2.0,
    )
    build = time.perf_counter() - t0
    times, ke = [], []
    while sim.time < t_end - 1e-9:
        sim.step(10)
        times.append(sim.time)
        ke.append(sim.kinetic_energy())
    t = np.asarray(times)
    e = np.asarray(ke)
    rising = (e > 1e-16) & (e < 1e-2)
    rate = math.nan
    if rising.sum() >= 3:
        rate = float(np.polyfit(t[rising], np.log(e[rising]), 1)[0])

    def at(tt: float) -> float:
        return float(e[np.argmin(np.abs(t - tt))])

    return {
        "kernel": kernel,
        "support": support,
        "lattice": lattice,
        "ke": [at(x) for x in (0.1, 0.2, 0.3, t_end)],
        "rate": rate,
        "wall": time.perf_counter() - t0,
        "build": build,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dx", type=float, default=0.04)
    parser.add_argument("--t-end", type=float, default=0.6)
    args = parser.parse_args()
    cases = [
        ("wendland_c2", 2.5, "square"),
        ("wendland_c2", 4.0, "square"),
        ("quintic", 3.0, "square"),
        ("wendland_c4", 3.5, "square"),
        ("wendland_c2", 2.5, "relaxed"),
        ("wendland_c2", 4.0, "relaxed"),
    ]
    te = args.t_end
    print(f"dx = {args.dx} m, dt = 1e-3 s, wave energy for scale {WAVE_ENERGY:.2f} J\n")
    print(
        f"| kernel | support | start | KE 0.1 s [J] | KE 0.2 s | KE 0.3 s | KE {te:g} s "
        "| growth of ln KE [1/s] | wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for kernel, support, lattice in cases:
        r = run(args.dx, kernel, support, lattice, te)
        ke = " | ".join(f"{v:.2e}" for v in r["ke"])
        rate = "—" if math.isnan(r["rate"]) else f"{r['rate']:.0f}"
        print(
            f"| {kernel} | {support:g} | {lattice} | {ke} | {rate} | {r['wall']:.0f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
