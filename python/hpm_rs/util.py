"""Small helpers every layer uses: one-line error messages, JSON-able values, atomic
writes and the ``hpm_rs`` logger. Imports nothing from the package."""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = ["atomic_write", "describe", "error", "jsonable", "log", "setup_logging"]

log = logging.getLogger("hpm_rs")


def describe(exc: BaseException) -> str:
    """``Type: message`` on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def error(message: str) -> None:
    """The one-line error message of the command line, on stderr."""
    print(f"hpm-rs: error: {' '.join(message.split())}", file=sys.stderr)


def jsonable(value: Any) -> Any:
    """Plain JSON types; NaN and infinities become ``None``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    return str(value)


def _file_mode() -> int:
    """The mode ``open`` gives a new file under the process's umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


def atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> None:
    """Writes ``path`` through a temporary file in the same folder, fsynced and renamed
    over it: a reader sees the old file or the new one, never half of one."""
    # A fresh name, created exclusively (O_EXCL): two writers of one path never share a
    # temporary file, and a link planted under a guessable name is never written through.
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(name)
    try:
        os.chmod(fd, _FILE_MODE)  # mkstemp's 0600 would make every output private
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def setup_logging(quiet: bool) -> None:
    """The ``hpm_rs`` logger on stderr (``hpm-rs: message``): INFO, or WARNING when
    ``quiet``. Other libraries' loggers (Dask's) are left alone."""
    if not any(getattr(h, "_hpm_rs", False) for h in log.handlers):
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("hpm-rs: %(message)s"))
        handler._hpm_rs = True  # type: ignore[attr-defined]
        log.addHandler(handler)
        log.propagate = False
    log.setLevel(logging.WARNING if quiet else logging.INFO)
