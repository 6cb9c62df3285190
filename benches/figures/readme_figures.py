"""The README's comparison figures, drawn again from run folders and small runs.

* ``docs/figures/standing_wave_peer.png`` — the centre elevation of the paper's case at
  dx 0.01 from hpm_rs (``hpm-rs run standing-wave --out benches/results/standing-wave-dx0.01``)
  and from SPlisHSPlasH's DFSPH (``benches/peer``, its ``timeseries.csv`` in
  ``benches/results/peer-idle/splishsplash-dx0.01-dtmax0.001``) against the fully nonlinear
  potential-flow solution;
* ``docs/figures/solid_scenes.png`` — the four solid scenes, each run here at its defaults
  through ``hpm_rs.run_scene`` (about a minute on two cores): the plate's tip against the
  thin-plate period, the rings' velocities, the spinning square's angular momentum, the
  incompressible block's width.

    python benches/figures/readme_figures.py [--peer-only | --solids-only]
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import hpm_rs
import numpy as np
from hpm_rs.analysis import theory
from matplotlib.figure import Figure

ROOT = Path(__file__).resolve().parents[2]
FIGURES = ROOT / "docs" / "figures"
HPM = ROOT / "benches/results/standing-wave-dx0.01/timeseries.csv"
PEER = ROOT / "benches/results/peer-idle/splishsplash-dx0.01-dtmax0.001/timeseries.csv"


def _columns(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def peer_figure() -> Path:
    hpm, peer = _columns(HPM), _columns(PEER)
    t_ref, eta_ref = theory.nonlinear_reference(0.1, 1.0, 2.0)
    fig = Figure(figsize=(8, 3.6), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t_ref, eta_ref, "-", color="k", lw=1.2, label="fully nonlinear potential flow")
    for name, data, colour in (
        ("hpm_rs (RATTLE, paper's set-up)", hpm, "tab:red"),
        ("SPlisHSPlasH DFSPH", peer, "tab:blue"),
    ):
        t, eta = data["t"], data["eta_centre"]
        rms = theory.rms_error(t, eta, t_ref, eta_ref, 5.0) / 0.1
        ax.plot(t, eta, "-", color=colour, lw=1.0, label=f"{name}: RMS/A {rms:.3f} over 0–5 s")
    ax.set_xlim(0.0, 5.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("η at x = 0 [m]")
    ax.set_title("Standing wave, dx = 0.01 m, dt = 1e-3 s: hpm_rs and SPlisHSPlasH")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    path = FIGURES / "standing_wave_peer.png"
    fig.savefig(path, dpi=90)
    return path


def solids_figure() -> Path:
    fig = Figure(figsize=(10, 6), layout="constrained")
    axes = fig.subplots(2, 2)
    with tempfile.TemporaryDirectory() as tmp:
        runs = {
            name: (hpm_rs.run_scene(name, Path(tmp) / name), Path(tmp) / name)
            for name in hpm_rs.scenes.SCENES
            if name not in ("standing-wave", "dam-break")
        }
        series = {name: _columns(folder / "timeseries.csv") for name, (_, folder) in runs.items()}
    s, d = runs["oscillating-plate"][0], series["oscillating-plate"]
    ax = axes[0, 0]
    ax.plot(d["t"], d["tip_y"], color="tab:red")
    ax.set_title(
        f"oscillating-plate: tip, T = {s['period_measured']:.4f} s "
        f"(thin-plate theory {s['period_theory']:.4f} s)",
        fontsize="small",
    )
    ax.set_ylabel("tip y [m]")
    s, d = runs["colliding-rings"][0], series["colliding-rings"]
    ax = axes[0, 1]
    ax.plot(d["t"], d["vx_ring0"], label="ring 0")
    ax.plot(d["t"], d["vx_ring1"], label="ring 1")
    ax.set_title(f"colliding-rings: restitution {s['restitution']:.3f}", fontsize="small")
    ax.set_ylabel("centre-of-mass vx [m/s]")
    ax.legend(fontsize="small")
    s, d = runs["spinning-plate"][0], series["spinning-plate"]
    ax = axes[1, 0]
    lz = d["angular_momentum_z"]
    ax.plot(d["t"], (lz - lz[0]) / lz[0], color="tab:green")
    ax.set_title(
        f"spinning-plate: (L − L0)/L0, energy error {s['energy_error_max_rel']:.1e}",
        fontsize="small",
    )
    s, d = runs["incompressible-block"][0], series["incompressible-block"]
    ax = axes[1, 1]
    ax.plot(d["t"], d["width"], color="tab:purple")
    ax.set_title(
        f"incompressible-block: width; max |J − 1| residual {s['residual_max']:.1e}",
        fontsize="small",
    )
    ax.set_ylabel("width [m]")
    for ax in axes.flat:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    path = FIGURES / "solid_scenes.png"
    fig.savefig(path, dpi=80)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--peer-only", action="store_true")
    ap.add_argument("--solids-only", action="store_true")
    args = ap.parse_args()
    if not args.solids_only:
        print(peer_figure())
    if not args.peer_only:
        print(solids_figure())


if __name__ == "__main__":
    main()
