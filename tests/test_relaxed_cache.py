"""The user cache of relaxed still-water sets (issue 32, relaxation paid once): a second run
with the same parameters takes the set from the cache instead of relaxing, bit for bit; a
file of other parameters, a forged or broken one is never taken; a cache that cannot be
written lets the run go on; ``HPM_RS_CACHE=off`` writes nothing."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hpm_rs.io import cache
from hpm_rs.scenes import relaxed_start as kept
from hpm_rs.scenes.standing_wave import standing_wave_simulation

KW: dict[str, Any] = {
    "spacing": 0.1,
    "dt": 4e-3,
    "threads": 1,
    "lattice": "relaxed",
    "relax_time": 0.2,
}
"""The tiny relaxed standing wave of tests/test_checkpoint.py: 50 relaxation steps."""


class _Counter:
    """A ``relax_progress`` that counts its calls (a relaxation reports every stretch)."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []

    def __call__(self, done: int, total: int) -> None:
        self.calls.append((done, total))


def _build(**kw: Any) -> tuple[Any, list[tuple[int, int]]]:
    progress = _Counter()
    sim = standing_wave_simulation(**{**KW, **kw}, relax_progress=progress)
    return sim, progress.calls


def _entries(folder: Path) -> list[Path]:
    return sorted((folder / kept.CACHE_KIND).glob("*.npz"))


def _no_relaxation(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("relaxed although the set was in the cache")

    monkeypatch.setattr(kept, "relax", refuse)


@pytest.fixture
def user_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv(cache.CACHE_ENV, str(folder))
    return folder


def test_the_cache_folder_follows_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv(cache.CACHE_ENV)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "hpm_rs"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "hpm_rs"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "hpm_rs"
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"
    for off in ("", "off", "OFF"):
        monkeypatch.setenv(cache.CACHE_ENV, off)
        assert cache.cache_dir() is None
        assert cache.entry(kept.CACHE_KIND, "{}") is None
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "mine"))
    name = cache.entry_name('{"a": 1}')
    assert len(name) == 64 + 4 and name.endswith(".npz")
    assert cache.entry(kept.CACHE_KIND, '{"a": 1}') == tmp_path / "mine" / "relaxed" / name


def test_a_second_build_takes_the_set_from_the_cache_bit_for_bit(
    user_cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first, calls = _build()
    assert calls, "the first build relaxes"
    [entry] = _entries(user_cache)
    with np.load(entry) as f:
        assert sorted(f.files) == ["key", "masses", "positions"]
        assert entry.name == cache.entry_name(str(f["key"]))
    assert not [p for p in entry.parent.iterdir() if p.suffix == ".tmp"]
    _no_relaxation(monkeypatch)
    run = tmp_path / "run" / "relaxed_start.npz"
    run.parent.mkdir()
    second, calls = _build(relaxed_start=run)
    assert calls == []
    assert np.array_equal(second.positions, first.positions)
    assert np.array_equal(second.masses, first.masses)
    assert second.n_fluid == first.n_fluid
    # The set is also kept in the run folder, so that a resume reads it from there.
    with np.load(run) as f, np.load(entry) as g:
        assert str(f["key"]) == str(g["key"])
        assert np.array_equal(f["positions"], g["positions"])
    # A run that is not the relaxation's (another amplitude) takes the same set.
    _build(amplitude=0.05)


@pytest.mark.parametrize("other", [{"spacing": 0.125}, {"support": 3.0}, {"relax_time": 0.1}])
def test_other_parameters_miss(user_cache: Path, other: dict[str, Any]) -> None:
    first, _ = _build()
    second, calls = _build(**other)
    assert calls, "other parameters relax again"
    assert len(_entries(user_cache)) == 2
    assert not np.array_equal(second.positions, first.positions)


def _forge(entry: Path, **changes: Any) -> None:
    with np.load(entry) as f:
        arrays = {k: f[k] for k in f.files}
    arrays.update(changes)
    np.savez(entry, **arrays)


def test_a_file_whose_key_or_arrays_are_not_right_is_not_used(user_cache: Path) -> None:
    first, _ = _build()
    [entry] = _entries(user_cache)
    with np.load(entry) as f:
        key, positions = str(f["key"]), np.array(f["positions"])
    moved = positions + 0.01
    forgeries: list[dict[str, Any]] = [
        {
            "key": np.array(key.replace('"relax_time": 0.2', '"relax_time": 0.3')),
            "positions": moved,
        },
        {"key": np.array(key + " "), "positions": moved},
        {"key": np.array([key]), "positions": moved},
        {"key": np.array(key.encode()), "positions": moved},
        {"positions": moved.astype(np.float32)},
        {"positions": np.where(np.arange(len(moved))[:, None] == 3, np.nan, moved)},
        {"positions": moved[:, :1]},
        {"positions": moved[:-1]},
        {"masses": -np.ones(len(moved))},
    ]
    for forged in forgeries:
        _forge(entry, **forged)
        again, calls = _build()
        assert calls, f"a forged file was used: {sorted(forged)}"
        assert np.array_equal(again.positions, first.positions)
        # ... and replaced by the true set
        with np.load(entry) as f:
            assert str(f["key"]) == key
            assert np.array_equal(f["positions"], positions)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "folder"])
def test_a_broken_file_is_a_miss_and_gets_replaced(user_cache: Path, damage: str) -> None:
    first, _ = _build()
    [entry] = _entries(user_cache)
    data = entry.read_bytes()
    if damage == "truncated":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        entry.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)
    elif damage == "empty":
        entry.write_bytes(b"")
    else:  # a folder where the file should be: cannot be replaced, the run goes on
        entry.unlink()
        entry.mkdir()
    again, calls = _build()
    assert calls
    assert np.array_equal(again.positions, first.positions)
    if damage != "folder":
        assert kept.read(entry, str(np.load(entry)["key"])) is not None
        third, calls = _build()
        assert calls == []
        assert np.array_equal(third.positions, first.positions)


def test_a_link_in_the_cache_is_replaced_never_written_through(
    user_cache: Path, tmp_path: Path
) -> None:
    first, _ = _build()
    [entry] = _entries(user_cache)
    outside = tmp_path / "outside.txt"
    outside.write_text("not the cache's")
    entry.unlink()
    entry.symlink_to(outside)
    again, calls = _build()
    assert calls
    assert np.array_equal(again.positions, first.positions)
    assert outside.read_text() == "not the cache's"
    assert entry.is_file() and not entry.is_symlink()


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@pytest.fixture
def logged() -> Any:
    handler = _Records()
    logger = logging.getLogger("hpm_rs")
    logger.addHandler(handler)
    yield handler.messages
    logger.removeHandler(handler)


def test_an_unwritable_cache_lets_the_run_go_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, logged: list[str]
) -> None:
    fresh, _ = _build()  # the cache off (tests/conftest.py)
    # A file where the cache folder should be: it cannot be made (the tests may run as
    # root, for whom a read-only folder is writable).
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    monkeypatch.setenv(cache.CACHE_ENV, str(blocker))
    run = tmp_path / "relaxed_start.npz"
    sim, calls = _build(relaxed_start=run)
    assert calls
    assert np.array_equal(sim.positions, fresh.positions)
    assert run.is_file()
    assert any("cannot write" in m for m in logged)


def test_a_full_disk_lets_the_run_go_on_and_leaves_no_temporary_file(
    user_cache: Path, monkeypatch: pytest.MonkeyPatch, logged: list[str]
) -> None:
    def full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(os, "fsync", full)
        sim, calls = _build()
    assert calls
    assert list((user_cache / kept.CACHE_KIND).iterdir()) == []
    assert any("No space left" in m for m in logged)
    assert sim.n_fluid > 0


def test_the_cache_off_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    home, xdg = tmp_path / "home", tmp_path / "xdg"
    home.mkdir()
    xdg.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_CACHE_HOME", str(xdg))
    for off in ("", "off"):
        monkeypatch.setenv(cache.CACHE_ENV, off)
        _, calls = _build()
        assert calls
        _, calls = _build()
        assert calls, "the cache off: every build relaxes"
    assert list(home.iterdir()) == [] and list(xdg.iterdir()) == []


def test_a_set_shipped_with_the_package_is_taken_with_the_same_checks(
    user_cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first, _ = _build()
    [entry] = _entries(user_cache)
    shipped = tmp_path / "package_data"
    shipped.mkdir()
    (shipped / entry.name).write_bytes(entry.read_bytes())
    entry.unlink()
    monkeypatch.setattr(kept, "_packaged", lambda: shipped)
    with monkeypatch.context() as m:
        _no_relaxation(m)
        run = tmp_path / "relaxed_start.npz"
        sim, calls = _build(relaxed_start=run)
    assert calls == []
    assert np.array_equal(sim.positions, first.positions)
    assert run.is_file()
    # A shipped file of other parameters under this name is not taken.
    _forge(shipped / entry.name, key=np.array("{}"))
    entry.unlink(missing_ok=True)
    _, calls = _build()
    assert calls


def test_sets_placed_in_the_package_data_go_into_the_wheel_and_the_sdist() -> None:
    # maturin takes the package's files unless .gitignore'd; pyproject.toml's include
    # keeps data/relaxed/*.npz in for both formats whatever .gitignore says.
    import fnmatch
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    root = Path(__file__).resolve().parent.parent
    with (root / "pyproject.toml").open("rb") as fh:
        include = tomllib.load(fh)["tool"]["maturin"]["include"]
    name = "python/hpm_rs/data/relaxed/" + cache.entry_name("{}")
    formats = {
        fmt
        for item in include
        if fnmatch.fnmatchcase(name, item["path"])
        for fmt in item.get("format", ["sdist", "wheel"])
    }
    assert {"sdist", "wheel"} <= formats
