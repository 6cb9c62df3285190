"""The pressure as users see it: ``Simulation.pressure`` (the raw multipliers λ, what the
dynamics uses) beside ``Simulation.pressure_smoothed`` (their kernel average, for viewing),
on a small dam break with the unilateral free surface."""

from __future__ import annotations

import numpy as np
import pytest
from hpm_rs import scenes
from numpy.typing import NDArray

STEPS = 40


def _dam_break():
    return scenes.dam_break_simulation(dim=2, width=0.1, spacing=0.01, dt=5e-4, threads=2)


def _roughness(q: NDArray[np.float64], x: NDArray[np.float64], radius: float) -> float:
    """RMS over the particles of ``x_i`` minus the value at ``q_i`` of the least-squares
    plane through its neighbours within ``radius`` (itself left out): the
    particle-to-particle (checkerboard) part of ``x``. A linear field has none, beside
    walls and the surface too."""
    res = []
    for i in range(len(q)):
        d = q - q[i]
        r = np.linalg.norm(d, axis=1)
        near = (r < radius) & (r > 0.0)
        a = np.c_[np.ones(near.sum()), d[near]]
        coef, *_ = np.linalg.lstsq(a, x[near], rcond=None)
        res.append(x[i] - coef[0])
    return float(np.sqrt(np.mean(np.square(res))))


def _shepard_average(sim) -> NDArray[np.float64]:
    """``Σ_j V_j λ_j f(r_ij) / Σ_j V_j f(r_ij)`` over the fluid particles ``j`` within the
    support (``i`` included), computed here from the positions, the volumes ``m/ρ0`` and
    the raw multipliers with the Wendland C2 shape ``(1 − r/R)⁴ (1 + 4r/R)`` (its
    normalisation cancels); walls 0."""
    assert sim.info()["kernel"] == "wendland_c2" and not any(sim.info()["periodic"])
    fluid = sim.kinds == 0
    q = sim.positions[fluid]
    vol = sim.masses[fluid] / sim.rest_density[fluid]
    lam = sim.pressure[fluid]
    s = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=2) / sim.info()["support_radius"]
    w = np.where(s < 1.0, (1.0 - s) ** 4 * (1.0 + 4.0 * s), 0.0) * vol[None, :]
    out = np.zeros(sim.n_particles)
    out[fluid] = (w @ lam) / w.sum(axis=1)
    return out


@pytest.fixture(scope="module")
def stepped():
    sim = _dam_break()
    sim.step(STEPS)
    return sim


def test_smoothed_pressure_is_a_finite_non_negative_field_beside_the_raw_one(stepped) -> None:
    sim = stepped
    raw, smooth = sim.pressure, sim.pressure_smoothed
    assert smooth.shape == raw.shape == (sim.n_particles,)
    assert smooth.dtype == np.float64
    fluid = sim.kinds == 0
    assert np.all(np.isfinite(smooth[fluid]))
    # Walls carry no multiplier: 0, as in the raw field.
    assert np.all(smooth[~fluid] == 0.0) and np.all(raw[~fluid] == 0.0)
    # The unilateral surface: λ ≥ 0, and a weighted mean of non-negative values.
    scale = float(raw.max())
    assert scale > 0.0
    assert smooth[fluid].min() >= -1e-12 * scale
    # Within the range of the multipliers it averages.
    assert smooth[fluid].max() <= scale * (1.0 + 1e-12)
    # The kernel average computed here, independently: the same to round-off (measured
    # 2.3e-16 of the largest multiplier; bound: the rounding of a sum of its ~20 terms
    # in another order, 20 ε = 4.4e-15, with margin). A wrong kernel, a missing self
    # term or a wall in the sums is off by percents.
    assert np.abs(smooth - _shepard_average(sim)).max() < 1e-14 * scale


def test_smoothed_pressure_is_much_less_speckled_than_the_raw_multipliers(stepped) -> None:
    sim = stepped
    fluid = sim.kinds == 0
    q = sim.positions[fluid]
    radius = sim.info()["support_radius"]
    raw = _roughness(q, sim.pressure[fluid], radius)
    smooth = _roughness(q, sim.pressure_smoothed[fluid], radius)
    # Measured after 40 steps: raw 396 Pa, smoothed 111 Pa (ratio 0.28; the column's hydrostatic
    # pressure at the bottom is about ρ g 0.2 m = 1960 Pa).
    assert raw > 100.0, raw
    assert smooth < 0.4 * raw, (smooth, raw)


def test_reading_the_smoothed_pressure_leaves_the_run_unchanged() -> None:
    read, unread = _dam_break(), _dam_break()
    for _ in range(STEPS // 10):
        read.step(10)
        unread.step(10)
        _ = read.pressure_smoothed
    assert np.array_equal(read.positions, unread.positions)
    assert np.array_equal(read.velocities, unread.velocities)
    assert np.array_equal(read.pressure, unread.pressure)
    # What it reads is the kernel average of the multipliers at the current positions
    # (computed here independently: measured 2.3e-16 of the largest multiplier, bound as
    # above), and a second read gives the same bits.
    first = read.pressure_smoothed
    assert np.abs(first - _shepard_average(read)).max() < 1e-14 * float(read.pressure.max())
    assert np.array_equal(read.pressure_smoothed, first)
