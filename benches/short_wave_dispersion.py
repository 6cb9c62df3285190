"""Frequency of a short, small standing wave against linear theory: a benchmark script, not
a test.

    python benches/short_wave_dispersion.py [--cases 0.01:4:0.5,0.01:3:0.5,0.005:4:0.5:wendland_c2]
        [--wavelength 0.5] [--depth 0.25] [--amplitude 0.005] [--t-end 1.2] [--threads 1]

Each case ``DX:SUPPORT:RELAX[:KERNEL]`` runs ``hpm-rs run standing-wave --preset accurate``
with that spacing (``dt = dx/10``), support, relaxation time and kernel (default
``wendland_c2``, the preset's) on a wave of ``--wavelength`` in
``--depth`` of water, fits ``a cos ωt + b + c cos 2ωt`` to the centre elevation (ω by a scan
of ±5 % around theory, a, b, c by least squares) and prints ω against ``ω² = gk tanh kh``.

Why: in the paper's case (wavelength 2 m, depth 1 m) the harmonic of wavelength 0.5 m has
``ω₄ = 2√(gk)``, within 0.19 % of ``2ω``, so its forced response near the highest crest
depends on how well the particles get its frequency (README, *Results*). Runs go to
``benches/results/dispersion/``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from hpm_rs import cli

OUT = Path(__file__).resolve().parent / "results" / "dispersion"
DEFAULT_KERNEL = "wendland_c2"


def fit_frequency(t: np.ndarray, eta: np.ndarray, w0: float) -> tuple[float, float, float]:
    """(ω, amplitude a, RMS residual) of the best ``a cos ωt + b + c cos 2ωt``."""
    best = (math.inf, w0, 0.0)
    for w in np.linspace(0.95 * w0, 1.05 * w0, 2001):
        x = np.stack([np.cos(w * t), np.ones_like(t), np.cos(2.0 * w * t)], axis=1)
        coef = np.linalg.lstsq(x, eta, rcond=None)[0]
        r = float(np.sum((x @ coef - eta) ** 2))
        if r < best[0]:
            best = (r, float(w), float(coef[0]))
    return best[1], best[2], math.sqrt(best[0] / len(t))


def kept(out: Path, wanted: dict[str, float | str]) -> bool:
    """Whether ``out`` holds a finished run of exactly the ``wanted`` parameters (a folder is
    named by spacing, support and relaxation only, so a kept run of another depth, amplitude
    or duration is run again, not reused)."""
    path = out / "summary.json"
    if not path.is_file() or not (out / "timeseries.csv").is_file():
        return False
    summary = json.loads(path.read_text())
    if summary.get("error"):
        return False  # a failed run's summary: run it again
    params = summary.get("parameters", {})

    def same(key: str, value: float | str) -> bool:
        have = params.get(key)
        if isinstance(value, str) or not isinstance(have, (int, float)):
            return have == value
        return math.isclose(have, value)

    return all(same(key, value) for key, value in wanted.items())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default="0.01:4:0.5,0.01:3:0.5,0.005:4:0.5")
    parser.add_argument("--wavelength", type=float, default=0.5)
    parser.add_argument("--depth", type=float, default=0.25)
    parser.add_argument("--amplitude", type=float, default=0.005)
    parser.add_argument("--t-end", type=float, default=1.2)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    k = 2.0 * math.pi / args.wavelength
    w0 = math.sqrt(9.81 * k * math.tanh(k * args.depth))
    print(
        f"wavelength {args.wavelength:g} m, depth {args.depth:g} m, A {args.amplitude:g} m, "
        f"{args.t_end:g} s; linear ω = {w0:.4f} rad/s"
    )
    print(
        f"{'dx':>7} {'support':>7} {'relax':>6} {'kernel':>11} {'ω':>8} {'error':>8} "
        f"{'a/A':>6} {'rms/A':>6}"
    )
    for case in args.cases.split(","):
        fields = case.split(":")
        if len(fields) not in (3, 4):
            print(f"{case}: a case is DX:SUPPORT:RELAX[:KERNEL]")
            return 2
        dx, support, relax = (float(v) for v in fields[:3])
        kernel = fields[3] if len(fields) == 4 else DEFAULT_KERNEL
        name = f"L{args.wavelength:g}-dx{dx:g}-s{support:g}-rx{relax:g}"
        out = OUT / (name if kernel == DEFAULT_KERNEL else f"{name}-{kernel}")
        wanted = {
            "wavelength": args.wavelength,
            "depth": args.depth,
            "amplitude": args.amplitude,
            "dx": dx,
            "dt": dx / 10.0,
            "t_end": args.t_end,
            "support": support,
            "relax_time": relax,
            "kernel": kernel,
        }
        if not kept(out, wanted):
            code = cli.main(
                [
                    "run",
                    "standing-wave",
                    "--wavelength", str(args.wavelength),
                    "--depth", str(args.depth),
                    "--amplitude", str(args.amplitude),
                    "--dx", str(dx),
                    "--dt", str(dx / 10.0),
                    "--t-end", str(args.t_end),
                    "--preset", "accurate",
                    "--support", str(support),
                    "--relax-time", str(relax),
                    "--kernel", kernel,
                    "--threads", str(args.threads),
                    "--quiet",
                    "--out", str(out),
                ]
            )  # fmt: skip
            if code != 0:
                print(f"{case}: the run failed ({code})")
                continue
        summary = json.loads((out / "summary.json").read_text())
        rows = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
        w, a, rms = fit_frequency(rows["t"], rows["eta_centre"], w0)
        print(
            f"{dx:>7g} {support:>7g} {relax:>6g} {kernel:>11} {w:8.4f} {100 * (w / w0 - 1):+7.2f}% "
            f"{abs(a) / args.amplitude:6.3f} {rms / args.amplitude:6.3f}"
            f"   ({summary['particles']} particles, {summary['wall_time_s']:.0f} s)",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
