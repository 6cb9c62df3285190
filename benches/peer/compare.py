#!/usr/bin/env python3
"""Markdown table of hpm_rs against SPlisHSPlasH: run time against error on the standing wave.

python3 benches/peer/compare.py [RUN_DIR ...]

Without arguments it reads every `summary.json` under `benches/results/peer-idle/`. Each
argument is a run folder (hpm_rs's `hpm-rs run --out DIR`, or the peer script's `--out DIR`).
The two codes write different summaries; this reads both:

* hpm_rs: `wall_time_s` (stepping) plus `setup_time_s` (scene set-up and, with
  `--lattice relaxed`, the still-water relaxation), RMS against the nonlinear reference,
  `energy_error_max` (max over t of abs(E(t) - E(0)) / E_wave).
* SPlisHSPlasH: `wall_time_s` (`runSimulation()`, the Python probe included) and
  `setup_time_s`, `rms_error_over_amplitude`, `energy_error_over_wave_energy.max_abs`.

Both score the centre elevation against the same fully nonlinear reference over 0-3.4 s and
0-5 s, with hpm_rs's colour-field estimator (see benches/peer/README.md).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def row(folder: Path) -> tuple:
    d = json.loads((folder / "summary.json").read_text())
    if d.get("code") is not None:  # the peer script's summary
        rms = d["rms_error_over_amplitude"]
        s = d["settings"]
        return (
            folder.name,
            "SPlisHSPlasH DFSPH",
            d["dx"],
            d["particles"],
            d["setup_time_s"],
            d["wall_time_s"],
            rms.get("0-3.4s"),
            rms.get("0-5s"),
            d["energy_error_over_wave_energy"]["max_abs"],
            f"dt ≤ {s['cflMaxTimeStepSize']:.3g} s (CFL), cubic spline, maxError 0.01 %",
        )
    p = d["parameters"]
    rms = d["rms_error_over_amplitude"]
    desc = f"dt {p['dt']:g} s, {p['kernel']} support {p['support']:g}"
    if p.get("preset"):
        desc += f", preset {p['preset']}"
    if p.get("lattice") == "relaxed":
        desc += f", relaxed {p.get('relax_time')} s"
    return (
        folder.name,
        "hpm_rs RATTLE",
        p["dx"],
        d["fluid_particles"],
        d.get("setup_time_s", 0.0),
        d["wall_time_s"],
        rms["0-3.4s"]["nonlinear"],
        rms["0-5s"]["nonlinear"],
        d["energy_error_max"],
        desc,
    )


def main() -> None:
    if len(sys.argv) > 1:
        folders = [Path(a) for a in sys.argv[1:]]
    else:
        root = Path(__file__).resolve().parents[1] / "results" / "peer-idle"
        folders = sorted(f.parent for f in root.glob("*/summary.json"))
    rows = sorted((row(f) for f in folders), key=lambda r: (-r[2], r[1], r[4] + r[5]))
    print(
        "| run | code | dx [m] | particles | set-up [s] | stepping [s] | total [s] | "
        "RMS/A 0–3.4 s | RMS/A 0–5 s | max abs ΔE / E_wave | settings |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r[0]} | {r[1]} | {r[2]:g} | {r[3]} | {r[4]:.0f} | {r[5]:.0f} | {r[4] + r[5]:.0f} | "
            f"{r[6]:.3f} | {r[7]:.3f} | {r[8]:.2g} | {r[9]} |"
        )


if __name__ == "__main__":
    main()
