"""The Python API of the extension: set-up, stepping, state, and clear errors for bad input.

These tests import the compiled module directly: if it is not built they fail, not skip.
"""

from __future__ import annotations

from typing import Any

import hpm_rs
import numpy as np
import pytest
from hpm_rs import _core
from hpm_rs.geometry import standing_wave_lattice
from hpm_rs.options import FluidOptions
from hpm_rs.scenes import standing_wave_simulation

KEYWORDS = (
    *("dt", "spacing", "box_lo", "box_hi", "periodic", "gravity", "volumes", "planar_walls"),
    "threads",
)
"""The keywords of ``_core.Simulation`` besides its arrays and ``options``."""


def _raw(**fields: object) -> FluidOptions:
    """Fluid options with ``fields`` set past the dataclass's own checks: what reaches the
    core is checked there too (the core reads any object by its fields' names)."""
    options = FluidOptions()
    for name, value in fields.items():
        object.__setattr__(options, name, value)
    return options


def _drop(n: int = 5, dx: float = 0.1) -> dict[str, np.ndarray]:
    g = np.arange(-n, n + 1) * dx
    x, y = np.meshgrid(g, g)
    pts = np.column_stack([x.ravel(), y.ravel()])
    pts = pts[np.linalg.norm(pts, axis=1) <= n * dx + 1e-12]
    vel = np.column_stack([0.2 - pts[:, 1], pts[:, 0]])
    return {
        "positions": pts,
        "velocities": vel,
        "masses": np.full(len(pts), 1000 * dx * dx),
        "kinds": np.zeros(len(pts), dtype=np.int64),
    }


def _make(**over: object) -> _core.Simulation:
    """The drop with the arrays, keywords and options fields (unchecked, :func:`_raw`) of
    ``over`` replaced."""
    d = _drop()
    kw: dict[str, object] = {"dt": 1e-3, "spacing": 0.1}
    d.update({k: v for k, v in over.items() if k in d})  # type: ignore[misc]
    kw.update({k: v for k, v in over.items() if k in KEYWORDS})
    fields = {k: v for k, v in over.items() if k not in d and k not in KEYWORDS}
    return _core.Simulation(
        d["positions"], d["velocities"], d["masses"], d["kinds"], **kw, options=_raw(**fields)
    )


def test_step_conserves_momentum_and_reports_diagnostics() -> None:
    # Every step's momenta projected, so every step's diagnostics measured.
    sim = _make(threads=2, projection="every-step")
    sim.step(20)
    assert sim.step_count == 20
    assert sim.time == pytest.approx(0.02)
    h = sim.diagnostics()
    assert len(h["time"]) == 21
    # Round-off: measured 1.4e-15 of the momentum and 9.5e-16 of the angular momentum.
    assert np.ptp(h["momentum_x"]) < 1e-12 * abs(h["momentum_x"][0])
    assert np.ptp(h["angular_momentum_z"]) < 1e-13 * abs(h["angular_momentum_z"][0])
    assert h["residual_max"].max() <= 1e-10  # the Newton tolerance (measured 7.2e-11)
    assert sim.positions.shape == (sim.n_particles, 2)
    assert set(sim.timers()) >= {"neighbor_search", "factorization", "solves", "total"}


def test_arrays_come_back_in_the_users_order() -> None:
    # Fluid and wall particles interleaved in the user's arrays: the core keeps the fluid
    # first internally, so every array must be mapped back to the user's rows. The walls
    # lie beyond the kernel's support below the drop, so the drop's rotation stays tangent
    # to its constraints and its velocities come back unchanged.
    d = _drop()
    low = d["positions"][:, 1].min()
    xw = np.linspace(-0.5, 0.5, 11)
    walls = np.column_stack([xw, np.full_like(xw, low - 0.5)])
    pos = np.vstack([d["positions"], walls])
    vel = np.vstack([d["velocities"], np.zeros_like(walls)])
    mass = np.concatenate([d["masses"], np.full(len(xw), 7.0)])
    kinds = np.concatenate([d["kinds"], np.ones(len(xw), dtype=np.int64)])
    perm = np.random.default_rng(1).permutation(len(mass))
    sim = _core.Simulation(pos[perm], vel[perm], mass[perm], kinds[perm], dt=1e-3, spacing=0.1)
    fluid_first = np.argsort(kinds[perm], kind="stable")
    assert not np.array_equal(fluid_first, np.arange(len(perm)))  # the order is not the identity
    np.testing.assert_array_equal(sim.kinds, kinds[perm])
    np.testing.assert_array_equal(sim.masses, mass[perm])
    np.testing.assert_allclose(sim.positions, pos[perm])
    np.testing.assert_allclose(sim.velocities, vel[perm], atol=1e-12)
    is_wall = kinds[perm] == 1
    assert np.all(sim.pressure[is_wall] == 0.0) and np.all(np.isnan(sim.density[is_wall]))
    sim.step(5)
    # Walls stay where the user put them; the fluid moved.
    np.testing.assert_array_equal(sim.positions[is_wall], pos[perm][is_wall])
    assert np.abs(sim.positions[~is_wall] - pos[perm][~is_wall]).max() > 1e-4


def test_non_contiguous_and_integer_inputs_are_accepted() -> None:
    d = _drop()
    wide = np.zeros((len(d["masses"]), 4))
    wide[:, ::2] = d["positions"]
    sim = _core.Simulation(
        wide[:, ::2],
        d["velocities"].tolist(),
        d["masses"],
        d["kinds"].astype(np.int8),
        dt=1e-3,
        spacing=0.1,
    )
    np.testing.assert_allclose(sim.positions, d["positions"])


@pytest.mark.parametrize(
    ("over", "fragment"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"support": 0.5}, "support"),
        ({"kernel": "mps"}, "kernel"),
        ({"free_surface": "maybe"}, "free-surface"),
        ({"linear_solver": "lu"}, "linear solver"),
        ({"ordering": "metis"}, "factor ordering"),
        ({"gravity": [0.0]}, "gravity"),
        ({"periodic": [True, False]}, "box_lo"),
        ({"core_radius": 1.0}, "core radius"),
        ({"core_radius": -0.1}, "core radius"),
        ({"core_pressure": float("inf")}, "core pressure"),
        ({"core_pressure": -5.0}, "core pressure"),
        ({"core_shape": "cone"}, "core_shape"),
    ],
)
def test_bad_parameters_raise_value_error(over: dict[str, object], fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        _make(**over)


def test_an_options_field_the_core_cannot_read_is_named() -> None:
    # The core reads the options object field by field: a value of the wrong type, or an
    # object without the field, fails naming it (with the error's own type).
    with pytest.raises(TypeError, match="options.support"):
        _make(support="wide")
    with pytest.raises(OverflowError, match="options.max_newton"):
        _make(max_newton=-1)
    with pytest.raises(ValueError, match="options.solve_precision: must be .*half"):
        _make(solve_precision="half")
    with pytest.raises(ValueError, match="options.projection"):
        _make(projection="sometimes")
    d = _drop()

    class Partial:
        kernel = "quintic"

    with pytest.raises(AttributeError, match="options.free_surface"):
        _core.Simulation(
            d["positions"], d["velocities"], d["masses"], d["kinds"], dt=1e-3, spacing=0.1,
            options=Partial(),
        )  # fmt: skip


def test_the_options_reach_the_core_as_given() -> None:
    # Every FluidOptions field away from its default reaches the core's Config: info()
    # shows each under its field's name.
    away = {
        "free_surface": "unilateral",
        "kernel": "quintic",
        "support": 3.0,
        "rest_density": 1100.0,
        "core_radius": 0.3,
        "core_pressure": 10.0,
        "core_shape": "smooth",
        "linear_solver": "cg",
        "ordering": "amd",
        "integrator": "yoshida4",
        "tolerance": 1e-9,
        "max_newton": 7,
        "symbolic_reuse": 3,
        "solve_precision": "single",
        "refactor_newton": 2,
        "projection": "deferred",
        "skin": 0.2,
    }
    defaults = FluidOptions()
    assert set(away) == set(defaults.__dataclass_fields__)
    for name, value in away.items():
        assert getattr(defaults, name) != value, name
    d = _drop()
    info = _core.Simulation(
        d["positions"], d["velocities"], d["masses"], d["kinds"], dt=1e-3, spacing=0.1,
        options=FluidOptions(**away),
    ).info()  # fmt: skip
    for name, value in away.items():
        assert info[name] == value, name
    assert (info["single_precision_solves"], info["single_precision_factor"]) == (True, False)
    assert info["defer_projection"] is True


def test_the_elastic_simulation_reads_its_options_by_name() -> None:
    # ElasticOptions crosses the same way: every field reaches the core's SolverOptions,
    # and a field the core cannot read is named.
    from hpm_rs import solids
    from hpm_rs.options import ElasticOptions

    body = solids.rectangle((0.0, 0.0), (0.04, 0.04), 0.01)
    away = {
        "integrator": "yoshida4",
        "tolerance": 1e-9,
        "max_newton": 9,
        "exact_newton_after": 3,
        "anderson": 2,
        "projection": "deferred",
    }
    assert set(away) == set(ElasticOptions.__dataclass_fields__)
    info = solids.simulation(body, dt=1e-5, options=ElasticOptions(**away)).info()
    for name, value in away.items():
        assert info[name] == value, name
    assert info["defer_projection"] is True
    bad = ElasticOptions()
    object.__setattr__(bad, "anderson", "four")
    with pytest.raises(TypeError, match="options.anderson"):
        solids.simulation(body, dt=1e-5, options=bad)


def test_bad_arrays_raise_value_error() -> None:
    d = _drop()
    bad = d["positions"].copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        _make(positions=bad)
    v = d["velocities"].copy()
    v[0, 0] = np.inf
    with pytest.raises(ValueError, match="not finite"):
        _make(velocities=v)
    m = d["masses"].copy()
    m[2] = -1.0
    with pytest.raises(ValueError, match="mass"):
        _make(masses=m)
    with pytest.raises(ValueError, match="shape"):
        _make(velocities=d["velocities"][:-1])
    with pytest.raises(ValueError, match="2 or 3"):
        _make(positions=np.zeros((len(d["masses"]), 4)), velocities=np.zeros((len(d["masses"]), 4)))
    c = d["positions"].copy()
    c[1] = c[0]
    with pytest.raises(ValueError, match="coincide"):
        _make(positions=c)
    with pytest.raises(ValueError, match="no fluid"):
        _make(kinds=np.ones(len(d["masses"]), dtype=np.int64))
    with pytest.raises(ValueError, match="kinds"):
        _make(kinds=np.full(len(d["masses"]), 7))
    with pytest.raises(ValueError, match="outside the periodic box"):
        _make(box_lo=[-0.2, -1.0], box_hi=[0.2, 1.0], periodic=[True, False], support=1.2)
    with pytest.raises(ValueError, match="positions"):
        _make(positions="not an array")


def _coarse_wave(positions: np.ndarray | None = None, **options: Any) -> _core.Simulation:
    """The coarse standing wave (dx 0.1, planar bottom wall at y = -1) rebuilt through the
    constructor, with ``positions`` (default: the scene's) and the options fields
    ``options``."""
    sim = standing_wave_simulation(spacing=0.1, dt=4e-3)
    q = np.asarray(sim.positions) if positions is None else positions
    return _core.Simulation(
        q,
        np.zeros_like(q),
        sim.masses,
        sim.kinds,
        dt=4e-3,
        spacing=0.1,
        box_lo=sim.info()["box_lo"],
        box_hi=sim.info()["box_hi"],
        periodic=[True, False],
        gravity=[0.0, -9.81],
        planar_walls=[(1, -1.0, -1, 3)],
        options=FluidOptions(**options),
    )


def test_newton_failure_raises_convergence_error_and_keeps_state() -> None:
    sim2 = _coarse_wave(max_newton=1, tolerance=1e-14)
    before = sim2.positions
    with pytest.raises(hpm_rs.ConvergenceError, match="step 0"):
        sim2.step(3)
    assert sim2.step_count == 0
    np.testing.assert_array_equal(sim2.positions, before)
    assert issubclass(hpm_rs.ConvergenceError, hpm_rs.SimulationError)


def test_planar_wall_admits_a_particle_past_its_plane_but_not_at_its_first_layer() -> None:
    # The wall's first (smeared) layer lies half a spacing below its plane at y = -1: a
    # fluid particle that sank a little past the plane (as a relaxed fluid may) is a valid
    # state, one at the first layer is inside the wall.
    positions = np.asarray(_coarse_wave().positions).copy()
    lowest = int(np.argmin(positions[:, 1]))

    def make(y: float) -> _core.Simulation:
        p = positions.copy()
        p[lowest, 1] = y
        return _coarse_wave(p)

    past = make(-1.0 - 0.03)
    assert np.asarray(past.positions)[:, 1].min() == pytest.approx(-1.03)
    with pytest.raises(ValueError, match="inside the planar wall"):
        make(-1.0 - 0.05)


def test_three_dimensional_standing_wave_steps() -> None:
    sim = standing_wave_simulation(dim=3, spacing=0.1, dt=4e-3, slab_layers=7)
    sim.step(5)
    h = sim.diagnostics()
    assert sim.dim == 3
    assert h["residual_max"].max() <= 1e-10  # the Newton tolerance (measured 4.9e-11)
    # Round-off at every step (the projection is made at every step: a NaN is a failure,
    # not an unmeasured step): measured 2.3e-15 and 4.8e-15.
    assert np.isfinite(h["momentum_x"]).all() and np.isfinite(h["momentum_z"]).all()
    assert np.max(np.abs(h["momentum_x"])) < 1e-12
    assert np.max(np.abs(h["momentum_z"])) < 1e-12


def test_ctrl_c_stops_between_steps_and_keeps_a_good_state() -> None:
    import os
    import signal
    import threading

    sim = standing_wave_simulation(spacing=0.1, dt=4e-3)
    sim.step(1)  # a good step before the interrupted call, whenever the signal comes
    # Python's own Ctrl-C handler, also where SIGINT is ignored (a background job)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.step(10**6)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    # Stopped between two steps of the call (how many ran depends on the host, not
    # asserted), at a state as good as any step's.
    n = sim.step_count
    assert 1 <= n < 10**6
    assert np.isfinite(sim.positions).all()
    assert len(sim.diagnostics()["time"]) == n + 1
    sim.step(2)  # still usable
    assert sim.step_count == n + 2


def test_unilateral_free_surface_keeps_density_at_or_below_rest() -> None:
    sim = standing_wave_simulation(spacing=0.1, dt=4e-3, free_surface="unilateral")
    sim.step(20)
    fluid = sim.kinds == 0
    rho, rho0, lam = sim.density[fluid], sim.rest_density[fluid], sim.pressure[fluid]
    # The Newton tolerance on 1 - rho0/rho (1e-10), doubled for rounding: measured 6.3e-13.
    assert (rho <= rho0 * (1 + 2e-10)).all()
    assert (lam >= 0).all()
    assert sim.diagnostics()["residual_max"].max() <= 1e-10  # measured 9.9e-11


def test_fourth_order_composition_is_available_and_conserves() -> None:
    sim = standing_wave_simulation(spacing=0.1, dt=4e-3, integrator="yoshida4")
    assert sim.info()["integrator"] == "yoshida4"
    sim.step(10)
    h = sim.diagnostics()
    assert h["residual_max"].max() <= 1e-10  # the Newton tolerance (measured 7.8e-11)
    assert np.isfinite(h["momentum_x"]).all()  # measured at every step
    assert np.max(np.abs(h["momentum_x"])) < 1e-12  # round-off (measured 2.2e-14)
    with pytest.raises(ValueError, match="integrator"):
        standing_wave_simulation(spacing=0.1, dt=4e-3, integrator="euler")


def test_factor_orderings_give_one_trajectory_and_nested_dissection_fills_less() -> None:
    # The ordering changes the factor, not the solution: both runs satisfy the constraints
    # to the Newton tolerance, so they agree far below the particle spacing.
    runs = {}
    for ordering in ("nested-dissection", "amd"):
        sim = standing_wave_simulation(spacing=0.04, dt=2e-3, ordering=ordering)
        sim.step(20)
        info = sim.info()
        assert info["ordering"] == ordering
        assert sim.diagnostics()["residual_max"].max() <= 1e-10  # measured 7.3e-11
        runs[ordering] = (sim.positions, int(info["factor_nnz"]))
    (q_nd, nnz_nd), (q_amd, nnz_amd) = runs["nested-dissection"], runs["amd"]
    assert np.abs(q_nd - q_amd).max() < 7e-11 * 0.04  # measured 2.3e-11 spacings
    assert nnz_nd < nnz_amd


def test_time_reversal_retraces_the_trajectory() -> None:
    sim = standing_wave_simulation(spacing=0.1, dt=4e-3)
    q0 = sim.positions
    sim.step(25)
    assert np.abs(sim.positions - q0).max() > 1e-3
    sim.reverse_momenta()
    sim.step(25)
    # To the Newton tolerance: measured 2.8e-11 m (moved 0.070 m).
    assert np.abs(sim.positions - q0).max() < 9e-11


def test_arrays_of_the_wrong_dtype_are_refused_not_cast() -> None:
    d = _drop()
    with pytest.raises(ValueError, match="real numbers.*complex"):
        _make(positions=d["positions"] + 1e-3j)
    with pytest.raises(ValueError, match="real numbers"):
        _make(masses=d["masses"].astype(str))
    with pytest.raises(ValueError, match="kinds must hold whole numbers"):
        _make(kinds=np.full(len(d["masses"]), 0.5))
    # integer and float32 arrays, lists and non-contiguous views are fine
    sim = _make(
        positions=np.asfortranarray(d["positions"]).astype(np.float32).astype(float),
        masses=list(d["masses"]),
        kinds=d["kinds"].astype(np.int8),
    )
    wide = np.zeros((len(d["masses"]), 5))
    wide[:, 1::2] = d["velocities"]
    sim2 = _make(velocities=wide[:, 1::2])
    assert np.array_equal(sim2.velocities, _make().velocities)
    assert sim.n_particles == len(d["masses"])


def test_relaxed_still_water_stays_an_order_of_magnitude_quieter_than_the_lattice() -> None:
    # Under hydrostatic pressure the square lattice is not a stable equilibrium of the
    # discrete Lagrangian: round-off grows into tens of joules of particle motion within
    # 1.5 s. Kinetic-damping relaxation settles the particles into a much quieter state
    # (not a strictly stable one: its residual motion still grows about threefold here).
    dx, dt = 0.1, 4e-3
    # Every step's kinetic energy measured: the projection at every step.
    every = {"projection": "every-step"}
    square = standing_wave_simulation(spacing=dx, dt=dt, amplitude=0.0, threads=1, **every)
    relaxed = standing_wave_simulation(
        spacing=dx, dt=dt, amplitude=0.0, threads=1, lattice="relaxed", relax_time=2.0, **every
    )
    assert relaxed.n_fluid == square.n_fluid
    assert relaxed.kinetic_energy() == 0.0
    ke = {}
    for name, sim in (("square", square), ("relaxed", relaxed)):
        sim.step(375)
        e = sim.diagnostics()["e_kinetic"][1:]
        # means over the first and the last 50 steps, and the maximum
        ke[name] = (e[:50].mean(), e[-50:].mean(), e.max())
        assert sim.diagnostics()["residual_max"].max() <= 1e-10  # measured 9.96e-11, 6.7e-12
    assert ke["square"][0] < 1e-12  # still at round-off over the first 0.2 s (3.4e-15 J) ...
    assert ke["square"][1] > 10.0  # ... and grown by 1.5 s (measured 57.5 J, 63.6 J at most)
    # The relaxed set stays at a few joules (measured 1.85 J at 1.5 s, 1.95 J at most: 0.032
    # and 0.034 of the square lattice's).
    assert ke["relaxed"][2] < 0.15 * ke["square"][1]
    assert ke["relaxed"][1] < 0.1 * ke["square"][1]


def test_relaxed_standing_wave_holds_the_water_under_the_initial_surface() -> None:
    dx, h, amp = 0.1, 1.0, 0.1
    sim = standing_wave_simulation(spacing=dx, dt=4e-3, threads=1, lattice="relaxed")
    q = sim.positions
    m = sim.masses
    assert np.isclose(m.sum(), 1000.0 * h * 2.0, rtol=1e-2)
    # Every particle lies under the initial surface (stretched columns).
    eta0 = amp * np.cos(np.pi * (q[:, 0] + 1.0))
    assert np.all(q[:, 1] < eta0)
    assert np.all(q[:, 1] > -h)
    sim.step(10)
    d = sim.diagnostics()
    assert d["residual_max"].max() <= 1e-10  # the Newton tolerance (measured 7.1e-11)
    assert np.isfinite(d["momentum_x"]).all()
    assert np.max(np.abs(d["momentum_x"])) < 1e-12  # round-off (measured 1.6e-14)
    with pytest.raises(ValueError, match="lattice"):
        standing_wave_simulation(spacing=dx, dt=4e-3, lattice="hexagonal")
    with pytest.raises(ValueError, match="relax_time"):
        standing_wave_simulation(spacing=dx, dt=4e-3, lattice="relaxed", relax_time=-1.0)


def test_core_repulsion_is_inert_while_particles_keep_their_spacing() -> None:
    # On the coarse wave no two particles come within 0.3 spacings in 30 steps: the
    # trajectory is the one without the repulsion, bit for bit, and info reports it.
    runs = {}
    for radius in (0.0, 0.3):
        sim = standing_wave_simulation(
            spacing=0.1, dt=4e-3, core_radius=radius, core_pressure=1e3 if radius else 0.0
        )
        sim.step(30)
        runs[radius] = (sim.positions, sim.diagnostics()["e_total"])
        assert sim.info()["core_radius"] == radius
    np.testing.assert_array_equal(runs[0.0][0], runs[0.3][0])
    np.testing.assert_array_equal(runs[0.0][1], runs[0.3][1])


def test_the_core_shape_reaches_the_solver_and_changes_only_a_close_pair() -> None:
    # Inert on the coarse wave with either profile (no pair inside 0.3 spacings)...
    runs = {}
    for shape in ("cusp", "smooth"):
        sim = standing_wave_simulation(
            spacing=0.1, dt=4e-3, core_radius=0.3, core_pressure=1e3, core_shape=shape
        )
        sim.step(30)
        assert sim.info()["core_shape"] == shape
        runs[shape] = sim.positions
    np.testing.assert_array_equal(runs["cusp"], runs["smooth"])
    # ...and a pair pushed inside the core feels the profile: the cone pushes harder there.
    energy = {}
    q = np.array(standing_wave_simulation(spacing=0.1, dt=4e-3).positions)
    q[1] = q[0] + [0.01, 0.0]
    for shape in ("cusp", "smooth"):
        moved = _coarse_wave(q, core_radius=0.5, core_pressure=1e3, core_shape=shape)
        energy[shape] = moved.diagnostics()["e_potential"][0]
    # At r = 0.2 r_c: (1 − 0.2)⁴ = 0.41 against (1 − 0.04)⁴ = 0.85 of the barrier, per pair.
    assert energy["smooth"] > energy["cusp"]


def test_a_single_precision_factor_keeps_the_trajectory_and_resumes_bit_for_bit() -> None:
    runs = {}
    for single in (False, True):
        sim = standing_wave_simulation(
            spacing=0.05, dt=2e-3, solve_precision="single-factor" if single else "single"
        )
        sim.step(20)
        info = sim.info()
        assert info["single_precision_factor"] is single
        assert info["single_factor_fallbacks"] == 0
        assert info["single_factorizations"] == (info["factorizations"] if single else 0)
        assert info["factorizations"] > 0
        assert sim.diagnostics()["residual_max"].max() <= 1e-10  # measured 6.7e-11
        runs[single] = sim
    # Newton meets the same tolerance either way: one trajectory, far below a spacing
    # (measured 1.6e-11 spacings).
    assert np.abs(runs[True].positions - runs[False].positions).max() < 5e-11 * 0.05
    # The counters travel with the state, and a resumed run continues bit for bit.
    sim = runs[True]
    state = sim.state()
    resumed = standing_wave_simulation(spacing=0.05, dt=2e-3, solve_precision="single-factor")
    resumed.load_state(state)
    assert resumed.info()["single_factorizations"] == sim.info()["single_factorizations"]
    sim.step(10)
    resumed.step(10)
    np.testing.assert_array_equal(resumed.positions, sim.positions)
    # A state written before these counters existed loads, with them at zero.
    new_keys = ("single_factor", "double_factor_retries")
    old = {k: v for k, v in state.items() if not k.startswith(new_keys)}
    again = standing_wave_simulation(spacing=0.05, dt=2e-3, solve_precision="single-factor")
    again.load_state(old)
    assert again.info()["single_factorizations"] == 0
    assert again.info()["double_factor_retries"] == 0
    # The precision of the factor is part of the parameters a state belongs to.
    double = standing_wave_simulation(spacing=0.05, dt=2e-3, solve_precision="single")
    with pytest.raises(ValueError, match="fingerprint"):
        double.load_state(state)


def test_a_checkpoint_of_an_earlier_format_is_refused_by_name() -> None:
    # Checkpoints carry the format of their layout and fingerprint (3 since the solver
    # options split into the integrator's and the factor's; 2 before, since the core put
    # every system under one integrator); one without it (format 1) or of format 2 is
    # refused with a message that says so, not as a fingerprint mismatch.
    sim = standing_wave_simulation(spacing=0.05, dt=2e-3, threads=1)
    state = sim.state()
    assert int(state["format"]) == 3
    old = dict(state)
    del old["format"]
    with pytest.raises(ValueError, match="format 1 and this build reads format 3"):
        standing_wave_simulation(spacing=0.05, dt=2e-3, threads=1).load_state(old)
    old["format"] = 2
    with pytest.raises(ValueError, match="format 2 and this build reads format 3"):
        standing_wave_simulation(spacing=0.05, dt=2e-3, threads=1).load_state(old)
    # The thread count is not part of the fingerprint.
    other = standing_wave_simulation(spacing=0.05, dt=2e-3, threads=2)
    assert int(other.state()["fingerprint"]) == int(state["fingerprint"])
    other.load_state(state)


def _splash(single_precision_factor: bool) -> _core.Simulation:
    """The coarse tank (dx 0.05, support 4, core 250 Pa) with 3 m/s random velocities:
    within a few steps particles collide and splash, and a step's Newton iteration fails."""
    dx, depth, support = 0.05, 1.0, 4.0
    scene = standing_wave_lattice(2, dx, 0.1, depth, 2.0, 1000.0, wall_layers=4).particles
    fluid = scene.kinds == 0
    rng = np.random.default_rng(3)
    pos = np.array(scene.positions)[fluid]
    pos += 0.1 * dx * rng.uniform(-1.0, 1.0, pos.shape)
    pos[:, 1] = np.maximum(pos[:, 1], -depth + 0.3 * dx)
    vel = 3.0 * rng.standard_normal(pos.shape)
    return _core.Simulation(
        pos,
        vel,
        scene.masses[fluid],
        scene.kinds[fluid],
        dt=1e-3,
        spacing=dx,
        box_lo=[-1.0, -depth - 10 * dx],
        box_hi=[1.0, 1.0],
        periodic=[True, False],
        gravity=[0.0, -9.81],
        threads=2,
        planar_walls=[(1, -depth, -1, 4)],
        options=FluidOptions(
            support=support,
            skin=0.15,
            core_radius=0.5,
            core_pressure=250.0,
            solve_precision="single-factor" if single_precision_factor else "single",
        ),
    )


def test_a_step_that_fails_with_a_single_precision_factor_is_redone_in_double() -> None:
    # The step whose Newton iteration fails is tried once more with a double-precision
    # factor; when that fails too, the error names the step and the simulation stays at
    # the last good state, bit for bit, as it does without the single-precision factor.
    for single in (True, False):
        sim = _splash(single)
        assert sim.info()["single_precision_factor"] is single
        for _ in range(40):
            good = (sim.positions, sim.velocities, sim.pressure, sim.step_count, sim.time)
            retries = int(sim.info()["double_factor_retries"])
            try:
                sim.step(1)
            except hpm_rs.ConvergenceError as e:
                message = str(e)
                break
        else:
            pytest.fail("the splash ran 40 steps without a Newton failure")
        assert f"after step {good[3]}: residual" in message
        assert message.endswith(f"left at step {good[3]}")
        assert "residual" in message
        # Exactly the failing step was redone, and only with a single-precision factor.
        assert int(sim.info()["double_factor_retries"]) == retries + int(single)
        if single:
            assert int(sim.info()["single_factorizations"]) >= good[3] > 0
        else:
            assert int(sim.info()["single_factorizations"]) == 0
        np.testing.assert_array_equal(sim.positions, good[0])
        np.testing.assert_array_equal(sim.velocities, good[1])
        np.testing.assert_array_equal(sim.pressure, good[2])
        assert (sim.step_count, sim.time) == (good[3], good[4])
        assert len(sim.diagnostics()["time"]) == good[3] + 1
        # Calmed down, it goes on from there exactly as a run resumed from its state does.
        resumed = _splash(single)
        resumed.load_state(sim.state())
        assert resumed.info()["double_factor_retries"] == sim.info()["double_factor_retries"]
        for s in (sim, resumed):
            s.zero_momenta()
            s.step(3)
        np.testing.assert_array_equal(resumed.positions, sim.positions)


def test_solve_precision_and_symbolic_reuse_change_the_cost_not_the_trajectory() -> None:
    d = _drop(n=12)
    runs = {}
    for single, reuse in ((True, 1), (False, 0)):
        sim = _core.Simulation(
            d["positions"],
            d["velocities"],
            d["masses"],
            d["kinds"],
            dt=1e-3,
            spacing=0.1,
            options=FluidOptions(
                skin=0.05, solve_precision="single" if single else "double", symbolic_reuse=reuse
            ),
        )
        sim.step(30)
        info = sim.info()
        assert info["single_precision_solves"] is single
        assert info["symbolic_reuse"] == reuse
        assert sim.diagnostics()["residual_max"].max() <= 1e-10  # measured 9.6e-11
        runs[reuse] = (
            sim.positions,
            int(info["symbolic_analyses"]),
            int(info["neighbor_rebuilds"]),
        )
    (q1, analyses1, rebuilds1), (q0, analyses0, rebuilds0) = runs[1], runs[0]
    assert rebuilds0 == rebuilds1 >= 4
    # Without reuse every rebuild is analysed again; with it, about every other one.
    assert analyses0 >= rebuilds0
    assert analyses1 < analyses0
    # Both meet the constraints to the Newton tolerance: one trajectory, far below dx (they
    # agree to round-off: measured 1.4e-14 spacings).
    assert np.abs(q1 - q0).max() < 1e-12 * 0.1
    with pytest.raises(OverflowError):
        _make(symbolic_reuse=-1)


def test_newton_matrix_is_g_m_inverse_g_transpose_from_finite_differences() -> None:
    # A drop with a row of wall particles below it, shuffled so that walls and fluid
    # interleave in the user's arrays: the rows must follow the fluid particles' order.
    d = _drop(n=3)
    walls = np.column_stack([np.arange(-4, 5) * 0.1, np.full(9, -0.4)])
    q = np.vstack([d["positions"], walls])
    kinds = np.concatenate([d["kinds"], np.ones(len(walls), dtype=np.int64)])
    masses = np.full(len(q), 1000 * 0.01)
    perm = np.random.default_rng(3).permutation(len(q))
    q, kinds, masses = q[perm], kinds[perm], masses[perm]
    fluid = np.flatnonzero(kinds == 0)

    def make(positions: np.ndarray) -> _core.Simulation:
        return _core.Simulation(
            positions, np.zeros_like(positions), masses, kinds, dt=1e-3, spacing=0.1
        )

    sim = make(q)
    indptr, indices, data = sim.newton_matrix()
    nf = len(fluid)
    assert indptr.shape == (nf + 1,) and indptr[-1] == len(indices) == len(data)
    a = np.zeros((nf, nf))
    for r in range(nf):
        cols = indices[indptr[r] : indptr[r + 1]]
        assert np.all(np.diff(cols) > 0)
        a[r, cols] = data[indptr[r] : indptr[r + 1]]
    # g_i = V_i (1 - rho0_i / rho_i) with V_i = dx^2: dg_i/dq = V_i rho0_i / rho_i^2 drho_i/dq.
    rho = sim.density[fluid]
    c = 0.01 * sim.rest_density[fluid] / rho**2
    h = 1e-6
    g = np.zeros((nf, 2 * nf))
    for col, p in enumerate(fluid):
        for k in range(2):
            up, down = q.copy(), q.copy()
            up[p, k] += h
            down[p, k] -= h
            g[:, 2 * col + k] = c * (make(up).density[fluid] - make(down).density[fluid]) / (2 * h)
    expected = g @ np.diag(np.repeat(1 / masses[fluid], 2)) @ g.T
    assert np.abs(expected).max() > 0
    # The central difference's own error at h = 1e-6: measured 7.5e-11 of the largest entry.
    np.testing.assert_allclose(a, expected, rtol=0, atol=2.5e-10 * np.abs(expected).max())
    np.testing.assert_array_equal(a, a.T)


def test_every_front_takes_the_cores_one_set_of_solver_defaults() -> None:
    # hpm_rs.options.FluidOptions holds the Python side's one set of defaults: its solver
    # fields are the core's SolverOptions and its physics fields what a Simulation built
    # without options runs with; every fluid scene's flags start from it (with only the
    # scene's declared overrides), and the builders run with it.
    from hpm_rs import options, scenes
    from hpm_rs.cli.run import scene_parser
    from hpm_rs.options import FluidOptions
    from hpm_rs.scenes import dam_break, standing_wave

    core = _core.solver_defaults()
    assert core["single_precision_factor"] is True and core["tolerance"] == 1e-10
    d = FluidOptions()
    # The defaults are the core's, field by field (``fluid_defaults`` writes its Config::new
    # under the fields' names), and the elastic solver's are the same SolverOptions.
    kw = options.to_params(d)
    assert kw == _core.fluid_defaults()
    for key in ("tolerance", "integrator", "ordering", "linear_solver", "max_newton"):
        assert kw[key] == core[key], key
    assert d.symbolic_reuse == core["symbolic_reuse"]
    assert d.refactor_newton == core["refactor_newton"]
    assert d.solve_precision == "single-factor" and d.projection == "every-step"
    assert options.to_params(options.ElasticOptions()) == _core.elastic_defaults()
    for key in ("tolerance", "integrator", "max_newton", "anderson", "exact_newton_after"):
        assert _core.elastic_defaults()[key] == core[key], key
    # A simulation built without options runs with them, and shows them under their names.
    bare = _core.Simulation(
        np.array([[0.0, 0.0], [0.05, 0.0]]),
        np.zeros((2, 2)),
        np.ones(2),
        np.zeros(2, dtype=np.int64),
        dt=1e-3,
        spacing=0.05,
    ).info()
    for key, value in kw.items():
        assert bare[key] == value, key
    assert bare["single_precision_factor"] is True and bare["single_precision_solves"] is True
    # The command line: each fluid scene's flags at their defaults are FluidOptions with the
    # runs' shared overrides (the Newton tolerance from the energy budget), the scene's
    # declared overrides and its default preset's support and core, and nothing else.
    assert (
        options.SCENE_OPTIONS == {"tolerance": options.SCENE_TOLERANCE}
        and options.SCENE_TOLERANCE == 1e-8
    )
    for spec, own in (
        (scenes.SCENES["standing-wave"], standing_wave.DEFAULTS),
        (scenes.SCENES["dam-break"], dam_break.DEFAULTS),
    ):
        params = spec.run_parameters(scene_parser(spec).parse_args([]))
        got = options.from_params(FluidOptions, params)
        preset = options.preset_options(spec.default_preset, params["dx"], params["dt"])
        want = {**options.to_params(d), **options.SCENE_OPTIONS, **own, **preset}
        assert options.to_params(got) == want, spec.name
    assert scenes.SCENES["standing-wave"].default_preset == options.DEFAULT_PRESET == "accurate"
    # The builders run with the core's options and the scene's own overrides (the preset
    # and the runs' tolerance are the command line's).
    info = scenes.standing_wave_simulation(spacing=0.1, dt=2e-3).info()
    for key in ("tolerance", "solve_precision", "kernel", "support"):
        assert info[key] == kw[key], key
    assert info["skin"] == standing_wave.DEFAULTS["skin"]
    dam = scenes.dam_break_simulation(width=0.1, spacing=0.05).info()
    assert dam["free_surface"] == dam_break.DEFAULTS["free_surface"] == "unilateral"


def test_the_deferred_projection_moves_the_particles_as_rattle_does() -> None:
    # The SHAKE form (Leimkuhler & Skeel 1994): skipping the momentum projection inside a
    # step(n) call leaves RATTLE's positions; the projection at the call's end gives its
    # momenta and energies. 100 steps at dx 0.05 against the projection at every step:
    # positions within 7.1e-9 m (1.4e-7 spacings, the Newton tolerance grown by the
    # particles' chaos), the energy at the end within 3.9e-8 J of 1.1e4 J.
    runs = {}
    for projection in ("every-step", "deferred"):
        sim = standing_wave_simulation(spacing=0.05, dt=2e-3, projection=projection, threads=2)
        assert sim.info()["defer_projection"] is (projection == "deferred")
        sim.step(100)
        runs[projection] = sim
    every, deferred = runs["every-step"], runs["deferred"]
    assert np.abs(every.positions - deferred.positions).max() < 2e-8
    assert np.abs(every.velocities - deferred.velocities).max() < 1e-6  # measured 2.1e-7
    e_every, e_deferred = every.diagnostics()["e_total"], deferred.diagnostics()["e_total"]
    assert abs(e_every[-1] - e_deferred[-1]) < 1.2e-7  # J (measured 3.9e-8 J, of 1.1e4 J)
    # Inside the call nothing is measured; at its ends everything is.
    assert np.isnan(e_deferred[1:-1]).all() and np.isfinite(e_deferred[[0, -1]]).all()
    assert np.isfinite(e_every).all()
    # Fewer linear solves: the projection's are gone (measured 375 against 558).
    assert (
        deferred.diagnostics()["solver_iterations"].sum()
        < 0.8 * every.diagnostics()["solver_iterations"].sum()
    )
    # A state saved between calls carries the projection it still owes, if any, and its
    # continuation is the same as the uninterrupted run's.
    sim = standing_wave_simulation(spacing=0.05, dt=2e-3, threads=2, projection="deferred")
    sim.step(10)
    state = sim.state()
    assert float(state["deferred_dt"]) == 0.0  # the call's end projected the momenta
    twin = standing_wave_simulation(spacing=0.05, dt=2e-3, threads=1, projection="deferred")
    twin.load_state(state)
    sim.step(7)
    twin.step(7)
    assert np.array_equal(sim.positions, twin.positions)
    assert np.array_equal(sim.velocities, twin.velocities)
