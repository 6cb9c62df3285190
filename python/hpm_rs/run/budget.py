"""Size before work: what a run will need (particles, memory, disk), estimated from its
parameters before anything is built, and refused with one line naming the estimate when the
machine (or ``--max-memory``) cannot hold it.

The memory model is deliberately simple and errs high: per particle the state, the
workspace and the neighbour lists; the constraint matrix and its Cholesky factor, whose
entries grow as ``N log N`` in 2D and ``N^{4/3}`` in 3D (fitted to the factor sizes of the
standing wave: 200–410 entries per row in 2D for N = 1.2k–20k, 780–1400 in 3D for
N = 1.6k–6.4k); and the per-step diagnostics the run keeps. Measured against the resident
size of the standing wave at dx 0.01 (160 MB), it says 250 MB.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..io.space import free_bytes
from ..scenes import SceneSpec

__all__ = ["Budget", "BudgetRefused", "available_memory", "check", "estimate", "size"]

_GIB = 1024**3
BASE_BYTES = 200 * 1024**2
"""The interpreter, numpy, matplotlib and the extension, before any particle."""
DIAGNOSTIC_BYTES_PER_STEP = 40 * 8
"""The per-step diagnostics kept in memory and in the checkpoint (about 40 columns)."""


class BudgetRefused(ValueError):
    """A run that does not fit; the message names the estimate and the limit."""


@dataclass(frozen=True)
class Budget:
    """A run's estimated needs."""

    particles: int
    steps: int
    memory: int
    """Bytes of memory at the largest."""
    output: int
    """Bytes written into the run folder."""

    def describe(self) -> str:
        return (
            f"{self.particles:,} particles and {self.steps:,} steps: about "
            f"{size(self.memory)} of memory and {size(self.output)} of output"
        )


def size(n: float) -> str:
    """Bytes for a reader: ``1.2 GiB``, ``340 MiB``, ``12 KiB``."""
    for unit, scale in (("TiB", 1024**4), ("GiB", _GIB), ("MiB", 1024**2), ("KiB", 1024)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} bytes"


def available_memory() -> int:
    """Memory the run may take: ``MemAvailable`` (Linux), else the physical memory."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 2**62


def _factor_entries(n: int, dim: int) -> float:
    if n < 2:
        return float(n)
    return 32.0 * n * math.log2(n) if dim == 2 else 80.0 * n ** (4.0 / 3.0)


def estimate(spec: SceneSpec, params: dict[str, Any], start_step: int = 0) -> Budget | None:
    """The needs of the run of ``spec`` with ``params`` from ``start_step`` on, or ``None``
    when the scene cannot count its particles before building them."""
    n = spec.count_particles(params)
    if n is None:
        return None
    dim = int(params.get("dim", 2) or 2)
    dt = float(params["dt"])
    steps = max(0, math.ceil(float(params["t_end"]) / dt))
    support = float(params.get("support", 2.5) or 2.5) * (1.0 + float(params.get("skin", 0.3)))
    ball = math.pi * support**2 if dim == 2 else 4.0 / 3.0 * math.pi * support**3
    per_particle = 80 * 8 * dim + 48 * ball
    matrix = 12 * n * (4 * ball) + 12 * _factor_entries(n, dim)
    history = DIAGNOSTIC_BYTES_PER_STEP * steps
    memory = int(BASE_BYTES + n * per_particle + matrix + 2 * history)
    state = n * (2 * dim + 8) * 8
    frames_every = float(params.get("frames_every") or 0.0)
    n_frames = math.floor(float(params["t_end"]) / frames_every) + 1 if frames_every > 0 else 0
    formats = len(params.get("frame_formats") or ())
    samples = math.floor(float(params["t_end"]) / float(params["output_every_s"])) + 2
    output = int(
        state * 2
        + history  # the checkpoint (written beside its old copy)
        + n_frames * formats * n * (2 * dim + 5) * 8
        + samples * 40 * 24
    )
    return Budget(int(n), steps - start_step, memory, output)


def check(
    spec: SceneSpec,
    params: dict[str, Any],
    out: Path,
    *,
    max_memory: float | None = None,
    start_step: int = 0,
) -> Budget | None:
    """Raises :class:`BudgetRefused` when the run's estimate exceeds the memory the machine
    has (or ``max_memory`` GiB) or the free space of ``out``'s disk; returns the estimate."""
    budget = estimate(spec, params, start_step)
    if budget is None:
        return None
    limit = available_memory() if max_memory is None else int(max_memory * _GIB)
    what = "--max-memory" if max_memory is not None else "the memory available"
    if budget.memory > limit:
        raise BudgetRefused(
            f"the run needs {budget.describe()}, more than {what} ({size(limit)}); "
            "use a coarser spacing or a smaller domain"
        )
    free = free_bytes(out)
    if budget.output > free:
        raise BudgetRefused(
            f"the run needs {budget.describe()}, more than the {size(free)} free on "
            f"the disk of {out}; write fewer frames (--output-every) or free space"
        )
    return budget
