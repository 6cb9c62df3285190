"""Prints a table (markdown) of standing-wave run folders: accuracy, energy and time."""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path


def main(folders: list[str]) -> None:
    print(f"machine: {platform.machine()} {platform.processor() or ''}".rstrip())
    print(
        "| dx [m] | particles | steps | wall [s] | RMS/A 0-3.4 s (nonlinear) | RMS/A 0-5 s | "
        "max abs(E-E0)/E_wave | max abs(P_x) | max residual | Newton mean/max |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for f in sorted(folders, key=lambda p: -float(Path(p).name.split("dx")[-1])):
        s = json.loads((Path(f) / "summary.json").read_text())
        rms = s["rms_error_over_amplitude"]
        print(
            f"| {s['parameters']['dx']} | {s['fluid_particles']} | {s['steps']} | "
            f"{s['wall_time_s']:.0f} | {rms['0-3.4s']['nonlinear']:.4f} | "
            f"{rms['0-5s']['nonlinear']:.4f} | {s['energy_error_max']:.2e} | "
            f"{s['momentum_x_max']:.1e} | {s['residual_max_max']:.1e} | "
            f"{s['newton_iterations_mean']:.1f}/{s['newton_iterations_max']} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
