"""Elastic solids from Python: builders, scenes against theory, conservation, checkpoints,
and clear errors for bad input (``hpm_rs.solids`` over ``hpm_rs._core.ElasticSimulation``)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hpm_rs import ElasticSimulation, NonFiniteError, run_scene, scenes, solids
from hpm_rs.analysis.plate import plate_mode_velocity

MAT = solids.Material("neo_hookean", 1000.0, 2.0e6, 0.3975)


def _run(name: str, out: Path, samples: int | None = None, **params: object) -> dict:
    """The scene through the run loop of ``hpm-rs run``; ``samples`` rows over the run."""
    if samples is not None:
        t_end = float(params.get("t_end", scenes.SCENES[name].default_t_end))  # type: ignore[arg-type]
        params["output_every_s"] = t_end / samples
    return run_scene(name, out, **params)


def _step(name: str, cfl: float = 0.3, **params: object) -> float:
    """The scene's time step at CFL number ``cfl`` (its default is 0.3)."""
    return cfl / 0.3 * scenes.SCENES[name].step_for(params)


def _block(n: int = 6, dx: float = 0.01, **kw: object) -> ElasticSimulation:
    body = solids.rectangle((0, 0), (n * dx, n * dx), dx)
    body = body.with_velocity(lambda q: np.column_stack([-20 * q[:, 1], 20 * q[:, 0] + 0.1]))
    return solids.simulation(body, kw.pop("material", MAT), dt=kw.pop("dt", 2e-5), **kw)  # type: ignore[arg-type]


def test_builders_fill_their_shapes() -> None:
    r = solids.rectangle((0, 0), (0.25, 0.02), 0.002)
    assert len(r) == 125 * 10
    assert r.volumes.sum() == pytest.approx(0.25 * 0.02, rel=1e-12)
    b = solids.box((0, 0, 0), (0.1, 0.05, 0.02), 0.01)
    assert len(b) == 10 * 5 * 2 and b.dim == 3
    ring = solids.ring((0.1, 0.0), 0.03, 0.04, 0.002)
    rad = np.linalg.norm(ring.positions - [0.1, 0.0], axis=1)
    assert rad.min() > 0.03 and rad.max() < 0.04
    assert ring.volumes.sum() == pytest.approx(math.pi * (0.04**2 - 0.03**2), rel=1e-12)
    d = solids.disc((0, 0), 0.05, 0.005)
    assert d.volumes.sum() == pytest.approx(math.pi * 0.05**2, rel=1e-12)
    with pytest.raises(ValueError, match="smaller than the spacing"):
        solids.rectangle((0, 0), (0.001, 1), 0.01)
    with pytest.raises(ValueError, match="unknown material"):
        solids.Material("rubber")


def test_forces_are_gradients_of_the_energy_through_the_binding() -> None:
    body = solids.box((0, 0, 0), (0.04, 0.04, 0.03), 0.01)
    sim = solids.simulation(body, MAT, dt=1e-5, gravity=[0, 0, -9.81], hourglass=0.5)
    rng = np.random.default_rng(3)
    q = body.positions + 1e-3 * rng.standard_normal(body.positions.shape)
    q[:, 0] += 0.2 * q[:, 2]
    u, g = sim.potential_and_gradient(q)
    assert g.shape == q.shape and u > 0
    eps = 1e-9
    for k in range(0, len(q), 5):
        for a in range(3):
            qp, qm = q.copy(), q.copy()
            qp[k, a] += eps
            qm[k, a] -= eps
            fd = (sim.potential_and_gradient(qp)[0] - sim.potential_and_gradient(qm)[0]) / (2 * eps)
            # the central difference's own error at 1e-9 m: measured 9.1e-9 at most
            assert abs(fd - g[k, a]) < 3e-8 * np.abs(g).max()


def test_spinning_plate_conserves_momenta_and_energy(tmp_path: Path) -> None:
    s = _run("spinning-plate", tmp_path, dx=0.01, t_end=0.02, samples=50)
    # The reference: the rigid rotation at ω = 50 rad/s it starts in. Its angular
    # momentum is ω Σ m r² over the cell centres of the 10 × 10 lattice of the 0.1 m
    # square, ρ ω s⁴/6 (1 − (dx/s)²) exactly, and its energy ½ ω L (all kinetic, the
    # square unstrained). Measured: L0 to 1.8e-15, E0 to 2e-16.
    omega, side, dx = 50.0, 0.1, 0.01
    l_rigid = 1000.0 * omega * side**4 / 6.0 * (1.0 - (dx / side) ** 2)
    assert s["angular_momentum_initial"] == pytest.approx(l_rigid, rel=1e-12)
    # Round-off: measured 2.3e-15 of L, and 3.0e-16 of the momentum scale L/(0.05 m).
    assert s["angular_momentum_drift_rel"] < 1e-12
    assert s["momentum_drift_abs"] < 1e-13 * abs(s["angular_momentum_initial"]) / 0.05
    # Störmer-Verlet: bounded O(dt²) energy error (measured 1.07e-6 at the CFL-0.3 step),
    # about the rigid rotation's ½ ω L.
    assert s["energy_error_max_rel"] < 3.2e-6
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    e_rigid = 0.5 * omega * l_rigid
    assert float(rows[0]["e_total"]) == pytest.approx(e_rigid, rel=1e-12)
    assert max(abs(float(r["e_total"]) / e_rigid - 1.0) for r in rows) < 3.2e-6
    # The motion is the rigid rotation's, up to the centrifugal stretch: every particle
    # within 0.006 dx of R(ωt) q0 (measured; bound 0.02 dx), and the mean angle lags ωt
    # by the stretch's share of the inertia, 9.1e-4 of it over 0.02 s (measured; its
    # sign is set by the stretch, which only slows the rotation; bound 2.7e-3).
    sim = scenes.spinning_plate_simulation(dx=dx, dt=_step("spinning-plate", dx=dx))
    q0 = sim.positions.copy()
    for _ in range(10):
        sim.step(43)
        c, si = math.cos(omega * sim.time), math.sin(omega * sim.time)
        rigid = q0 @ np.array([[c, si], [-si, c]])
        assert np.abs(sim.positions - rigid).max() < 0.02 * dx
    q = sim.positions
    angle = math.atan2(np.sum(q0[:, 0] * q[:, 1] - q0[:, 1] * q[:, 0]), np.sum(q0 * q))
    assert -2.7e-3 < angle / (omega * sim.time) - 1.0 < 0.0
    assert {"e_kinetic", "e_strain", "angular_momentum_z", "e_total"} <= set(rows[0])
    assert (tmp_path / "angular_momentum.png").stat().st_size > 0
    assert json.loads((tmp_path / "summary.json").read_text())["scene"] == "spinning-plate"


def test_spinning_cube_3d_conserves_momenta(tmp_path: Path) -> None:
    s = _run("spinning-plate", tmp_path, dim=3, dx=0.02, t_end=0.01, samples=20)
    assert s["n_particles"] == 125
    assert s["angular_momentum_drift_rel"] < 1e-12  # round-off (measured 1.6e-15)
    assert s["energy_error_max_rel"] < 1e-5  # measured 4.2e-6


def _drop(cfl: float) -> tuple[ElasticSimulation, list[float]]:
    block = solids.rectangle((-0.02, 0.0025), (0.02, 0.0225), 0.005).with_velocity((0.0, -2.0))
    sim = solids.simulation(
        block,
        MAT,
        cfl=cfl,
        gravity=[0.0, -9.81],
        walls=[([0.0, 1.0], 0.0)],
        contact_stiffness=2e6,
    )
    vy = []
    n = round(0.02 / sim.dt)
    for _ in range(20):
        sim.step(n // 20)
        assert sim.positions[:, 1].min() > 0.0  # never through the wall
        vy.append(float(np.mean(sim.velocities[:, 1])))
    return sim, vy


def test_block_dropped_on_a_wall_bounces_conservatively() -> None:
    errors = []
    for cfl in (0.3, 0.15):
        sim, vy = _drop(cfl)
        # it hit the wall and came back up (measured: -2.01 m/s, then 1.22 m/s)
        assert min(vy) < -1.9 and vy[-1] > 1.0
        assert sim.diagnostics()["e_potential"].max() > 0
        e = sim.diagnostics()["e_total"]
        errors.append(np.abs(e - e[0]).max())
    # Conservative wall potential: the energy error is the integrator's O(dt²)
    # (measured 1.8e-3 and 4.5e-4 of E0, ratio 3.95).
    assert 3.2 < errors[0] / errors[1] < 4.8, errors


def _beam_period(length: float, thickness: float, rho: float, e: float, nu: float) -> float:
    """The clamped-free Euler–Bernoulli beam's first period under plane strain (modulus
    E/(1 − ν²)), with kL the first root of cos kL cosh kL = −1 found here by bisection."""
    lo, hi = 1.0, 3.0  # cos x cosh x + 1: +1.8 at 1, −9.0 at 3, one root between
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if (math.cos(mid) * math.cosh(mid) + 1.0) > 0.0:
            lo = mid
        else:
            hi = mid
    k = 0.5 * (lo + hi) / length
    return 2.0 * math.pi / math.sqrt(e * thickness**2 * k**4 / (12.0 * rho * (1.0 - nu**2)))


def test_oscillating_plate_period_converges_to_thin_plate_theory(tmp_path: Path) -> None:
    # Measured (neo-Hookean, hourglass 0.1, CFL 0.3): T/T_theory = 1.257 (4 layers through
    # the thickness), 1.123 (6), 1.052 (10): convergence from above. CI economy: CFL 0.5
    # (the period is the same to 4e-4) and 0.5 s (three crossings), which measure
    # T/T_beam = 1.2568 (4 layers) and 1.1229 (6): errors 0.2568 and 0.1229, a ratio of
    # 2.09 (order 1.8 in the layer count). Asserted: the error at 6 layers within ±10 % of
    # the measured one, and the ratio in a band that fails for first order (1.5) and for
    # third (3.4).
    t_beam = _beam_period(0.2, 0.02, 1000.0, 2.0e6, 0.3975)  # kL = 1.87510, 0.254032 s
    runs = {}
    for n in (4, 6):
        dt = _step("oscillating-plate", cfl=0.5, dx=0.02 / n)
        runs[n] = _run("oscillating-plate", tmp_path / f"l{n}", dx=0.02 / n, dt=dt, t_end=0.5)
    r4, r6 = runs[4], runs[6]
    e4, e6 = r4["period_measured"] / t_beam - 1, r6["period_measured"] / t_beam - 1
    assert 0.11 < e6 < 0.135, e6
    assert 1.7 < e4 / e6 < 2.5, (e4, e6)
    # The scene's theory rounds kL to 1.875: measured 1.1e-4 long (bound 3.3e-4).
    assert r6["period_theory"] == pytest.approx(t_beam, rel=3.3e-4)
    assert r6["period_ratio"] == pytest.approx(r6["period_measured"] / r6["period_theory"])
    assert r6["tip_velocity_initial"] == pytest.approx(0.05 * r6["c0"])
    assert r6["energy_error_max_rel"] < 3.5e-5  # measured 1.11e-5
    with open(tmp_path / "l6" / "timeseries.csv") as fh:
        row = next(csv.DictReader(fh))
    assert {"tip_x", "tip_y"} <= set(row)
    assert float(row["tip_x"]) == pytest.approx(0.2 - 0.5 * 0.02 / 6)


def test_plate_mode_shape_matches_the_paper_normalisation() -> None:
    # [M(cos kL − cosh kL) − N(sin kL − sinh kL)]/Q = 1 at the tip; 0 at the root.
    v = plate_mode_velocity([0.0, 0.2], 0.2, 1.0, 1.0)
    assert v[0] == 0.0 and v[1] == pytest.approx(1.0, rel=1e-12)


def test_colliding_rings_bounce_without_interpenetration(tmp_path: Path) -> None:
    s = _run("colliding-rings", tmp_path, dx=0.0025, samples=200)
    # The rings exchange momentum through the contact: each ring's velocity reverses
    # (measured: +6.868 m/s each way before, -5.360 and +5.360 m/s after).
    assert s["bounced"], s
    assert s["vx_ring0_final"] < 0 < s["vx_ring1_final"], s
    assert s["x_gap_min_over_dx"] > 0.3  # measured 0.63, never overlapping
    assert s["min_distance_over_dx"] > 0.5  # measured 0.81
    assert s["min_jacobian"] > 0.5  # no tensile break-up or inversion (measured 0.92)
    assert s["contact_pairs_max"] > 0  # measured 42
    # The restitution (the rest of the kinetic energy rings on as vibration) against the
    # same collision at half the step, a solution converged by another route: measured
    # 0.78040 and 0.78008, a difference of 3.1e-4 (second order: the step's own error
    # is 4.2e-4; bound 1.3e-3, about 3× it). Its value, two-sided about the measured
    # 0.7804 by 0.004 (ten times the step's error): the shear modulus × 1.2 gave 0.786.
    half = _run(
        "colliding-rings",
        tmp_path / "half",
        dx=0.0025,
        dt=0.5 * _step("colliding-rings", dx=0.0025),
        samples=200,
    )
    assert abs(s["restitution"] - half["restitution"]) < 1.3e-3, half["restitution"]
    assert 0.7764 < s["restitution"] < 0.7844, s["restitution"]
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    # Equal and opposite centre-of-mass velocities: the total momentum is kept through the
    # collision to round-off (measured: |vx0 + vx1| 9.8e-15 m/s; |p_x| 1.5e-13 and |p_y|
    # 1.9e-14 kg m/s, against 18 kg m/s of each ring).
    for r in rows:
        assert abs(float(r["vx_ring0"]) + float(r["vx_ring1"])) < 1e-12
        assert abs(float(r["momentum_x"])) < 1e-11 and abs(float(r["momentum_y"])) < 1e-11
    assert float(rows[0]["vx_ring0"]) == pytest.approx(s["approach_speed"], rel=1e-12)
    assert s["energy_error_max_rel"] < 6e-4  # measured 2.0e-4


def test_incompressible_material_keeps_volume_every_step() -> None:
    sim = _block(material=solids.Material("incompressible_neo_hookean", 1000.0, 2.0e6, 0.3975))
    assert sim.info()["constrained"] and sim.info()["matrix_rows"] == sim.n_particles
    sim.step(60)
    d = sim.diagnostics()
    # The Newton tolerance (measured 9.2e-11 at most, |J - 1| 4.3e-14 at the end).
    assert (d["residual_max"] <= 1e-10).all()
    assert np.abs(sim.jacobians - 1).max() <= 1e-10
    assert len(sim.multipliers) == sim.n_particles
    plain = _block()
    assert not plain.info()["constrained"] and plain.info()["matrix_rows"] == 0


def test_state_roundtrip_is_bitwise() -> None:
    for mat in (MAT, solids.Material("incompressible_neo_hookean", 1000.0, 2.0e6, 0.3975)):
        a = _block(material=mat)
        a.step(15)
        saved = a.state()
        a.step(15)
        b = _block(material=mat)
        b.load_state(saved)
        assert b.step_count == 15 and b.time == saved["time"]
        b.step(15)
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.velocities, b.velocities)
        assert np.array_equal(a.state()["multipliers"], b.state()["multipliers"])
    with pytest.raises(ValueError, match="positions"):
        b.load_state({**saved, "positions": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="lacks 'momenta'"):
        b.load_state({"positions": saved["positions"], "fingerprint": saved["fingerprint"]})
    # Like the fluid's, an elastic state must say whose it is.
    with pytest.raises(ValueError, match="lacks 'fingerprint'"):
        b.load_state({k: v for k, v in saved.items() if k != "fingerprint"})
    other = _block(dt=1e-5)
    with pytest.raises(ValueError, match="fingerprint"):
        other.load_state(saved)
    assert other.step_count == 0


def test_failed_step_raises_and_keeps_the_last_good_state() -> None:
    body = solids.rectangle((0, 0), (0.05, 0.05), 0.01)
    body = body.with_velocity(lambda q: np.column_stack([-2e4 * q[:, 0], 0 * q[:, 0]]))
    sim = solids.simulation(body, MAT, dt=1e-4)
    q0 = sim.positions.copy()
    with pytest.raises(NonFiniteError, match="inverted"):
        sim.step()
    assert sim.step_count == 0 and np.array_equal(sim.positions, q0)


def _args(n: int = 9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    b = solids.rectangle((0, 0), (0.03, 0.03), 0.01)
    return b.positions, np.zeros_like(b.positions), np.full(len(b.positions), 0.1)


KW = {"dt": 1e-5, "spacing": 0.01, "density": 1000.0, "youngs_modulus": 1e6, "poisson_ratio": 0.3}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"density": -1.0}, "density"),
        ({"youngs_modulus": 0.0}, "Young"),
        ({"poisson_ratio": 0.5}, "Poisson"),
        ({"poisson_ratio": -1.0}, "Poisson"),
        ({"material": "rubber"}, "unknown material"),
        ({"kernel": "mps"}, "unknown kernel"),
        ({"hourglass": -1.0}, "hourglass"),
        ({"gravity": [0.0, 0.0, 1.0]}, "gravity"),
        ({"walls": [([0.0, 0.0], 0.0)]}, "wall"),
        ({"body": [0, 1]}, "body"),
        ({"body": [-1] * 9}, "body"),
        ({"prescribed": [True]}, "prescribed"),
    ],
)
def test_bad_parameters_raise_value_error(change: dict[str, object], message: str) -> None:
    q, v, m = _args()
    with pytest.raises(ValueError, match=message):
        ElasticSimulation(q, v, m, **{**KW, **change})  # type: ignore[arg-type]


def test_bad_arrays_raise_value_error() -> None:
    q, v, m = _args()
    bad_q = q.copy()
    bad_q[0, 0] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        ElasticSimulation(bad_q, v, m, **KW)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="masses"):
        ElasticSimulation(q, v, np.zeros(len(m)), **KW)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        ElasticSimulation(q, v[:3], m, **KW)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        ElasticSimulation(q[:, :1], v, m, **KW)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="real numbers"):
        ElasticSimulation(q + 1j, v, m, **KW)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="at least one particle"):
        ElasticSimulation(np.zeros((0, 2)), np.zeros((0, 2)), [], **KW)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown scene"):
        _run("jelly", Path("."))
    with pytest.raises(ValueError, match="unknown parameter"):
        _run("spinning-plate", Path("."), colour="red")


def test_cli_runs_the_elastic_scenes_and_resumes_bit_for_bit(tmp_path: Path) -> None:
    from hpm_rs import cli
    from hpm_rs.io.checkpoint import CHECKPOINT, load_checkpoint

    rings = tmp_path / "rings"
    args = ["--dx", "0.0025", "--t-end", "0.002", "--output-every-s", "2e-4", "--quiet"]
    assert cli.main(["run", "colliding-rings", *args, "--out", str(rings)]) == 0
    with open(rings / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {"vx_ring0", "vx_ring1", "e_strain", "e_kinetic"} <= set(rows[0])
    assert len(rows) >= 11  # t = 0, every 2e-4 s, and the end
    summary = json.loads((rings / "summary.json").read_text())
    assert summary["error"] is None and "velocity.png" in summary["outputs"]
    # Interrupted at half time, resumed: the same state as one uninterrupted run.
    spin = ["--dx", "0.01", "--dt", "2e-5", "--output-every-s", "1e-3", "--quiet"]
    half, full = tmp_path / "half", tmp_path / "full"
    assert cli.main(["run", "spinning-plate", *spin, "--t-end", "0.004", "--out", str(half)]) == 0
    assert cli.main(["resume", str(half), "--t-end", "0.008", "--quiet"]) == 0
    assert cli.main(["run", "spinning-plate", *spin, "--t-end", "0.008", "--out", str(full)]) == 0
    a = load_checkpoint(half / CHECKPOINT)["state"]
    b = load_checkpoint(full / CHECKPOINT)["state"]
    assert int(a["step_count"]) == int(b["step_count"]) == 400
    assert np.array_equal(a["positions"], b["positions"])
    assert np.array_equal(a["momenta"], b["momenta"])
    # Bad flags exit 2 with a clear message instead of a traceback.
    bad = ["run", "oscillating-plate", "--dx", "0.003", "--t-end", "0.001", "--quiet"]
    assert cli.main([*bad, "--out", str(tmp_path / "bad")]) == 2


def test_the_cli_scales_the_explicit_step_with_the_spacing(tmp_path: Path) -> None:
    from hpm_rs.cli.run import parse_run

    params = parse_run("oscillating-plate", ["--dx", "0.005"])[1]
    coarse = parse_run("oscillating-plate", ["--dx", "0.01"])[1]
    assert params["dt"] == pytest.approx(0.5 * coarse["dt"], rel=1e-12)
    # 0.3 dx / c with c the plate material's fastest wave speed
    assert params["dt"] == pytest.approx(0.3 * 0.005 / MAT.wave_speed, rel=1e-12)
    # an explicit --dt wins
    assert parse_run("oscillating-plate", ["--dt", "1e-6"])[1]["dt"] == 1e-6
    # a written scene file leaves dt out, and loading it (with another spacing) scales it
    text = scenes.scene_toml("oscillating-plate")
    assert "\n# dt =" in text
    path = tmp_path / "plate.toml"
    lines = ["dx = 0.005" if ln.startswith("dx =") else ln for ln in text.splitlines()]
    path.write_text("\n".join(lines) + "\n")
    loaded = scenes.load_scene(path)
    assert loaded.params["dt"] == pytest.approx(params["dt"], rel=1e-12)


def test_the_elastic_scenes_take_the_fourth_order_integrator(tmp_path: Path) -> None:
    # The solids share the fluid's integrator, so --integrator yoshida4 composes three
    # Störmer–Verlet stages into a fourth-order step: at the same dt the energy error of
    # the spinning plate falls by far more than the threefold cost.
    from hpm_rs import cli

    errors = {}
    for name in ("rattle", "yoshida4"):
        out = tmp_path / name
        args = ["--dx", "0.01", "--dt", "4e-5", "--t-end", "0.01", "--quiet"]
        assert (
            cli.main(["run", "spinning-plate", *args, "--integrator", name, "--out", str(out)]) == 0
        )
        summary = json.loads((out / "summary.json").read_text())
        assert summary["parameters"]["integrator"] == name
        errors[name] = summary["energy_error_max_rel"]
    # Measured: 9.1e-7 (Störmer–Verlet) and 3.6e-9 (Yoshida-4), a ratio of 0.004.
    assert errors["yoshida4"] < 0.01 * errors["rattle"]
    bad = ["run", "spinning-plate", "--integrator", "euler", "--out", str(tmp_path / "x")]
    assert cli.main(bad) == 2


def _boundary_area(reference: np.ndarray, q: np.ndarray) -> float:
    """The area of the polygon through the outer ring of a square lattice's particles
    (found, and ordered by angle, in the ``reference`` positions) at positions ``q``."""
    c = reference.mean(axis=0)
    h = np.abs(reference - c).max()
    ring = np.nonzero(np.isclose(np.abs(reference - c).max(axis=1), h))[0]
    ring = ring[np.argsort(np.arctan2(*(reference[ring] - c).T[::-1]))]
    x, y = q[ring].T
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_incompressible_block_keeps_the_area_its_boundary_encloses() -> None:
    # An independent measure of the volume the constraint J_i = 1 is to hold: the area of
    # the polygon through the boundary particles, against the exact initial area — the
    # (0.1 − dx)² = 0.095² m² between the outer particles' centres, which the stretch
    # x·1.2, y/1.2 keeps. Measured over 0.015 s: within 7.7e-5 of it (bound 2.5e-4); the
    # compressible neo-Hookean block (ν 0.3975) released from the same stretch changes it
    # by 6.7e-2.
    ref = solids.rectangle((-0.05, -0.05), (0.05, 0.05), 0.005).positions
    exact = 0.095**2
    dt = _step("incompressible-block")
    for material, low, high in (
        ("incompressible_neo_hookean", 0.0, 2.5e-4),
        ("neo_hookean", 2e-2, 1.0),  # measured 6.7e-2: the measure sees a volume change
    ):
        sim = scenes.incompressible_block_simulation(dt=dt, material=material)
        assert _boundary_area(ref, sim.positions) == pytest.approx(exact, rel=1e-14)
        worst = 0.0
        for _ in range(134):
            sim.step(2)
            worst = max(worst, abs(_boundary_area(ref, sim.positions) / exact - 1.0))
        assert low <= worst < high, (material, worst)


def test_incompressible_block_holds_its_volume_and_oscillates_back(tmp_path: Path) -> None:
    # An incompressible neo-Hookean square released from the stretch x·1.2, y/1.2: RATTLE
    # keeps every J_i = 1 to the Newton tolerance at every step, the energy error is
    # bounded and second order in dt, and the block swings back through its reference
    # width (0.095 m between the outer particles' centres).
    dt = _step("incompressible-block")
    runs = {}
    for f in (1.0, 0.5):
        out = tmp_path / f"dt{f}"
        runs[f] = _run("incompressible-block", out, dt=f * dt, t_end=0.015)
    s = runs[1.0]
    # Measured: 9.0e-11 and 9.99e-11 (the tolerance is 1e-10).
    assert s["residual_max"] <= 1e-10 and runs[0.5]["residual_max"] <= 1e-10
    assert s["min_jacobian"] >= 1.0 - 1e-10
    # Measured: 2.3e-3 at the CFL-0.3 step and 5.4e-4 at half of it (ratio 4.32).
    assert s["energy_error_max_rel"] < 7e-3
    ratio = s["energy_error_max_rel"] / runs[0.5]["energy_error_max_rel"]
    assert 3.2 < ratio < 4.8, ratio
    # Measured: width 0.114 m at release, 0.083267 m at its narrowest (0.083257 m at
    # half the step: converged in dt to 1.0e-5 m; bound 3e-5 m), never wider than at
    # release. The narrowest width, two-sided: past the reference width 0.095 m, and not
    # past 0.095/1.2 m, where a homogeneous swing that kept all its energy would turn
    # (W = μ/2 (λ² + λ⁻² − 2) is the same at the stretches 1.2 and 1/1.2).
    assert s["width_initial"] == pytest.approx(1.2 * 0.095)
    assert 0.095 / 1.2 < s["width_min"] < 0.095
    assert abs(s["width_min"] - runs[0.5]["width_min"]) < 3e-5
    assert s["width_max"] < 1.02 * s["width_initial"]
    sim = scenes.incompressible_block_simulation()
    sim.step(50)
    assert sim.diagnostics()["residual_max"].max() <= 1e-10
    assert (out / "width.png").stat().st_size > 0
