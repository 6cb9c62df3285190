"""Particle frames for the tools users already have, and :func:`load` to read them back.

A run with ``--output-every S`` (``frames_every`` in the parameters) writes a frame every
``S`` simulated seconds, each holding per particle its position, velocity, the raw
pressure λ (the multipliers, exact but speckled) and its smoothed field ``pressure_smoothed``, density and kind (0 fluid,
1 wall):

* **VTK** (``"vtk"``): ``frames/frame_<step>.vtu`` (VTK XML unstructured grids of vertex
  cells, through meshio) and ``frames.pvd``, the time series that ParaView opens directly
  (File → Open → ``frames.pvd``);
* **HDF5** (``"hdf5"``): the whole run in one file ``run.h5`` (h5py): every frame, the
  per-step diagnostics, the sampled time series, the parameters and the summary.

Nothing half-written looks complete: each ``.vtu`` is written under a temporary name and
renamed, ``frames.pvd`` is rewritten atomically after each frame (it lists only finished
frames), and the HDF5 file grows as ``.run.h5.part`` and becomes ``run.h5`` only when the
run ends (its attribute ``complete`` says whether the run reached its end time).

Layout of ``run.h5``::

    /            attrs: scene, version, dim, parameters (JSON), summary (JSON), complete
    /particles   kinds (N,), masses (N,)
    /frames      time (F,), step (F,), positions (F, N, dim), velocities (F, N, dim),
                 pressure (F, N), pressure_smoothed (F, N), density (F, N)
    /diagnostics one array per diagnostic, one entry per step
    /timeseries  one array per column of timeseries.csv
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..options import FRAME_FORMATS as FORMATS
from ..options import parse_formats
from . import hdf5, vtk
from .frame_data import RunData, frame_of
from .hdf5 import H5, H5_PART, load_h5
from .vtk import FRAMES_DIR, PVD, load_pvd

__all__ = ["FORMATS", "FrameWriter", "RunData", "load", "parse_formats"]


class FrameWriter:
    """Writes the frames of one run into its folder ``out`` (see the module docstring).

    ``start_step`` > 0 continues a resumed run: frames after that step (written by the
    interrupted run past its checkpoint) are dropped and the series goes on."""

    def __init__(
        self,
        out: Path,
        formats: Sequence[str],
        *,
        start_step: int = 0,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.out = Path(out)
        self.formats = parse_formats(formats)
        self.meta = dict(meta or {})
        self.entries: list[tuple[float, str]] = []
        self.frames_dir = self.out / FRAMES_DIR
        self.pvd = self.out / PVD
        self.h5_part = self.out / H5_PART
        self.h5 = self.out / H5
        if "vtk" in self.formats:
            self._start_vtk(start_step)
        if "hdf5" in self.formats:
            self._start_hdf5(start_step)

    # -- VTK --------------------------------------------------------------------------

    def _start_vtk(self, start_step: int) -> None:
        self.entries = vtk.start(self.out, start_step)

    def _vtk(self, frame: dict[str, Any]) -> None:
        self.entries = vtk.write_frame(self.out, self.entries, frame)

    # -- HDF5 -------------------------------------------------------------------------

    def _start_hdf5(self, start_step: int) -> None:
        hdf5.start(self.out, start_step)

    def _hdf5(self, frame: dict[str, Any]) -> None:
        hdf5.write_frame(self.h5_part, frame, self.meta)

    # -- both -------------------------------------------------------------------------

    def write(self, sim: Any) -> None:
        """Writes the current state of ``sim`` as a frame in every format."""
        if not self.formats:
            return
        frame = frame_of(sim)
        if "vtk" in self.formats:
            self._vtk(frame)
        if "hdf5" in self.formats:
            self._hdf5(frame)

    def abandon_hdf5(self) -> list[str]:
        """Stops the HDF5 output and deletes its unfinished file (to make room for the
        last good state on a full disk); returns what was dropped."""
        if "hdf5" not in self.formats:
            return []
        self.formats = [f for f in self.formats if f != "hdf5"]
        if self.h5_part.is_file() and not self.h5_part.is_symlink():
            self.h5_part.unlink()
            return [f"{H5} (unfinished; deleted to make room)"]
        return []

    def finish(
        self,
        *,
        history: dict[str, NDArray[np.float64]],
        rows: list[dict[str, float]],
        summary: dict[str, Any],
        complete: bool,
    ) -> list[str]:
        """Closes the run: adds the diagnostics, the time series and the summary to the
        HDF5 file and gives it its final name. Returns the names of the outputs."""
        written: list[str] = []
        if "vtk" in self.formats and self.pvd.is_file():
            written.append(PVD)
        if "hdf5" in self.formats and self.h5_part.is_file():
            hdf5.finish(
                self.out,
                history=history,
                rows=rows,
                summary=summary,
                meta=self.meta,
                complete=complete,
            )
            written.append(H5)
        return written


def load(path: str | os.PathLike[str]) -> RunData:
    """Reads a run back as numpy arrays.

    ``path`` is a run folder (its ``run.h5`` if there is one, else its ``frames.pvd``), an
    HDF5 file written by a run, or a ``.pvd`` time series. Raises ``ValueError`` if there is
    nothing to read or the file is not a run's output."""
    p = Path(path)
    if p.is_dir():
        if (p / H5).is_file():
            return load_h5(p / H5)
        if (p / PVD).is_file():
            return load_pvd(p / PVD)
        raise ValueError(f"{p} holds no frames ({H5} or {PVD}); run with --output-every > 0")
    if not p.is_file():
        raise ValueError(f"{p}: no such file or folder")
    if p.suffix == ".pvd":
        return load_pvd(p)
    return load_h5(p)
