"""``hpm_rs.util.atomic_write``, under every file the package writes: whole or not at all,
through a fresh temporary name, with the mode a plain ``open`` would give."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from hpm_rs.util import atomic_write


def test_the_file_is_replaced_whole_with_the_umask_mode_and_no_temporary_left(
    tmp_path: Path,
) -> None:
    path = tmp_path / "out.bin"
    path.write_bytes(b"old")
    atomic_write(path, lambda fh: fh.write(b"new"))
    assert path.read_bytes() == b"new"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary(tmp_path: Path) -> None:
    path = tmp_path / "out.bin"
    path.write_bytes(b"old")

    def fail(fh: object) -> None:
        fh.write(b"half")  # type: ignore[attr-defined]
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        atomic_write(path, fail)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_links_planted_under_the_old_guessable_names_are_not_written_through(
    tmp_path: Path,
) -> None:
    # Before, the temporary was ".NAME.tmp<pid>": a link there sent the data elsewhere.
    victim = tmp_path / "victim"
    victim.write_bytes(b"keep")
    path = tmp_path / "out.bin"
    for pid in {os.getpid(), os.getppid()}:
        (tmp_path / f".out.bin.tmp{pid}").symlink_to(victim)
    atomic_write(path, lambda fh: fh.write(b"new"))
    assert victim.read_bytes() == b"keep"
    assert path.read_bytes() == b"new" and not path.is_symlink()
