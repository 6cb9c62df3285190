"""Free-surface estimator against fake simulations with a known colour field."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hpm_rs.analysis import surface


class StepColour:
    """A fake simulation: smooth step ``0.5 (1 − tanh((y − y0(z)) / w))`` and a lattice column.

    ``positions``/``kinds`` hold a square lattice of fluid (under ``eta0``) and wall particles,
    as the standing-wave scene builds it.
    """

    def __init__(
        self,
        y0: float = -0.0734,
        w: float = 0.01,
        dim: int = 2,
        spacing: float = 0.01,
        depth: float = 1.0,
        eta0: float = -0.1,
        slope: float = 0.0,
    ) -> None:
        self.y0, self.w, self.dim, self.spacing, self.slope = y0, w, dim, spacing, slope
        self.calls = 0
        self.points = 0
        xs = (np.arange(-3, 3) + 0.5) * spacing
        zs = (np.arange(4) + 0.5) * spacing if dim == 3 else np.zeros(1)
        rows = []
        kinds = []
        for z in zs:
            for x in xs:
                j = 0
                while -depth + (j + 0.5) * spacing <= eta0:
                    rows.append([x, -depth + (j + 0.5) * spacing, z][:dim])
                    kinds.append(0)
                    j += 1
                for layer in range(3):
                    rows.append([x, -depth - (layer + 0.5) * spacing, z][:dim])
                    kinds.append(1)
        self.positions = np.array(rows)
        self.kinds = np.array(kinds, dtype=np.int8)

    def colour(self, points: Any) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        assert p.ndim == 2 and p.shape[1] == self.dim
        self.calls += 1
        self.points += p.shape[0]
        y0 = self.y0 + (self.slope * p[:, 2] if self.dim == 3 else 0.0)
        return 0.5 * (1.0 - np.tanh((p[:, 1] - y0) / self.w))

    def info(self) -> dict[str, Any]:
        return {"spacing": self.spacing, "support_radius": 2.5 * self.spacing}


def test_finds_the_half_level_in_2d() -> None:
    sim = StepColour(y0=-0.0734)
    eta = surface.eta_centre(sim, -0.2, 0.2)
    assert eta == pytest.approx(-0.0734, abs=1e-8)
    # one coarse call plus the bisection; ~200 colour evaluations at most
    assert sim.points <= 200
    assert sim.calls <= 30


def test_other_threshold() -> None:
    sim = StepColour(y0=0.03, w=0.02)
    c = 0.3
    expected = 0.03 + 0.02 * math.atanh(1.0 - 2.0 * c)
    assert surface.eta_centre(sim, -0.2, 0.2, threshold=c) == pytest.approx(expected, abs=1e-8)


def test_highest_crossing_wins() -> None:
    class TwoLayers(StepColour):
        def colour(self, points: Any) -> np.ndarray:
            y = np.asarray(points)[:, 1]
            return np.where(y > 0.0, super().colour(points), 1.0 - 0.9 * (y > -0.1))

    sim = TwoLayers(y0=0.05, w=0.005)
    assert surface.eta_centre(sim, -0.2, 0.2) == pytest.approx(0.05, abs=1e-8)


def test_no_crossing_gives_nan() -> None:
    assert math.isnan(surface.eta_centre(StepColour(y0=0.5), -0.2, 0.2))  # above the range
    assert math.isnan(surface.eta_centre(StepColour(y0=-0.5), -0.2, 0.2))  # below it


def test_3d_averages_the_lines() -> None:
    sim = StepColour(y0=-0.05, dim=3, slope=0.5)
    zs = [0.005, 0.015, 0.025, 0.035]
    eta = surface.eta_centre(sim, -0.2, 0.2, z_values=zs)
    assert eta == pytest.approx(-0.05 + 0.5 * np.mean(zs), abs=1e-8)
    # default: the lattice's z rows
    assert surface.lattice_z_values(sim) == pytest.approx(zs, abs=1e-12)
    assert surface.eta_centre(sim, -0.2, 0.2) == pytest.approx(eta, abs=1e-12)


def test_column_level_counts_the_staircase() -> None:
    # centres at -1 + (j + 0.5) dx <= -0.1 → j = 0..89: 90 particles, level -1 + 0.9 = -0.1
    sim = StepColour(eta0=-0.1)
    assert surface.centre_column_level(sim, depth=1.0) == pytest.approx(-0.1, abs=1e-12)
    sim = StepColour(eta0=-0.097)  # still 90 particles: the level is the staircase's
    assert surface.centre_column_level(sim, depth=1.0) == pytest.approx(-0.1, abs=1e-12)
    sim3 = StepColour(eta0=-0.1, dim=3)
    assert surface.centre_column_level(sim3, depth=1.0) == pytest.approx(-0.1, abs=1e-12)


def test_probe_offset() -> None:
    sim = StepColour(y0=-0.0934, eta0=-0.1)
    probe = surface.SurfaceProbe(sim, depth=1.0, y_lo=-0.2, y_hi=0.2)
    assert probe.threshold == 0.5
    assert probe.column_level == pytest.approx(-0.1, abs=1e-12)
    assert probe.raw_initial == pytest.approx(-0.0934, abs=1e-8)
    assert probe.offset == pytest.approx(0.0066, abs=1e-8)
    assert probe(sim) == pytest.approx(-0.1, abs=1e-8)
    sim.y0 = 0.02  # the surface moves; the offset stays
    assert probe(sim) == pytest.approx(0.02 - 0.0066, abs=1e-8)
    d = probe.as_dict()
    assert d["offset"] == probe.offset and d["threshold"] == 0.5


def test_probe_refuses_a_range_without_surface() -> None:
    with pytest.raises(ValueError, match="no colour crossing"):
        surface.SurfaceProbe(StepColour(y0=0.5), depth=1.0, y_lo=-0.2, y_hi=0.2)


def test_bad_arguments() -> None:
    sim = StepColour()
    with pytest.raises(ValueError):
        surface.eta_centre(sim, 0.2, -0.2)
    with pytest.raises(ValueError):
        surface.colour_crossing(sim.colour, 3, -0.2, 0.2, 0.01)  # 3D without z values
