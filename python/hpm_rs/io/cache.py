"""The user's cache: results that depend only on their parameters, kept between runs.

Its folder is ``$HPM_RS_CACHE`` if set, else ``$XDG_CACHE_HOME/hpm_rs``, else
``~/.cache/hpm_rs``; ``HPM_RS_CACHE=""`` or ``HPM_RS_CACHE=off`` turns the cache off. An
entry is ``<kind>/<sha256 of its key>.npz`` (the relaxed still-water sets of the standing
wave are ``relaxed/…``, :mod:`hpm_rs.scenes.relaxed_start`); the file holds its key, which
the reader compares with the one it wants, so a file of other parameters is never taken.

Entries are written atomically (a new temporary file in the same folder, renamed over the
entry: a link there is replaced, never written through), and a cache that cannot be written
(a read-only folder, a full disk) is skipped with a warning: the run goes on without it.
Deleting the folder clears the cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..util import describe, log

__all__ = ["CACHE_ENV", "cache_dir", "entry", "entry_name", "write_entry"]

CACHE_ENV = "HPM_RS_CACHE"
"""Environment variable naming the cache folder (``""`` or ``off``: no cache)."""

_OFF = ("", "off")


def cache_dir() -> Path | None:
    """The cache folder (not necessarily there yet), or None when the cache is off (or no
    home folder is known)."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen is not None:
        return None if chosen.strip().lower() in _OFF else Path(chosen).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if os.path.isabs(xdg):  # the XDG spec: a relative path is to be ignored
        return Path(xdg) / "hpm_rs"
    try:
        return Path.home() / ".cache" / "hpm_rs"
    except RuntimeError:  # no HOME and no password entry
        return None


def entry_name(key: str) -> str:
    """The file name of the entry of ``key``: its SHA-256 in hex, ``.npz``."""
    return hashlib.sha256(key.encode("utf-8")).hexdigest() + ".npz"


def entry(kind: str, key: str) -> Path | None:
    """The path of the entry of ``key`` among the ``kind`` entries, or None when the cache
    is off."""
    folder = cache_dir()
    return None if folder is None else folder / kind / entry_name(key)


def write_entry(path: Path, **arrays: Any) -> bool:
    """``np.savez(path, **arrays)`` atomically: into a new temporary file of ``path``'s
    folder (created exclusively, so never an existing file or link), fsynced, renamed over
    ``path``. An ``OSError`` (the folder cannot be made or written, the disk is full) is
    logged as a warning and skipped; returns whether the entry was written."""
    tmp: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        tmp = Path(name)
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as err:
        log.warning("cache: cannot write %s (%s); going on without it", path, describe(err))
        return False
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()
    return True
