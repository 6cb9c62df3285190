"""Scene files: round trips with the built-in scenes, custom scenes, and bad input."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from hpm_rs import cli, load
from hpm_rs.io.checkpoint import CHECKPOINT, load_checkpoint
from hpm_rs.io.scenefile import key_lines


def _set(text: str, key: str, value: str) -> str:
    new, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value} ", text)
    assert n == 1, key
    return new


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("hpm-rs: error:")
    return err[0]


def test_standing_wave_from_its_scene_file_is_bit_identical(tmp_path: Path) -> None:
    scene = tmp_path / "standing-wave.toml"
    assert cli.main(["scene", "standing-wave", "-o", str(scene)]) == 0
    text = _set(scene.read_text(), "dx", "0.04")
    text = _set(text, "t_end", "0.05")
    scene.write_text(text)
    assert cli.main(["run", str(scene), "--out", str(tmp_path / "file"), "--quiet"]) == 0
    args = ["--dx", "0.04", "--t-end", "0.05", "--quiet", "--out", str(tmp_path / "builtin")]
    assert cli.main(["run", "standing-wave", *args]) == 0
    a = (tmp_path / "file" / "timeseries.csv").read_bytes()
    b = (tmp_path / "builtin" / "timeseries.csv").read_bytes()
    assert a == b
    assert len(a.splitlines()) == 12  # header + t = 0, 0.005, ..., 0.05


def test_scene_stdout_is_a_runnable_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["scene", "dam-break"]) == 0
    text = capsys.readouterr().out
    assert 'builtin = "dam-break"' in text
    assert re.search(r"(?m)^free_surface = \"unilateral\"", text)
    assert cli.main(["scene", "no-such-scene"]) == 2
    assert "unknown scene" in _one_error_line(capsys)


CUSTOM_DAM_BREAK = """\
[scene]
name = "my dam break"
dim = 2
spacing = 0.02

[solver]
free_surface = "unilateral"

[[fluid_block]]
lo = [0.0, 0.0]
hi = [0.2, 0.4]

[[wall_box]]
lo = [0.0, 0.0]
hi = [0.8, 0.6]
layers = 3

[run]
dt = 5e-4
t_end = 0.02

[output]
frames_every = 0.01
formats = ["hdf5"]
"""


def test_custom_scene_matches_the_built_in_dam_break(tmp_path: Path) -> None:
    scene = tmp_path / "custom.toml"
    scene.write_text(CUSTOM_DAM_BREAK)
    assert cli.main(["run", str(scene), "--out", str(tmp_path / "custom"), "--quiet"]) == 0
    flags = ["--dx", "0.02", "--t-end", "0.02", "--output-every", "0.01", "--format", "hdf5"]
    out = tmp_path / "builtin"
    assert cli.main(["run", "dam-break", *flags, "--quiet", "--out", str(out)]) == 0
    a, b = load(tmp_path / "custom"), load(out)
    assert a.n_frames == b.n_frames == 3
    np.testing.assert_array_equal(a.kinds, b.kinds)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.pressure, b.pressure)
    assert a.parameters["name"] == "my dam break"


def test_the_skin_of_a_scene_file_reaches_the_solver(tmp_path: Path) -> None:
    scene = tmp_path / "custom.toml"
    scene.write_text(
        CUSTOM_DAM_BREAK.replace(
            'free_surface = "unilateral"', 'free_surface = "unilateral"\nskin = 0.2'
        )
    )
    out = tmp_path / "custom"
    assert cli.main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["info"]["skin"] == 0.2


def test_particle_files_csv_and_npz(tmp_path: Path) -> None:
    dx = 0.05
    g = (np.arange(4) + 0.5) * dx
    fluid = np.array([(x, y) for x in g for y in g])
    with (tmp_path / "fluid.csv").open("w") as fh:
        fh.write("x,y\n")
        for x, y in fluid:
            fh.write(f"{float(x)!r},{float(y)!r}\n")
    wg = (np.arange(-3, 7) + 0.5) * dx
    walls = np.array([(x, y) for x in wg for y in (np.arange(-3, 0) + 0.5) * dx])
    np.savez(tmp_path / "walls.npz", positions=walls)
    scene = tmp_path / "files.toml"
    scene.write_text(
        "[scene]\ndim = 2\nspacing = 0.05\n"
        '[[particles]]\nfile = "fluid.csv"\n'
        '[[particles]]\nfile = "walls.npz"\nkind = "wall"\n'
        "[run]\ndt = 2e-3\nt_end = 0.01\n"
    )
    out = tmp_path / "out"
    assert cli.main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert rows[0].split(",")[:2] == ["t", "step"]
    assert len(rows) == 3  # header, t = 0 and t = 0.01 (the sampling interval)


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


BAD = [
    # (file text, the key named, the line)
    ('[scene]\nbuiltin = "standing-wave"\n[parameters]\ndx = [0.01,\n', "invalid TOML", 4),
    ('[scene]\nbuiltin = "standing-wave"\n[parameters]\nx = 1\nx = 2\n', "invalid TOML", 5),
    ('[scene]\nbuiltin = "standing-wave"\n\n[parameters]\ndxx = 0.01\n', "parameters.dxx", 5),
    ('[scene]\nbuiltin = "standing-wave"\n[parameters]\ndx = "0.01"\n', "parameters.dx", 4),
    ('[scene]\nbuiltin = "standing-wave"\n[parameters]\ndim = 2.0\n', "parameters.dim", 4),
    ('[scene]\nbuiltin = "standing-wave"\n[parameters]\nwalls = "wood"\n', "parameters.walls", 4),
    ('[scene]\nbuiltin = "standing-wave"\n[run]\ndt = true\n', "run.dt", 4),
    ('[scene]\nbuiltin = "standing-wave"\n[run]\ndt = -1e-3\n', "run.dt", 4),
    ('[scene]\nbuiltin = "standing-wave"\n\n[outptu]\ndir = "x"\n', "outptu", 4),
    ('[scene]\nbuiltin = "no-such"\n', "scene.builtin", 2),
    (
        (
            "[scene]\ndim = 2\nspacing = 0.05\n"
            "[[fluid_block]]\nlo = [0.0, 0.0]\nhi = [0.2, 0.2]\n"
            "[[fluid_block]]\nlo = [0.4, 0.0]\nhi = [0.6, 0.2]\nvelocty = [1.0, 0.0]\n"
        ),
        "fluid_block[1].velocty",
        10,
    ),
    (
        "[scene]\ndim = 2\nspacing = 0.05\n[[fluid_block]]\nlo = [0.0, 0.0, 0.0]\nhi = [1, 1]\n",
        "fluid_block[0].lo",
        5,
    ),
    (
        (
            "[scene]\ndim = 2\nspacing = 0.05\n[solver]\nkernel = 'gauss'\n"
            "[[fluid_block]]\nlo = [0.0, 0.0]\nhi = [0.2, 0.2]\n"
        ),
        "solver.kernel",
        5,
    ),
    (
        (
            "[scene]\ndim = 2\nspacing = 0.05\n[solver]\nskin = -0.1\n"
            "[[fluid_block]]\nlo = [0.0, 0.0]\nhi = [0.2, 0.2]\n"
        ),
        "solver.skin",
        5,
    ),
]


@pytest.mark.parametrize(("text", "key", "line"), BAD)
def test_bad_scene_files_exit_2_naming_key_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, key: str, line: int
) -> None:
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    msg = _one_error_line(capsys)
    assert f"{path}:{line}:" in msg, msg
    assert key in msg, msg
    assert not out.exists()  # rejected before anything is written


def test_unreadable_particle_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04 not really a zip file")
    for name in ("missing.npz", "broken.npz"):
        path = _write(
            tmp_path, f'[scene]\ndim = 2\nspacing = 0.05\n\n[[particles]]\nfile = "{name}"\n'
        )
        out = tmp_path / f"out-{name}"
        assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 2
        msg = _one_error_line(capsys)
        assert f"{path}:6:" in msg and name in msg, msg
        assert not out.exists()


ELASTIC = (
    "[scene]\ndim = 2\nspacing = 0.01\ngravity = [0.0, -9.81]\n"
    "[run]\ndt = 2e-5\nt_end = 0.004\nsample_every = 0.001\n"
    "[materials.rubber]\ndensity = 1100.0\nyoung = 1e6\npoisson = 0.45\n"
    '[[elastic_body]]\nmaterial = "rubber"\nlo = [0.0, 0.005]\nhi = [0.1, 0.055]\n'
    "velocity = [0.3, -1.0]\n"
    "[[planar_wall]]\naxis = 1\nposition = 0.0\nside = -1\n"
)


def test_elastic_bodies_in_a_scene_file(tmp_path: Path) -> None:
    from hpm_rs import solids

    path = _write(tmp_path, ELASTIC)
    out = tmp_path / "o"
    assert cli.main(["run", str(path), "--quiet", "--out", str(out)]) == 0
    with (out / "timeseries.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {"e_strain", "momentum_x", "angular_momentum_z"} <= set(rows[0])
    assert float(rows[-1]["t"]) == pytest.approx(0.004)
    # the same body through the Python API gives the same trajectory, bit for bit
    body = solids.rectangle([0.0, 0.005], [0.1, 0.055], 0.01).with_velocity([0.3, -1.0])
    sim = solids.simulation(
        body,
        solids.Material("neo_hookean", 1100.0, 1e6, 0.45),
        dt=2e-5,
        gravity=[0.0, -9.81],
        walls=[([0.0, 1.0], 0.0)],
    )
    sim.step(200)
    final = np.asarray(load_checkpoint(out / CHECKPOINT)["state"]["positions"])
    assert np.array_equal(final, np.asarray(sim.state()["positions"]))
    assert float(np.min(sim.positions[:, 1])) > 0.0  # the wall holds
    # momentum along the wall is kept (gravity and the wall act along y only)
    px = [float(r["momentum_x"]) for r in rows]
    assert max(px) - min(px) < 1e-12 * abs(px[0])


def test_elastic_scene_files_that_cannot_be_built(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    coupled = ELASTIC + "[[fluid_block]]\nlo = [0.2, 0.0]\nhi = [0.3, 0.1]\n"
    path = _write(tmp_path, coupled)
    assert cli.main(["run", str(path), "--quiet", "--out", str(tmp_path / "o")]) == 2
    msg = _one_error_line(capsys)
    assert f"{path}:" in msg and "coupled fluid-solid" in msg, msg
    two = ELASTIC + (
        "[materials.steel]\ndensity = 7800.0\nyoung = 2e11\npoisson = 0.3\n"
        '[[elastic_body]]\nmaterial = "steel"\nlo = [0.2, 0.0]\nhi = [0.3, 0.1]\n'
    )
    path = _write(tmp_path, two)
    assert cli.main(["run", str(path), "--quiet", "--out", str(tmp_path / "o2")]) == 2
    assert "one material per scene" in _one_error_line(capsys)


def test_unwritable_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    code = cli.main(
        [
            "run",
            "dam-break",
            "--dx",
            "0.05",
            "--t-end",
            "0.01",
            "--quiet",
            "--out",
            str(blocker / "run"),
        ]
    )
    assert code == 2
    assert "cannot write to the output folder" in _one_error_line(capsys)


def test_key_lines() -> None:
    text = '[a]\nx = 1\n"y" = 2\n[[b]]\nz = [1,\n  2]\nw = 3\n[[b]]\nz = 4\n[c.d]\ne.f = 1\n'
    lines = key_lines(text)
    assert lines[("a", "x")] == 2
    assert lines[("a", "y")] == 3
    assert lines[("b", 0, "z")] == 5
    assert lines[("b", 0, "w")] == 7
    assert lines[("b", 1, "z")] == 9
    assert lines[("c", "d", "e", "f")] == 11
