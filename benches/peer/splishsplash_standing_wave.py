#!/usr/bin/env python3
"""The hpm_rs standing wave (Suzuki & Koshizuka) run in SPlisHSPlasH (pysplishsplash, 2D).

Peer benchmark for issue 4: same initial lattice as hpm_rs (square lattice of spacing dx,
centres x = -1 + (i + 1/2) dx, y = -1 + (j + 1/2) dx, kept where y <= eta0(x) =
A cos(k (x + lambda/2))), fluid at rest, gravity 9.81 m/s^2 along -y, in a tank with walls
at x = +-1 m and a bottom at y = -1 m (equivalent to the periodic box for this mode).

Walls are Akinci 2012 boundary particles (boundaryHandlingMethod 0) read from a particle
file: ``--wall-layers`` layers on the continuation of the fluid lattice, i.e. the first
layer half a spacing outside the wall line, one spacing from the outermost fluid particles.

The centre elevation is measured like hpm_rs (hpm_rs.analysis.surface): the colour field
c(x) = sum_j dx^2 W(|x - q_j|) with the 2D Wendland C2 kernel of support 2.5 dx, the
highest crossing of c = 0.5 on the line x = 0 (grid of dx/4 from y = 0.5 down, then
bisection to 1e-10 m), calibrated at t = 0 by subtracting
offset = raw(0) - (-h + n_c dx), n_c = mean particle count of the lattice columns at
x = +-dx/2. It is evaluated after every SPlisHSPlasH time step and linearly interpolated
onto a 200 Hz grid (every sub-step is <= --max-dt = 0.005 s by default).

Energy: E = sum_i m (|v_i|^2 / 2 + g y_i) with m = rho dx^2 (per metre of width), also
after every step; reported as (E(t) - E(0)) / (rho g A^2 lambda / 4).

Usage (see benches/peer/README.md):

    OMP_NUM_THREADS=1 LD_PRELOAD=libGLdispatch.so.0 /work/peer-venv/bin/python \
        benches/peer/splishsplash_standing_wave.py --dx 0.04 --t-end 5 --method dfsph

The script re-executes itself with LD_PRELOAD set to the system libGLdispatch.so.0 if it
is missing (importing pysplishsplash without it segfaults on this machine).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _ensure_preload() -> None:
    """Re-exec with the system libGLdispatch preloaded (see README)."""
    if "GLdispatch" in os.environ.get("LD_PRELOAD", ""):
        return
    lib = "libGLdispatch.so.0"
    try:
        out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if "libGLdispatch.so.0" in line and "=>" in line:
                lib = line.split("=>")[1].strip()
                break
    except OSError:
        pass
    env = dict(os.environ)
    env["LD_PRELOAD"] = (lib + " " + env.get("LD_PRELOAD", "")).strip()
    os.execve(sys.executable, [sys.executable] + sys.argv, env)


REPO = Path(__file__).resolve().parents[2]
REFERENCE_CSV = REPO / "python" / "hpm_rs" / "data" / "standing_wave_fnpf_h1_L2_A0.1.csv"

G = 9.81
RHO = 1000.0
DEPTH = 1.0
WAVELENGTH = 2.0
AMPLITUDE = 0.1
SAMPLE_HZ = 200.0
SUPPORT = 2.5  # colour kernel support, in spacings (hpm_rs default)
THRESHOLD = 0.5
TOL = 1e-10

METHODS = {"wcsph": 0, "pcisph": 1, "pbf": 2, "iisph": 3, "dfsph": 4}


# ---------------------------------------------------------------------------------------
# scene files
# ---------------------------------------------------------------------------------------
def write_bgeo(path: Path, points) -> None:
    """Uncompressed Houdini classic BGEO v5 with position (+ zero velocity), as Partio reads it."""
    n = len(points)
    with open(path, "wb") as f:
        magic = (((((ord("B") << 8) | ord("g")) << 8) | ord("e")) << 8) | ord("o")
        f.write(struct.pack(">i", magic))
        f.write(struct.pack(">ci", b"V", 5))
        # nPoints nPrims nPointGroups nPrimGroups nPointAttrib nVertexAttrib nPrimAttrib nAttrib
        f.write(struct.pack(">8i", n, 0, 0, 0, 1, 0, 0, 0))
        name = b"velocity"
        f.write(struct.pack(">H", len(name)) + name)
        f.write(struct.pack(">Hi", 3, 5))  # size 3, houdini type 5 = vector
        f.write(struct.pack(">3i", 0, 0, 0))  # defaults
        buf = bytearray()
        for x, y in points:
            buf += struct.pack(">7f", x, y, 0.0, 1.0, 0.0, 0.0, 0.0)
        f.write(buf)


def lattice(dx: float):
    nx = round(WAVELENGTH / dx)
    if abs(WAVELENGTH / dx - nx) > 1e-6:
        raise SystemExit(f"wavelength {WAVELENGTH} must be a whole number of spacings {dx}")
    k = 2.0 * math.pi / WAVELENGTH
    half = 0.5 * WAVELENGTH
    pts = []
    for i in range(nx):
        x = -half + (i + 0.5) * dx
        eta = AMPLITUDE * math.cos(k * (x + half))
        j = 0
        while True:
            y = -DEPTH + (j + 0.5) * dx
            if y > eta:
                break
            pts.append((x, y))
            j += 1
    return pts


def wall_particles(dx: float, layers: int, top: float):
    """Lattice continuation outside the tank: side walls up to `top`, bottom, corners."""
    half = 0.5 * WAVELENGTH
    nx = round(WAVELENGTH / dx)
    pts = []
    # bottom incl. corners
    for l in range(layers):
        y = -DEPTH - (l + 0.5) * dx
        for i in range(-layers, nx + layers):
            pts.append((-half + (i + 0.5) * dx, y))
    # side walls
    ny = math.ceil((top + DEPTH) / dx)
    for j in range(ny):
        y = -DEPTH + (j + 0.5) * dx
        for l in range(layers):
            pts.append((-half - (l + 0.5) * dx, y))
            pts.append((half + (l + 0.5) * dx, y))
    return pts


def write_box_obj(path: Path, lo, hi) -> None:
    """Closed box mesh (only used for rendering/bookkeeping; walls come from the particle file)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [
        (x0, y0, z0),
        (x1, y0, z0),
        (x1, y1, z0),
        (x0, y1, z0),
        (x0, y0, z1),
        (x1, y0, z1),
        (x1, y1, z1),
        (x0, y1, z1),
    ]
    faces = [
        (1, 3, 2),
        (1, 4, 3),
        (5, 6, 7),
        (5, 7, 8),
        (1, 2, 6),
        (1, 6, 5),
        (2, 3, 7),
        (2, 7, 6),
        (3, 4, 8),
        (3, 8, 7),
        (4, 1, 5),
        (4, 5, 8),
    ]
    with open(path, "w") as f:
        f.writelines(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in v)
        f.writelines(f"f {a:d} {b:d} {c:d}\n" for a, b, c in faces)


def cubic2d(r, h):
    """SPlisHSPlasH's CubicKernel2D (support radius h)."""
    k = 40.0 / (7.0 * math.pi * h * h)
    q = r / h
    if q <= 0.5:
        return k * (6.0 * q**3 - 6.0 * q**2 + 1.0)
    if q <= 1.0:
        return k * 2.0 * (1.0 - q) ** 3
    return 0.0


def lattice_sum(dx: float, h: float) -> float:
    reach = math.ceil(h / dx) + 1
    return sum(
        cubic2d(math.hypot(a * dx, b * dx), h)
        for a in range(-reach, reach + 1)
        for b in range(-reach, reach + 1)
    )


def consistent_radius(dx: float) -> float:
    """Particle radius r with (2r)^2 * sum_lattice W_{h=4r} = 1 on the lattice of spacing dx.

    SPlisHSPlasH gives every particle the volume (2r)^2 and the support h = 4r, and computes
    rho_i = rho0 sum_j V_j W_ij. With r = dx/2 the square lattice sits at 1.00086 rho0, and
    DFSPH removes that 0.086 % within one step, which kicks the fluid (an energy jump of
    order the wave energy at dt = 1 ms). Shrinking r by ~0.04 % puts the lattice at rho0.
    """

    def f(r):
        return (2.0 * r) ** 2 * lattice_sum(dx, 4.0 * r) - 1.0

    lo, hi = 0.49 * dx, 0.5 * dx
    if f(hi) <= 0.0:
        return 0.5 * dx
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def build_scene(args, scene_dir: Path) -> tuple[Path, dict, int, int]:
    dx = args.dx
    fluid = lattice(dx)
    walls = wall_particles(dx, args.wall_layers, args.wall_top)
    write_bgeo(scene_dir / "fluid.bgeo", fluid)
    write_bgeo(scene_dir / "walls.bgeo", walls)
    write_box_obj(scene_dir / "tank.obj", (-1.0, -1.0, -0.1), (1.0, args.wall_top, 0.1))
    # SPlisHSPlasH 2.19: XSPH is a separate non-pressure force (material keys "xsph",
    # "xsphBoundary"); viscosityMethod 0 = none (2 would be Bender & Koschier 2017).
    xsph = args.xsph if args.viscosity == "xsph" else 0.0
    config = {
        "Configuration": {
            "pause": False,
            "sim2D": True,
            "particleRadius": args.radius,
            "numberOfStepsPerRenderUpdate": 1,
            "density0": RHO,
            "simulationMethod": METHODS[args.method],
            "gravitation": [0.0, -G, 0.0],
            "timeStepSize": args.max_dt,
            "cflMethod": args.cfl_method,
            "cflFactor": args.cfl_factor,
            "cflMinTimeStepSize": 1e-5,
            "cflMaxTimeStepSize": args.max_dt,
            "maxIterations": args.max_iterations,
            "maxError": args.max_error,
            "maxIterationsV": args.max_iterations,
            "maxErrorV": args.max_error_v,
            "enableDivergenceSolver": True,
            "boundaryHandlingMethod": 0,
            "stopAt": args.t_end,
            "enablePartioExport": False,
            "enableVTKExport": False,
            "enableStateExport": False,
        },
        "Materials": [
            {
                "id": "Fluid",
                "viscosityMethod": 0,
                "viscosity": 0.0,
                "xsph": xsph,
                "xsphBoundary": 0.0,
                "surfaceTensionMethod": 0,
                "vorticityMethod": 0,
                "dragMethod": 0,
                "elasticityMethod": 0,
            }
        ],
        "RigidBodies": [
            {
                "geometryFile": str(scene_dir / "tank.obj"),
                "particleFile": "walls.bgeo",
                "translation": [0.0, 0.0, 0.0],
                "rotationAxis": [1.0, 0.0, 0.0],
                "rotationAngle": 0.0,
                "scale": [1.0, 1.0, 1.0],
                "isDynamic": False,
                "isWall": True,
                "color": [0.1, 0.4, 0.6, 1.0],
            }
        ],
        "FluidModels": [
            {
                "id": "Fluid",
                "particleFile": str(scene_dir / "fluid.bgeo"),
                "translation": [0.0, 0.0, 0.0],
                "scale": [1.0, 1.0, 1.0],
            }
        ],
    }
    scene = scene_dir / "scene.json"
    scene.write_text(json.dumps(config, indent=2))
    return scene, config, len(fluid), len(walls)


# ---------------------------------------------------------------------------------------
# measurement
# ---------------------------------------------------------------------------------------
def make_probe(np, dx: float):
    H = SUPPORT * dx
    alpha = 7.0 / (math.pi * H * H)
    vol = dx * dx

    def colour(px, py, ys):
        """c(0, y) for the heights ys from the particles (px, py) near x = 0."""
        dxs = px[None, :]
        dys = ys[:, None] - py[None, :]
        q = np.sqrt(dxs * dxs + dys * dys) / H
        w = np.where(q < 1.0, (1.0 - q) ** 4 * (1.0 + 4.0 * q), 0.0)
        return vol * alpha * w.sum(axis=1)

    y_hi, y_lo = 0.5, -0.5
    grid = np.arange(y_hi, y_lo - 1e-12, -0.25 * dx)

    def raw_eta(pos) -> float:
        near = np.abs(pos[:, 0]) < H
        px, py = pos[near, 0], pos[near, 1]
        c = colour(px, py, grid)
        idx = np.nonzero(c >= THRESHOLD)[0]
        if idx.size == 0 or idx[0] == 0:
            return math.nan
        lo, hi = grid[idx[0]], grid[idx[0] - 1]  # c(lo) >= 0.5 > c(hi)
        while hi - lo > TOL:
            mid = 0.5 * (lo + hi)
            if colour(px, py, np.array([mid]))[0] >= THRESHOLD:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    return raw_eta


def column_level(np, pos, dx: float) -> float:
    dist = np.abs(pos[:, 0])
    near = dist <= 0.5 * dx * (1 + 1e-6)
    keys = np.round(pos[near, 0] / (1e-6 * dx)).astype(np.int64)
    _, counts = np.unique(keys, return_counts=True)
    return -DEPTH + float(np.mean(counts)) * dx


def load_reference(np):
    data = np.loadtxt(REFERENCE_CSV, delimiter=",", comments="#", skiprows=2)
    return data[:, 0], data[:, 1], data[:, 2]


def rms_over(np, t, eta, rt, re, t_max):
    m = t <= t_max * (1 + 1e-12) + 1e-12
    if not m.any() or t[m][-1] < t_max - 1e-9:
        return None  # run shorter than the window
    d = eta[m] - np.interp(t[m], rt, re)
    return float(np.sqrt(np.mean(d * d)))


# ---------------------------------------------------------------------------------------
def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--dx", type=float, default=0.04)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--method", choices=sorted(METHODS), default="dfsph")
    ap.add_argument("--viscosity", choices=["none", "xsph"], default="none")
    ap.add_argument(
        "--xsph", type=float, default=0.01, help="XSPH coefficient for --viscosity xsph"
    )
    ap.add_argument("--max-error", type=float, default=0.01, help="DFSPH density error, percent")
    ap.add_argument(
        "--max-error-v", type=float, default=0.1, help="DFSPH divergence error, percent"
    )
    ap.add_argument("--cfl-factor", type=float, default=0.5)
    ap.add_argument(
        "--cfl-method", type=int, default=1, help="0 none, 1 CFL, 2 CFL + iteration count"
    )
    ap.add_argument(
        "--max-iterations",
        type=int,
        default=1000,
        help="DFSPH max iterations (density and divergence)",
    )
    ap.add_argument("--max-dt", type=float, default=0.005)
    ap.add_argument("--wall-layers", type=int, default=3)
    ap.add_argument("--wall-top", type=float, default=0.5)
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="default benches/results/peer/splishsplash-dx<dx>[-tag]",
    )
    ap.add_argument("--tag", default="", help="suffix of the default output folder")
    ap.add_argument("--keep-scene", action="store_true")
    ap.add_argument(
        "--akinci-volumes",
        dest="lattice_consistent",
        action="store_false",
        help="keep SPlisHSPlasH's Akinci wall volumes and rho0 = 1000 (default: lattice-consistent)",
    )
    args = ap.parse_args()

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _ensure_preload()

    import numpy as np
    import pysplishsplash as sph

    out = args.out or (
        REPO
        / "benches"
        / "results"
        / "peer"
        / (f"splishsplash-dx{args.dx:g}" + (f"-{args.tag}" if args.tag else ""))
    )
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    args.radius = consistent_radius(args.dx) if args.lattice_consistent else 0.5 * args.dx
    scene_dir = Path(tempfile.mkdtemp(prefix="sph-standing-wave-"))
    scene, config, n_fluid, _n_walls = build_scene(args, scene_dir)
    shutil.copy(scene, out / "scene.json")

    dx = args.dx
    mass = RHO * dx * dx
    e_wave = RHO * G * AMPLITUDE**2 * WAVELENGTH / 4.0
    raw_eta = make_probe(np, dx)

    t_setup = time.perf_counter()
    base = sph.Exec.SimulatorBase()
    base.init(
        useGui=False, outputDir=str(out / "sph_output"), sceneFile=str(scene), initialPause=False
    )
    base.setValueFloat(base.STOP_AT, args.t_end)
    base.initSimulation()
    sim = sph.Simulation.getCurrent()
    tm = sph.TimeManager.getCurrent()
    fm = sim.getFluidModel(0)
    n_active = fm.numActiveParticles()
    if n_active != n_fluid:
        raise SystemExit(f"SPlisHSPlasH loaded {n_active} fluid particles, expected {n_fluid}")

    def state():
        n = fm.numActiveParticles()
        p = np.array(fm.getFieldBuffer("position"), copy=False).reshape(-1)
        v = np.array(fm.getFieldBuffer("velocity"), copy=False).reshape(-1)
        p = p.astype(np.float64)[: 3 * n].reshape(n, 3)
        v = v.astype(np.float64)[: 3 * n].reshape(n, 3)
        return p, v

    xo = fm.getXSPH()
    xsph_read = (float(xo.getValueFloat(0)), float(xo.getValueFloat(1)))

    # pysplishsplash 2.19 does not apply the solver settings of the scene's "Configuration"
    # to the DFSPH time step (maxIterations/maxError read back as the defaults 100/0.01), so
    # set the solver and CFL parameters through the API and record what they read back as.
    tstep = sim.getTimeStep()

    def by_name(obj, name):
        for i in range(obj.numParameters()):
            if obj.getName(i) == name:
                return i
        return None

    def set_param(obj, name, value):
        i = by_name(obj, name)
        if i is None:
            return None
        t = str(obj.getType(i))
        if t.endswith(("FLOAT", "DOUBLE")):
            obj.setValueFloat(i, float(value))
            return float(obj.getValueFloat(i))
        if "UINT" in t:
            obj.setValueUInt(i, int(value))
            return int(obj.getValueUInt(i))
        if "BOOL" in t:
            obj.setValueBool(i, bool(value))
            return bool(obj.getValueBool(i))
        obj.setValueInt(i, int(value))
        return int(obj.getValueInt(i))

    readback = {}
    for name, value in (
        ("maxIterations", args.max_iterations),
        ("maxError", args.max_error),
        ("maxIterationsV", args.max_iterations),
        ("maxErrorV", args.max_error_v),
        ("enableDivergenceSolver", True),
    ):
        readback[name] = set_param(tstep, name, value)
    for name, value in (
        ("cflMethod", args.cfl_method),
        ("cflFactor", args.cfl_factor),
        ("cflMaxTimeStepSize", args.max_dt),
        ("cflMinTimeStepSize", 1e-5),
    ):
        readback[name] = set_param(sim, name, value)
    print(f"[peer] solver settings read back: {readback}", flush=True)
    p0, v0 = state()  # the initial lattice as loaded (z = 0)
    p_init = p0.copy()
    level0 = column_level(np, p0, dx)
    raw0 = raw_eta(p0)
    offset = raw0 - level0

    # Lattice-consistent wall volumes (see README "Initial state"). SPlisHSPlasH computes
    # rho_i = rho0 (sum_j V_j W_ij + sum_b V_b W_ib) with the fluid volume V = (2r)^2, and r
    # was chosen (consistent_radius) so that V * S = 1, S = sum_ab W(|(a, b)| dx) being the
    # infinite square-lattice sum of its kernel. Giving every wall particle the same volume
    # V_b = V (a lattice site) puts every particle whose support is covered by fluid and wall
    # sites exactly at rest density at t = 0. Checked here with SPlisHSPlasH's own kernel.
    reach = math.ceil(sim.getSupportRadius() / dx) + 1
    S = 0.0
    for ia in range(-reach, reach + 1):
        for ib in range(-reach, reach + 1):
            S += float(sim.W(np.array([ia * dx, ib * dx, 0.0], dtype=np.float32)))
    v_fluid = float(fm.getVolume(0))
    v_wall = v_fluid
    rest_density = RHO
    mass = RHO * dx * dx  # physical mass per metre of width, for the energy

    def energy(p, v):
        return float(mass * (0.5 * np.sum(v[:, :2] ** 2) + G * np.sum(p[:, 1])))

    def kinetic(v):
        return float(mass * 0.5 * np.sum(v[:, :2] ** 2))

    e0 = energy(p0, v0)
    ts, raws, es, ks = [0.0], [raw0], [e0], [kinetic(v0)]
    steps = [0]
    iters = {"pressure": 0, "divergence": 0}
    cb_time = [0.0]
    warm = {
        "done": False,
        "density_before": None,
        "density_after": None,
        "wall_volume_akinci": None,
    }

    def write_field(name, values):
        buf = np.asarray(fm.getFieldBuffer(name))
        flat = buf.reshape(-1)
        n = fm.numActiveParticles()
        vals = np.asarray(values, dtype=flat.dtype).reshape(-1)
        flat[: vals.size] = vals
        return n

    def warmup_reset():
        """After SPlisHSPlasH's first (throw-away) step: fix masses/volumes, restore t = 0."""
        bm = sim.getBoundaryModel(0)
        nb = bm.numberOfParticles()
        vols = np.array([bm.getVolume(i) for i in range(nb)])
        warm["wall_volume_akinci"] = {
            "min": float(vols.min()),
            "max": float(vols.max()),
            "lattice": dx * dx,
        }
        if args.lattice_consistent:
            for i in range(nb):
                bm.setVolume(i, v_wall)
        write_field("position", p_init)
        write_field("velocity", np.zeros_like(p_init))
        for name in ("p / rho^2", "p_v / rho^2", "pressure acceleration"):
            # Optional solver fields: absent (or shaped differently) for some methods and
            # versions, and whatever pysplishsplash raises then is not documented.
            with contextlib.suppress(Exception):
                write_field(
                    name,
                    np.zeros(
                        fm.numActiveParticles() * (3 if name == "pressure acceleration" else 1)
                    ),
                )
        xo = fm.getXSPH()
        warm["xsph_after_init"] = (float(xo.getValueFloat(0)), float(xo.getValueFloat(1)))
        want = args.xsph if args.viscosity == "xsph" else 0.0
        if abs(warm["xsph_after_init"][0] - want) > 1e-12 or warm["xsph_after_init"][1] != 0.0:
            xo.setValueFloat(0, want)
            xo.setValueFloat(1, 0.0)
        warm["xsph_used"] = (float(xo.getValueFloat(0)), float(xo.getValueFloat(1)))
        tm.setTime(0.0)
        warm["done"] = True

    def on_step():
        c0 = time.perf_counter()
        if not warm["done"]:
            d = np.asarray(fm.getFieldBuffer("density")).reshape(-1)[: fm.numActiveParticles()]
            warm["density_before"] = {
                "min": float(d.min()),
                "mean": float(d.mean()),
                "max": float(d.max()),
            }
            warmup_reset()
            cb_time[0] += time.perf_counter() - c0
            return
        if steps[0] == 0:
            d = np.asarray(fm.getFieldBuffer("density")).reshape(-1)[: fm.numActiveParticles()]
            warm["density_after"] = {
                "min": float(d.min()),
                "mean": float(d.mean()),
                "max": float(d.max()),
            }
        steps[0] += 1
        p, v = state()
        ts.append(float(tm.getTime()))
        raws.append(raw_eta(p))
        es.append(energy(p, v))
        ks.append(kinetic(v))
        # DFSPH-only counters; other time-step classes lack them, and what pysplishsplash
        # raises then is not documented.
        with contextlib.suppress(Exception):
            iters["pressure"] += int(tstep.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS))
            iters["divergence"] += int(tstep.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS_V))
        cb_time[0] += time.perf_counter() - c0

    base.setTimeStepCB(on_step)
    setup_s = time.perf_counter() - t_setup
    print(
        f"[peer] dx={dx} fluid={n_active} setup {setup_s:.2f}s r/dx={args.radius / dx:.6f} V*S={v_fluid * S:.6f}",
        flush=True,
    )
    t0 = time.perf_counter()
    base.runSimulation()
    wall = time.perf_counter() - t0
    t_final = float(tm.getTime())
    n_b = sim.getBoundaryModel(0).numberOfParticles()
    p_end, _ = state()
    nan_count = int(np.sum(~np.isfinite(p_end)))
    base.cleanup()
    print(
        f"[peer] density at the throw-away step {warm['density_before']}, first real step {warm['density_after']}",
        flush=True,
    )

    t = np.asarray(ts)
    eta = np.asarray(raws) - offset
    e = (np.asarray(es) - e0) / e_wave
    # 200 Hz resampling
    t_grid = np.arange(0.0, min(t_final, args.t_end) + 1e-9, 1.0 / SAMPLE_HZ)
    eta_grid = np.interp(t_grid, t, eta)
    e_grid = np.interp(t_grid, t, e)
    k_grid = np.interp(t_grid, t, np.asarray(ks) / e_wave)
    with open(out / "timeseries.csv", "w") as f:
        f.write("t,eta_centre,energy_error_over_wave_energy,kinetic_over_wave_energy\n")
        f.writelines(
            f"{a:.4f},{b:.9e},{c:.6e},{d:.6e}\n"
            for a, b, c, d in zip(t_grid, eta_grid, e_grid, k_grid)
        )
    rt, re, _ = load_reference(np)
    rms = {}
    for label, tmax in (("0-3.4s", 3.4), ("0-5s", 5.0)):
        r = rms_over(np, t_grid, eta_grid, rt, re, tmax)
        rms[label] = None if r is None else r / AMPLITUDE
    dts = np.diff(t)
    summary = {
        "code": "SPlisHSPlasH (pysplishsplash)",
        "version": _version(),
        "method": args.method,
        "dx": dx,
        "particles": n_active,
        "boundary_particles": n_b,
        "t_end": t_final,
        "wall_time_s": wall,
        "wall_time_note": "runSimulation() only (includes the per-step Python probe); setup excluded",
        "probe_time_s": cb_time[0],
        "setup_time_s": setup_s,
        "sub_steps": steps[0],
        "dt_min": float(dts.min()) if dts.size else None,
        "dt_mean": float(dts.mean()) if dts.size else None,
        "dt_max": float(dts.max()) if dts.size else None,
        "solver_iterations_total": iters,
        "rms_error_over_amplitude": rms,
        "eta_initial": float(eta[0]),
        "energy_error_over_wave_energy": {
            "final": float(e[-1]),
            "max_abs": float(np.max(np.abs(e))),
            "wave_energy_J_per_m": e_wave,
            "definition": "(E(t)-E(0))/(rho g A^2 lambda/4), E = sum m(|v|^2/2 + g y), m = rho dx^2",
        },
        "nonfinite_positions_at_end": nan_count,
        "initial_state": {
            "lattice_consistent": bool(args.lattice_consistent),
            "particle_radius_over_dx": args.radius / dx,
            "lattice_kernel_sum_times_volume": S * v_fluid,
            "fluid_volume": v_fluid,
            "wall_volume": (
                v_wall if args.lattice_consistent else "Akinci 2012 (SPlisHSPlasH's own)"
            ),
            "rest_density_used": rest_density,
            "mass_for_energy": mass,
            "wall_volume_akinci_computed": warm["wall_volume_akinci"],
            "density_after_throwaway_step": warm["density_before"],
            "density_after_first_step": warm["density_after"],
            "note": "SPlisHSPlasH finishes its initialisation in the first step; that step is thrown away (state reset to the lattice at rest, t = 0)",
        },
        "surface_probe": {
            "estimator": "colour c = sum dx^2 W_WendlandC2(2.5 dx), highest c=0.5 crossing at x=0, dx/4 grid + bisection 1e-10 m",
            "offset": offset,
            "column_level": level0,
            "raw_initial": raw0,
            "sampling": "after every SPlisHSPlasH step, linear interpolation to 200 Hz",
        },
        "machine": {
            "description": "2-core rust-pyo3 VM, shared with other jobs while measured",
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "processor": _cpu_model(),
        },
        "threads": {"OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")},
        "settings": {
            "simulationMethod": config["Configuration"]["simulationMethod"],
            "boundaryHandlingMethod": (
                f"0 (Akinci 2012 particles), {args.wall_layers:d} layers on the lattice continuation"
            ),
            "viscosity": args.viscosity,
            "viscosityMethod": "0 (none)",
            "solver_settings_readback": readback,
            "xsph_readback_after_initSimulation": xsph_read,
            "xsph_readback_after_first_step": warm.get("xsph_after_init"),
            "xsph_used_fluid_boundary": warm.get("xsph_used"),
            "cflMethod": args.cfl_method,
            "cflFactor": args.cfl_factor,
            "cflMaxTimeStepSize": args.max_dt,
            "maxError_percent": args.max_error,
            "maxIterations": args.max_iterations,
            "maxErrorV_percent": args.max_error_v,
            "particleRadius": args.radius,
            "kernel": "cubic spline 2D (SPlisHSPlasH default in 2D), support 4 r (r = particle_radius_over_dx * dx, about 2 dx)",
        },
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if not args.keep_scene:
        shutil.rmtree(scene_dir, ignore_errors=True)
    shutil.rmtree(out / "sph_output", ignore_errors=True)
    print(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "dx",
                    "particles",
                    "wall_time_s",
                    "sub_steps",
                    "rms_error_over_amplitude",
                    "t_end",
                )
            }
        )
    )
    print(f"[peer] energy error final {e[-1]:.4f} max {np.max(np.abs(e)):.4f}; written {out}")


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("pysplishsplash")
    except Exception:  # noqa: BLE001 - a failed version lookup must not lose the run's summary
        return "unknown"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    main()
