"""``hpm-rs stress``: reversibility, energy drift, dt limit and residuals (issue 5)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hpm_rs import cli, scenes
from hpm_rs.run import stress

SMALL = ["--dx", "0.1", "--dt", "4e-3", "--quiet"]


def test_stress_battery_on_a_coarse_standing_wave(tmp_path: Path) -> None:
    out = tmp_path / "st"
    args = [
        "stress",
        "standing-wave",
        *SMALL,
        # The integrator's own exactness: the paper's lattice and the core's tolerance.
        "--preset",
        "paper",
        "--tolerance",
        "1e-10",
        "--reverse-steps",
        "50",
        "--long-t",
        "2",
        "--probe-t",
        "0.2",
        "--out",
        str(out),
    ]
    assert cli.main(args) == 0
    res = json.loads((out / "stress.json").read_text())
    assert (out / "stress.txt").read_text().startswith("hpm-rs stress standing-wave")
    rev = res["reversibility"]
    assert rev["moved_spacings"] > 0.1  # something happened …
    # … and was undone, to the Newton tolerance (measured 3.7e-10 spacings, moved 1.35)
    assert res["reversibility_error"] < 1.1e-9
    en = res["energy_drift"]
    assert en["steps"] == 500 and en["drift_within_spread"]
    # of the wave energy, at dt = 4e-3 (measured 3.4e-3)
    assert en["energy_error_max"] < 1e-2
    assert en["residual_max"] <= 1e-10  # the Newton tolerance (measured 9.9e-11)
    # measured: 4.09 on average, 5 at most
    assert 1 <= en["newton_iterations_mean"] <= en["newton_iterations_max"] <= 15
    dl = res["dt_limit"]
    # a bracket: the limit passed its probe, the first failure just above it did not
    assert 4e-3 <= dl["dt_limit"] < dl["first_failure_dt"]
    ok = {t["dt"]: t["stable"] for t in dl["trials"]}
    assert ok[dl["dt_limit"]] and not ok[dl["first_failure_dt"]]
    assert dl["failure"]
    assert dl["first_failure_dt"] - dl["dt_limit"] <= 0.2 * dl["dt_limit"]


def test_a_scene_whose_own_dt_fails_says_so() -> None:
    spec = scenes.SCENES["standing-wave"]
    params = {
        **spec.defaults(),
        "dx": 0.1,
        "dt": 0.2,
        "threads": 1,
    }
    res = stress.dt_limit(spec, params, 1.0)
    assert res["dt_limit"] is None and "fails" in res["note"]
    assert not res["trials"][0]["stable"]


@pytest.mark.parametrize("flag", ["--reverse-steps=0", "--long-t=-1", "--probe-t=nan"])
def test_bad_battery_flags_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str
) -> None:
    assert cli.main(["stress", "standing-wave", *SMALL, flag, "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("hpm-rs: error:")


def test_stress_runs_on_a_scene_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["scene", "standing-wave"]) == 0
    text = capsys.readouterr().out
    lines = [
        "dx = 0.1" if ln.startswith("dx =") else "dt = 4e-3" if ln.startswith("dt =") else ln
        for ln in text.splitlines()
    ]
    scene = tmp_path / "wave.toml"
    scene.write_text("\n".join(lines) + "\n")
    out = tmp_path / "st"
    args = [
        "stress",
        str(scene),
        "--reverse-steps",
        "20",
        "--skip",
        "energy",
        "--skip",
        "dt",
        "--quiet",
        "--out",
        str(out),
    ]
    assert cli.main(args) == 0
    res = json.loads((out / "stress.json").read_text())
    assert res["parameters"]["dx"] == 0.1 and res["parameters"]["dt"] == 4e-3
    # The accurate preset's core pressure from the file's own step, ρ(dx/2)²/(100 dt²), as
    # `hpm-rs stress standing-wave --dx 0.1 --dt 4e-3` gives (before, the file's took the
    # default step's, 25 kPa).
    assert res["parameters"]["core_pressure"] == pytest.approx(1562.5)
    # The scene's defaults: undone to the Newton tolerance 1e-8 grown by the particles' chaos
    # (measured 7.0e-7 spacings, the same bit for bit as that command line).
    assert res["reversibility_error"] < 2e-6
    bad = tmp_path / "bad.toml"
    bad.write_text("[scene]\nname = 'standing-wave'\nbogus = 1\n")
    assert cli.main(["stress", str(bad), "--out", str(out)]) == 2
    assert "bogus" in capsys.readouterr().err
