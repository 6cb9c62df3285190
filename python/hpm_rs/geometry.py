"""Particle sets on a square (cubic) lattice: fluid blocks and boxes of wall particles.

Every particle sits at the centre of a lattice cell ``lo + (i + ½)·spacing``, so a block
from ``lo`` to ``hi`` holds ``round((hi − lo)/spacing)`` particles along each axis and its
faces lie half a spacing outside the outermost particles. A wall box puts ``layers`` layers
of wall particles outside the faces of a tank (the first layer half a spacing outside the
face), which is what a fluid particle needs to see a full kernel support at the wall
(``layers ≥ ceil(support)``). :func:`standing_wave_lattice` is the paper's standing wave on
the lattice, with its periodic box.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ParticleBox",
    "ParticleSet",
    "block",
    "cells",
    "realisation",
    "slab_layers",
    "standing_wave_lattice",
    "wall_box",
]

FLUID = 0
"""``kinds`` value of a fluid particle."""
WALL = 1
"""``kinds`` value of a fixed wall particle."""


@dataclass
class ParticleSet:
    """Positions ``(n, dim)``, velocities ``(n, dim)``, masses ``(n,)`` and kinds ``(n,)``
    (0 fluid, 1 wall) of a set of particles, in the order the core receives them."""

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    masses: NDArray[np.float64]
    kinds: NDArray[np.int64]
    volumes: NDArray[np.float64] | None = field(default=None)

    @property
    def dim(self) -> int:
        return int(self.positions.shape[1])

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @staticmethod
    def empty(dim: int) -> ParticleSet:
        return ParticleSet(
            np.zeros((0, dim)), np.zeros((0, dim)), np.zeros(0), np.zeros(0, dtype=np.int64)
        )

    @staticmethod
    def concat(parts: Sequence[ParticleSet]) -> ParticleSet:
        """The particles of ``parts`` one after the other (all of the same dimension)."""
        if not parts:
            raise ValueError("no particles")
        dims = {p.dim for p in parts}
        if len(dims) != 1:
            raise ValueError(f"particle sets of different dimensions {sorted(dims)}")
        with_volumes = [p.volumes is not None for p in parts]
        volumes = None
        if any(with_volumes):
            volumes = np.concatenate(
                [p.volumes if p.volumes is not None else p.masses * math.nan for p in parts]
            )
            if not all(with_volumes):
                raise ValueError("either every particle set gives volumes or none does")
        return ParticleSet(
            np.concatenate([p.positions for p in parts]),
            np.concatenate([p.velocities for p in parts]),
            np.concatenate([p.masses for p in parts]),
            np.concatenate([p.kinds for p in parts]),
            volumes,
        )


def _count(length: float, spacing: float, what: str) -> int:
    n = round(length / spacing)
    if n < 1 or abs(n * spacing - length) > 1e-9 * max(1.0, abs(length)):
        raise ValueError(
            f"{what}: the length {length:g} is not a whole number of spacings dx = {spacing:g}"
        )
    return n


def cells(lo: Sequence[float], counts: Sequence[int], spacing: float) -> NDArray[np.float64]:
    """Cell centres ``lo + (i + ½)·spacing`` for ``i`` in ``0..counts`` along each axis, the
    last axis varying fastest."""
    axes = [lo[k] + (np.arange(n) + 0.5) * spacing for k, n in enumerate(counts)]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1).astype(np.float64)


def block(
    lo: Sequence[float],
    hi: Sequence[float],
    spacing: float,
    *,
    density: float = 1000.0,
    velocity: Sequence[float] | None = None,
    kind: int = FLUID,
) -> ParticleSet:
    """A rectangular block of particles filling ``[lo, hi]`` on the lattice of spacing
    ``spacing`` (each particle of mass ``density · spacing^dim``)."""
    if len(lo) != len(hi) or len(lo) not in (2, 3):
        raise ValueError(f"lo and hi must both have 2 or 3 entries, got {list(lo)}, {list(hi)}")
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ValueError(f"the spacing must be positive, got {spacing}")
    dim = len(lo)
    counts = [_count(hi[k] - lo[k], spacing, f"block axis {k}") for k in range(dim)]
    pos = cells(lo, counts, spacing)
    vel = np.zeros_like(pos)
    if velocity is not None:
        if len(velocity) != dim:
            raise ValueError(f"the velocity must have {dim} entries, got {list(velocity)}")
        vel[:] = np.asarray(velocity, dtype=np.float64)
    n = pos.shape[0]
    return ParticleSet(
        pos, vel, np.full(n, density * spacing**dim), np.full(n, kind, dtype=np.int64)
    )


def wall_box(
    lo: Sequence[float],
    hi: Sequence[float],
    spacing: float,
    layers: int,
    *,
    density: float = 1000.0,
    open_top: bool = True,
    up: int = 1,
) -> ParticleSet:
    """``layers`` layers of wall particles around the tank ``[lo, hi]`` (its inside stays
    empty), open at the top face of axis ``up`` when ``open_top``."""
    if len(lo) != len(hi) or len(lo) not in (2, 3):
        raise ValueError(f"lo and hi must both have 2 or 3 entries, got {list(lo)}, {list(hi)}")
    if layers < 1:
        raise ValueError(f"a wall box needs at least one layer, got {layers}")
    dim = len(lo)
    inner = [_count(hi[k] - lo[k], spacing, f"wall box axis {k}") for k in range(dim)]
    outer_lo = [lo[k] - layers * spacing for k in range(dim)]
    counts = [inner[k] + 2 * layers for k in range(dim)]
    if open_top:
        counts[up] = inner[up] + layers
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in counts], indexing="ij"), axis=-1).reshape(
        -1, dim
    )
    inside = np.all((idx >= layers) & (idx < np.asarray(inner) + layers), axis=1)
    idx = idx[~inside]
    pos = np.asarray(outer_lo, dtype=np.float64) + (idx + 0.5) * spacing
    n = pos.shape[0]
    return ParticleSet(
        pos,
        np.zeros_like(pos),
        np.full(n, density * spacing**dim),
        np.full(n, WALL, dtype=np.int64),
    )


@dataclass(frozen=True)
class ParticleBox:
    """A particle set and the box of its domain (``box_lo``, ``box_hi``, the periodic axes)."""

    particles: ParticleSet
    box_lo: list[float]
    box_hi: list[float]
    periodic: list[bool]


def standing_wave_lattice(
    dim: int = 2,
    spacing: float = 0.01,
    amplitude: float = 0.1,
    depth: float = 1.0,
    wavelength: float = 2.0,
    density: float = 1000.0,
    wall_layers: int = 3,
    slab_layers: int = 8,
) -> ParticleBox:
    """The paper's standing-wave particle set (§3(1)): a periodic box ``−λ/2 ≤ x < λ/2``
    (and ``0 ≤ z < slab_layers·dx`` in 3D) whose cells ``(i + ½)·dx`` hold a fluid particle
    wherever the centre lies under the initial surface ``η0(x) = A cos k(x + λ/2)``
    (``y ≥ −h``), and ``wall_layers`` layers of wall particles below ``y = −h``; all at rest,
    of mass ``ρ dx^D``. Column by column from ``x = −λ/2`` (and slab layer by slab layer
    in 3D): each column's fluid particles upwards from the bottom, then its wall layers
    downwards (the order of ``hpm_core::scenes::StandingWave``, bit for bit)."""
    for name, value in (
        ("spacing", spacing),
        ("depth", depth),
        ("wavelength", wavelength),
        ("density", density),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"standing wave: {name} must be positive, got {value}")
    if not math.isfinite(amplitude) or abs(amplitude) >= depth:
        raise ValueError(
            f"standing wave: amplitude must be finite and smaller than the depth, got {amplitude}"
        )
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    across = wavelength / spacing
    nx = round(across)
    if abs(across - nx) > 1e-6 or nx < 4:
        raise ValueError(
            f"standing wave: the wavelength {wavelength:g} must be a whole number (≥ 4) of "
            f"spacings {spacing:g}"
        )
    nz = max(slab_layers, 1) if dim == 3 else 1
    rows = math.ceil((depth + abs(amplitude)) / spacing) + 1
    if nx * rows * nz > 50_000_000:
        raise ValueError("standing wave: more than 5e7 particles requested")
    half = 0.5 * wavelength
    k = 2.0 * math.pi / wavelength
    xs = -half + (np.arange(nx) + 0.5) * spacing
    ys = -depth + (np.arange(rows + 1) + 0.5) * spacing
    below = -depth - (np.arange(wall_layers) + 0.5) * spacing
    # A column holds the cells whose centres lie at or under its η0 (x), then the walls.
    columns = [
        np.concatenate(
            [ys[: int(np.searchsorted(ys, amplitude * math.cos(k * (x + half)), "right"))], below]
        )
        for x in xs.tolist()
    ]
    counts = np.array([len(c) for c in columns])
    slab = np.column_stack([np.repeat(xs, counts), np.concatenate(columns)])
    kinds = np.concatenate(
        [np.repeat([FLUID, WALL], [len(c) - wall_layers, wall_layers]) for c in columns]
    ).astype(np.int64)
    lo = [-half, -depth - (wall_layers + 1.0) * spacing]
    hi = [half, depth]
    periodic = [True, False]
    if dim == 3:
        zs = (np.arange(nz) + 0.5) * spacing
        slab = np.column_stack([np.tile(slab, (nz, 1)), np.repeat(zs, len(slab))])
        kinds = np.tile(kinds, nz)
        lo, hi, periodic = [*lo, 0.0], [*hi, nz * spacing], [*periodic, True]
    # ρ dx^D as the core's powi: dx·dx (·dx).
    volume = spacing * spacing * spacing if dim == 3 else spacing * spacing
    n = len(slab)
    particles = ParticleSet(
        np.ascontiguousarray(slab, dtype=np.float64),
        np.zeros((n, dim)),
        np.full(n, density * volume),
        kinds,
    )
    return ParticleBox(particles, lo, hi, periodic)


def slab_layers(support: float, skin: float) -> int:
    """The 3D slab's default layers: 8, or the fewest wider than twice the interaction radius
    ``support·(1 + skin)`` spacings that the periodic neighbour search needs (10 at 4, 0.15)."""
    return max(8, math.floor(2.0 * support * (1.0 + skin)) + 1)


REALISATION_SCALE = 1e-6
"""The displacement of a realisation, in spacings (far below any physical length)."""


def realisation(
    positions: NDArray[np.float64], moving: NDArray[np.bool_], spacing: float, k: int
) -> NDArray[np.float64]:
    """Realisation ``k`` of a start: the ``moving`` particles displaced by a Gaussian of
    ``REALISATION_SCALE`` spacings per component drawn from seed ``k`` (numpy's PCG64), so
    the same ``k`` gives the same start bit for bit; ``k = 0`` is the start itself."""
    if k == 0:
        return positions
    if k < 0:
        raise ValueError(f"realisation must be a whole number >= 0, got {k}")
    out = np.array(positions, dtype=np.float64, copy=True)
    noise = np.random.default_rng(k).standard_normal(out.shape)
    out[moving] += REALISATION_SCALE * spacing * noise[moving]
    return out
