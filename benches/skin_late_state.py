"""Per-step cost of a late, disordered state of a standing-wave run, for several Verlet skins.

python benches/skin_late_state.py RUN_FOLDER STEPS SKIN [SKIN ...]

RUN_FOLDER is an `hpm-rs run standing-wave --lattice relaxed` folder with `checkpoint.npz` and
`relaxed_start.npz` (copied to a temporary file first, so it is never rewritten). For each skin a
fresh simulation is built from the run's relaxed start (masses) and the checkpoint's positions and
momenta (so its rest densities are those of that state), 5 steps are run, then STEPS are timed on
one thread and the phase timers printed.
"""

import json
import shutil
import sys
import tempfile
import time

import numpy as np
from hpm_rs import _core, scenes

folder, steps, skins = sys.argv[1], int(sys.argv[2]), [float(s) for s in sys.argv[3:]]
start = tempfile.mkdtemp() + "/relaxed_start.npz"
shutil.copy(f"{folder}/relaxed_start.npz", start)
z = np.load(f"{folder}/checkpoint.npz")
p = json.loads(str(z["meta"]))["parameters"]
kernel = p["kernel"]
base = scenes.standing_wave_simulation(
    2,
    p["dx"],
    p["dt"],
    p["amplitude"],
    p["depth"],
    p["wavelength"],
    free_surface="reference",
    kernel=kernel,
    support=p["support"],
    threads=1,
    linear_solver="cholesky",
    walls="planar",
    lattice="relaxed",
    relax_time=p["relax_time"],
    core_radius=p["core_radius"],
    core_pressure=p["core_pressure"],
    relaxed_start=start,
)
masses = np.asarray(base.masses)
info = base.info()  # the box of the run
kinds = np.asarray(base.kinds)
assert (kinds == 0).all()
q = z["state.positions"]
mom = z["state.momenta"]
for skin in skins:
    sim = _core.Simulation(
        q,
        mom / masses[:, None],
        masses,
        kinds,
        volumes=masses / 1000.0,
        dt=p["dt"],
        spacing=p["dx"],
        box_lo=list(info["box_lo"]),
        box_hi=list(info["box_hi"]),
        periodic=[True, False],
        gravity=[0.0, -9.81],
        kernel=kernel,
        support=p["support"],
        threads=1,
        planar_walls=[(1, -1.0, -1, int(np.ceil(p["support"])))],
        core_radius=p["core_radius"],
        core_pressure=p["core_pressure"],
        skin=skin,
    )
    sim.step(5)
    t0 = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t0
    d = sim.diagnostics()
    print(
        f"skin {skin}: {wall / steps:.3f} s/step, newton {np.mean(d['newton_iterations'][-steps:]):.2f}, "
        f"rebuilds {sim.info()['neighbor_rebuilds']}, timers {{{', '.join(f'{k}: {v:.2f}' for k, v in sim.timers().items())}}}",
        flush=True,
    )
