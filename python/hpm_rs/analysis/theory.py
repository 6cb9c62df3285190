"""Reference solutions of the standing wave (Suzuki & Koshizuka's test case).

The wave lives in a periodic box ``-λ/2 ≤ x < λ/2`` over a flat bottom at ``y = -h``; the
fluid starts at rest with the surface ``η0(x) = A cos k(x + λ/2)``, so the centre ``x = 0`` is
a trough (``η0(0) = -A``) at ``t = 0``. Provided here:

* :func:`linear_eta` — the linear (Airy) standing wave;
* :func:`second_order_eta` — the second-order initial-value solution of Wu & Eatock Taylor
  (1994), which keeps the free second-order mode of frequency ``Ω`` that the initial
  condition excites;
* :func:`nonlinear_reference` / :func:`nonlinear_eta` — tabulated fully nonlinear
  potential-flow solutions at the centre for the cases of :data:`REFERENCES`
  (``λ = 2 m``; ``h = 1 m`` with ``A = 0.1 m``, the paper's case, and ``A = 0.025 m``;
  ``h = 0.75 m`` with ``A = 0.075 m``; package data, see ``hpm_rs/data/README.md``);
* :func:`wave_energy` and :func:`rms_error`.

All functions broadcast over numpy arrays.
"""

from __future__ import annotations

import functools
from importlib import resources
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "REFERENCES",
    "REFERENCE_CASE",
    "G",
    "ReferenceCase",
    "SecondOrderCoefficients",
    "angular_frequency",
    "linear_eta",
    "load_reference_table",
    "nonlinear_eta",
    "nonlinear_reference",
    "period",
    "reference_case",
    "rms_error",
    "second_order_coefficients",
    "second_order_eta",
    "wave_energy",
    "wavenumber",
]

G = 9.81
"""Gravitational acceleration used throughout, m/s²."""


class ReferenceCase(NamedTuple):
    """A tabulated fully nonlinear solution: its package data file and its wave."""

    file: str
    """File name in ``hpm_rs/data``."""
    amplitude: float
    """Initial amplitude ``A``, m."""
    depth: float
    """Still-water depth ``h``, m."""
    wavelength: float
    """Wavelength ``λ`` (the periodic box's width), m."""


REFERENCES: tuple[ReferenceCase, ...] = (
    ReferenceCase("standing_wave_fnpf_h1_L2_A0.1.csv", 0.1, 1.0, 2.0),
    ReferenceCase("standing_wave_fnpf_h1_L2_A0.025.csv", 0.025, 1.0, 2.0),
    ReferenceCase("standing_wave_fnpf_h0.75_L2_A0.075.csv", 0.075, 0.75, 2.0),
)
"""The cases with a tabulated fully nonlinear solution (all with g = 9.81, ρ = 1000, the
fluid at rest at ``t = 0``; ``hpm_rs/data/README.md``); the first is the paper's case,
the one :func:`load_reference_table` and :func:`nonlinear_eta` read by default."""

REFERENCE_FILE = REFERENCES[0].file
REFERENCE_CASE = {
    "amplitude": REFERENCES[0].amplitude,
    "depth": REFERENCES[0].depth,
    "wavelength": REFERENCES[0].wavelength,
}
"""The paper's case (the first of :data:`REFERENCES`) as keyword arguments."""

_CASE_TOLERANCE = 1e-12
_HEADER_KEYS = {"A": "amplitude", "H": "depth", "L": "wavelength"}
"""The header's names of the wave's parameters (``# conformal N=512 … A=0.1 H=1 L=2``)."""


def wavenumber(wavelength: float = 2.0) -> float:
    """Wavenumber ``k = 2π/λ``."""
    return 2.0 * np.pi / wavelength


def angular_frequency(depth: float = 1.0, wavelength: float = 2.0, g: float = G) -> float:
    """Linear angular frequency from the dispersion relation ``ω² = g k tanh(k h)``."""
    k = wavenumber(wavelength)
    return float(np.sqrt(g * k * np.tanh(k * depth)))


def period(depth: float = 1.0, wavelength: float = 2.0, g: float = G) -> float:
    """Linear wave period ``2π/ω``."""
    return 2.0 * np.pi / angular_frequency(depth, wavelength, g)


def _shifted_x(x: ArrayLike, wavelength: float) -> NDArray[np.float64]:
    return np.asarray(x, dtype=np.float64) + 0.5 * wavelength


def linear_eta(
    x: ArrayLike,
    t: ArrayLike,
    amplitude: float = 0.1,
    depth: float = 1.0,
    wavelength: float = 2.0,
    g: float = G,
) -> NDArray[np.float64]:
    """Linear standing wave ``η = A cos(k x') cos(ω t)`` with ``x' = x + λ/2``.

    ``x`` and ``t`` broadcast against each other.
    """
    k = wavenumber(wavelength)
    omega = angular_frequency(depth, wavelength, g)
    xs = _shifted_x(x, wavelength)
    tt = np.asarray(t, dtype=np.float64)
    return amplitude * np.cos(k * xs) * np.cos(omega * tt)


class SecondOrderCoefficients(NamedTuple):
    """Coefficients of the second-order solution (per unit ``A²``) and its frequencies."""

    k: float
    """Wavenumber, 1/m."""
    omega: float
    """Primary (linear) angular frequency ``ω``, rad/s."""
    big_omega: float
    """Free second-order angular frequency ``Ω = sqrt(2 g k tanh 2kh)``, rad/s."""
    p: float
    """Mean (set-down/set-up) term ``P = k(1 + σ²)/(8σ)``."""
    q: float
    """Bound second harmonic ``Q`` (frequency ``2ω``)."""
    r: float
    """Free second-order mode ``R = -(P + Q)`` (frequency ``Ω``)."""


def second_order_coefficients(
    depth: float = 1.0, wavelength: float = 2.0, g: float = G
) -> SecondOrderCoefficients:
    """The coefficients ``P, Q, R`` of Wu & Eatock Taylor (1994) and ``k, ω, Ω``.

    ``σ = tanh kh``, ``ω² = g k σ``, ``Ω² = 2 g k tanh 2kh``,
    ``P = k(1+σ²)/(8σ)``,
    ``Q = (2k tanh(2kh)(3ω²/8 − gk/(8σ)) − g k²)/(Ω² − 4ω²)``, ``R = −(P+Q)``
    (so that the second-order correction vanishes at ``t = 0``).
    """
    k = wavenumber(wavelength)
    sigma = np.tanh(k * depth)
    omega2 = g * k * sigma
    big_omega2 = 2.0 * g * k * np.tanh(2.0 * k * depth)
    p = k * (1.0 + sigma**2) / (8.0 * sigma)
    q = (
        2.0 * k * np.tanh(2.0 * k * depth) * (3.0 * omega2 / 8.0 - g * k / (8.0 * sigma)) - g * k**2
    ) / (big_omega2 - 4.0 * omega2)
    r = -(p + q)
    return SecondOrderCoefficients(
        k=float(k),
        omega=float(np.sqrt(omega2)),
        big_omega=float(np.sqrt(big_omega2)),
        p=float(p),
        q=float(q),
        r=float(r),
    )


def second_order_eta(
    x: ArrayLike,
    t: ArrayLike,
    amplitude: float = 0.1,
    depth: float = 1.0,
    wavelength: float = 2.0,
    g: float = G,
) -> NDArray[np.float64]:
    """Second-order initial-value standing wave of Wu & Eatock Taylor (1994).

    ``η = A cos kx' cos ωt + A² [P + Q cos 2ωt + R cos Ωt] cos 2kx'`` with ``x' = x + λ/2``
    (coefficients from :func:`second_order_coefficients`). At ``t = 0`` it equals the linear
    initial surface ``A cos kx'`` exactly, since ``R = −(P+Q)``.
    """
    c = second_order_coefficients(depth, wavelength, g)
    xs = _shifted_x(x, wavelength)
    tt = np.asarray(t, dtype=np.float64)
    first = amplitude * np.cos(c.k * xs) * np.cos(c.omega * tt)
    second = (
        amplitude**2
        * (c.p + c.q * np.cos(2.0 * c.omega * tt) + c.r * np.cos(c.big_omega * tt))
        * np.cos(2.0 * c.k * xs)
    )
    return first + second


def wave_energy(
    amplitude: float = 0.1, wavelength: float = 2.0, density: float = 1000.0, g: float = G
) -> float:
    """Energy of one wavelength of the linear standing wave per unit width (2D), ``ρ g A² λ/4``.

    This is the potential energy of the initial surface above the flat level (the fluid is
    at rest), in J/m; multiply by the slab thickness for a 3D slab.
    """
    return density * g * amplitude**2 * wavelength / 4.0


@functools.cache
def _reference_table(
    case: ReferenceCase,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    name = case.file
    resource = resources.files("hpm_rs").joinpath("data").joinpath(name)
    text = resource.read_text(encoding="utf-8")
    # '#' comment lines, then a line naming the columns, then numbers.
    lines = [ln.strip() for ln in text.splitlines()]
    _check_header([ln for ln in lines if ln.startswith("#")], case)
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    names = [name.strip() for name in lines[0].split(",")]
    try:
        cols = [names.index(name) for name in ("t", "eta_centre", "energy")]
    except ValueError as exc:
        raise RuntimeError(f"{name}: unexpected columns {names}") from exc
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], dtype=np.float64)
    t, eta, energy = (np.ascontiguousarray(data[:, c]) for c in cols)
    for a in (t, eta, energy):
        a.setflags(write=False)
    return t, eta, energy


def _check_header(comments: list[str], case: ReferenceCase) -> None:
    """The wave the file's header records (``A=… H=… L=…``) must be the table's."""
    for token in " ".join(c.lstrip("#") for c in comments).split():
        key, sep, value = token.partition("=")
        if not sep or key not in _HEADER_KEYS:
            continue
        want = getattr(case, _HEADER_KEYS[key])
        if abs(float(value) - want) > _CASE_TOLERANCE:
            raise RuntimeError(f"{case.file}: its header has {key}={value}, the table {want:g}")


def reference_case(amplitude: float, depth: float, wavelength: float) -> ReferenceCase | None:
    """The case of :data:`REFERENCES` with this ``A``, ``h`` and ``λ`` (each matched to
    1e-12), or ``None``."""
    for case in REFERENCES:
        want = (case.amplitude, case.depth, case.wavelength)
        if all(abs(a - b) <= _CASE_TOLERANCE for a, b in zip((amplitude, depth, wavelength), want)):
            return case
    return None


def load_reference_table(
    case: ReferenceCase | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A tabulated fully nonlinear solution: ``(t, eta_centre, energy)`` (read-only arrays).

    ``case`` is one of :data:`REFERENCES` (default the paper's case, ``A = 0.1 m, h = 1 m,
    λ = 2 m``); all were computed with g = 9.81, ρ = 1000 by an exact conformal-mapping
    potential-flow solver; ``energy`` is per unit width, J/m. Raises :class:`ValueError`
    for a case not in :data:`REFERENCES`.
    """
    return _reference_table(_known(case))


def _known(case: ReferenceCase | None) -> ReferenceCase:
    if case is None:
        return REFERENCES[0]
    if case not in REFERENCES:
        raise ValueError(f"no tabulated nonlinear solution for {case}")
    return case


def nonlinear_reference(
    amplitude: float = 0.1, depth: float = 1.0, wavelength: float = 2.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``(t, eta_centre)`` of the fully nonlinear solution, or ``None`` for another case.

    Data exist for the cases of :data:`REFERENCES` (each of ``A``, ``h``, ``λ`` matched to
    1e-12; g = 9.81).
    """
    case = reference_case(amplitude, depth, wavelength)
    if case is None:
        return None
    t, eta, _ = _reference_table(case)
    return t, eta


def nonlinear_eta(t: ArrayLike, case: ReferenceCase | None = None) -> NDArray[np.float64]:
    """Fully nonlinear centre elevation of ``case`` (default the paper's case), linearly
    interpolated at ``t``.

    Raises :class:`ValueError` for times outside the table (0–5 s).
    """
    ref_t, ref_eta, _ = load_reference_table(case)
    tt = np.asarray(t, dtype=np.float64)
    _check_within(tt, ref_t)
    return np.interp(tt, ref_t, ref_eta)


def _check_within(t: NDArray[np.float64], ref_t: NDArray[np.float64]) -> None:
    if t.size == 0:
        return
    slack = 1e-9 * max(1.0, abs(float(ref_t[-1])))  # accumulated time-step round-off
    lo, hi = float(np.min(t)), float(np.max(t))
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError("times must be finite")
    if lo < ref_t[0] - slack or hi > ref_t[-1] + slack:
        raise ValueError(
            f"times [{lo:g}, {hi:g}] s lie outside the reference table "
            f"[{ref_t[0]:g}, {ref_t[-1]:g}] s"
        )


def rms_error(
    t: ArrayLike, eta: ArrayLike, ref_t: ArrayLike, ref_eta: ArrayLike, t_max: float
) -> float:
    """RMS of ``eta − ref`` over the samples with ``t ≤ t_max``.

    The reference ``(ref_t, ref_eta)`` (``ref_t`` increasing) is interpolated linearly at the
    sample times; samples beyond its range raise :class:`ValueError`, as does an empty
    selection. NaNs in ``eta`` propagate (the result is NaN).
    """
    tt = np.asarray(t, dtype=np.float64)
    ee = np.asarray(eta, dtype=np.float64)
    rt = np.asarray(ref_t, dtype=np.float64)
    re = np.asarray(ref_eta, dtype=np.float64)
    if tt.shape != ee.shape or tt.ndim != 1:
        raise ValueError("t and eta must be 1-D arrays of the same length")
    if rt.shape != re.shape or rt.ndim != 1 or rt.size < 1:
        raise ValueError("ref_t and ref_eta must be non-empty 1-D arrays of the same length")
    mask = tt <= t_max * (1.0 + 1e-12) + 1e-12
    if not np.any(mask):
        raise ValueError(f"no samples with t <= {t_max:g}")
    ts = tt[mask]
    _check_within(ts, rt)
    diff = ee[mask] - np.interp(ts, rt, re)
    return float(np.sqrt(np.mean(diff**2)))
