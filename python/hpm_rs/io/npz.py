"""Reading ``.npz`` files that may be hostile or broken: no pickles, every member's header
checked against the bytes it really has before anything is allocated, and every failure
(a truncated file, a bad zip, a header claiming terabytes) one ``ValueError`` naming the
file."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

__all__ = ["NpzError", "load_npz", "member_shapes"]


class NpzError(ValueError):
    """An ``.npz`` file that cannot be read safely; the message names it, ``reason`` says
    why without the name."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path
        self.reason = reason


def _header(fh: Any) -> tuple[tuple[int, ...], np.dtype[Any]]:
    version = npy_format.read_magic(fh)
    if version == (1, 0):
        shape, _, dtype = npy_format.read_array_header_1_0(fh)
    elif version in ((2, 0), (3, 0)):
        shape, _, dtype = npy_format.read_array_header_2_0(fh)
    else:  # pragma: no cover - numpy writes 1.0–3.0 only
        raise ValueError(f"unknown .npy version {version}")
    return tuple(int(s) for s in shape), dtype


def member_shapes(path: str | Path) -> dict[str, tuple[tuple[int, ...], np.dtype[Any]]]:
    """The shape and dtype of every array in ``path``, from the headers only, each checked
    against the member's stored size. Raises :class:`NpzError`."""
    p = Path(path)
    out: dict[str, tuple[tuple[int, ...], np.dtype[Any]]] = {}
    try:
        with zipfile.ZipFile(p) as z:
            for info in z.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                with z.open(info) as fh:
                    shape, dtype = _header(fh)
                    header_bytes = fh.tell()
                if dtype.hasobject:
                    raise NpzError(p, f"{info.filename} holds Python objects (refused)")
                claimed = math.prod(shape) * dtype.itemsize
                if claimed > info.file_size - header_bytes:
                    raise NpzError(
                        p,
                        f"{info.filename} claims {claimed:,} bytes of data but holds "
                        f"{max(0, info.file_size - header_bytes):,} (truncated or forged)",
                    )
                out[info.filename[:-4]] = (shape, dtype)
    except NpzError:
        raise
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zipfile.LargeZipFile) as exc:
        raise NpzError(p, f"unreadable ({type(exc).__name__}: {exc})") from None
    return out


def load_npz(path: str | Path, *, limit_bytes: int | None = None) -> dict[str, np.ndarray]:
    """Every array of ``path``, after :func:`member_shapes` has checked each header (and
    their total against ``limit_bytes`` when given). Raises :class:`NpzError`."""
    p = Path(path)
    shapes = member_shapes(p)
    total = sum(math.prod(s) * d.itemsize for s, d in shapes.values())
    if limit_bytes is not None and total > limit_bytes:
        raise NpzError(
            f"{p} holds {total:,} bytes of arrays, more than the {limit_bytes:,} allowed"
        )
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        raise NpzError(p, f"unreadable ({type(exc).__name__}: {exc})") from None
