"""What the standing wave's error at the centre is made of, period by period.

    python benches/accuracy/error_parts.py RUN_FOLDER [RUN_FOLDER ...] [--t-max 3.4]

For each run folder of ``hpm-rs run standing-wave`` (its ``timeseries.csv`` and
``summary.json``), the error ``e(t) = η_centre(t) − η_truth(t)`` (the fully nonlinear
solution where one is tabulated for the run's depth and amplitude, second-order theory
otherwise) is fitted over each wave period ``[kT, (k+1)T)`` (T from linear theory) by least
squares as

    e ≈ a·η_truth + b·(dη_truth/dt)/ω + c + r(t),

so ``a`` is the relative amplitude error (−0.05: the centre swings 5 % less than the truth),
``b`` the phase error in radians (positive: ahead), ``c/A`` an offset of the mean level, and
the RMS of ``r/A`` what is left (noise, harmonics). Prints one markdown row per run with the
RMS of ``e/A`` over ``[0, t_max]`` and ``a``, ``b`` and RMS ``r/A`` per period.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from hpm_rs.analysis import theory


def truth(t: np.ndarray, amplitude: float, depth: float, wavelength: float) -> np.ndarray:
    case = theory.reference_case(amplitude, depth, wavelength)
    if case is not None:
        return theory.nonlinear_eta(t, case)
    return theory.second_order_eta(0.0, t, amplitude, depth, wavelength)


def parts(folder: Path, t_max: float) -> tuple[float, list[tuple[float, float, float]]]:
    """The RMS of e/A over [0, t_max] and (a, b, RMS r/A) for each whole or partial period."""
    params = json.loads((folder / "summary.json").read_text())["parameters"]
    amplitude, depth = float(params["amplitude"]), float(params["depth"])
    wavelength = float(params["wavelength"])
    data = np.genfromtxt(folder / "timeseries.csv", delimiter=",", names=True)
    t, eta = data["t"], data["eta_centre"]
    keep = t <= t_max + 1e-12
    t, eta = t[keep], eta[keep]
    exact = truth(t, amplitude, depth, wavelength)
    omega = theory.angular_frequency(depth, wavelength)
    err = eta - exact
    rate = np.gradient(exact, t) / omega
    period = 2.0 * math.pi / omega
    rows = []
    k = 0
    while k * period < t[-1]:
        w = (t >= k * period) & (t < (k + 1) * period)
        if w.sum() > 10:
            x = np.vstack([exact[w], rate[w], np.ones(w.sum())]).T
            coef = np.linalg.lstsq(x, err[w], rcond=None)[0]
            rest = err[w] - x @ coef
            rows.append((float(coef[0]), float(coef[1]), float(np.sqrt(np.mean(rest**2)))))
        k += 1
    rms = float(np.sqrt(np.mean(err**2)) / amplitude)
    return rms, [(a, b, r / amplitude) for a, b, r in rows]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--t-max", type=float, default=3.4)
    args = ap.parse_args()
    for folder in args.folders:
        rms, rows = parts(folder, args.t_max)
        cells = " | ".join(f"{a:+.3f}, {b:+.3f}, {r:.3f}" for a, b, r in rows)
        print(f"| {folder.name} | {rms:.4f} | {cells} |")


if __name__ == "__main__":
    main()
