"""Free-surface elevation at the centre ``x = 0`` from the kernel-smoothed colour field.

A simulation exposes ``colour(points)``, the kernel-smoothed fluid volume fraction
``c(x) = Σ_j V_j f(|x − q_j|)``: about 1 inside the fluid, 0 outside, and falling through the
free surface over one kernel support. The surface along the vertical line ``x = 0`` is taken
as the *highest* height ``y`` where ``c`` crosses a threshold ``c*`` (0.5 by default): the
colour is sampled on a grid of ``spacing/4`` from ``y_hi`` downwards (one vectorised
``colour`` call), and the first upward-to-downward crossing is refined by bisection to
1e-10 m (one ``colour`` call per halving, all lines at once). In 3D the elevation is the mean
over several lines ``x = 0, z = z_k``.

Treatment of the initial staircase
----------------------------------
The particles start on a square lattice whose centres lie under the initial surface, so the
column at ``x = 0`` holding ``n_c`` fluid particles represents the level
``−h + n_c·dx`` (its particles fill ``[−h, −h + n_c·dx]``), not the exact ``η0(0) = −A``; and
the 0.5-colour height of a lattice column differs from its top by a kernel-dependent
amount. :class:`SurfaceProbe` therefore records two numbers at ``t = 0``:

* ``threshold`` — the colour level ``c*`` that defines the surface (0.5 by default);
* ``offset`` — (raw estimate at ``t = 0``) − (``−h + n_c·dx``), the bias of the
  ``c*``-crossing relative to the level the staircase represents.

It reports ``raw − offset`` afterwards, so that the estimate starts at the staircase's level.
The remaining initial mismatch ``−h + n_c·dx − η0(0)`` is a discretisation error of the
initial condition (at most ``dx`` in magnitude) and is left in the comparison with theory.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ColourSource",
    "SurfaceProbe",
    "centre_column_level",
    "colour_crossing",
    "eta_centre",
    "lattice_z_values",
]

BISECTION_TOLERANCE = 1e-10
"""Width, in metres, to which the crossing is bracketed."""


class ColourSource(Protocol):
    """What the estimator needs from a simulation (``hpm_rs.Simulation`` satisfies it)."""

    @property
    def dim(self) -> int:
        """Spatial dimension, 2 or 3."""
        ...

    def colour(self, points: ArrayLike) -> NDArray[np.float64]:
        """Colour (smoothed fluid volume fraction) at ``points`` of shape ``(M, dim)``."""
        ...

    def info(self) -> dict[str, Any]:
        """Parameters; must hold ``spacing`` (absolute lattice spacing)."""
        ...


def _spacing(sim: ColourSource, spacing: float | None) -> float:
    if spacing is not None:
        value = float(spacing)
    else:
        info = sim.info()
        if "spacing" not in info:
            raise ValueError("sim.info() has no 'spacing'; pass spacing= explicitly")
        value = float(info["spacing"])
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"spacing must be positive, got {value}")
    return value


def colour_crossing(
    colour: Callable[[NDArray[np.float64]], ArrayLike],
    dim: int,
    y_lo: float,
    y_hi: float,
    dy: float,
    threshold: float = 0.5,
    z_values: Sequence[float] | None = None,
    x: float = 0.0,
    tol: float = BISECTION_TOLERANCE,
) -> NDArray[np.float64]:
    """Highest ``y`` in ``[y_lo, y_hi]`` where ``colour`` rises through ``threshold``.

    Works along the vertical lines ``(x, y)`` (2D) or ``(x, y, z)`` for each ``z`` in
    ``z_values`` (3D). The colour is sampled at ``y_hi, y_hi − dy, …, y_lo`` in one call; the
    first sample from the top with ``colour ≥ threshold`` and the one above it bracket the
    crossing, which is bisected to ``tol``. Returns one height per line; NaN where the colour
    is already at or above the threshold at ``y_hi`` or never reaches it down to ``y_lo``.
    """
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    if not (math.isfinite(y_lo) and math.isfinite(y_hi) and y_hi > y_lo):
        raise ValueError(f"need finite y_lo < y_hi, got [{y_lo}, {y_hi}]")
    if not (math.isfinite(dy) and dy > 0.0):
        raise ValueError(f"dy must be positive, got {dy}")
    if dim == 3:
        if z_values is None or len(z_values) == 0:
            raise ValueError("3D needs at least one z value")
        zs = np.asarray(z_values, dtype=np.float64).reshape(-1)
    else:
        zs = np.zeros(1)
    n_lines = zs.size

    n = max(1, math.ceil((y_hi - y_lo) / dy - 1e-9))
    ys = np.maximum(y_hi - dy * np.arange(n + 1), y_lo)

    def points(y: NDArray[np.float64], z: NDArray[np.float64]) -> NDArray[np.float64]:
        pts = np.empty((y.size, dim), dtype=np.float64)
        pts[:, 0] = x
        pts[:, 1] = y
        if dim == 3:
            pts[:, 2] = z
        return pts

    grid_y = np.tile(ys, n_lines)
    grid_z = np.repeat(zs, ys.size)
    c = np.asarray(colour(points(grid_y, grid_z)), dtype=np.float64).reshape(n_lines, ys.size)

    inside = c >= threshold
    first = np.argmax(inside, axis=1)
    found = inside.any(axis=1) & (first > 0)
    result = np.full(n_lines, np.nan)
    if not found.any():
        return result
    lines = np.flatnonzero(found)
    lo = ys[first[lines]]  # colour >= threshold
    hi = ys[first[lines] - 1]  # colour < threshold
    z_sel = zs[lines]
    n_iter = max(0, math.ceil(math.log2(max(float(np.max(hi - lo)), tol) / tol)))
    for _ in range(n_iter):
        mid = 0.5 * (lo + hi)
        cm = np.asarray(colour(points(mid, z_sel)), dtype=np.float64).reshape(-1)
        up = cm >= threshold
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    result[lines] = 0.5 * (lo + hi)
    return result


def eta_centre(
    sim: ColourSource,
    y_lo: float,
    y_hi: float,
    threshold: float = 0.5,
    z_values: Sequence[float] | None = None,
    *,
    spacing: float | None = None,
    x: float = 0.0,
) -> float:
    """Raw free-surface elevation at the centre ``x = 0`` (no staircase offset applied).

    The highest ``y`` in ``[y_lo, y_hi]`` where ``sim.colour`` crosses ``threshold``, found on
    a ``spacing/4`` grid then bisected to 1e-10 m; ``spacing`` defaults to
    ``sim.info()["spacing"]``. In 3D the mean over the lines ``z`` in ``z_values`` (default:
    :func:`lattice_z_values`). Returns NaN if no crossing lies in the range (in 3D, if any
    line has none). Costs one colour call of about ``4 (y_hi − y_lo)/spacing`` points per
    line, then about 25 calls of one point per line.
    """
    dx = _spacing(sim, spacing)
    dim = int(sim.dim)
    if dim == 3 and z_values is None:
        z_values = lattice_z_values(sim, spacing=dx)
    heights = colour_crossing(
        sim.colour, dim, y_lo, y_hi, 0.25 * dx, threshold=threshold, z_values=z_values, x=x
    )
    if np.isnan(heights).any():
        return math.nan
    return float(np.mean(heights))


def _fluid_positions(sim: Any) -> NDArray[np.float64]:
    pos = np.asarray(sim.positions, dtype=np.float64)
    kinds = np.asarray(sim.kinds)
    return pos[kinds == 0]


def lattice_z_values(sim: Any, spacing: float | None = None) -> list[float]:
    """The distinct ``z`` rows of the fluid particles (3D), e.g. ``(k + 0.5)·dx``.

    Meant for the initial lattice: call it at ``t = 0`` and keep the result. Rows closer
    than ``1e-6·spacing`` are merged.
    """
    if int(sim.dim) != 3:
        return []
    dx = _spacing(sim, spacing)
    z = _fluid_positions(sim)[:, 2]
    if z.size == 0:
        raise ValueError("no fluid particles")
    keys = np.unique(np.round(z / (1e-6 * dx)).astype(np.int64))
    return [float(k) * 1e-6 * dx for k in keys]


def centre_column_level(
    sim: Any, depth: float, spacing: float | None = None, x: float = 0.0
) -> float:
    """The level ``−h + n_c·dx`` that the lattice column(s) nearest ``x`` represent.

    ``n_c`` counts the fluid particles of a column; the columns used are those whose ``x``
    lies within ``dx/2`` of ``x`` (two columns at ``±dx/2`` when the lattice straddles it,
    averaged) or, failing that, the nearest one. In 3D each ``z`` row is a separate column and
    the counts are averaged. Meant for the initial lattice at ``t = 0``.
    """
    dx = _spacing(sim, spacing)
    pos = _fluid_positions(sim)
    if pos.shape[0] == 0:
        raise ValueError("no fluid particles")
    dist = np.abs(pos[:, 0] - x)
    near = dist <= 0.5 * dx * (1.0 + 1e-6)
    if not near.any():
        near = dist <= float(np.min(dist)) + 1e-6 * dx
    sel = pos[near]
    key_cols = [0] if sel.shape[1] == 2 else [0, 2]
    keys = np.round(sel[:, key_cols] / (1e-6 * dx)).astype(np.int64)
    _, counts = np.unique(keys, axis=0, return_counts=True)
    n_c = float(np.mean(counts))
    return -float(depth) + n_c * dx


class SurfaceProbe:
    """Centre-elevation estimator calibrated on the initial state (see the module docstring).

    Construct it at ``t = 0``; calling it returns ``raw − offset`` for the current state.

    Attributes:
        threshold: colour level ``c*`` defining the surface.
        column_level: ``−h + n_c·dx``, the level the initial staircase represents at ``x = 0``.
        raw_initial: the raw estimate at ``t = 0``.
        offset: ``raw_initial − column_level`` (subtracted from every raw estimate).
        y_lo, y_hi: the search range.
        z_values: the lines averaged in 3D (empty in 2D).
    """

    def __init__(
        self,
        sim: Any,
        depth: float,
        y_lo: float,
        y_hi: float,
        threshold: float = 0.5,
        z_values: Sequence[float] | None = None,
        *,
        spacing: float | None = None,
        column_level: float | None = None,
    ) -> None:
        """Calibrate on ``sim``'s current (initial) state; ``depth`` is ``h``.
        ``column_level`` replaces the lattice column level (for particle sets that are
        not a staircase lattice, e.g. relaxed ones)."""
        self.spacing = _spacing(sim, spacing)
        self.threshold = float(threshold)
        self.y_lo = float(y_lo)
        self.y_hi = float(y_hi)
        if int(sim.dim) == 3:
            zs = lattice_z_values(sim, self.spacing) if z_values is None else list(z_values)
        else:
            zs = []
        self.z_values: list[float] = [float(z) for z in zs]
        self.column_level = (
            centre_column_level(sim, depth, spacing=self.spacing)
            if column_level is None
            else float(column_level)
        )
        self.raw_initial = self.raw(sim)
        if math.isnan(self.raw_initial):
            raise ValueError(
                f"no colour crossing of {self.threshold} at x = 0 within "
                f"[{self.y_lo}, {self.y_hi}] at t = 0"
            )
        self.offset = self.raw_initial - self.column_level

    def raw(self, sim: ColourSource) -> float:
        """The uncorrected estimate :func:`eta_centre` for ``sim``'s current state."""
        return eta_centre(
            sim,
            self.y_lo,
            self.y_hi,
            self.threshold,
            self.z_values if int(sim.dim) == 3 else None,
            spacing=self.spacing,
        )

    def __call__(self, sim: ColourSource) -> float:
        """The corrected estimate ``raw − offset`` (NaN if no crossing was found)."""
        return self.raw(sim) - self.offset

    def as_dict(self) -> dict[str, Any]:
        """The calibration, for ``summary.json``."""
        return {
            "threshold": self.threshold,
            "offset": self.offset,
            "column_level": self.column_level,
            "raw_initial": self.raw_initial,
            "y_range": [self.y_lo, self.y_hi],
            "z_values": list(self.z_values),
            "grid_step": 0.25 * self.spacing,
            "bisection_tolerance": BISECTION_TOLERANCE,
        }
