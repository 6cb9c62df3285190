"""Figures more than one scene draws: particle panels coloured by pressure."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["bounds", "marker_size", "particle_panels"]


def bounds(points: Sequence[np.ndarray]) -> tuple[float, float, float, float]:
    allp = np.concatenate([np.asarray(p)[:, :2] for p in points])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def marker_size(width_in: float, x_span: float, dx: float) -> float:
    pts_per_m = 0.8 * width_in * 72.0 / max(x_span, 1e-12)
    return max(0.05, (0.9 * dx * pts_per_m) ** 2)


def particle_panels(path: Path, snapshots: list[dict[str, Any]], params: dict[str, Any]) -> bool:
    """One panel per snapshot: wall particles grey, fluid particles coloured by pressure
    (the x–y plane; in 3D the particles nearest the mid-plane in z)."""
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    if not snapshots:
        return False
    dx = float(params.get("dx", params.get("spacing", 0.01)))
    selected = []
    for s in snapshots:
        pos, kinds, p = s["positions"], s["kinds"], s["pressure"]
        if pos.shape[1] == 3:
            z = pos[:, 2]
            mid = 0.5 * (np.min(z[kinds == 0]) + np.max(z[kinds == 0]))
            zc = z[np.argmin(np.abs(z - mid))]
            sel = np.abs(z - zc) < 0.5 * dx
            pos, kinds, p = pos[sel], kinds[sel], p[sel]
        selected.append((s, pos, kinds, p))
    fluid_p = np.concatenate([p[k == 0] for _, _, k, p in selected])
    finite = fluid_p[np.isfinite(fluid_p)]
    # The 99th percentile: a few particles at an impact would wash out the rest.
    vmax = float(np.percentile(finite, 99.0)) if finite.size else 1.0
    vmin = min(0.0, float(np.percentile(finite, 1.0))) if finite.size else 0.0
    norm = Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1.0)
    x0, x1, y0, y1 = bounds([pos for _, pos, _, _ in selected])
    n = len(selected)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    width_in = 5.0
    panel_h = width_in * (y1 - y0) / max(x1 - x0, 1e-12) + 0.5
    fig = Figure(figsize=(cols * width_in + 1.0, rows * panel_h + 0.3), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    size = marker_size(width_in, x1 - x0, dx)
    mappable = None
    for ax, (snap, pos, kinds, p) in zip(axes, selected):
        wall = kinds != 0
        ax.scatter(pos[wall, 0], pos[wall, 1], s=size, c="0.6", marker="s", linewidths=0)
        mappable = ax.scatter(
            pos[~wall, 0],
            pos[~wall, 1],
            s=size,
            c=p[~wall],
            cmap="viridis",
            norm=norm,
            linewidths=0,
        )
        ax.set_xlim(x0 - dx, x1 + dx)
        ax.set_ylim(y0 - dx, y1 + dx)
        ax.set_aspect("equal")
        ax.set_title(f"t = {float(snap['t']):.3f} s", fontsize="small", loc="left")
    for ax in axes[n:]:
        ax.set_visible(False)
    if mappable is not None:
        fig.colorbar(
            mappable, ax=list(axes[:n]), label="pressure λ [Pa] (1st–99th percentile)", shrink=0.6
        )
    fig.savefig(path, dpi=110)
    return True
