"""Room on the disk: free space, the process's file-size limit, and the check made before a
write that an outside library (h5py) does not survive failing."""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

try:
    import resource
except ImportError:  # pragma: no cover - not on Windows
    resource = None  # type: ignore[assignment]

__all__ = ["DISK_FULL", "ensure_room", "file_size_limit", "free_bytes", "is_disk_full"]

DISK_FULL = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
"""The errors of a write that did not fit: no space, a file-size limit, a quota."""

MARGIN = 1 << 18
"""Bytes kept free beyond a write's own size (metadata, the checkpoint's first bytes)."""


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is a write that did not fit (:data:`DISK_FULL`)."""
    return isinstance(exc, OSError) and exc.errno in DISK_FULL


def free_bytes(path: Path) -> int:
    """Free space where ``path`` is, in bytes."""
    return int(shutil.disk_usage(path).free)


def file_size_limit() -> int | None:
    """The process's file-size limit (``ulimit -f``) in bytes, or ``None`` when unlimited."""
    if resource is None:  # pragma: no cover
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else int(soft)


def ensure_room(path: Path, nbytes: int) -> None:
    """Raises ``OSError(ENOSPC)`` when the disk of ``path`` lacks ``nbytes`` (plus a margin),
    and ``OSError(EFBIG)`` when growing the file ``path`` by ``nbytes`` would pass the
    file-size limit — before the write, so that nothing is half written."""
    folder = path if path.is_dir() else path.parent
    need = 2 * nbytes + MARGIN
    free = free_bytes(folder)
    if free < need:
        raise OSError(
            errno.ENOSPC,
            f"{os.strerror(errno.ENOSPC)}: {free:,} bytes free, {nbytes:,} to write",
            str(path),
        )
    limit = file_size_limit()
    size = path.stat().st_size if path.is_file() else 0
    # The limit is per file: the file written (a new frame's, or the growing HDF5 file)
    # must stay below it with its metadata.
    if limit is not None and size + nbytes + nbytes // 8 + 65536 > limit:
        raise OSError(
            errno.EFBIG, f"{os.strerror(errno.EFBIG)}: {nbytes:,} bytes more for", str(path)
        )
