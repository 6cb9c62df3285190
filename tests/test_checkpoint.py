"""Checkpoints and resume: nothing is lost under faults, and a resumed run is bitwise
identical to an uninterrupted one (issue 5)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hpm_rs import cli
from hpm_rs.io.checkpoint import CHECKPOINT, load_checkpoint
from hpm_rs.scenes import standing_wave_simulation

# The paper's preset (from the square lattice): these tests are about checkpoints.
TINY = ["--dx", "0.04", "--dt", "2e-3", "--quiet", "--output-every-s", "0.01", "--preset", "paper"]


def _sim(dt: float = 2e-3, threads: int = 1) -> object:
    return standing_wave_simulation(spacing=0.1, dt=dt, threads=threads)


def test_state_round_trip_continues_bit_for_bit() -> None:
    # The same calls (12 steps, then 18): the state between them is all a run needs. (With
    # the deferred projection, where a call ends is where the momenta are projected, so
    # other splits agree to round-off, not bit for bit.)
    a = _sim(threads=2)
    a.step(12)
    a.step(18)
    b = _sim(threads=1)
    b.step(12)
    state = b.state()
    c = _sim(threads=2)
    c.load_state(state)
    assert c.step_count == 12 and c.time == b.time
    c.step(18)
    assert np.array_equal(c.positions, a.positions)
    assert np.array_equal(c.velocities, a.velocities)
    assert np.array_equal(c.pressure, a.pressure)


def test_state_of_another_scene_is_refused_and_leaves_the_simulation_alone() -> None:
    a = _sim()
    a.step(2)
    state = a.state()
    b = _sim(dt=1e-3)
    before = b.positions.copy()
    with pytest.raises(ValueError, match="fingerprint"):
        b.load_state(state)
    assert np.array_equal(b.positions, before) and b.step_count == 0
    broken = dict(state)
    del broken["momenta"]
    with pytest.raises(ValueError, match="lacks 'momenta'"):
        _sim().load_state(broken)
    broken = dict(state)
    broken["positions"] = np.asarray(state["positions"])[:-1]
    with pytest.raises(ValueError, match="inconsistent"):
        _sim().load_state(broken)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _state(folder: Path) -> dict[str, np.ndarray]:
    return load_checkpoint(folder / CHECKPOINT)["state"]


def test_resume_is_bitwise_identical_to_an_uninterrupted_run(tmp_path: Path) -> None:
    straight, split = tmp_path / "straight", tmp_path / "split"
    base = ["run", "standing-wave", *TINY]
    assert cli.main([*base, "--t-end", "0.08", "--out", str(straight)]) == 0
    assert cli.main([*base, "--t-end", "0.04", "--threads", "1", "--out", str(split)]) == 0
    assert _state(split)["step"] == 20
    assert cli.main(["resume", str(split), "--t-end", "0.08", "--quiet", "--threads", "2"]) == 0
    assert _rows(split / "timeseries.csv") == _rows(straight / "timeseries.csv")
    a, b = _state(straight), _state(split)
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    s1 = json.loads((straight / "summary.json").read_text())
    s2 = json.loads((split / "summary.json").read_text())
    assert s2["resumed_from_step"] == 20 and s2["steps"] == s1["steps"] == 40
    # the per-step history survives the resume: the same energy statistics
    assert s2["energy_error_max"] == s1["energy_error_max"]


def test_a_relaxed_run_resumes_from_its_kept_relaxed_set_bit_for_bit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    straight, split = tmp_path / "straight", tmp_path / "split"
    base = ["run", "standing-wave", "--dx", "0.1", "--dt", "4e-3", "--quiet"]
    base += ["--output-every-s", "0.02", "--lattice", "relaxed", "--relax-time", "0.2"]
    assert cli.main([*base, "--t-end", "0.16", "--out", str(straight)]) == 0
    assert cli.main([*base, "--t-end", "0.08", "--out", str(split)]) == 0
    kept = split / "relaxed_start.npz"
    assert kept.is_file()
    assert cli.main(["resume", str(split), "--t-end", "0.16", "--quiet"]) == 0
    assert _rows(split / "timeseries.csv") == _rows(straight / "timeseries.csv")
    a, b = _state(straight), _state(split)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    # The resume read the kept set rather than relaxing again: a kept set that differs
    # makes another simulation, which the checkpoint refuses by its fingerprint.
    with np.load(kept) as f:
        key, positions, masses = str(f["key"]), np.array(f["positions"]), np.array(f["masses"])
    positions[:, 1] *= 1.0 + 1e-9
    np.savez(kept, key=np.array(key), positions=positions, masses=masses)
    capsys.readouterr()
    assert cli.main(["resume", str(split), "--t-end", "0.2", "--quiet"]) == 2
    assert "fingerprint" in capsys.readouterr().err


def test_a_kept_relaxed_set_of_other_parameters_is_relaxed_afresh(tmp_path: Path) -> None:
    kept = tmp_path / "relaxed.npz"
    kw = {"spacing": 0.1, "dt": 4e-3, "threads": 1, "lattice": "relaxed", "relax_time": 0.2}
    fresh = standing_wave_simulation(**kw)
    np.savez(kept, key=np.array("other"), positions=np.zeros((3, 2)), masses=np.ones(3))
    made = standing_wave_simulation(**kw, relaxed_start=kept)
    assert np.array_equal(made.positions, fresh.positions)
    read = standing_wave_simulation(**kw, relaxed_start=kept)
    assert np.array_equal(read.positions, fresh.positions)
    assert np.array_equal(read.masses, fresh.masses)
    with np.load(kept) as f:
        assert str(f["key"]) != "other"
    # another relaxation time is another set
    other = standing_wave_simulation(**{**kw, "relax_time": 0.1}, relaxed_start=kept)
    assert not np.array_equal(other.positions, fresh.positions)


def test_a_relaxed_set_is_taken_from_another_run_with_other_solver_costs_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    kw = {"spacing": 0.1, "dt": 4e-3, "threads": 1, "lattice": "relaxed", "relax_time": 0.2}
    theirs = tmp_path / "theirs.npz"
    made = standing_wave_simulation(**kw, relaxed_start=theirs)
    ours = tmp_path / "ours.npz"
    # Another factor precision and refactorisation: the set is taken, not relaxed again
    # (a relaxation under these options rounds differently).
    costs = {"solve_precision": "single", "refactor_newton": 3}
    relaxed = standing_wave_simulation(**kw, **costs)
    taken = standing_wave_simulation(**kw, **costs, relaxed_from=theirs, relaxed_start=ours)
    assert np.array_equal(taken.positions, made.positions)
    assert np.array_equal(taken.masses, made.masses)
    assert not np.array_equal(relaxed.positions, made.positions)
    # It is kept under this simulation's own parameters, so a resume finds it there.
    again = standing_wave_simulation(**kw, **costs, relaxed_start=ours)
    assert np.array_equal(again.positions, made.positions)
    # Other physics is refused, naming what differs.
    with pytest.raises(ValueError, match=r"relax_time \(0\.2 there, 0\.1 here\)"):
        standing_wave_simulation(**{**kw, "relax_time": 0.1}, relaxed_from=theirs)
    with pytest.raises(ValueError, match="support"):
        standing_wave_simulation(**kw, support=3.0, relaxed_from=theirs)
    with pytest.raises(ValueError, match="lattice='relaxed'"):
        standing_wave_simulation(spacing=0.1, relaxed_from=theirs)
    with pytest.raises(ValueError, match="cannot read"):
        standing_wave_simulation(**kw, relaxed_from=tmp_path / "missing.npz")
    # A file of the right key but unsound arrays (a NaN position, integer masses) is
    # refused, not run from.
    with np.load(theirs) as f:
        arrays = {k: f[k] for k in f.files}
    for bad in (
        {
            "positions": np.where(
                arrays["positions"] == arrays["positions"][0, 0], np.nan, arrays["positions"]
            )
        },
        {"masses": arrays["masses"].astype(np.int64)},
    ):
        forged = tmp_path / "forged.npz"
        np.savez(forged, **{**arrays, **bad})
        with pytest.raises(ValueError, match="no sound set"):
            standing_wave_simulation(**kw, relaxed_from=forged)
    # On the command line: a one-line message and exit status 2.
    base = ["run", "standing-wave", "--dx", "0.1", "--dt", "4e-3", "--t-end", "0.008"]
    # The builders' set-up (the paper's support, no core, the core's Newton tolerance).
    base += ["--preset", "paper", "--tolerance", "1e-10"]
    base += ["--lattice", "relaxed", "--relax-time", "0.4", "--quiet"]
    code = cli.main([*base, "--relaxed-from", str(theirs), "--out", str(tmp_path / "run")])
    assert code == 2
    assert "relax_time (0.2 there, 0.4 here)" in capsys.readouterr().err
    base[base.index("0.4")] = "0.2"
    run = tmp_path / "run2"
    args = [*base, "--solve-precision", "single", "--relaxed-from", str(theirs)]
    assert cli.main([*args, "--out", str(run)]) == 0
    with np.load(run / "relaxed_start.npz") as f, np.load(theirs) as g:
        assert np.array_equal(f["positions"], g["positions"])
        assert str(f["key"]) != str(g["key"])


class _Stop(Exception):
    pass


def test_a_stopped_relaxation_goes_on_from_its_kept_state_bit_for_bit(tmp_path: Path) -> None:
    kept = tmp_path / "relaxed.npz"
    # 250 steps: two stretches of RELAX_SAVE_EVERY = 100 and one of 50
    kw = {"spacing": 0.1, "dt": 4e-3, "lattice": "relaxed", "relax_time": 1.0}
    kw |= {"support": 4.0, "core_radius": 0.5, "core_pressure": 10.0}
    straight = standing_wave_simulation(**kw, threads=1)
    reports: list[tuple[int, int]] = []

    def stop_after_two(done: int, total: int) -> None:
        reports.append((done, total))
        if len(reports) == 2:
            raise _Stop

    with pytest.raises(_Stop):
        standing_wave_simulation(**kw, threads=2, relaxed_start=kept, relax_progress=stop_after_two)
    with np.load(kept) as f:
        assert int(f["done"]) == 200 and int(f["total"]) == 250
        assert "positions" not in f.files
    in_progress = kept.read_bytes()
    went_on = standing_wave_simulation(
        **kw, threads=1, relaxed_start=kept, relax_progress=lambda d, t: reports.append((d, t))
    )
    # It went on from step 200, not from the start.
    assert reports == [(100, 250), (200, 250), (250, 250)]
    assert np.array_equal(went_on.positions, straight.positions)
    assert np.array_equal(went_on.masses, straight.masses)
    with np.load(kept) as f:
        assert sorted(f.files) == ["key", "masses", "positions"]
    # A relaxation in progress for other parameters is not taken up: it starts afresh.
    kept.write_bytes(in_progress)
    del reports[:]
    standing_wave_simulation(
        **{**kw, "relax_time": 0.8},
        relaxed_start=kept,
        relax_progress=lambda d, t: reports.append((d, t)),
    )
    assert reports == [(100, 200), (200, 200)]


def test_periodic_checkpoints_and_a_failed_step_keep_the_last_good_state(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    # dt far beyond the stability limit of this resolution: Newton fails within a few steps
    code = cli.main(
        [
            "run",
            "standing-wave",
            "--dx",
            "0.04",
            "--dt",
            "0.2",
            "--preset",
            "paper",  # from the lattice: the failure is the run's, not the relaxation's
            "--t-end",
            "2",
            "--quiet",
            "--checkpoint-every",
            "1",
            "--out",
            str(out),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("hpm-rs: error:") and "step" in err[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert "ConvergenceError" in summary["error"] or "SimulationError" in summary["error"]
    state = _state(out)
    assert int(state["step"]) == summary["steps"] < 10
    assert np.isfinite(state["positions"]).all()
    assert not list(out.glob(".*tmp*")), "a temporary file was left behind"


def test_resume_refuses_a_folder_without_a_checkpoint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["resume", str(tmp_path)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    (tmp_path / CHECKPOINT).write_bytes(b"not a checkpoint")
    assert cli.main(["resume", str(tmp_path)]) == 2
    assert "cannot read the checkpoint" in capsys.readouterr().err


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigterm_writes_a_final_checkpoint_that_resumes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "hpm_rs",
        "run",
        "standing-wave",
        *TINY,
        "--t-end",
        "20",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "timeseries.csv").is_file() or len(_rows(out / "timeseries.csv")) < 3:
        assert proc.poll() is None and time.monotonic() < deadline, "the run did not start"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    assert "stopped" in err and "checkpoint" in err
    step = int(_state(out)["step"])
    assert step > 0
    rows = _rows(out / "timeseries.csv")
    assert int(rows[-1]["step"]) <= step
    t_next = (step + 5) * 2e-3
    env = dict(os.environ)
    res = subprocess.run(
        [sys.executable, "-m", "hpm_rs", "resume", str(out), "--t-end", f"{t_next!r}", "--quiet"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    assert int(_state(out)["step"]) == step + 5
