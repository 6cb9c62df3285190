"""The ``hpm-rs`` command line on a tiny, short standing wave (needs the extension)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hpm_rs import cli

REQUIRED_COLUMNS = {
    "t",
    "eta_centre",
    "e_kinetic",
    "e_potential",
    "e_total",
    "momentum_x",
    "momentum_y",
    "angular_momentum",
    "residual_max",
    "newton_iterations",
}


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["list"]) == 0
    assert "standing-wave" in capsys.readouterr().out


def test_run_standing_wave(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = cli.main(
        ["run", "standing-wave", "--dx", "0.04", "--t-end", "0.05", "--quiet", "--out", str(out)]
    )
    assert code == 0
    for name in ("timeseries.csv", "summary.json", "eta_centre.png", "energy.png"):
        assert (out / name).is_file(), name

    with (out / "timeseries.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert REQUIRED_COLUMNS <= set(rows[0])
    assert len(rows) == 11  # t = 0, 0.005, ..., 0.05
    assert float(rows[0]["t"]) == 0.0
    assert float(rows[-1]["t"]) == pytest.approx(0.05)
    # The centre elevation against the nonlinear solution, from the default (accurate)
    # preset's relaxed start: the estimator's offset is calibrated at t = 0 so that it
    # reads the relaxed set's column level, η0(0) = −A, there (so eta[0] = ref[0] by
    # construction); what is checked at t = 0 is that offset, the raw reading's distance
    # from η0 (measured −1.03e-3 m, dx/39: the relaxed surface sits where η0 puts it).
    # From there the centre rises as the trough starts to fill.
    from hpm_rs.analysis import theory

    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["preset"] == "accurate"
    assert summary["parameters"]["lattice"] == "relaxed"
    assert abs(summary["surface_estimator"]["offset"]) < 3.1e-3  # measured 1.03e-3
    t = np.array([float(r["t"]) for r in rows])
    eta = np.array([float(r["eta_centre"]) for r in rows])
    ref = theory.nonlinear_eta(t)
    assert eta[0] == pytest.approx(ref[0], abs=1e-12)
    rise, ref_rise = eta[-1] - eta[0], ref[-1] - ref[0]
    # Measured: 3.721e-3 m against the nonlinear 3.747e-3 m (0.993 of it): the band is
    # ±2 %, about 3× the measured 0.7 %. A period 12 % long (the reference read at
    # t/1.12) rises 0.80 of it in these 0.05 s (the rise goes as (t/T)²), and the band
    # must leave it out.
    band = (0.98 * ref_rise, 1.02 * ref_rise)
    slow = theory.nonlinear_eta(t / 1.12)
    assert not band[0] < slow[-1] - slow[0] < band[1]
    assert band[0] < rise < band[1]
    # Measured 2.6e-5 m (the slow build: 7.5e-4 m at 0.05 s).
    assert np.abs((eta - eta[0]) - (ref - ref[0])).max() < 8e-5

    assert summary["error"] is None
    assert summary["steps"] == 50
    assert summary["particles"] > 0 and summary["fluid_particles"] > 0
    for key in (
        "wall_time_s",
        "setup_time_s",
        "steps_per_second",
        "timers",
        "energy_error_max",
        "momentum_x_max",
        "residual_max_max",
        "newton_iterations_mean",
        "surface_estimator",
        "rms_error_over_amplitude",
    ):
        assert key in summary, key
    assert summary["surface_estimator"]["threshold"] == 0.5
    rms = summary["rms_error_over_amplitude"]["0-3.4s"]
    assert rms["t_max"] == pytest.approx(0.05)
    assert rms["nonlinear"] is not None


def test_run_standing_wave_from_a_relaxed_particle_set(tmp_path: Path) -> None:
    out = tmp_path / "relaxed"
    args = ["run", "standing-wave", "--dx", "0.1", "--dt", "4e-3", "--t-end", "0.04"]
    args += ["--lattice", "relaxed", "--relax-time", "0.4", "--quiet", "--out", str(out)]
    assert cli.main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["lattice"] == "relaxed"
    # The relaxation runs while the scene is built: its time is reported on its own.
    assert summary["setup_time_s"] > 0.0
    est = summary["surface_estimator"]
    # The stretched columns hold the volume under η0: the level at x = 0 is η0(0) = −A.
    assert est["column_level"] == pytest.approx(-0.1)
    with (out / "timeseries.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[0]["eta_centre"]) == pytest.approx(-0.1)


def test_the_relaxation_shows_its_progress_unless_quiet(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["run", "standing-wave", "--dx", "0.1", "--dt", "4e-3", "--t-end", "0.008"]
    args += ["--lattice", "relaxed", "--relax-time", "0.8"]
    assert cli.main([*args, "--out", str(tmp_path / "shown")]) == 0
    err = capsys.readouterr().err
    # 200 steps, reported after each stretch of 100
    assert "relaxing: step 100/200" in err and "relaxing: step 200/200" in err
    assert cli.main([*args, "--quiet", "--out", str(tmp_path / "quiet")]) == 0
    assert "relaxing" not in capsys.readouterr().err


def test_the_accurate_preset_sets_support_lattice_and_core_and_flags_override_it(
    tmp_path: Path,
) -> None:
    base = ["run", "standing-wave", "--dx", "0.1", "--dt", "4e-3", "--t-end", "0.008"]
    base += ["--relax-time", "0.04", "--quiet"]
    out = tmp_path / "accurate"
    assert cli.main([*base, "--preset", "accurate", "--out", str(out)]) == 0
    p = json.loads((out / "summary.json").read_text())["parameters"]
    assert (p["preset"], p["support"], p["lattice"], p["core_radius"]) == (
        "accurate",
        4.0,
        "relaxed",
        0.5,
    )
    # ρ (dx/2)² / (100 dt²): ω·dt ≈ 0.5 for the core's pair oscillation
    assert p["core_pressure"] == pytest.approx(1000.0 * 0.05**2 / (100.0 * 4e-3**2))
    out = tmp_path / "override"
    args = [*base, "--preset", "accurate", "--support", "3", "--lattice", "square"]
    assert cli.main([*args, "--core-pressure", "0", "--out", str(out)]) == 0
    p = json.loads((out / "summary.json").read_text())["parameters"]
    assert (p["support"], p["lattice"], p["core_pressure"]) == (3.0, "square", 0.0)
    out = tmp_path / "paper"
    assert cli.main([*base, "--preset", "paper", "--out", str(out)]) == 0
    p = json.loads((out / "summary.json").read_text())["parameters"]
    assert (p["preset"], p["support"], p["lattice"], p["core_pressure"]) == (
        "paper",
        2.5,
        "square",
        0.0,
    )
    # Without --preset: the accurate set-up, the default.
    out = tmp_path / "default"
    assert cli.main([*base, "--out", str(out)]) == 0
    p = json.loads((out / "summary.json").read_text())["parameters"]
    assert (p["preset"], p["support"], p["lattice"], p["core_radius"]) == (
        "accurate",
        4.0,
        "relaxed",
        0.5,
    )


def test_scripts_resolve_a_preset_and_the_spacing_as_the_command_line_does() -> None:
    """``run_scene(name, out, **params)`` takes its parameters through the scene's flags, so a
    preset fills what it derives (support, lattice, core) and a spacing rescales the core,
    exactly as ``hpm-rs run`` does; explicit values still override the preset."""
    from hpm_rs import scenes
    from hpm_rs.run.runner import scene_parameters

    spec = scenes.SCENES["standing-wave"]
    argv = ["--preset", "accurate", "--dx", "0.02", "--support", "3"]
    by_cli = spec.run_parameters(spec.parser().parse_args(argv))
    by_script = scene_parameters(spec, {"preset": "accurate", "dx": 0.02, "support": 3.0})
    assert by_script == by_cli
    assert (by_script["support"], by_script["lattice"], by_script["core_radius"]) == (
        3.0,
        "relaxed",
        0.5,
    )
    assert by_script["core_pressure"] == pytest.approx(1000.0 * 0.01**2 / (100.0 * 1e-3**2))
    with pytest.raises(ValueError, match="unknown parameter.*bogus"):
        scene_parameters(spec, {"bogus": 1})


def _runs_by_flags(
    tmp_path: Path, base: list[str], flags: dict[str, list[str]]
) -> dict[str, tuple[dict[str, Any], list[float]]]:
    """Runs ``base`` with each entry's extra flags; each run's summary and centre elevations."""
    runs = {}
    for name, extra in flags.items():
        out = tmp_path / name
        assert cli.main([*base, *extra, "--out", str(out)]) == 0
        summary = json.loads((out / "summary.json").read_text())
        with (out / "timeseries.csv").open(newline="") as fh:
            rows = list(csv.DictReader(fh))
        runs[name] = (summary, [float(r["eta_centre"]) for r in rows])
    return runs


def test_the_solve_options_reach_the_solver_and_keep_the_trajectory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # From the square lattice (the paper's preset): the runs differ only in the flag.
    base = ["run", "standing-wave", "--dx", "0.05", "--t-end", "0.04", "--quiet"]
    base += ["--preset", "paper"]
    runs = _runs_by_flags(
        tmp_path,
        base,
        {
            "default": [],
            "double": ["--symbolic-reuse", "0", "--solve-precision", "double"],
            "single": ["--solve-precision", "single"],
            "lagged": ["--refactor-newton", "6"],
        },
    )
    default, double = runs["default"][0], runs["double"][0]
    assert (default["parameters"]["symbolic_reuse"], default["parameters"]["solve_precision"]) == (
        1,
        "single-factor",
    )
    assert default["info"]["single_precision_solves"] is True
    assert default["info"]["symbolic_reuse"] == 1
    assert double["info"]["single_precision_solves"] is False
    assert double["info"]["symbolic_reuse"] == 0
    # By default the factorisations themselves run in single precision; "single" keeps
    # them in double and rounds the factor for the solves.
    assert default["info"]["single_precision_factor"] is True
    assert default["info"]["single_factorizations"] == default["info"]["factorizations"] > 0
    assert default["info"]["single_factor_fallbacks"] == 0
    assert default["info"]["double_factor_retries"] == 0
    single = runs["single"][0]
    assert single["parameters"]["solve_precision"] == "single"
    assert single["info"]["single_precision_factor"] is False
    assert single["info"]["single_factorizations"] == 0
    assert single["info"]["single_precision_solves"] is True
    # Each rebuild gets its own analysis without reuse, so there are more of them.
    assert double["info"]["symbolic_analyses"] > default["info"]["symbolic_analyses"]
    # A factor kept while Newton needs at most 6 iterations is rebuilt less often.
    lagged = runs["lagged"][0]
    assert (default["info"]["refactor_newton"], lagged["info"]["refactor_newton"]) == (0, 6)
    assert lagged["info"]["factorizations"] < default["info"]["factorizations"]
    # Both converge Newton to the same tolerance: the same wave to far below a spacing.
    for other in ("double", "single", "lagged"):
        diff = max(abs(a - b) for a, b in zip(runs["default"][1], runs[other][1], strict=True))
        assert diff < 1e-6 * 0.05, other
    for flag in ("--symbolic-reuse", "--refactor-newton"):
        assert cli.main([*base, flag, "-1", "--out", str(tmp_path / "bad")]) == 2
        assert flag in capsys.readouterr().err


def test_the_skin_is_a_flag_whose_scene_default_fits_the_flow(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # From the square lattice (the paper's preset): the runs differ only in the flag.
    base = ["run", "standing-wave", "--dx", "0.05", "--t-end", "0.04", "--quiet"]
    base += ["--preset", "paper"]
    runs = _runs_by_flags(tmp_path, base, {"default": [], "wide": ["--skin", "0.3"]})
    thin, wide = runs["default"][0], runs["wide"][0]
    # The standing wave's particles move little per step: it defaults to the thin skin.
    assert (thin["parameters"]["skin"], thin["info"]["skin"]) == (0.15, 0.15)
    assert (wide["parameters"]["skin"], wide["info"]["skin"]) == (0.3, 0.3)
    # A thinner skin rebuilds the lists at least as often.
    assert thin["info"]["neighbor_rebuilds"] >= wide["info"]["neighbor_rebuilds"]
    # The skin holds only pairs beyond the support: the same wave to far below a spacing.
    diff = max(abs(a - b) for a, b in zip(runs["default"][1], runs["wide"][1], strict=True))
    assert diff < 1e-6 * 0.05
    # The dam break moves particles fast: it keeps the wide skin.
    out = tmp_path / "dam"
    dam = ["run", "dam-break", "--dx", "0.02", "--a", "0.2", "--t-end", "0.004", "--quiet"]
    assert cli.main([*dam, "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["info"]["skin"] == 0.3
    assert cli.main([*base, "--skin", "0", "--out", str(tmp_path / "bad")]) == 2
    assert "--skin" in capsys.readouterr().err


def test_invalid_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 2 m is not a whole number of 0.03 m spacings
    code = cli.main(
        [
            "run",
            "standing-wave",
            "--dx",
            "0.03",
            "--t-end",
            "0.01",
            "--quiet",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hpm-rs: error:")
    assert "whole number" in err[0] and "spacings" in err[0]
    # Refused while the scene is built: the folder (the user's) is left as it was.
    assert list(tmp_path.iterdir()) == []
