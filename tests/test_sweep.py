"""``hpm-rs sweep`` on a local Dask cluster, against the same runs made one by one, and
what it refuses before any run (those tests need no Dask)."""

from __future__ import annotations

import csv
import json
import re
import socket
from pathlib import Path

import pytest
from hpm_rs import cli
from hpm_rs.run import sweep

GRID = ["--param", "dx=0.1,0.05", "--param", "dt=4e-3,2e-3"]
FIXED = ["--t-end", "0.04"]


def test_sweep_matches_runs_one_by_one(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "sweep"
    code = cli.main(
        ["sweep", "standing-wave", *GRID, "--param", "t_end=0.04", "--workers", "2"]
        + ["--out", str(out), "--quiet"]
    )
    assert code == 0
    with (out / "sweep.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["dx"], r["dt"]) for r in rows] == [
        ("0.1", "0.004"),
        ("0.1", "0.002"),
        ("0.05", "0.004"),
        ("0.05", "0.002"),
    ]
    metric = "rms_error_over_amplitude.0-3.4s.second_order"
    for r in rows:
        assert r["exit_code"] == "0" and r["error"] == ""
        assert float(r["wall_time_s"]) > 0.0
        single = tmp_path / f"single-{r['dx']}-{r['dt']}"
        args = ["--dx", r["dx"], "--dt", r["dt"], *FIXED, "--threads", "1", "--quiet"]
        assert cli.main(["run", "standing-wave", *args, "--out", str(single)]) == 0
        expected = sweep.metrics(json.loads((single / "summary.json").read_text()))
        assert r["steps"] == str(round(0.04 / float(r["dt"])))
        assert metric in expected
        for key, value in expected.items():
            assert float(r[key]) == value, key  # bit for bit: same code path, same inputs
        # The per-configuration run folders are complete runs.
        folder = out / "runs" / r["config"]
        single_ts = (single / "timeseries.csv").read_bytes()
        assert (folder / "timeseries.csv").read_bytes() == single_ts


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_unreachable_scheduler(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    code = cli.main(
        ["sweep", "standing-wave", *GRID, "--scheduler", address, "--connect-timeout", "1"]
        + ["--out", str(tmp_path / "sweep"), "--quiet"]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hpm-rs: error:")
    # The client was given the flag's timeout (not its default of 10 s).
    assert address in err[0] and "did not answer within 1 s" in err[0]
    assert not (tmp_path / "sweep" / "sweep.csv").exists()


@pytest.mark.parametrize(
    ("params", "message"),
    [
        (["--param", "dxx=0.1"], "not a parameter"),
        (["--param", "dx=abc"], "not a number"),
        (["--param", "dx"], "expected KEY=V1,V2"),
        ([], "nothing to sweep"),
    ],
)
def test_bad_grids(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], params: list[str], message: str
) -> None:
    code = cli.main(["sweep", "standing-wave", *params, "--out", str(tmp_path / "s"), "--quiet"])
    assert code == 2
    assert message in capsys.readouterr().err


def test_unwritable_sweep_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = cli.main(["sweep", "standing-wave", *GRID, "--out", str(blocker / "s"), "--quiet"])
    assert code == 2
    assert "cannot write to the output folder" in capsys.readouterr().err


CUSTOM = """[scene]
dim = 2
spacing = 0.05
[solver]
preset = "accurate"
[run]
dt = 2e-3
[[fluid_block]]
lo = [0.0, 0.0]
hi = [0.2, 0.2]
[[wall_box]]
lo = [0.0, 0.0]
hi = [0.4, 0.4]
layers = 4
"""

BUILTIN = """[scene]
builtin = "standing-wave"
[parameters]
dx = 0.1
preset = "accurate"
[run]
dt = 4e-3
"""


@pytest.mark.parametrize(
    ("text", "spacing_key"), [(CUSTOM, "spacing"), (BUILTIN, "dx")], ids=["custom", "builtin"]
)
def test_a_scene_files_preset_follows_the_swept_spacing_and_step(
    tmp_path: Path, text: str, spacing_key: str
) -> None:
    # The accurate preset's core pressure is ρ(dx/2)²/(100 dt²): a configuration of a
    # sweep of a scene file that changes dx or dt gets the pressure of its own dx and dt,
    # as the file run with those values would, not the file's (before, it kept the file's).
    from hpm_rs import options, scenes

    path = tmp_path / "scene.toml"
    path.write_text(text)
    spec, base = sweep.resolve(str(path))
    dx0, dt0 = base[spacing_key], base["dt"]
    assert base["core_pressure"] == pytest.approx(1000.0 * (dx0 / 2) ** 2 / (100 * dt0**2))
    for over in ({spacing_key: dx0 / 2}, {"dt": dt0 / 2}, {spacing_key: dx0 / 2, "dt": dt0 / 2}):
        params = sweep.configuration_parameters(str(path), spec, base, dict(over))
        dx, dt = params[spacing_key], params["dt"]
        assert (dx, dt) == (over.get(spacing_key, dx0), over.get("dt", dt0))
        want = options.preset_options("accurate", dx, dt, 1000.0)
        assert {k: params[k] for k in options.PRESET_FIELDS} == pytest.approx(want)
        # The same as the file written with those values and read again.
        edited = re.sub(rf"(?m)^{spacing_key} = .*$", f"{spacing_key} = {dx!r}", text)
        edited = re.sub(r"(?m)^dt = .*$", f"dt = {dt!r}", edited)
        assert edited.count(repr(dx)) >= 1 and edited.count(repr(dt)) >= 1
        (tmp_path / "edited.toml").write_text(edited)
        again = scenes.load_scene(tmp_path / "edited.toml").params
        assert {k: params[k] for k in options.PRESET_FIELDS} == {
            k: again[k] for k in options.PRESET_FIELDS
        }
    # The paper's preset swept in: its support, no core.
    params = sweep.configuration_parameters(str(path), spec, base, {"preset": "paper"})
    assert (params["support"], params["core_pressure"]) == (2.5, 0.0)
