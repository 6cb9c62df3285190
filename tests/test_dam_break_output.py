"""The dam break (physics) and what a run writes for ParaView, HDF5, plots and animations."""

from __future__ import annotations

import csv
import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import hpm_rs
import meshio
import numpy as np
import pytest
from hpm_rs import cli

A, DX = 0.2, 0.02  # ten particles across the column
T_END = 0.25  # T = t √(2g/a) ≈ 2.48


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dam") / "run"
    args = ["--dx", str(DX), "--a", str(A), "--t-end", str(T_END), "--output-every", "0.025"]
    assert cli.main(["run", "dam-break", *args, "--quiet", "--out", str(out)]) == 0
    return out


def _rows(out: Path) -> list[dict[str, float]]:
    with (out / "timeseries.csv").open(newline="") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def test_front_moves_forward_and_leads_the_experiment(run_dir: Path) -> None:
    rows = _rows(run_dir)
    z = np.array([r["Z"] for r in rows])
    h = np.array([r["H"] for r in rows])
    assert z[0] == 1.0 and h[0] == 2.0  # the column's faces at T = 0
    assert np.all(np.diff(z) >= 0.0), "the surge front moved back"
    assert np.all(np.diff(h) <= 1e-12), "the column rose"
    assert rows[-1]["T"] == pytest.approx(T_END * np.sqrt(2 * 9.81 / A))
    assert z[-1] > 2.0  # the column has collapsed
    cmp = json.loads((run_dir / "summary.json").read_text())["front_vs_experiment"]
    for series in ("a=1.125in", "a=2.25in"):
        entry = cmp[series]
        assert entry["points"] >= 3
        # Inviscid and with no gate to lift, the computed front runs ahead of the
        # measured one (as in Koshizuka & Oka's MPS). Measured at dx = a/10 to T = 2.48
        # (the default, paper preset): mean 0.2285 and 0.2316 column widths ahead, RMS
        # 0.2359 and 0.2422. Two-sided, ±0.03 (13 %) about them. (A kernel derivative
        # off by a uniform factor moves neither: the multipliers absorb it,
        # docs/broken-builds.md.)
        assert 0.2 < entry["mean_dZ"] < 0.26
        assert 0.205 < entry["rms_dZ"] < 0.27


def test_no_particle_crosses_a_wall_and_pressure_is_unilateral(run_dir: Path) -> None:
    data = hpm_rs.load(run_dir)
    fluid = data.kinds == 0
    q = data.positions[:, fluid, :]
    # The first layer of wall particles lies half a spacing outside each tank face.
    assert q[..., 0].min() > -0.5 * DX
    assert q[..., 1].min() > -0.5 * DX
    assert q[..., 0].max() < 4 * A + 0.5 * DX
    # From the first step on (frame 0 holds the core's initial estimate of λ).
    assert np.all(data.pressure[1:, fluid] >= 0.0)
    walls = data.positions[:, ~fluid, :]
    np.testing.assert_array_equal(walls, np.broadcast_to(walls[0], walls.shape))


def test_hdf5_round_trip(run_dir: Path) -> None:
    data = hpm_rs.load(run_dir / "run.h5")
    assert data.complete is True and data.scene == "dam-break"
    assert data.n_frames == 11  # t = 0, 0.025, ..., 0.25
    np.testing.assert_allclose(data.time, np.arange(11) * 0.025, rtol=0, atol=1e-12)
    n = data.kinds.shape[0]
    assert data.positions.shape == (11, n, 2) and data.velocities.shape == (11, n, 2)
    assert data.pressure.shape == data.density.shape == (11, n)
    assert data.parameters["dx"] == DX and data.parameters["frames_every"] == 0.025
    # The frames are the state the time series was sampled from.
    rows = {round(r["t"], 9): r for r in _rows(run_dir)}
    fluid = data.kinds == 0
    for k, t in enumerate(data.time):
        front = data.positions[k, fluid, 0].max() + 0.5 * DX
        assert front == pytest.approx(rows[round(float(t), 9)]["front_x"], rel=0, abs=1e-15)
    assert data.timeseries["Z"].shape == (len(rows),)
    assert data.diagnostics["e_total"].shape[0] == 1 + round(T_END / 5e-4)
    # … and the last frame is the state the checkpoint holds.
    assert data.summary["steps"] == 500
    with np.load(run_dir / "checkpoint.npz") as ck:
        np.testing.assert_array_equal(ck["state.positions"], data.positions[-1, fluid])


def test_vtk_series_parses_back(run_dir: Path) -> None:
    root = ET.parse(run_dir / "frames.pvd").getroot()
    sets = list(root.iter("DataSet"))
    h5 = hpm_rs.load(run_dir / "run.h5")
    assert [float(s.get("timestep", "nan")) for s in sets] == list(h5.time)
    for k, s in enumerate(sets):
        mesh = meshio.read(run_dir / str(s.get("file")))
        assert {"velocity", "pressure", "density", "kind"} <= set(mesh.point_data)
        assert mesh.points.shape == (h5.kinds.shape[0], 3)
        np.testing.assert_array_equal(mesh.points[:, :2], h5.positions[k])
        np.testing.assert_array_equal(mesh.points[:, 2], 0.0)
        np.testing.assert_array_equal(mesh.point_data["velocity"][:, :2], h5.velocities[k])
        np.testing.assert_array_equal(mesh.point_data["pressure"], h5.pressure[k])
        np.testing.assert_array_equal(mesh.point_data["pressure_smoothed"], h5.pressure_smoothed[k])
        np.testing.assert_array_equal(mesh.point_data["kind"], h5.kinds)
    vtk = hpm_rs.load(run_dir / "frames.pvd")
    np.testing.assert_array_equal(vtk.positions, h5.positions)
    np.testing.assert_array_equal(vtk.pressure_smoothed, h5.pressure_smoothed)
    np.testing.assert_array_equal(vtk.density, h5.density)


def test_plot_redraws_the_comparison(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    names = ("front.png", "height.png", "snapshots.png")
    for name in names:
        assert (run_dir / name).stat().st_size > 0
        (run_dir / name).unlink()
    assert cli.main(["plot", str(run_dir)]) == 0
    for name in names:
        assert (run_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    assert cli.main(["plot", str(run_dir / "frames")]) == 2
    assert "not a run folder" in capsys.readouterr().err


def test_animate_gif(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from PIL import Image

    gif = tmp_path / "dam.gif"
    assert cli.main(["animate", str(run_dir), "-o", str(gif), "--fps", "5"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 11
    capsys.readouterr()
    mp4 = tmp_path / "dam.mp4"
    code = cli.main(["animate", str(run_dir), "-o", str(mp4)])
    if shutil.which("ffmpeg") is None:
        assert code == 2 and "ffmpeg" in capsys.readouterr().err
        assert not mp4.exists()
    else:
        assert code == 0 and mp4.stat().st_size > 0


def test_resumed_frames_continue_the_series(tmp_path: Path) -> None:
    flags = ["--dx", "0.05", "--output-every", "0.005", "--checkpoint-every", "20", "--quiet"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert cli.main(["run", "dam-break", *flags, "--t-end", "0.04", "--out", str(full)]) == 0
    assert cli.main(["run", "dam-break", *flags, "--t-end", "0.02", "--out", str(part)]) == 0
    assert cli.main(["resume", str(part), "--t-end", "0.04", "--quiet"]) == 0
    a, b = hpm_rs.load(full), hpm_rs.load(part)
    assert b.complete and b.n_frames == a.n_frames == 9
    np.testing.assert_array_equal(a.step, b.step)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert len(list((part / "frames").glob("*.vtu"))) == 9
    np.testing.assert_array_equal(hpm_rs.load(part / "frames.pvd").positions, a.positions)


def test_dam_break_3d(tmp_path: Path) -> None:
    out = tmp_path / "3d"
    flags = ["--dim", "3", "--dx", "0.05", "--t-end", "0.01", "--output-every", "0.005"]
    assert cli.main(["run", "dam-break", *flags, "--quiet", "--out", str(out)]) == 0
    data = hpm_rs.load(out)
    n_fluid = int(np.count_nonzero(data.kinds == 0))
    assert n_fluid == 4 * 8 * 4
    assert data.positions.shape[0] == 3 and data.positions.shape[2] == 3
    mesh = meshio.read(out / "frames" / "frame_00000020.vtu")
    np.testing.assert_array_equal(mesh.points, data.positions[-1])


def test_a_failed_run_is_not_marked_complete(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fail"
    # dt = 8 ms is too long for this impact: the core stops at step 22 with a clear error.
    flags = ["--dx", "0.05", "--dt", "0.008", "--t-end", "0.3", "--output-every", "0.008"]
    assert cli.main(["run", "dam-break", *flags, "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "SimulationError" in err[0]
    data = hpm_rs.load(out / "run.h5")
    assert data.complete is False
    steps = json.loads((out / "summary.json").read_text())["steps"]
    assert 0 < steps < round(0.3 / 0.008)
    assert data.step[-1] == steps  # the frames end at the last good state
    sets = list(ET.parse(out / "frames.pvd").getroot().iter("DataSet"))
    assert len(sets) == data.n_frames
    assert all((out / str(s.get("file"))).is_file() for s in sets)
    assert not list(out.glob(".*"))  # no temporary file left behind


def test_load_rejects_what_is_not_a_run(tmp_path: Path) -> None:

    with pytest.raises(ValueError, match="no such file"):
        hpm_rs.load(tmp_path / "nothing")
    with pytest.raises(ValueError, match="holds no frames"):
        hpm_rs.load(tmp_path)
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1.0
    with pytest.raises(ValueError, match="not an hpm-rs run file"):
        hpm_rs.load(tmp_path / "other.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(ValueError, match="cannot read"):
        hpm_rs.load(tmp_path / "text.h5")


def test_the_accurate_preset_gets_through_steps_whose_active_set_cycled() -> None:
    # dx 0.01, support 4 dx: from step 30 on the active-set sweeps of a step cycled
    # (constraints released, then violated and taken back) until the 100-sweep limit, and
    # the run failed. The core keeps releases to the first 25 sweeps: measured, step 30
    # now settles in 30 sweeps and step 32 in 29 (the others in 6-21), and the run reaches
    # t = 0.3 s (docs/results.md).
    from hpm_rs import scenes
    from hpm_rs.run.runner import scene_parameters

    spec = scenes.SCENES["dam-break"]
    sim = spec.build(scene_parameters(spec, {"preset": "accurate", "threads": 1}))
    assert sim.info()["support"] == 4.0 and sim.info()["free_surface"] == "unilateral"
    fluid = sim.kinds == 0
    sweeps = []
    for _ in range(40):
        sim.step(1)
        sweeps.append(sim.last_diagnostics()["active_set_sweeps"])
        # Unilateral: no particle denser than its rest density beyond the tolerance.
        excess = sim.density[fluid] / sim.rest_density[fluid] - 1.0
        assert excess.max() < 3e-8  # measured up to 9.99e-9 (the tolerance is 1e-8)
    assert max(sweeps) > 25, "no step needed the frozen releases: the test lost its case"
