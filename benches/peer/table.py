#!/usr/bin/env python3
"""Markdown table of the SPlisHSPlasH peer runs in benches/results/peer/*/summary.json.

python3 benches/peer/table.py [RESULTS_DIR]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def fmt(x, spec):
    return "—" if x is None else format(x, spec)


def main() -> None:
    root = (
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else Path(__file__).resolve().parents[1] / "results" / "peer"
    )
    rows = []
    for f in sorted(root.glob("*/summary.json")):
        d = json.loads(f.read_text())
        s = d["settings"]
        rms = d["rms_error_over_amplitude"]
        e = d["energy_error_over_wave_energy"]
        it = d.get("solver_iterations_total", {}).get("pressure")
        rows.append(
            (
                f.parent.name,
                d["dx"],
                d["particles"],
                d["t_end"],
                d["wall_time_s"],
                d["wall_time_s"] - d.get("probe_time_s", 0.0),
                d["sub_steps"],
                None if not it else it / max(d["sub_steps"], 1),
                rms.get("0-3.4s"),
                rms.get("0-5s"),
                e["final"],
                e["max_abs"],
                f"dt≤{s['cflMaxTimeStepSize']:.3g}, maxIter {s.get('maxIterations')}, xsph {s['xsph_used_fluid_boundary'][0]:.3g}, "
                + ("lattice walls" if d["initial_state"]["lattice_consistent"] else "Akinci walls"),
            )
        )
    print(
        "| run | dx [m] | particles | t_end [s] | wall [s] | wall − probe [s] | sub-steps | pressure iters/step | RMS/A 0–3.4 s | RMS/A 0–5 s | ΔE/E_wave at end | max abs ΔE/E_wave | settings |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r[0]} | {r[1]:g} | {r[2]} | {r[3]:.2f} | {r[4]:.1f} | {r[5]:.1f} | {r[6]} | {fmt(r[7], '.0f')} | "
            f"{fmt(r[8], '.3f')} | {fmt(r[9], '.3f')} | {r[10]:+.2f} | {r[11]:.2f} | {r[12]} |"
        )


if __name__ == "__main__":
    main()
