"""Growth of round-off in the still-water relaxation of the paper's tank: a benchmark
script, not a test.

Builds the standing-wave tank at rest (amplitude 0, the accurate preset's core repulsion
of radius 0.5 dx and pressure ρ(dx/2)²/(100 dt²)) on the square lattice and relaxes it by
kinetic damping (``Simulation.relax``) in stretches of ten steps, printing the largest
speed, the kinetic energy and the Newton iterations after each. An unstable rest state
shows as a speed that grows by a steady factor per stretch until the step fails, which
the script reports with the error. ``benches/still_water.py`` measures the undamped growth
rate of the same instability (plain steps, no core repulsion) for several kernels at once;
this script follows one set-up through the preset's relaxation, to where it fails.

    python benches/relaxation_stability.py --kernel quintic --support 3 --dx 0.01
"""

from __future__ import annotations

import argparse

import numpy as np
from hpm_rs import SimulationError
from hpm_rs.scenes import standing_wave_simulation


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dx", type=float, default=0.01)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--depth", type=float, default=1.0)
    parser.add_argument("--wavelength", type=float, default=2.0)
    parser.add_argument("--kernel", default="wendland_c2")
    parser.add_argument("--support", type=float, default=4.0)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    core_pressure = 1000.0 * (0.5 * args.dx) ** 2 / (100.0 * args.dt**2)
    sim = standing_wave_simulation(
        2,
        args.dx,
        args.dt,
        0.0,
        args.depth,
        args.wavelength,
        free_surface="reference",
        kernel=args.kernel,
        support=args.support,
        threads=args.threads,
        core_radius=0.5,
        core_pressure=core_pressure,
    )
    print(
        f"{args.kernel}, support {args.support:g} dx, dx {args.dx:g}, dt {args.dt:g}, "
        f"depth {args.depth:g} m"
    )
    print(f"{'step':>5} {'max speed':>10} {'E_kin':>10} {'newton':>6}")
    for done in range(10, args.steps + 1, 10):
        try:
            sim.relax(10)
        except SimulationError as err:
            print(f"failed: {err}")
            return 1
        speed = float(np.abs(np.asarray(sim.velocities)).max())
        d = sim.last_diagnostics()
        print(
            f"{done:>5} {speed:10.3e} {d['e_kinetic']:10.3e} {int(d['newton_iterations']):>6}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
