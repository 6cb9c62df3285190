"""Faults and hostile input: a full disk, folders holding other runs, absurd sizes, hostile
checkpoints and any kind of failure end a run the same way — the last good state and the
summary on disk, one ``hpm-rs: error:`` line, exit 2 — and never with a traceback, a crash
or an attempt at the impossible."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hpm_rs import _core, cli, scenes
from hpm_rs.io.checkpoint import CHECKPOINT, load_checkpoint

TINY = ["--dx", "0.1", "--dt", "4e-3", "--t-end", "0.02", "--quiet"]


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hpm-rs: error:"), err
    return err[0]


# ---- size before work ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        # 596 GiB of particles in the old numpy traceback: refused from the parameters.
        (["run", "dam-break", "--dx", "1e-6"], "particles"),
        # A trillion steps: the schedule is lazy, the history is what would not fit.
        (["run", "standing-wave", "--t-end", "1e9"], "1,000,000,000,000 steps"),
        (["run", "standing-wave", *TINY, "--max-memory", "0.01"], "--max-memory"),
        (["run", "oscillating-plate", "--dx", "1e-7"], "particles"),
    ],
)
def test_absurd_sizes_are_refused_before_any_work(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    argv: list[str],
    words: str,
) -> None:
    # Refused from the estimate alone: no scene is built (the old attempts allocated for
    # minutes while building).
    built = []
    for spec in scenes.SCENES.values():
        monkeypatch.setattr(type(spec), "build_in", lambda self, *a, **k: built.append(self.name))
    assert cli.main([*argv, "--quiet", "--out", str(tmp_path / "x")]) == 2
    assert built == []
    line = _one_error_line(capsys)
    assert words in line and "memory" in line
    assert not (tmp_path / "x").exists()  # refused before the folder was made


def test_bad_thread_counts_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["run", "standing-wave", *TINY, "--threads", "-1", "--out", str(tmp_path)]) == 2
    assert "--threads" in _one_error_line(capsys)


def test_a_sparse_particle_set_is_refused_not_given_a_huge_grid() -> None:
    # Two particles 11.6 km apart once made the neighbour grid allocate 10 GB.
    q = np.array([[0.0, 0.0], [11_600.0, 11_600.0]])
    with pytest.raises(ValueError, match="too many cells"):
        _core.Simulation(q, np.zeros_like(q), np.ones(2), np.zeros(2, dtype=np.int64), dt=1e-3,
                         spacing=0.01)  # fmt: skip


# ---- folders are the user's --------------------------------------------------------------


def test_a_folder_holding_another_run_is_refused_unless_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert cli.main(["run", "standing-wave", *TINY, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    assert cli.main(["run", "dam-break", "--dx", "0.04", "--quiet", "--out", str(out)]) == 2
    assert "another run's outputs" in _one_error_line(capsys)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    # Its own resume goes on; --force replaces it.
    assert cli.main(["resume", str(out), "--t-end", "0.04", "--quiet"]) == 0
    assert cli.main(["run", "dam-break", "--dx", "0.04", "--t-end", "0.01", "--quiet",
                     "--out", str(out), "--force"]) == 0  # fmt: skip
    assert json.loads((out / "summary.json").read_text())["scene"] == "dam-break"


def test_nothing_is_written_or_deleted_through_a_symlink(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "frame_00000000.vtu").write_text("someone else's file")
    out = tmp_path / "run"
    out.mkdir()
    (out / "frames").symlink_to(target)
    argv = ["run", "dam-break", "--dx", "0.04", "--t-end", "0.01", "--quiet", "--out", str(out)]
    assert cli.main([*argv, "--force"]) == 2
    assert "symbolic link" in _one_error_line(capsys)
    assert (target / "frame_00000000.vtu").read_text() == "someone else's file"


def test_a_scene_files_output_folder_lies_beside_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = scenes.scene_toml("standing-wave")
    for given, ok in (('""', False), ('"/tmp/abs"', False), ('"../up"', False), ('"o/wave"', True)):
        path = tmp_path / "cfg" / "wave.toml"
        path.parent.mkdir(exist_ok=True)
        path.write_text(text.replace('dir = "out/standing-wave"', f"dir = {given}"))
        if ok:
            loaded = scenes.load_scene(path)
            assert Path(str(loaded.out)) == (tmp_path / "cfg" / "o" / "wave").resolve()
        else:
            with pytest.raises(scenes.SceneFileError, match=r"output\.dir"):
                scenes.load_scene(path)


# ---- a full disk -------------------------------------------------------------------------


def _limited(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def test_a_full_disk_stops_the_run_with_its_last_good_state(tmp_path: Path) -> None:
    # A file-size limit (ulimit -f) is a full disk for one file: the HDF5 file outgrows it
    # mid-run. Measured: stopped at step 180 of 200, checkpoint 93 kB. The old run loop
    # crashed inside h5py (exit 139) with no checkpoint at all.
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "hpm_rs", "run", "dam-break", "--dx", "0.02", "--t-end",
            "0.1", "--out", str(out), "--quiet"]  # fmt: skip
    done = subprocess.run(
        argv,
        check=False,
        preexec_fn=lambda: _limited(400_000),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and "disk is full" in err[0] and "kept checkpoint.npz" in err[0]
    summary = json.loads((out / "summary.json").read_text())
    assert "disk is full" in summary["error"] and 0 < summary["steps"] < 200
    ck = load_checkpoint(out / CHECKPOINT)
    assert ck["meta"]["step"] == summary["steps"]
    assert not list(out.glob(".*tmp*")) and not (out / "run.h5").exists()
    assert all(p.stat().st_size > 0 for p in out.rglob("*") if p.is_file())
    # … and it resumes from there once there is room.
    assert cli.main(["resume", str(out), "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["steps"] == 200


# ---- resume trusts nothing -----------------------------------------------------------------


def _finished(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    assert cli.main(["run", "standing-wave", *TINY, "--out", str(out)]) == 0
    return out


def _rewrite_meta(path: Path, **changes: object) -> None:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["parameters"].update(changes)
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)


def test_a_truncated_or_forged_checkpoint_is_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _finished(tmp_path)
    path = out / CHECKPOINT
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    capsys.readouterr()
    assert cli.main(["resume", str(out), "--quiet"]) == 2
    assert "cannot read the checkpoint" in _one_error_line(capsys)
    # A member whose header claims 8 TB: refused from the header, nothing allocated.
    header = np.lib.format.header_data_from_array_1_0(np.zeros(1))
    header["shape"] = (10**9, 1000)
    with zipfile.ZipFile(path, "w") as z, z.open("state.positions.npy", "w") as fh:
        np.lib.format.write_array_header_1_0(fh, header)
        fh.write(np.zeros(4).tobytes())
    assert cli.main(["resume", str(out), "--quiet"]) == 2
    assert "claims 8,000,000,000,000 bytes" in _one_error_line(capsys)


def test_resume_checks_the_stored_parameters(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _finished(tmp_path)
    path = out / CHECKPOINT
    clean = path.read_bytes()
    capsys.readouterr()
    for changes, words in (
        ({"dx": 1e-7}, "particles"),  # once a 116-TiB allocation attempt
        ({"kernel": "gaussian"}, "kernel"),
        ({"dim": 7}, "dim"),
        ({"dt": -1.0}, "dt"),
    ):
        path.write_bytes(clean)
        _rewrite_meta(path, **changes)
        assert cli.main(["resume", str(out), "--quiet"]) == 2, changes
        assert words in _one_error_line(capsys), changes
    path.write_bytes(clean)
    assert cli.main(["resume", str(out), "--t-end", "0.04", "--quiet"]) == 0


def test_a_scene_files_inputs_live_in_its_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Particle files are copied into the run folder; a checkpoint naming one outside it
    # is refused instead of opened.
    np.savez(tmp_path / "block.npz", positions=np.array([[x, y] for x in np.arange(0.005, 0.1, 0.01)
                                                        for y in np.arange(0.005, 0.1, 0.01)]))  # fmt: skip
    scene = tmp_path / "scene.toml"
    scene.write_text(
        '[scene]\ndim = 2\nspacing = 0.01\n[[particles]]\nfile = "block.npz"\n'
        "[[wall_box]]\nlo = [0.0, 0.0]\nhi = [0.3, 0.3]\n[run]\ndt = 1e-3\nt_end = 0.005\n"
    )
    out = tmp_path / "run"
    assert cli.main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    assert (out / "inputs" / "00-block.npz").is_file()
    (tmp_path / "block.npz").unlink()  # the folder alone resumes
    assert cli.main(["resume", str(out), "--t-end", "0.01", "--quiet"]) == 0
    ck = load_checkpoint(out / CHECKPOINT)
    clean = (out / CHECKPOINT).read_bytes()
    # The file named exists and holds the run's own particles, so a build that opened it
    # would resume (exit 0): only the refusal exits 2.
    (tmp_path / "elsewhere.npz").write_bytes((out / "inputs" / "00-block.npz").read_bytes())
    capsys.readouterr()
    for name in (str(tmp_path / "elsewhere.npz"), "../elsewhere.npz", "inputs/../../elsewhere.npz"):
        files = ck["meta"]["parameters"]["particle_files"]
        files[0]["file"] = name
        (out / CHECKPOINT).write_bytes(clean)
        _rewrite_meta(out / CHECKPOINT, particle_files=files)
        assert cli.main(["resume", str(out), "--t-end", "0.02", "--quiet"]) == 2, name
        assert "outside its run folder" in _one_error_line(capsys), name
    # The same file inside the run folder resumes.
    files[0]["file"] = "inputs/00-block.npz"
    (out / CHECKPOINT).write_bytes(clean)
    _rewrite_meta(out / CHECKPOINT, particle_files=files)
    assert cli.main(["resume", str(out), "--t-end", "0.02", "--quiet"]) == 0


# ---- one catch-all ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", [MemoryError, OverflowError, RuntimeError])
def test_any_failure_writes_the_last_good_state(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, kind: type
) -> None:
    spec = scenes.SCENES["standing-wave"]
    original = type(spec).sample
    calls = {"n": 0}

    def failing(self: object, sim: object, params: object, ctx: object) -> dict[str, float]:
        calls["n"] += 1
        if calls["n"] == 3:
            raise kind("injected")
        return original(self, sim, params, ctx)  # type: ignore[arg-type]

    monkeypatch.setattr(type(spec), "sample", failing)
    out = tmp_path / "run"
    argv = ["run", "standing-wave", *TINY, "--output-every-s", "4e-3", "--out", str(out)]
    assert cli.main(argv) == 2
    assert kind.__name__ in _one_error_line(capsys)
    summary = json.loads((out / "summary.json").read_text())
    assert kind.__name__ in summary["error"] and summary["steps"] == 2
    assert load_checkpoint(out / CHECKPOINT)["meta"]["step"] == 2
