"""Hyperelastic Hamiltonian particle solids: materials, body builders and
:func:`simulation`, which turns bodies into an :class:`hpm_rs.ElasticSimulation`.

The compute core is :class:`hpm_rs._core.ElasticSimulation` (Rust); this module builds the
particle sets and picks the material constants. The built-in solid scenes
(``oscillating-plate``, ``colliding-rings``, ``spinning-plate``, ``incompressible-block``)
are in :mod:`hpm_rs.scenes`. See ``docs/solids.md`` for the discretisation and the
validation numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import ElasticSimulation
from .options import ElasticOptions

__all__ = [
    "MATERIAL_NAMES",
    "Body",
    "Material",
    "box",
    "combine",
    "disc",
    "rectangle",
    "ring",
    "simulation",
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
    options: ElasticOptions | None = None,
    **kwargs: Any,
) -> ElasticSimulation:
    """An :class:`ElasticSimulation` of ``bodies``. ``material`` is a :class:`Material` or a
    model name (with the default constants); ``dt`` defaults to ``cfl · spacing / c``
    with ``c`` the fastest wave speed. The solver is ``options``
    (:class:`~hpm_rs.options.ElasticOptions`, its defaults when not given) with the fields
    named among ``kwargs`` replaced (``integrator="yoshida4"``, ``tolerance=1e-9``); the
    other ``kwargs`` go to the core (``hourglass``, ``gravity``, ``walls``,
    ``contact_stiffness``, ``support``, ``threads``…)."""
    solver = {k: kwargs.pop(k) for k in list(kwargs) if k in ElasticOptions.__dataclass_fields__}
    opts = options if options is not None else ElasticOptions()
    if solver:
        opts = replace(opts, **solver)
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
        options=opts,
        **kwargs,
    )
