"""Standing-wave references (pure Python, no extension needed)."""

from __future__ import annotations

import numpy as np
import pytest
from hpm_rs.analysis import theory

A, H, LAM, G = 0.1, 1.0, 2.0, 9.81


def test_dispersion_relation() -> None:
    k = 2 * np.pi / LAM
    omega = theory.angular_frequency(H, LAM)
    assert omega**2 == pytest.approx(G * k * np.tanh(k * H), rel=1e-14)
    assert theory.period(H, LAM) == pytest.approx(2 * np.pi / omega, rel=1e-14)


def test_linear_solution_at_centre() -> None:
    t = np.linspace(0.0, 5.0, 101)
    omega = theory.angular_frequency(H, LAM)
    eta = theory.linear_eta(0.0, t, A, H, LAM)
    np.testing.assert_allclose(eta, -A * np.cos(omega * t), atol=1e-15)
    # broadcasting: a row of x against a column of t
    grid = theory.linear_eta(np.linspace(-1, 1, 5), t[:, None], A, H, LAM)
    assert grid.shape == (101, 5)


def test_second_order_coefficients() -> None:
    c = theory.second_order_coefficients(H, LAM)
    k = 2 * np.pi / LAM
    sigma = np.tanh(k * H)
    assert c.r == -(c.p + c.q)
    assert c.p == pytest.approx(k * (1 + sigma**2) / (8 * sigma), rel=1e-14)
    assert c.big_omega**2 == pytest.approx(2 * G * k * np.tanh(2 * k * H), rel=1e-14)
    # the free mode is not resonant with the bound second harmonic
    assert abs(c.big_omega - 2 * c.omega) > 0.1


def test_second_order_theory_meets_the_nonlinear_solutions_to_third_order() -> None:
    # An independent check of P, Q, R and Ω: against two fully nonlinear potential-flow
    # solutions (A = 0.025 m from tests/data, A = 0.1 m from the package), over the first
    # second, the second-order error shrinks like A³ and the linear one like A².
    from pathlib import Path

    small = np.loadtxt(
        Path(__file__).parent / "data" / "standing_wave_fnpf_h1_L2_A0.025.csv",
        delimiter=",",
        skiprows=2,
    )
    t_big, eta_big, _ = theory.load_reference_table()
    errors = {}
    for amp, t, eta in ((0.025, small[:, 0], small[:, 1]), (0.1, t_big, eta_big)):
        m = t <= 1.0
        second = np.abs(theory.second_order_eta(0.0, t[m], amp, H, LAM) - eta[m]).max()
        linear = np.abs(theory.linear_eta(0.0, t[m], amp, H, LAM) - eta[m]).max()
        errors[amp] = (second, linear)
    # Measured: 1.63e-4 m against 1.62e-3 m at A = 0.025.
    assert errors[0.025][0] < 0.15 * errors[0.025][1]
    # Measured ratios between A = 0.1 and 0.025: 66.9 (A³: 64) and 16.5 (A²: 16).
    assert 45.0 < errors[0.1][0] / errors[0.025][0] < 90.0
    assert 12.0 < errors[0.1][1] / errors[0.025][1] < 21.0


def test_second_order_starts_at_minus_amplitude() -> None:
    # eta0(0) = A cos(k λ/2) + A² (P + Q + R) cos(k λ) = -A exactly, since R = -(P + Q)
    assert theory.second_order_eta(0.0, 0.0, A, H, LAM) == pytest.approx(-A, abs=1e-15)
    x = np.linspace(-1.0, 1.0, 41)
    np.testing.assert_allclose(
        theory.second_order_eta(x, 0.0, A, H, LAM),
        theory.linear_eta(x, 0.0, A, H, LAM),
        atol=1e-15,
    )


def test_second_order_tends_to_linear() -> None:
    t = np.linspace(0.0, 5.0, 501)
    x = np.linspace(-1.0, 1.0, 9)[:, None]
    ratios = []
    for amp in (1e-2, 1e-3, 1e-4):
        diff = theory.second_order_eta(x, t, amp, H, LAM) - theory.linear_eta(x, t, amp, H, LAM)
        ratios.append(np.max(np.abs(diff)) / amp)
    # difference / A = O(A): shrinks tenfold with A
    assert ratios[0] < 0.1
    r = np.array(ratios)
    np.testing.assert_allclose(r[1:] / r[:-1], 0.1, rtol=1e-9)


def test_wave_energy() -> None:
    assert theory.wave_energy(A, LAM) == pytest.approx(1000 * G * A**2 * LAM / 4)
    _, _, energy = theory.load_reference_table()
    np.testing.assert_allclose(energy, theory.wave_energy(A, LAM), rtol=1e-9)


def test_reference_table() -> None:
    t, eta, energy = theory.load_reference_table()
    assert t[0] == 0.0 and t[-1] == pytest.approx(5.0)
    assert t.shape == eta.shape == energy.shape and t.size > 900
    assert np.all(np.diff(t) > 0)
    assert eta[0] == pytest.approx(-A, abs=1e-12)


def test_nonlinear_reference_only_for_its_case() -> None:
    ref = theory.nonlinear_reference(A, H, LAM)
    assert ref is not None
    t, eta = ref
    assert t.shape == eta.shape
    assert theory.nonlinear_reference(0.05, H, LAM) is None
    assert theory.nonlinear_reference(A, 0.5, LAM) is None
    assert theory.nonlinear_reference(A, H, 1.0) is None
    assert theory.nonlinear_reference(A + 1e-9, H, LAM) is None


def test_nonlinear_eta_interpolates_and_refuses_extrapolation() -> None:
    t, eta = theory.nonlinear_reference(A, H, LAM)  # type: ignore[misc]
    np.testing.assert_array_equal(theory.nonlinear_eta(t[:10]), eta[:10])
    mid = theory.nonlinear_eta(0.5 * (t[3] + t[4]))
    assert mid == pytest.approx(0.5 * (eta[3] + eta[4]))
    with pytest.raises(ValueError, match="outside"):
        theory.nonlinear_eta([0.0, 5.1])
    with pytest.raises(ValueError, match="outside"):
        theory.nonlinear_eta(-0.01)


def test_rms_error() -> None:
    t = np.linspace(0.0, 2.0, 201)
    ref = np.sin(t)
    assert theory.rms_error(t, ref + 0.5, t, ref, 1.0) == pytest.approx(0.5)
    # only samples with t <= t_max count
    eta = np.where(t <= 1.0, ref + 0.1, ref + 10.0)
    assert theory.rms_error(t, eta, t, ref, 1.0) == pytest.approx(0.1)
    with pytest.raises(ValueError):
        theory.rms_error(t, ref, t[:50], ref[:50], 1.0)  # reference too short
    with pytest.raises(ValueError):
        theory.rms_error(t + 5.0, ref, t, ref, 1.0)  # no samples


def test_second_order_against_nonlinear_reference() -> None:
    # the numbers stated in the issue: 0.096 A over 0-3 s, 0.147 A over 0-5 s
    ref_t, ref_eta = theory.nonlinear_reference(A, H, LAM)  # type: ignore[misc]
    t = ref_t
    eta2 = theory.second_order_eta(0.0, t, A, H, LAM)
    assert theory.rms_error(t, eta2, ref_t, ref_eta, 3.0) / A == pytest.approx(0.096, abs=5e-4)
    assert theory.rms_error(t, eta2, ref_t, ref_eta, 5.0) / A == pytest.approx(0.147, abs=5e-4)
    # and the second-order theory is closer to it than the linear one
    eta1 = theory.linear_eta(0.0, t, A, H, LAM)
    assert theory.rms_error(t, eta1, ref_t, ref_eta, 3.0) > theory.rms_error(
        t, eta2, ref_t, ref_eta, 3.0
    )
