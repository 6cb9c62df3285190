"""The oscillating plate's reference: the first bending mode of a clamped thin plate
(Gray, Monaghan & Swift 2001) and the period measured from a time series."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["PLATE_KL", "measured_period", "plate_mode_velocity", "plate_period_theory"]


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
