"""The standing wave's figures: the centre elevation against theory (the paper's Fig. 2),
the energy error (Fig. 5) and particle snapshots coloured by pressure (Fig. 3)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import theory
from .base import draw
from .base import series as _series

__all__ = ["plots"]


def plots(
    out: Path,
    args: argparse.Namespace,
    rows: list[dict[str, float]],
    snapshots: list[dict[str, Any]],
    summary: dict[str, Any],
) -> list[str]:
    """Writes ``eta_centre.png``, ``energy.png`` and ``snapshots.png``."""
    return draw(
        out,
        [
            ("eta_centre.png", lambda p: _plot_eta(p, args, rows)),
            ("energy.png", lambda p: _plot_energy(p, rows, summary)),
            ("snapshots.png", lambda p: _plot_snapshots(p, args, snapshots)),
        ],
    )


def _plot_eta(path: Path, args: argparse.Namespace, rows: list[dict[str, float]]) -> bool:
    from matplotlib.figure import Figure

    t = _series(rows, "t")
    if t.size == 0:
        return False
    eta = _series(rows, "eta_centre")
    amp, h, lam = args.amplitude, args.depth, args.wavelength
    tt = np.linspace(0.0, max(float(t[-1]), 1e-9), 2001)
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(tt, theory.linear_eta(0.0, tt, amp, h, lam), "--", lw=1, color="0.5", label="linear")
    ax.plot(
        tt,
        theory.second_order_eta(0.0, tt, amp, h, lam),
        ":",
        lw=1.5,
        color="tab:green",
        label="second order (Wu & Eatock Taylor)",
    )
    ref = theory.nonlinear_reference(amp, h, lam)
    if ref is not None:
        m = ref[0] <= t[-1] + 1e-12
        ax.plot(ref[0][m], ref[1][m], "-", lw=1, color="k", label="fully nonlinear potential flow")
    ax.plot(t, eta, "-", lw=1.5, color="tab:red", label="HPM")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("η at x = 0 [m]")
    ax.set_title(f"Standing wave, centre elevation (dx = {args.dx:g} m, dt = {args.dt:g} s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.savefig(path, dpi=120)
    return True


def _plot_energy(path: Path, rows: list[dict[str, float]], summary: dict[str, Any]) -> bool:
    from matplotlib.figure import Figure

    t = _series(rows, "t")
    e = _series(rows, "e_total")
    e_wave = summary.get("wave_energy")
    if t.size == 0 or not e_wave or not np.isfinite(e).any():
        return False
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, (e - e[0]) / e_wave, "-", lw=1.2, color="tab:blue")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("(E(t) − E(0)) / (ρ g A² λ / 4)")
    ax.set_title("Total energy error relative to the wave energy")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    return True


def _plot_snapshots(path: Path, args: argparse.Namespace, snapshots: list[dict[str, Any]]) -> bool:
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    if not snapshots:
        return False
    fluid_p = [s["pressure"][s["kinds"] == 0] for s in snapshots]
    finite = np.concatenate([p[np.isfinite(p)] for p in fluid_p])
    vmax = float(np.max(finite)) if finite.size else 1.0
    vmin = min(0.0, float(np.min(finite))) if finite.size else 0.0
    norm = Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1.0)
    n = len(snapshots)
    lam, h, dx = args.wavelength, args.depth, args.dx
    y_top = 2.0 * abs(args.amplitude) + 2.0 * dx
    y_bot = -h - (math.ceil(args.support) + 1) * dx
    width_in = 7.0
    panel_h = width_in * 0.8 * (y_top - y_bot) / lam + 0.4
    fig = Figure(figsize=(width_in + 1.2, panel_h * n + 0.3), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    pts_per_m = 0.8 * width_in * 72.0 / lam
    size = max(0.05, (0.9 * dx * pts_per_m) ** 2)
    mappable = None
    for ax, snap in zip(axes, snapshots):
        pos, kinds, p = snap["positions"], snap["kinds"], snap["pressure"]
        if pos.shape[1] == 3:  # one lattice row of the slab: the x–y section
            z = pos[:, 2]
            sel = np.abs(z - np.min(z[kinds == 0])) < 0.5 * dx
            pos, kinds, p = pos[sel], kinds[sel], p[sel]
        wall = kinds != 0
        if wall.any():
            ax.scatter(pos[wall, 0], pos[wall, 1], s=size, c="0.6", marker="s", linewidths=0)
        fl = ~wall
        mappable = ax.scatter(
            pos[fl, 0], pos[fl, 1], s=size, c=p[fl], cmap="viridis", norm=norm, linewidths=0
        )
        ax.set_xlim(-0.5 * lam, 0.5 * lam)
        ax.set_ylim(y_bot, y_top)
        ax.set_aspect("equal")
        ax.set_ylabel("y [m]")
        ax.set_title(f"t = {snap['t']:.3f} s", fontsize="small", loc="left")
    axes[-1].set_xlabel("x [m]")
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes), label="pressure [Pa]", shrink=0.6)
    fig.savefig(path, dpi=110)
    return True
