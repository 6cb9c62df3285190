"""The standing wave on a family of waves (issue 32): the tabulated fully nonlinear
solutions of ``hpm_rs.analysis.theory.REFERENCES``, the summary's ``nonlinear`` entry for
each of them, and one of them run through the run loop
(``benches/accuracy/wave_family.py`` runs the whole family).

The theory tests are pure Python; the last two need the extension."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hpm_rs.analysis import theory

FAMILY = theory.REFERENCES
IDS = [f"h{c.depth:g}-A{c.amplitude:g}" for c in FAMILY]


@pytest.mark.parametrize("case", FAMILY, ids=IDS)
def test_each_reference_table_loads(case: theory.ReferenceCase) -> None:
    amp, h, lam = case.amplitude, case.depth, case.wavelength
    t, eta, energy = theory.load_reference_table(case)
    assert t.shape == eta.shape == energy.shape == (1001,)
    assert t[0] == 0.0 and t[-1] == pytest.approx(5.0, abs=1e-12)
    assert np.all(np.diff(t) > 0)
    assert not (t.flags.writeable or eta.flags.writeable or energy.flags.writeable)
    # The centre starts in a trough: η0(0) = A cos(k λ/2) = −A. Measured: to 4e-16
    # relative (the files' last digit).
    assert float(theory.linear_eta(0.0, 0.0, amp, h, lam)) == pytest.approx(-amp, rel=1e-15)
    assert eta[0] == pytest.approx(-amp, rel=1e-9)
    # The fluid starts at rest, so the energy is the initial surface's potential energy
    # ρ g A² λ / 4 exactly. Measured: the first value to 4e-16 relative, the whole column to
    # 2.6e-12, 1.8e-13 and 1.2e-12 (A = 0.1, 0.025, 0.075) over the 5 s.
    e_wave = theory.wave_energy(amp, lam)
    assert energy[0] == pytest.approx(e_wave, rel=1e-12)
    assert float(np.max(np.abs(energy - e_wave))) / e_wave < 1e-11
    # nonlinear_reference finds the same table from the wave's parameters
    ref = theory.nonlinear_reference(amp, h, lam)
    assert ref is not None
    assert ref[0] is t and ref[1] is eta
    assert theory.reference_case(amp, h, lam) == case
    np.testing.assert_array_equal(theory.nonlinear_eta(t[:20], case), eta[:20])


def test_the_cases_differ_and_the_default_is_the_papers() -> None:
    assert len({c.file for c in FAMILY}) == len({c[1:] for c in FAMILY}) == 3
    assert FAMILY[0] == theory.ReferenceCase("standing_wave_fnpf_h1_L2_A0.1.csv", 0.1, 1.0, 2.0)
    assert theory.REFERENCE_CASE == {"amplitude": 0.1, "depth": 1.0, "wavelength": 2.0}
    t = np.linspace(0.0, 5.0, 37)
    np.testing.assert_array_equal(theory.nonlinear_eta(t), theory.nonlinear_eta(t, FAMILY[0]))
    for a, b in zip(theory.load_reference_table(), theory.load_reference_table(FAMILY[0])):
        assert a is b
    etas = [theory.load_reference_table(c)[1] for c in FAMILY]
    assert not np.allclose(etas[0], etas[1]) and not np.allclose(etas[0], etas[2])


@pytest.mark.parametrize(
    ("amp", "h", "lam"),
    [
        (0.01, 1.0, 2.0),  # the small wave of benches/accuracy/wave_family.py: second order only
        (0.05, 1.0, 2.0),
        (0.1, 0.75, 2.0),
        (0.075, 1.0, 2.0),
        (0.075, 0.75, 1.0),
        (0.025 + 1e-9, 1.0, 2.0),
        (0.075, 0.75 - 1e-9, 2.0),
        (-0.1, 1.0, 2.0),
        (math.nan, 1.0, 2.0),
    ],
)
def test_an_unknown_case_has_no_reference(amp: float, h: float, lam: float) -> None:
    assert theory.nonlinear_reference(amp, h, lam) is None
    assert theory.reference_case(amp, h, lam) is None


def test_a_case_outside_the_table_is_refused() -> None:
    made_up = theory.ReferenceCase("standing_wave_fnpf_h1_L2_A0.05.csv", 0.05, 1.0, 2.0)
    with pytest.raises(ValueError, match="no tabulated"):
        theory.load_reference_table(made_up)
    with pytest.raises(ValueError, match="no tabulated"):
        theory.nonlinear_eta(0.0, made_up)


@pytest.mark.parametrize("case", FAMILY, ids=IDS)
def test_the_summary_reports_the_nonlinear_error_for_each_case(
    case: theory.ReferenceCase,
) -> None:
    # The standing wave's summary, fed the reference itself as the run's centre elevation
    # (cheap: no run): its nonlinear error is there and zero, its second-order one that of
    # theory against the reference.
    import argparse

    from hpm_rs.scenes.standing_wave import _accuracy

    amp, h, lam = case.amplitude, case.depth, case.wavelength
    t, eta, _ = theory.load_reference_table(case)
    rows = [{"t": float(a), "eta_centre": float(b)} for a, b in zip(t, eta)]
    args = argparse.Namespace(amplitude=amp, depth=h, wavelength=lam)
    acc = _accuracy(args, rows)["rms_error_over_amplitude"]
    second = theory.second_order_eta(0.0, t, amp, h, lam)
    for window, t_max in (("0-3.4s", 3.4), ("0-5s", 5.0)):
        entry = acc[window]
        assert entry["nonlinear"] is not None
        assert entry["nonlinear"] == pytest.approx(0.0, abs=1e-15)
        want = theory.rms_error(t, second, t, eta, t_max) / amp
        assert entry["second_order"] == pytest.approx(want, rel=1e-12)
    # and none for a wave without a table
    small = argparse.Namespace(amplitude=0.01, depth=1.0, wavelength=2.0)
    rows = [{"t": float(a), "eta_centre": 0.0} for a in t[:100]]
    assert _accuracy(small, rows)["rms_error_over_amplitude"]["0-3.4s"]["nonlinear"] is None


def test_a_family_member_through_the_run_loop(tmp_path: Path) -> None:
    # h = 0.75 m, A = 0.075 m (kA = 0.24) from the scene's defaults (the accurate preset:
    # a relaxed start, support 4 dx, the core; dt 1e-3 s, Newton tolerance 1e-8) at dx 0.04
    # for two periods (T = 1.144 s): 950 particles, 2,000 relaxation and 2,300 steps, 63 s
    # on one thread of a shared machine (20 s of it relaxing). The paper's preset gave
    # RMS/A 0.165 and an energy error of 3.66e-4 here.
    import hpm_rs

    summary = hpm_rs.run_scene(
        "standing-wave",
        tmp_path / "wave",
        dx=0.04,
        amplitude=0.075,
        depth=0.75,
        t_end=2.3,
        threads=1,
    )
    entry = summary["rms_error_over_amplitude"]["0-3.4s"]
    assert entry["t_max"] == pytest.approx(2.3)
    assert entry["nonlinear"] is not None
    assert summary["parameters"]["preset"] == "accurate"
    # Measured 0.094 (against second-order theory 0.110, against linear theory 0.148).
    # Linear theory itself is 0.119 from the nonlinear solution over these 2.3 s (second
    # order 0.036): the run must beat linear theory by a tenth (a bound 0.107), so a run
    # no better than linear theory fails.
    t, eta, _ = theory.load_reference_table(theory.reference_case(0.075, 0.75, 2.0))
    linear = theory.linear_eta(0.0, t, 0.075, 0.75, 2.0)
    linear_score = theory.rms_error(t, linear, t, eta, 2.3) / 0.075
    assert linear_score == pytest.approx(0.119, abs=5e-4)
    assert entry["nonlinear"] < 0.9 * linear_score
    assert summary["energy_error_max"] < 3.5e-5  # measured 1.12e-5
    assert summary["constraint_energy_max"] < 1e-6  # measured 3.3e-7 (tolerance 1e-8)
