"""The run folder is the user's: a run writes only into a folder that holds no other run's
outputs (unless ``--force``, or it is that run's own resume), never through a symbolic
link, and only after checking that the disk can take what it will write."""

from __future__ import annotations

import os
from pathlib import Path

from ..io.checkpoint import CHECKPOINT

__all__ = ["RUN_OUTPUTS", "FolderRefused", "claim"]

RUN_OUTPUTS = (
    "summary.json",
    "timeseries.csv",
    CHECKPOINT,
    "run.h5",
    ".run.h5.part",
    "frames.pvd",
    "frames",
    "relaxed_start.npz",
    "stress.json",
)
"""What a run (or a stress battery) writes into its folder: a folder holding any of these
belongs to a run."""


class FolderRefused(ValueError):
    """The output folder cannot be used for this run; the message says why."""


def claim(out: Path, *, resume: bool = False, force: bool = False) -> Path | None:
    """Makes ``out`` this run's folder, or raises :class:`FolderRefused`: when it holds
    another run's outputs (unless ``force``, or ``resume``: the folder's own run), when any
    of those is a symbolic link (nothing is written or deleted through one), or when it
    cannot be written. Returns the topmost folder it made (``out`` or a parent of it that
    did not exist: removing it undoes the claim of a run refused at set-up), or ``None``
    when ``out`` existed."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FolderRefused(f"the output folder {out} is a file")
    linked = [n for n in RUN_OUTPUTS if (out / n).is_symlink()]
    if linked:
        raise FolderRefused(
            f"{out} holds symbolic links where a run writes ({', '.join(linked)}): nothing is "
            "written or deleted through a link; remove them or choose another --out"
        )
    present = [n for n in RUN_OUTPUTS if (out / n).exists()]
    if present and not (resume or force):
        raise FolderRefused(
            f"{out} holds another run's outputs ({', '.join(present)}); choose another --out, "
            "continue that run with `hpm-rs resume`, or give --force to replace them"
        )
    created = _topmost_missing(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise FolderRefused(f"cannot write to the output folder {out}: {exc}") from None
    return created


def _topmost_missing(out: Path) -> Path | None:
    """The outermost folder of ``out``'s path that does not exist yet (``None``: ``out``
    exists)."""
    if out.exists():
        return None
    top = out
    for parent in out.parents:
        if parent.exists() or parent.is_symlink():
            break
        top = parent
    return top
