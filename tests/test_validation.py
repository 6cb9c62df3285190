"""CI-sized validation of the standing wave against linear theory: its period."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from hpm_rs import cli
from hpm_rs.analysis import theory


def _trough_time(out: Path) -> float:
    """Time of the centre's first trough after the start (a parabola through ±8 samples)."""
    with (out / "timeseries.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t"]) for r in rows])
    eta = np.array([float(r["eta_centre"]) for r in rows])
    late = (t > 0.8) & (t < 1.4)
    i = int(np.argmin(np.where(late, eta, np.inf)))
    window = slice(i - 8, i + 9)
    c = np.polyfit(t[window], eta[window], 2)
    return float(-c[1] / (2.0 * c[0]))


@pytest.mark.parametrize(
    ("dx", "preset", "low", "high"),
    [
        (0.05, "paper", -0.05, 0.05),  # measured: 2.4 % short
        (0.04, "paper", -0.02, 0.02),  # measured: 0.4 % long
        # The default: support 4 dx is 0.16 m here, 8 % of the wavelength, and slows the
        # wave (measured: 3.05 % long). Two-sided, ±0.5 % about it: the kernel derivative
        # × 1.1 gives 1.80 %, and × (1 + 0.1 q) 2.29 % (docs/broken-builds.md).
        (0.04, "accurate", 0.0255, 0.0355),
    ],
)
def test_the_standing_wave_period_meets_linear_theory(
    dx: float, preset: str, low: float, high: float, tmp_path: Path
) -> None:
    # A wave of half the paper's amplitude (kA = 0.16) at coarse spacings: the centre
    # starts in a trough, and the next trough comes one period later, T = 2π/ω with
    # ω² = g k tanh kh (1.134 s for h = 1 m, λ = 2 m).
    out = tmp_path / "wave"
    args = ["--dx", str(dx), "--dt", "2e-3", "--amplitude", "0.05", "--t-end", "1.4"]
    args += ["--preset", preset]
    args += ["--output-every-s", "0.01", "--threads", "2", "--quiet", "--out", str(out)]
    assert cli.main(["run", "standing-wave", *args]) == 0
    period = theory.period(1.0, 2.0)
    assert low < _trough_time(out) / period - 1.0 < high
