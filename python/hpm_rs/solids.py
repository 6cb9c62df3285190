"""Hyperelastic Hamiltonian particle solids: body builders, materials and the built-in
scenes ``oscillating-plate``, ``colliding-rings`` and ``spinning-plate``.

The compute core is :class:`hpm_rs._core.ElasticSimulation` (Rust); this module is a thin
front that builds particle sets, picks materials and runs scenes end to end
(:func:`run_scene` writes ``timeseries.csv``, ``summary.json`` and PNG plots).
See ``docs/solids.md`` for the discretisation and the validation numbers.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import ElasticSimulation

__all__ = [
    "BASE_COLUMNS",
    "MATERIAL_NAMES",
    "SCENES",
    "Body",
    "Material",
    "SolidScene",
    "box",
    "combine",
    "default_dt",
    "disc",
    "measured_period",
    "plate_mode_velocity",
    "plate_period_theory",
    "rectangle",
    "ring",
    "run_scene",
    "simulation",
    "snapshot",
]

#: Constitutive models of the core (``material=`` argument).
MATERIAL_NAMES = ("stvk", "neo_hookean", "incompressible_neo_hookean")


@dataclass(frozen=True)
class Material:
    """A named constitutive model with its constants (SI units)."""

    name: str = "neo_hookean"
    density: float = 1000.0
    youngs_modulus: float = 2.0e6
    poisson_ratio: float = 0.3975

    def __post_init__(self) -> None:
        if self.name not in MATERIAL_NAMES:
            raise ValueError(
                f"unknown material {self.name!r}; expected one of {', '.join(MATERIAL_NAMES)}"
            )

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def lame_lambda(self) -> float:
        nu = self.poisson_ratio
        return self.youngs_modulus * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))

    @property
    def bulk_modulus(self) -> float:
        return self.youngs_modulus / (3.0 * (1.0 - 2.0 * self.poisson_ratio))

    @property
    def wave_speed(self) -> float:
        """Fastest wave the explicit step must resolve (P wave; shear wave if incompressible)."""
        if self.name == "incompressible_neo_hookean":
            return math.sqrt(self.shear_modulus / self.density)
        return math.sqrt((self.lame_lambda + 2.0 * self.shear_modulus) / self.density)


@dataclass
class Body:
    """Particles of one body on a lattice of spacing ``spacing``."""

    positions: NDArray[np.float64]
    spacing: float
    velocities: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    prescribed: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: Reference volume per particle (default ``spacing^D``); masses are ``density · volume``.
    volumes: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 2 or self.positions.shape[1] not in (2, 3):
            raise ValueError(
                f"positions must have shape (N, 2) or (N, 3), got {self.positions.shape}"
            )
        if len(self.positions) == 0:
            raise ValueError(
                "a body needs at least one particle (the shape is empty at this spacing)"
            )
        if not np.isfinite(self.positions).all():
            raise ValueError("body positions must be finite")
        if not (math.isfinite(self.spacing) and self.spacing > 0):
            raise ValueError(f"spacing must be positive, got {self.spacing}")
        n, d = self.positions.shape
        if self.velocities.shape != (n, d):
            self.velocities = np.zeros((n, d)) if self.velocities.size == 0 else self.velocities
        if self.velocities.shape != (n, d):
            raise ValueError(f"velocities must have shape {(n, d)}, got {self.velocities.shape}")
        if self.prescribed.shape != (n,):
            if self.prescribed.size:
                raise ValueError(f"prescribed must have shape {(n,)}")
            self.prescribed = np.zeros(n, dtype=bool)
        if self.volumes.shape != (n,):
            if self.volumes.size:
                raise ValueError(f"volumes must have shape {(n,)}")
            self.volumes = np.full(n, self.spacing**d)
        if not (np.isfinite(self.volumes).all() and (self.volumes > 0).all()):
            raise ValueError("particle volumes must be positive and finite")

    @property
    def dim(self) -> int:
        return int(self.positions.shape[1])

    def __len__(self) -> int:
        return len(self.positions)

    def with_velocity(self, v: ArrayLike | Callable[[NDArray[np.float64]], ArrayLike]) -> Body:
        """A copy moving with ``v`` (an (N, D) array, a D-vector, or a function of positions)."""
        vel = v(self.positions) if callable(v) else v
        vel = np.broadcast_to(np.asarray(vel, dtype=np.float64), self.positions.shape).copy()
        return replace(self, velocities=vel)

    def translated(self, offset: Sequence[float]) -> Body:
        return replace(self, positions=self.positions + np.asarray(offset, dtype=np.float64))

    def with_prescribed(self, mask: ArrayLike) -> Body:
        """A copy whose particles where ``mask`` is true move with their given velocity
        forever (zero velocity: clamped)."""
        m = np.asarray(mask, dtype=bool)
        if m.shape != (len(self),):
            raise ValueError(f"mask must have shape {(len(self),)}, got {m.shape}")
        return replace(self, prescribed=m.copy())


def _lattice(
    lo: Sequence[float], hi: Sequence[float], dx: float
) -> tuple[NDArray[np.float64], float]:
    if not (math.isfinite(dx) and dx > 0):
        raise ValueError(f"spacing must be positive, got {dx}")
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if lo_a.shape != hi_a.shape or not (hi_a > lo_a).all():
        raise ValueError(f"need lo < hi componentwise, got {lo} and {hi}")
    axes = []
    cell = 1.0
    for a, b in zip(lo_a, hi_a):
        n = round((b - a) / dx)
        if n < 1:
            raise ValueError(f"extent {b - a} is smaller than the spacing {dx}")
        axes.append(a + (np.arange(n) + 0.5) * (b - a) / n)
        cell *= (b - a) / n
    grids = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([g.ravel() for g in grids]), cell


def rectangle(lo: Sequence[float], hi: Sequence[float], dx: float) -> Body:
    """2D rectangle ``[lo, hi]`` filled with cell-centred particles (spacing ≈ ``dx``,
    adjusted so a whole number of particles fits each side)."""
    if len(lo) != 2:
        raise ValueError("rectangle is 2D: lo and hi need 2 components")
    q, cell = _lattice(lo, hi, dx)
    return Body(q, dx, volumes=np.full(len(q), cell))


def box(lo: Sequence[float], hi: Sequence[float], dx: float) -> Body:
    """3D box ``[lo, hi]`` filled with cell-centred particles."""
    if len(lo) != 3:
        raise ValueError("box is 3D: lo and hi need 3 components")
    q, cell = _lattice(lo, hi, dx)
    return Body(q, dx, volumes=np.full(len(q), cell))


def ring(center: Sequence[float], inner: float, outer: float, dx: float) -> Body:
    """2D annulus ``inner ≤ r ≤ outer``: concentric layers of spacing ``dx`` through the
    wall, each with a whole number of particles (≈ ``dx`` apart) around it."""
    if not (0 <= inner < outer) or not math.isfinite(outer):
        raise ValueError(f"need 0 <= inner < outer, got {inner}, {outer}")
    layers = round((outer - inner) / dx)
    if layers < 1:
        raise ValueError(f"ring wall {outer - inner} is thinner than the spacing {dx}")
    h = (outer - inner) / layers
    pts, vol = [], []
    for k in range(layers):
        r = inner + (k + 0.5) * h
        m = max(3, round(2 * math.pi * r / h))
        t = (np.arange(m) + 0.5 * (k % 2)) * 2 * math.pi / m
        pts.append(np.column_stack([r * np.cos(t), r * np.sin(t)]))
        # The layer's annulus area shared equally.
        vol.append(np.full(m, math.pi * ((r + 0.5 * h) ** 2 - (r - 0.5 * h) ** 2) / m))
    q = np.vstack(pts) + np.asarray(center, dtype=float)
    return Body(q, h, volumes=np.concatenate(vol))


def disc(center: Sequence[float], radius: float, dx: float) -> Body:
    """2D disc: a centre particle and concentric rings (the same layout as :func:`ring`)."""
    if not (radius > 0 and math.isfinite(radius)):
        raise ValueError(f"radius must be positive, got {radius}")
    layers = round(radius / dx - 0.5)
    core = np.zeros((1, 2)) + np.asarray(center, dtype=float)
    if layers < 1:
        return Body(core, dx, volumes=np.array([math.pi * radius**2]))
    h = radius / (layers + 0.5)  # the core particle owns the disc of radius h/2
    annulus = ring(center, 0.5 * h, radius, h)
    q = np.vstack([core, annulus.positions])
    return Body(q, h, volumes=np.concatenate([[math.pi * 0.25 * h * h], annulus.volumes]))


def combine(bodies: Sequence[Body], density: float) -> dict[str, NDArray[Any]]:
    """Arrays for :class:`ElasticSimulation` from several bodies (body ids 0, 1, …;
    masses ``density · volume``)."""
    if not bodies:
        raise ValueError("need at least one body")
    dims = {b.dim for b in bodies}
    if len(dims) != 1:
        raise ValueError(f"bodies of different dimensions: {sorted(dims)}")
    if not (math.isfinite(density) and density > 0):
        raise ValueError(f"density must be positive, got {density}")
    return {
        "positions": np.vstack([b.positions for b in bodies]),
        "velocities": np.vstack([b.velocities for b in bodies]),
        "masses": np.concatenate([density * b.volumes for b in bodies]),
        "body": np.concatenate([np.full(len(b), i, dtype=np.int64) for i, b in enumerate(bodies)]),
        "prescribed": np.concatenate([b.prescribed for b in bodies]),
    }


def simulation(
    bodies: Body | Sequence[Body],
    material: Material | str = "neo_hookean",
    *,
    dt: float | None = None,
    cfl: float = 0.3,
    **options: Any,
) -> ElasticSimulation:
    """An :class:`ElasticSimulation` of ``bodies``. ``material`` is a :class:`Material` or a
    model name (with the default constants); ``dt`` defaults to ``cfl · spacing / c``
    with ``c`` the fastest wave speed. ``options`` go to the core (``hourglass``,
    ``gravity``, ``walls``, ``contact_stiffness``, ``support``, ``threads``…)."""
    bl = [bodies] if isinstance(bodies, Body) else list(bodies)
    mat = Material(material) if isinstance(material, str) else material
    arrays = combine(bl, mat.density)
    spacing = max(b.spacing for b in bl)
    if dt is None:
        dt = cfl * min(b.spacing for b in bl) / mat.wave_speed
    return ElasticSimulation(
        arrays["positions"],
        arrays["velocities"],
        arrays["masses"],
        dt=dt,
        spacing=spacing,
        material=mat.name,
        density=mat.density,
        youngs_modulus=mat.youngs_modulus,
        poisson_ratio=mat.poisson_ratio,
        body=arrays["body"],
        prescribed=arrays["prescribed"],
        **options,
    )


# --------------------------------------------------------------------------------------
# Theory for the oscillating plate (Gray, Monaghan & Swift 2001).

PLATE_KL = 1.875


def _mode_constants(kl: float = PLATE_KL) -> tuple[float, float, float]:
    m = math.sin(kl) + math.sinh(kl)
    n = math.cos(kl) + math.cosh(kl)
    q = 2.0 * (math.cos(kl) * math.sinh(kl) - math.sin(kl) * math.cosh(kl))
    return m, n, q


def plate_mode_velocity(
    x: ArrayLike, length: float, c0: float, v_f: float, kl: float = PLATE_KL
) -> NDArray[np.float64]:
    """``v_y(x) = V_f c0 [M(cos kx − cosh kx) − N(sin kx − sinh kx)]/Q`` for ``x ≥ 0``
    (``x`` from the clamp root), 0 inside the clamp. At ``x = L`` the bracket over ``Q``
    is exactly 1, so the tip starts at ``V_f c0``."""
    m, n, q = _mode_constants(kl)
    k = kl / length
    xa = np.asarray(x, dtype=float)
    kx = k * np.clip(xa, 0.0, None)
    shape = m * (np.cos(kx) - np.cosh(kx)) - n * (np.sin(kx) - np.sinh(kx))
    return np.where(xa > 0, v_f * c0 * shape / q, 0.0)


def plate_period_theory(
    length: float,
    thickness: float,
    density: float,
    youngs: float,
    poisson: float,
    kl: float = PLATE_KL,
) -> float:
    """Thin-plate (plane strain) first bending period: ``ω² = E H² k⁴ / (12 ρ (1 − ν²))``,
    i.e. Euler–Bernoulli with the plane-strain modulus ``E/(1 − ν²)``."""
    k = kl / length
    omega2 = youngs * thickness**2 * k**4 / (12.0 * density * (1.0 - poisson**2))
    return 2.0 * math.pi / math.sqrt(omega2)


def measured_period(t: ArrayLike, y: ArrayLike) -> float:
    """Mean period from the zero crossings of ``y − mean(y)`` (linear interpolation);
    NaN with fewer than three crossings."""
    ta, ya = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if len(ta) < 3:
        return float("nan")
    s = ya - 0.5 * (ya.max() + ya.min())
    idx = np.nonzero(np.signbit(s[:-1]) != np.signbit(s[1:]))[0]
    if len(idx) < 3:
        return float("nan")
    tc = ta[idx] - s[idx] * (ta[idx + 1] - ta[idx]) / (s[idx + 1] - s[idx])
    return float(2.0 * (tc[-1] - tc[0]) / (len(tc) - 1))


# --------------------------------------------------------------------------------------
# Scenes.


@dataclass
class SolidScene:
    """A built-in scene, in pieces that both :func:`run_scene` and the command line's
    scene registry (``hpm_rs.solids_scenes``) drive:

    * ``build(**options) -> sim`` — a fresh simulation at t = 0;
    * ``context(sim, **options) -> ctx`` — what sampling needs, from the initial state;
    * ``row(sim, ctx) -> dict`` — one time-series sample (``columns`` names its keys);
    * ``summarize(sim, ctx, rows) -> dict`` — summary entries (e.g. period vs theory);
    * ``plots(out, rows, summary, snapshot) -> list[str]`` — writes the PNGs (``snapshot``:
      positions, body and prescribed at the end, or ``None``).

    ``defaults``: every option and its default (``dt`` ``None`` means ``cfl · dx / c``).
    """

    name: str
    description: str
    build: Callable[..., ElasticSimulation]
    context: Callable[..., dict[str, Any]]
    row: Callable[[ElasticSimulation, dict[str, Any]], dict[str, float]]
    summarize: Callable[[ElasticSimulation, dict[str, Any], list[dict[str, float]]], dict[str, Any]]
    plots: Callable[
        [Path, list[dict[str, float]], dict[str, Any], dict[str, Any] | None], list[str]
    ]
    columns: list[str]
    defaults: dict[str, Any]
    #: Help text of the scene's own options.
    help: dict[str, str] = field(default_factory=dict)


BASE_COLUMNS = [
    "time",
    "step",
    "e_kinetic",
    "e_strain",
    "e_hourglass",
    "e_potential",
    "e_total",
    "momentum_x",
    "momentum_y",
    "momentum_z",
    "angular_momentum_z",
    "residual_max",
    "newton_iterations",
    "min_jacobian",
]


def _base_row(sim: ElasticSimulation) -> dict[str, float]:
    d = sim.last_diagnostics()
    row = {k: float(d[k]) for k in BASE_COLUMNS[2:]}
    return {"time": float(sim.time), "step": float(sim.step_count), **row}


def snapshot(sim: ElasticSimulation) -> dict[str, Any]:
    """Arrays the final-state plot needs."""
    return {
        "t": float(sim.time),
        "positions": np.array(sim.positions, copy=True),
        "body": np.array(sim.body, copy=True),
        "prescribed": np.array(sim.prescribed, copy=True),
    }


def _common_summary(sim: ElasticSimulation, rows: list[dict[str, float]]) -> dict[str, Any]:
    e = np.array([r["e_total"] for r in rows])
    scale = max(abs(e[0]), max(r["e_kinetic"] for r in rows), 1e-300)
    info = sim.info()
    return {
        "n_particles": sim.n_particles,
        "steps": sim.step_count,
        "dt": sim.dt,
        "t_end": sim.time,
        "material": info["material"],
        "spacing": info["spacing"],
        "hourglass": info["hourglass"],
        "energy_initial": float(e[0]),
        "energy_error_max_rel": float(np.max(np.abs(e - e[0])) / scale),
        "residual_max": float(max(r["residual_max"] for r in rows)),
        "min_jacobian": float(min(r["min_jacobian"] for r in rows)),
    }


def _figure() -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(7, 4))


def _plot(
    out: Path,
    name: str,
    x: NDArray[Any],
    ys: dict[str, NDArray[Any]],
    xlabel: str,
    ylabel: str,
    title: str,
) -> str:
    fig = _figure()
    ax = fig.add_subplot()
    for label, y in ys.items():
        ax.plot(x, y, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if len(ys) > 1:
        ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    return name


def _snapshot_plot(out: Path, snap: dict[str, Any] | None, title: str) -> list[str]:
    if snap is None:
        return []
    from matplotlib.figure import Figure

    q = np.asarray(snap["positions"])
    colour = np.where(np.asarray(snap["prescribed"], dtype=bool), -1, snap["body"])
    fig = Figure(figsize=(6, 5))
    ax = fig.add_subplot()
    ax.scatter(q[:, 0], q[:, 1], c=colour, s=4, cmap="viridis")
    ax.set_aspect("equal")
    ax.set_title(f"{title}, t = {float(snap['t']):.4g} s")
    fig.tight_layout()
    fig.savefig(out / "final.png", dpi=110)
    return ["final.png"]


def _series(rows: list[dict[str, float]], key: str) -> NDArray[np.float64]:
    return np.array([r[key] for r in rows], dtype=np.float64)


def _energy_plot(out: Path, rows: list[dict[str, float]]) -> str:
    t = _series(rows, "time")
    cols = ("e_kinetic", "e_strain", "e_hourglass", "e_potential", "e_total")
    return _plot(
        out,
        "energy.png",
        t,
        {c: _series(rows, c) for c in cols},
        "t (s)",
        "energy (J; per metre of thickness in 2D)",
        "energies",
    )


# oscillating-plate -------------------------------------------------------------------

PLATE = {"length": 0.2, "thickness": 0.02, "density": 1000.0, "youngs": 2.0e6, "poisson": 0.3975}


def _plate_material(material: str) -> Material:
    return Material(material, PLATE["density"], PLATE["youngs"], PLATE["poisson"])


def _plate_layers(dx: float) -> int:
    H = PLATE["thickness"]
    n = round(H / dx)
    if n < 2 or abs(n * dx - H) > 1e-6 * H:
        raise ValueError(
            f"dx = {dx} must divide the plate thickness {H} m into at least 2 layers "
            "(e.g. 0.002 for 10 particles through the thickness)"
        )
    return n


def _plate_build(
    dx: float = 0.002,
    dt: float | None = None,
    material: str = "neo_hookean",
    v_f: float = 0.05,
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    L, H = PLATE["length"], PLATE["thickness"]
    _plate_layers(dx)
    mat = _plate_material(material)
    body = rectangle((-0.25 * L, -0.5 * H), (L, 0.5 * H), dx)
    x = body.positions[:, 0]
    c0 = math.sqrt(mat.bulk_modulus / mat.density)
    vy = plate_mode_velocity(x, L, c0, v_f)
    body = body.with_velocity(np.column_stack([np.zeros_like(vy), vy])).with_prescribed(x < 0)
    return simulation(body, mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads)


def _plate_context(sim: ElasticSimulation, **opts: Any) -> dict[str, Any]:
    mat = _plate_material(opts.get("material", "neo_hookean"))
    x = sim.positions[:, 0]
    return {
        "tip": np.nonzero(np.isclose(x, x.max()))[0],
        "c0": math.sqrt(mat.bulk_modulus / mat.density),
        "v_f": float(opts.get("v_f", 0.05)),
        "layers": _plate_layers(float(sim.info()["spacing"])),
        "period_theory": plate_period_theory(PLATE["length"], PLATE["thickness"], *_theory(mat)),
    }


def _theory(mat: Material) -> tuple[float, float, float]:
    """(ρ, E, ν) for the thin-plate formula; the incompressible model has E = 3μ, ν = ½."""
    if mat.name == "incompressible_neo_hookean":
        return mat.density, 3.0 * mat.shear_modulus, 0.5
    return mat.density, mat.youngs_modulus, mat.poisson_ratio


def _plate_row(sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
    r = _base_row(sim)
    tip = sim.positions[ctx["tip"]].mean(axis=0)
    r["tip_x"], r["tip_y"] = float(tip[0]), float(tip[1])
    return r


def _plate_summarize(
    sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
) -> dict[str, Any]:
    y = _series(rows, "tip_y")
    period = measured_period(_series(rows, "time"), y)
    s = _common_summary(sim, rows)
    s.update(
        {
            "layers_through_thickness": ctx["layers"],
            "c0": ctx["c0"],
            "v_f": ctx["v_f"],
            "tip_velocity_initial": ctx["v_f"] * ctx["c0"],
            "tip_y_amplitude": float(0.5 * (y.max() - y.min())),
            "period_measured": period,
            "period_theory": ctx["period_theory"],
            "period_ratio": period / ctx["period_theory"],
            "theory": "omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)), kL = 1.875 (plane strain)",
        }
    )
    return s


def _plate_plots(
    out: Path, rows: list[dict[str, float]], summary: dict[str, Any], snap: dict[str, Any] | None
) -> list[str]:
    t = _series(rows, "time")
    title = (
        f"tip: T = {summary.get('period_measured', math.nan):.4f} s, "
        f"theory {summary.get('period_theory', math.nan):.4f} s"
    )
    tip = _plot(out, "tip.png", t, {"tip_y": _series(rows, "tip_y")}, "t (s)", "tip y (m)", title)
    return [tip, _energy_plot(out, rows), *_snapshot_plot(out, snap, "oscillating plate")]


# colliding-rings ---------------------------------------------------------------------

RINGS = {"inner": 0.03, "outer": 0.04, "density": 1200.0, "youngs": 1.0e7, "poisson": 0.3975}


def _rings_material(material: str) -> Material:
    return Material(material, RINGS["density"], RINGS["youngs"], RINGS["poisson"])


def _rings_build(
    dx: float = 0.002,
    dt: float | None = None,
    material: str = "neo_hookean",
    speed: float | None = None,
    gap: float | None = None,
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    mat = _rings_material(material)
    c0 = math.sqrt(mat.bulk_modulus / mat.density)
    v0 = 0.059 * c0 if speed is None else speed
    if not (math.isfinite(v0) and v0 > 0):
        raise ValueError(f"speed must be positive, got {v0}")
    g = 2.0 * dx if gap is None else gap
    if not (math.isfinite(g) and g >= 0):
        raise ValueError(f"gap must be non-negative, got {g}")
    xc = RINGS["outer"] + 0.5 * g
    r0 = ring((-xc, 0.0), RINGS["inner"], RINGS["outer"], dx).with_velocity((v0, 0.0))
    r1 = ring((xc, 0.0), RINGS["inner"], RINGS["outer"], dx).with_velocity((-v0, 0.0))
    return simulation(
        [r0, r1], mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads
    )


def _rings_context(sim: ElasticSimulation, **opts: Any) -> dict[str, Any]:
    mat = _rings_material(opts.get("material", "neo_hookean"))
    n0 = int(np.count_nonzero(sim.body == 0))
    return {
        "n0": n0,
        "v0": float(sim.velocities[:n0, 0].mean()),
        "c0": math.sqrt(mat.bulk_modulus / mat.density),
        "dx": float(sim.info()["spacing"]),
    }


def _rings_row(sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
    r = _base_row(sim)
    n0 = ctx["n0"]
    v = sim.velocities
    m = sim.masses
    r["vx_ring0"] = float(np.dot(m[:n0], v[:n0, 0]) / m[:n0].sum())
    r["vx_ring1"] = float(np.dot(m[n0:], v[n0:, 0]) / m[n0:].sum())
    q = sim.positions
    # Closest approach between the rings (only near the contact zone matters).
    a, b = q[:n0], q[n0:]
    a = a[a[:, 0] > a[:, 0].max() - 3 * ctx["dx"]]
    b = b[b[:, 0] < b[:, 0].min() + 3 * ctx["dx"]]
    r["min_distance"] = float(np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)))
    # The collision is head on, so the rings interpenetrate exactly when their x ranges
    # overlap (ring 0's rightmost particle passes ring 1's leftmost).
    r["x_gap"] = float(q[n0:, 0].min() - q[:n0, 0].max())
    r["contact_pairs"] = float(sim.last_diagnostics()["contact_pairs"])
    return r


def _rings_summarize(
    sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
) -> dict[str, Any]:
    v0, v1 = _series(rows, "vx_ring0"), _series(rows, "vx_ring1")
    s = _common_summary(sim, rows)
    s.update(
        {
            "approach_speed": ctx["v0"],
            "c0": ctx["c0"],
            "vx_ring0_final": float(v0[-1]),
            "vx_ring1_final": float(v1[-1]),
            "restitution": float((v1[-1] - v0[-1]) / (2.0 * ctx["v0"])),
            "bounced": bool(v0[-1] < 0 < v1[-1]),
            "min_distance_over_dx": float(_series(rows, "min_distance").min() / ctx["dx"]),
            "x_gap_min_over_dx": float(_series(rows, "x_gap").min() / ctx["dx"]),
            "contact_pairs_max": int(_series(rows, "contact_pairs").max()),
        }
    )
    return s


def _rings_plots(
    out: Path, rows: list[dict[str, float]], summary: dict[str, Any], snap: dict[str, Any] | None
) -> list[str]:
    t = _series(rows, "time")
    vel = _plot(
        out,
        "velocity.png",
        t,
        {"vx_ring0": _series(rows, "vx_ring0"), "vx_ring1": _series(rows, "vx_ring1")},
        "t (s)",
        "centre-of-mass vx (m/s)",
        "colliding rings",
    )
    return [vel, _energy_plot(out, rows), *_snapshot_plot(out, snap, "colliding rings")]


# spinning-plate ----------------------------------------------------------------------


def _spin_build(
    dx: float = 0.005,
    dim: int = 2,
    side: float = 0.1,
    omega: float = 50.0,
    dt: float | None = None,
    material: str = "neo_hookean",
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    mat = _plate_material(material)
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    h = 0.5 * side
    if int(dim) == 2:
        body = rectangle((-h, -h), (h, h), dx)
    else:
        body = box((-h, -h, -h), (h, h, h), dx)

    def spin(q: NDArray[np.float64]) -> NDArray[np.float64]:
        v = np.zeros_like(q)
        v[:, 0], v[:, 1] = -omega * q[:, 1], omega * q[:, 0]
        return v

    body = body.with_velocity(spin)
    return simulation(body, mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads)


def _spin_context(sim: ElasticSimulation, **opts: Any) -> dict[str, Any]:
    return {"omega": float(opts.get("omega", 50.0))}


def _spin_row(sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
    return _base_row(sim)


def _spin_summarize(
    sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
) -> dict[str, Any]:
    lz = _series(rows, "angular_momentum_z")
    p = np.column_stack([_series(rows, "momentum_x"), _series(rows, "momentum_y")])
    s = _common_summary(sim, rows)
    s.update(
        {
            "omega": ctx["omega"],
            "angular_momentum_initial": float(lz[0]),
            "angular_momentum_drift_rel": float(np.max(np.abs(lz - lz[0])) / abs(lz[0])),
            "momentum_drift_abs": float(np.max(np.abs(p - p[0]))),
        }
    )
    return s


def _spin_plots(
    out: Path, rows: list[dict[str, float]], summary: dict[str, Any], snap: dict[str, Any] | None
) -> list[str]:
    t = _series(rows, "time")
    lz = _series(rows, "angular_momentum_z")
    ang = _plot(
        out,
        "angular_momentum.png",
        t,
        {"(L - L0)/L0": (lz - lz[0]) / lz[0]},
        "t (s)",
        "relative change",
        "angular momentum",
    )
    return [ang, _energy_plot(out, rows), *_snapshot_plot(out, snap, "spinning plate")]


# incompressible-block ------------------------------------------------------------------


def _block_build(
    dx: float = 0.005,
    side: float = 0.1,
    stretch: float = 1.2,
    dt: float | None = None,
    material: str = "incompressible_neo_hookean",
    hourglass: float = 0.1,
    integrator: str = "rattle",
    threads: int = 0,
) -> ElasticSimulation:
    """A square of side ``side`` whose reference is the lattice, released at rest from the
    volume-preserving stretch ``x → s x``, ``y → y / s`` about its centre (``J = 1``)."""
    if not (math.isfinite(stretch) and 0.5 <= stretch <= 2.0):
        raise ValueError(f"stretch must lie in [0.5, 2], got {stretch}")
    mat = _plate_material(material)
    h = 0.5 * side
    body = rectangle((-h, -h), (h, h), dx)
    sim = simulation(body, mat, dt=dt, hourglass=hourglass, integrator=integrator, threads=threads)
    state = dict(sim.state())
    q = np.array(state["positions"], dtype=np.float64)
    q[:, 0] *= stretch
    q[:, 1] /= stretch
    state["positions"] = q
    sim.load_state(state)
    return sim


def _block_context(sim: ElasticSimulation, **opts: Any) -> dict[str, Any]:
    return {"side": float(opts.get("side", 0.1)), "stretch": float(opts.get("stretch", 1.2))}


def _block_row(sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
    r = _base_row(sim)
    x = sim.positions[:, 0]
    r["width"] = float(x.max() - x.min())
    return r


def _block_summarize(
    sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
) -> dict[str, Any]:
    w = _series(rows, "width")
    s = _common_summary(sim, rows)
    s.update(
        {
            "stretch": ctx["stretch"],
            "width_initial": float(w[0]),
            "width_min": float(w.min()),
            "width_max": float(w.max()),
        }
    )
    return s


def _block_plots(
    out: Path, rows: list[dict[str, float]], summary: dict[str, Any], snap: dict[str, Any] | None
) -> list[str]:
    t = _series(rows, "time")
    width = _plot(
        out, "width.png", t, {"width": _series(rows, "width")}, "t (s)", "m", "block width"
    )
    return [width, _energy_plot(out, rows), *_snapshot_plot(out, snap, "incompressible block")]


SCENES: dict[str, SolidScene] = {
    "oscillating-plate": SolidScene(
        "oscillating-plate",
        "Gray-Monaghan-Swift cantilever (L 0.2 m, H 0.02 m) clamped over L/4, first bending mode",
        _plate_build,
        _plate_context,
        _plate_row,
        _plate_summarize,
        _plate_plots,
        [*BASE_COLUMNS, "tip_x", "tip_y"],
        {
            "dx": 0.002,
            "dt": None,
            "t_end": 0.6,
            "material": "neo_hookean",
            "v_f": 0.05,
            "hourglass": 0.1,
            "integrator": "rattle",
            "samples": 600,
        },
        {
            "dx": "particle spacing, m; H/dx particles through the thickness (0.002: 10)",
            "v_f": "initial tip velocity over c0 = sqrt(K/rho) (0.05)",
        },
    ),
    "colliding-rings": SolidScene(
        "colliding-rings",
        "two rubber rings (radii 0.03-0.04 m, E 1e7 Pa) colliding head on",
        _rings_build,
        _rings_context,
        _rings_row,
        _rings_summarize,
        _rings_plots,
        [*BASE_COLUMNS, "vx_ring0", "vx_ring1", "min_distance", "x_gap", "contact_pairs"],
        {
            "dx": 0.002,
            "dt": None,
            "t_end": 0.012,
            "material": "neo_hookean",
            "speed": None,
            "gap": None,
            "hourglass": 0.1,
            "integrator": "rattle",
            "samples": 400,
        },
        {
            "dx": "spacing through the ring wall, m (0.002: 5 layers)",
            "speed": "approach speed of each ring, m/s (0.059 c0)",
            "gap": "initial gap between the rings, m (2 dx)",
        },
    ),
    "spinning-plate": SolidScene(
        "spinning-plate",
        "a free elastic square spinning without gravity (angular momentum and energy)",
        _spin_build,
        _spin_context,
        _spin_row,
        _spin_summarize,
        _spin_plots,
        list(BASE_COLUMNS),
        {
            "dx": 0.005,
            "dim": 2,
            "side": 0.1,
            "omega": 50.0,
            "dt": None,
            "t_end": 0.05,
            "material": "neo_hookean",
            "hourglass": 0.1,
            "integrator": "rattle",
            "samples": 400,
        },
        {
            "side": "edge length of the square (3D: cube), m (0.1)",
            "omega": "angular velocity about z, rad/s (50)",
            "dim": "2 (plane strain square) or 3 (cube) (2)",
        },
    ),
    "incompressible-block": SolidScene(
        "incompressible-block",
        "an incompressible neo-Hookean square released from a volume-preserving stretch "
        "(J = 1 held by RATTLE every step)",
        _block_build,
        _block_context,
        _block_row,
        _block_summarize,
        _block_plots,
        [*BASE_COLUMNS, "width"],
        {
            "dx": 0.005,
            "side": 0.1,
            "stretch": 1.2,
            "dt": None,
            "t_end": 0.03,
            "material": "incompressible_neo_hookean",
            "hourglass": 0.1,
            "integrator": "rattle",
            "samples": 300,
        },
        {
            "side": "edge length of the square, m (0.1)",
            "stretch": "initial stretch s along x (y by 1/s), released at rest (1.2)",
        },
    ),
}


def default_dt(name: str, cfl: float = 0.3, **options: Any) -> float:
    """The time step a scene uses when ``dt`` is not given: ``cfl · dx / c``."""
    scene = SCENES[name]
    opts = {**scene.defaults, **{k: v for k, v in options.items() if v is not None}}
    mat = {"colliding-rings": _rings_material}.get(name, _plate_material)(opts["material"])
    return cfl * float(opts["dx"]) / mat.wave_speed


def run_scene(
    name: str,
    out: Path | str,
    *,
    progress: Callable[[float], None] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Runs scene ``name`` to ``t_end`` and writes ``timeseries.csv``, ``summary.json`` and
    the PNG plots into ``out``; returns the summary. Options (``dx``, ``dt``, ``t_end``,
    ``material``, ``samples``, ``threads`` and the scene's own) override the scene
    defaults; ``None`` values are ignored."""
    if name not in SCENES:
        raise ValueError(f"unknown scene {name!r}; expected one of {', '.join(SCENES)}")
    scene = SCENES[name]
    unknown = set(options) - set(scene.defaults) - {"threads"}
    if unknown:
        raise ValueError(f"unknown option(s) for {name}: {', '.join(sorted(unknown))}")
    opts = dict(scene.defaults)
    opts.update({k: v for k, v in options.items() if v is not None})
    t_end = float(opts.pop("t_end"))
    samples = int(opts.pop("samples"))
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be positive, got {t_end}")
    if samples < 1:
        raise ValueError(f"samples must be at least 1, got {samples}")
    sim = scene.build(**opts)
    ctx = scene.context(sim, **opts)
    n_steps = max(1, math.ceil(t_end / sim.dt - 1e-9))
    every = max(1, n_steps // samples)
    rows = [scene.row(sim, ctx)]
    done = 0
    while done < n_steps:
        k = min(every, n_steps - done)
        sim.step(k)
        done += k
        rows.append(scene.row(sim, ctx))
        if progress is not None:
            progress(done / n_steps)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "timeseries.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=scene.columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    summary: dict[str, Any] = {"scene": name, "options": {**opts, "t_end": t_end}}
    summary.update(scene.summarize(sim, ctx, rows))
    summary["timers"] = sim.timers()
    summary["plots"] = scene.plots(out_dir, rows, summary, snapshot(sim))
    with open(out_dir / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=2, default=_json_default)
    return summary


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")


# --------------------------------------------------------------------------------------
# Scene files: ``[[elastic_body]]`` tables (see docs/scene-files.md).

_FILE_MODELS = {"st_venant_kirchhoff": "stvk"}


def scene_simulation(params: dict[str, Any]) -> ElasticSimulation:
    """The :class:`ElasticSimulation` of a checked scene file's ``elastic_bodies``
    (:mod:`hpm_rs.scenefile`): blocks ``lo``/``hi`` or particle files, each with its
    material and an optional initial velocity; ``planar_wall`` tables become contact walls.
    One material per scene (the core takes one constitutive model per simulation)."""
    from .scenefile import read_particles

    dim, dx = int(params["dim"]), float(params["spacing"])
    specs = params["elastic_bodies"]
    materials = {
        (
            _FILE_MODELS.get(
                b["material"].get("model", "neo_hookean"), b["material"].get("model", "neo_hookean")
            ),
            float(b["material"]["density"]),
            float(b["material"]["young"]),
            float(b["material"]["poisson"]),
        )
        for b in specs
    }
    if len(materials) != 1:
        names = sorted({b["material_name"] for b in specs})
        raise ValueError(
            f"elastic bodies with different materials ({', '.join(names)}): one material per "
            "scene is supported"
        )
    model, density, young, poisson = materials.pop()
    mat = Material(model, density, young, poisson)
    bodies = []
    for b in specs:
        if "file" in b:
            ps = read_particles(b["file"], dim, spacing=dx, density=density)
            body = Body(ps.positions, dx, velocities=ps.velocities)
        else:
            body = (rectangle if dim == 2 else box)(b["lo"], b["hi"], dx)
        if b.get("velocity") is not None:
            body = body.with_velocity(b["velocity"])
        bodies.append(body)
    walls = []
    for axis, position, side, _layers in params.get("planar_walls", []):
        normal = [0.0] * dim
        normal[int(axis)] = 1.0 if int(side) < 0 else -1.0
        walls.append((normal, float(position) if int(side) < 0 else -float(position)))
    return simulation(
        bodies,
        mat,
        dt=float(params["dt"]),
        gravity=list(params["gravity"]),
        walls=walls or None,
        support=float(params["support"]),
        kernel=str(params["kernel"]),
        tolerance=float(params["tolerance"]),
        threads=int(params.get("threads", 0)),
    )
