"""``timeseries.csv``: one row per sample, written as the run goes and read back on resume
and by ``hpm-rs plot``."""

from __future__ import annotations

import csv
import math
from pathlib import Path

__all__ = ["TIMESERIES", "csv_value", "read_rows"]

TIMESERIES = "timeseries.csv"


def csv_value(v: float) -> str:
    """A cell: whole numbers without a decimal point, others exactly (``repr``)."""
    if isinstance(v, bool):
        return str(int(v))
    fv = float(v)
    if math.isfinite(fv) and fv == int(fv) and abs(fv) < 2**53:
        return str(int(fv))
    return repr(fv)


def read_rows(path: Path, upto_step: int = 2**62) -> list[dict[str, float]]:
    """The rows of ``path`` up to step ``upto_step`` (empty cells are NaN)."""
    rows: list[dict[str, float]] = []
    if not path.is_file():
        return rows
    with path.open(newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            row = {k: float(v) if v not in ("", None) else math.nan for k, v in r.items()}
            if row.get("step", math.inf) <= upto_step:
                rows.append(row)
    return rows
