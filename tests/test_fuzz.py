"""Hostile input, property-based (hypothesis): random, degenerate and adversarial arguments
to the Python API, and mangled scene files for the scene loader. Every call must either work or raise a clear Python exception
(``ValueError``, ``TypeError``, ``OverflowError`` or a ``SimulationError``) — never crash the
interpreter, panic across the FFI boundary (``pyo3_runtime.PanicException`` derives from
``BaseException`` and would escape these ``except`` clauses), hang, or corrupt a running
simulation.

The CI runs 150 examples of each API property and 2,000 mangled scene files;
``HPM_FUZZ_EXAMPLES=3400`` and ``HPM_FUZZ_SCENES=…`` run the campaigns
(``benches/stability/fuzz_files.sh``, ``docs/robustness.md``).
"""

from __future__ import annotations

import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hpm_rs import SimulationError, _core
from hpm_rs.options import FluidOptions
from hpm_rs.scenes import standing_wave_simulation
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

EXAMPLES = int(os.environ.get("HPM_FUZZ_EXAMPLES", "150"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=EXAMPLES <= 150,  # CI: the same examples every run
)
CLEAR = (ValueError, TypeError, OverflowError, SimulationError)

KEYWORDS = frozenset(
    {"dt", "spacing", "box_lo", "box_hi", "periodic", "gravity", "volumes", "planar_walls"}
    | {"threads"}
)
"""The keywords of ``_core.Simulation`` besides its arrays and ``options``; a scene's other
keywords are fields of its options."""


def _simulation(args: tuple[Any, ...], kw: dict[str, Any]) -> _core.Simulation:
    """``_core.Simulation(*args)`` with the keywords of ``kw``, and its other entries as the
    fields of the options, set past the dataclass's own checks: the core checks what it
    reads by itself."""
    options = FluidOptions()
    for name, value in kw.items():
        if name not in KEYWORDS:
            object.__setattr__(options, name, value)
    keywords = {k: v for k, v in kw.items() if k in KEYWORDS}
    return _core.Simulation(*args, **keywords, options=options)

WEIRD_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, 5e-324, 1e-12, 0.1, 1.0, 1e12]),
)
SANE_FLOATS = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def arrays(draw: Any, n: int, dim: int, sane: bool) -> Any:
    """A float array of shape (n, dim), or something almost like it."""
    kind = draw(st.sampled_from(["ok", "ok", "ok", "shape", "dtype", "layout", "list"]))
    elements = SANE_FLOATS if sane and kind != "dtype" else WEIRD_FLOATS
    shape = (n, dim)
    if kind == "shape":
        shape = draw(
            st.sampled_from([(n,), (n, dim + 1), (max(n - 1, 0), dim), (n, dim, 1), (0, dim), ()])
        )
    if kind == "dtype":
        dtype = draw(st.sampled_from([np.int64, np.float32, np.complex128, np.bool_, object, "U3"]))
        base = draw(hnp.arrays(np.float64, shape, elements=SANE_FLOATS))
        try:
            return base.astype(dtype)
        except (ValueError, TypeError):
            return base
    a = draw(hnp.arrays(np.float64, shape, elements=elements))
    if kind == "layout" and a.ndim == 2:
        wide = np.zeros((a.shape[0], 2 * a.shape[1] + 1))
        wide[:, 1::2] = a
        return np.asfortranarray(wide[:, 1::2])  # non-contiguous view → Fortran copy mix
    if kind == "list":
        return a.tolist()
    return a


@st.composite
def valid_scenes(draw: Any) -> dict[str, Any]:
    """A small scene the constructor must accept: a jittered lattice of fluid particles
    (some of them walls), sane velocities, masses and step, and at most one option."""
    d = draw(st.sampled_from([2, 3]))
    side = draw(st.integers(1, 3))
    g = np.stack(np.meshgrid(*[np.arange(side) * 0.1] * d), -1).reshape(-1, d)
    g = g + draw(hnp.arrays(np.float64, g.shape, elements=st.floats(-0.02, 0.02)))
    n = len(g)
    kinds = np.zeros(n, dtype=np.int64)
    if n > 1 and draw(st.booleans()):
        kinds[-1] = 1
    kw: dict[str, Any] = {"dt": 1e-3, "spacing": 0.1}
    extra = {
        "integrator": st.sampled_from(["rattle", "yoshida4"]),
        "linear_solver": st.sampled_from(["cholesky", "cg"]),
        "free_surface": st.sampled_from(["reference", "reference-unilateral"]),
        "threads": st.integers(1, 2),
        "gravity": st.just([0.0] * (d - 1) + [-9.81]),
    }
    key = draw(st.sampled_from([None, *extra]))
    if key is not None:
        kw[key] = draw(extra[key])
    velocities = draw(hnp.arrays(np.float64, (n, d), elements=st.floats(-0.1, 0.1)))
    masses = draw(hnp.arrays(np.float64, (n,), elements=st.floats(1.0, 20.0)))
    return {"args": (g, velocities, masses, kinds), "kw": kw, "valid": True}


@st.composite
def scenes(draw: Any) -> dict[str, Any]:
    if draw(st.integers(0, 3)) == 0:
        return draw(valid_scenes())
    dim = draw(st.sampled_from([2, 3, 1, 4]))
    d = min(max(dim, 1), 4)
    n = draw(st.integers(0, 12))
    sane = draw(st.booleans())
    positions = draw(arrays(n, d, sane))
    velocities = draw(arrays(n, d, True))
    masses = draw(
        st.one_of(
            hnp.arrays(np.float64, (n,), elements=WEIRD_FLOATS),
            hnp.arrays(np.float64, (n,), elements=st.floats(0.5, 2.0)),
            hnp.arrays(np.float64, (max(n - 1, 0),), elements=st.floats(0.5, 2.0)),
        )
    )
    kinds = draw(
        st.one_of(
            hnp.arrays(np.int64, (n,), elements=st.integers(0, 1)),
            hnp.arrays(np.int64, (n,), elements=st.integers(-3, 300)),
            st.just(np.zeros(n, dtype=np.float64)),
        )
    )
    kw: dict[str, Any] = {
        "dt": draw(st.one_of(st.sampled_from([1e-3, 1e-2]), WEIRD_FLOATS)),
        "spacing": draw(st.one_of(st.sampled_from([0.1, 0.5]), WEIRD_FLOATS)),
    }
    optional = {
        "support": st.one_of(st.sampled_from([2.5, 1.0, 0.5, 20.0, 21.0]), WEIRD_FLOATS),
        "tolerance": st.one_of(st.sampled_from([1e-10, 1.0, 0.0]), WEIRD_FLOATS),
        "max_newton": st.integers(-5, 20_000),
        "skin": st.one_of(st.sampled_from([0.3, 0.01, 2.0]), WEIRD_FLOATS),
        "threads": st.integers(-2, 2000),
        "kernel": st.one_of(st.sampled_from(["wendland_c2", "quintic", "mps", ""]), st.text()),
        "free_surface": st.sampled_from(["reference", "unilateral", "bogus"]),
        "linear_solver": st.sampled_from(["cholesky", "cg", "lu"]),
        "integrator": st.sampled_from(["rattle", "yoshida4", "rk4"]),
        "gravity": st.lists(WEIRD_FLOATS, min_size=0, max_size=4),
        "box_lo": st.lists(WEIRD_FLOATS, min_size=0, max_size=4),
        "box_hi": st.lists(WEIRD_FLOATS, min_size=0, max_size=4),
        "periodic": st.lists(st.booleans(), min_size=0, max_size=4),
        "rest_density": st.one_of(st.none(), WEIRD_FLOATS),
        "volumes": hnp.arrays(np.float64, (n,), elements=WEIRD_FLOATS),
        "planar_walls": st.lists(
            st.tuples(st.integers(-1, 4), WEIRD_FLOATS, st.integers(-2, 2), st.integers(-1, 70)),
            max_size=3,
        ),
    }
    for key, strategy in optional.items():
        if draw(st.integers(0, 3)) == 0:
            kw[key] = draw(strategy)
    if "threads" in kw and kw["threads"] > 8:
        kw["threads"] = draw(st.sampled_from([kw["threads"], 1]))
    return {"args": (positions, velocities, masses, kinds), "kw": kw, "valid": False}


def _exercise(sim: _core.Simulation) -> None:
    sim.step(2)
    for name in ("positions", "velocities", "pressure", "density", "masses", "kinds"):
        value = getattr(sim, name)
        assert isinstance(value, np.ndarray)
    sim.diagnostics()
    sim.info()


def _construct_and_step(scene: dict[str, Any]) -> str:
    """What became of ``scene``: refused, built but failed to step, or stepped (with the
    exception's class, and "(valid)" for a scene of ``valid_scenes``)."""
    valid = " (valid)" if scene["valid"] else ""
    try:
        sim = _simulation(scene["args"], scene["kw"])
    except CLEAR as exc:
        event(f"refused: {type(exc).__name__}")
        assert str(exc), "an exception without a message"
        # A scene of ``valid_scenes`` is valid input: the constructor may fail to solve
        # for its first multipliers (a SimulationError), never refuse it as bad input.
        assert not (scene["valid"] and not isinstance(exc, SimulationError)), exc
        return f"refused: {type(exc).__name__}{valid}"
    try:
        _exercise(sim)
        event("built and stepped")
        outcome = f"stepped{valid}"
    except CLEAR as exc:
        event(f"built, step failed: {type(exc).__name__}")
        assert str(exc)
        outcome = f"built, step failed: {type(exc).__name__}{valid}"
    # whatever happened, the simulation reports a finite state or a clear failure
    assert np.isfinite(sim.positions).all()
    return outcome


def test_construction_and_stepping_never_crash() -> None:
    outcomes: Counter[str] = Counter()

    @FUZZ
    @given(scene=scenes())
    def run(scene: dict[str, Any]) -> None:
        outcomes[_construct_and_step(scene)] += 1

    run()
    # A generator whose every example is refused would test only the refusals, and one
    # that never reaches a refusal of some kind would not test that kind: a floor on each
    # outcome, about a third of its share measured with the CI's 150 derandomised
    # examples (101 refused with a ValueError, 14 with a TypeError, 2 with an
    # OverflowError, 19 valid scenes whose first solve fails (SolverError), 14 valid ones
    # built and stepped; none built that then failed to step).
    total = sum(outcomes.values())
    floors = {
        "stepped (valid)": 0.03,  # measured 14/150 = 0.093
        "refused: ValueError": 0.22,  # measured 0.67
        "refused: TypeError": 0.03,  # measured 0.093
        "refused: OverflowError": 0.004,  # measured 0.013 (2 of 150: at least 1)
        "refused: SolverError (valid)": 0.04,  # measured 0.13
    }
    for outcome, share in floors.items():
        assert outcomes[outcome] >= share * total, (outcome, dict(outcomes))


@st.composite
def lattices(draw: Any) -> dict[str, Any]:
    """Valid-looking fluid lattices with adversarial perturbations."""
    nx = draw(st.integers(1, 7))
    ny = draw(st.integers(1, 7))
    dx = 0.1
    g = np.stack(np.meshgrid(np.arange(nx) * dx, np.arange(ny) * dx), -1).reshape(-1, 2)
    mode = draw(st.sampled_from(["jitter", "coincide", "collapse", "spread", "fast"]))
    if mode == "jitter":
        g = g + draw(hnp.arrays(np.float64, g.shape, elements=st.floats(-0.04, 0.04)))
    elif mode == "coincide" and len(g) > 1:
        g[1] = g[0] + draw(st.sampled_from([0.0, 1e-9, 1e-7]))
    elif mode == "collapse":
        g = g * draw(st.sampled_from([1e-3, 0.3, 0.5]))
    elif mode == "spread":
        g = g * draw(st.sampled_from([1e3, 1e8, 1e15]))
    vel = np.zeros_like(g)
    if mode == "fast":
        vel = draw(hnp.arrays(np.float64, g.shape, elements=st.floats(-1e4, 1e4)))
    return {
        "positions": g,
        "velocities": vel,
        "masses": np.full(len(g), 1000 * dx * dx),
        "kinds": np.zeros(len(g), dtype=np.int64),
        "dt": draw(st.sampled_from([1e-4, 1e-3, 1e-2, 0.5])),
        "gravity": [0.0, draw(st.sampled_from([0.0, -9.81, -1e6]))],
        "free_surface": draw(st.sampled_from(["reference", "unilateral"])),
        "linear_solver": draw(st.sampled_from(["cholesky", "cg"])),
    }


def _degenerate_lattice(case: dict[str, Any]) -> str:
    try:
        sim = _core.Simulation(
            case["positions"],
            case["velocities"],
            case["masses"],
            case["kinds"],
            dt=case["dt"],
            spacing=0.1,
            gravity=case["gravity"],
            options=FluidOptions(
                free_surface=case["free_surface"], linear_solver=case["linear_solver"]
            ),
            threads=1,
        )
    except CLEAR as exc:
        event(f"refused: {type(exc).__name__}")
        assert str(exc)
        return f"refused: {type(exc).__name__}"
    for k in range(3):
        before = (sim.step_count, sim.positions.copy(), sim.velocities.copy())
        try:
            sim.step(1)
        except SimulationError as exc:
            event(f"step failed: {type(exc).__name__}")
            assert "step" in str(exc)
            assert sim.step_count == before[0]
            assert np.array_equal(sim.positions, before[1])
            assert np.array_equal(sim.velocities, before[2])
            return "rolled back" if k == 0 else "stepped, then rolled back"
        assert np.isfinite(sim.positions).all() and np.isfinite(sim.velocities).all()
    return "stepped"


def test_degenerate_lattices_fail_cleanly_and_keep_the_last_good_state() -> None:
    outcomes: Counter[str] = Counter()

    @FUZZ
    @given(case=lattices())
    def run(case: dict[str, Any]) -> None:
        outcomes[_degenerate_lattice(case)] += 1

    run()
    # Most of these lattices are valid enough to build, and enough of those fail their
    # first step that the rollback is exercised. A floor on each outcome, about a third
    # of its share measured with the CI's 150 derandomised examples: 64 stepped three
    # times, 31 failed their first step and were rolled back, 44 refused with a
    # ValueError and 11 with a SolverError (none failed after a good step).
    total = sum(outcomes.values())
    floors = {
        "stepped": 0.14,  # measured 64/150 = 0.43
        "rolled back": 0.07,  # measured 0.21
        "refused: ValueError": 0.1,  # measured 0.29
        "refused: SolverError": 0.024,  # measured 0.073
    }
    for outcome, share in floors.items():
        assert outcomes[outcome] >= share * total, (outcome, dict(outcomes))


@pytest.fixture(scope="module")
def live() -> tuple[_core.Simulation, _core.Simulation]:
    a = standing_wave_simulation(spacing=0.2, dt=4e-3, threads=1)
    b = standing_wave_simulation(spacing=0.2, dt=4e-3, threads=1)
    return a, b


@st.composite
def bad_calls(draw: Any) -> tuple[str, Any]:
    which = draw(st.sampled_from(["colour", "load_state", "step"]))
    if which == "colour":
        return which, draw(
            st.one_of(
                hnp.arrays(
                    np.float64,
                    st.tuples(st.integers(0, 5), st.integers(0, 4)),
                    elements=WEIRD_FLOATS,
                ),
                st.lists(st.text(max_size=3), max_size=3),
                st.none(),
            )
        )
    if which == "step":
        return which, draw(st.one_of(st.integers(-(2**70), -1), st.floats(), st.text(), st.none()))
    return which, draw(
        st.sampled_from(
            ["drop", "nan", "shape", "type", "dim", "fingerprint", "active", "not-a-dict"]
        )
    )


@FUZZ
@given(call=bad_calls())
def test_bad_calls_do_not_corrupt_a_running_simulation(
    live: tuple[_core.Simulation, _core.Simulation], call: tuple[str, Any]
) -> None:
    sim, twin = live
    which, arg = call
    try:
        if which == "colour":
            sim.colour(arg)
        elif which == "step":
            sim.step(arg)
        else:
            state = dict(sim.state())
            if arg == "drop":
                state.pop("pressure")
            elif arg == "nan":
                state["momenta"] = np.full_like(state["momenta"], math.nan)
            elif arg == "shape":
                state["lambda_half"] = np.zeros(3)
            elif arg == "type":
                state["positions"] = "positions"
            elif arg == "dim":
                state["dim"] = 3
            elif arg == "fingerprint":
                state["fingerprint"] = int(state["fingerprint"]) ^ 1
            elif arg == "active":
                state["active"] = np.zeros(5, dtype=bool)
            sim.load_state(state if arg != "not-a-dict" else 42)
            if arg not in ("not-a-dict",):
                pytest.fail(f"load_state accepted a broken state ({arg})")
    except CLEAR:
        pass
    # The simulation goes on exactly like its untouched twin.
    sim.step(1)
    twin.step(1)
    assert sim.step_count == twin.step_count
    assert np.array_equal(sim.positions, twin.positions)
    assert np.array_equal(sim.velocities, twin.velocities)


CUSTOM_SCENE = """[scene]
dim = 2
spacing = 0.05
gravity = [0.0, -9.81]
[solver]
free_surface = "unilateral"
[run]
dt = 1e-3
t_end = 0.002
[[fluid_block]]
lo = [0.0, 0.0]
hi = [0.2, 0.2]
[[wall_box]]
lo = [0.0, 0.0]
hi = [0.4, 0.4]
layers = 3
[materials.rubber]
density = 1100.0
young = 1e6
poisson = 0.45
"""

TOML_PIECES = st.sampled_from(
    [
        "",
        "\n",
        "[",
        "]",
        "[[",
        "]]",
        "=",
        '"',
        "'",
        "#",
        ",",
        ".",
        "-",
        "1e999",
        "nan",
        "inf",
        "-0.0",
        "1e-320",
        "true",
        "0",
        "-1",
        "99999999999999999999",
        "[1, 2]",
        "[]",
        "{}",
        "{ a = 1 }",
        "dim",
        "spacing",
        "dt",
        "t_end",
        "lo",
        "hi",
        "layers",
        "scene",
        "run",
        "fluid_block",
        "wall_box",
        "elastic_body",
        "materials",
        "particles",
        "file",
        "builtin",
        '"dam-break"',
        '"standing-wave"',
        '"nope.npz"',
        "velocity",
        "axis",
        "side",
        "\u00e9",
    ]
)


@st.composite
def scene_texts(draw: Any) -> str:
    """A valid custom scene with a few lines replaced, inserted or deleted, or noise."""
    if draw(st.integers(0, 9)) == 0:
        return "".join(draw(st.lists(TOML_PIECES, max_size=30)))
    lines = CUSTOM_SCENE.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        k = draw(st.integers(0, len(lines)))
        what = draw(st.sampled_from(["replace", "insert", "delete", "value"]))
        junk = " ".join(draw(st.lists(TOML_PIECES, min_size=1, max_size=5)))
        if what == "insert" or not lines:
            lines.insert(k, junk)
        elif what == "delete":
            del lines[min(k, len(lines) - 1)]
        elif what == "replace":
            lines[min(k, len(lines) - 1)] = junk
        else:
            i = min(k, len(lines) - 1)
            if "=" in lines[i]:
                lines[i] = lines[i].split("=")[0] + "= " + junk
    return "\n".join(lines) + "\n"


SCENE_EXAMPLES = int(os.environ.get("HPM_FUZZ_SCENES", "2000"))


def _load_build_and_step(text: str, folder: Path) -> str:
    """What became of a scene file holding ``text``: refused by the loader (one line that
    names the file), loaded but refused by the builder or the core, or built and stepped."""
    from hpm_rs.scenes import SceneFileError, load_scene

    path = folder / "scene.toml"
    path.write_text(text, encoding="utf-8")
    try:
        loaded = load_scene(path)
    except SceneFileError as exc:
        event("refused")
        msg = str(exc)
        assert msg.startswith(str(path)) and "\n" not in msg, msg
        return "refused"
    event("loaded")
    try:
        sim = loaded.spec.build(loaded.params)
        sim.step(1)
    except CLEAR as exc:
        event(f"loaded, build or step failed: {type(exc).__name__}")
        assert str(exc)
        return "loaded, build or step failed"
    event("built and stepped")
    return "built and stepped"


def test_the_scene_loader_names_every_problem(tmp_path_factory: pytest.TempPathFactory) -> None:
    outcomes: Counter[str] = Counter()

    @settings(
        max_examples=SCENE_EXAMPLES,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        derandomize=SCENE_EXAMPLES <= 2000,  # CI: the same examples every run
    )
    @given(text=scene_texts())
    def run(text: str) -> None:
        outcomes[_load_build_and_step(text, tmp_path_factory.mktemp("scene"))] += 1

    run()
    # A floor on what was exercised, about a third of each share measured with the CI's
    # 2,000 derandomised files: 1,903 refused by the loader, 97 loaded, built and stepped
    # (none loaded that the builder or the core then refused).
    total = sum(outcomes.values())
    assert outcomes["refused"] >= 0.3 * total, dict(outcomes)  # measured 0.95
    assert outcomes["built and stepped"] >= 0.016 * total, dict(outcomes)  # measured 0.049
