"""Exports the Newton matrix of the paper's standing wave for the cargo benches
``ordering_study`` and ``analysis_timing`` (``rust/hpm-core/benches/``).

    python benches/speed/newton_matrix.py [--dx 0.01] [--support 2.5] [--steps 20] [--out FILE]
    cargo bench -p hpm-core --bench ordering_study -- FILE [REPS]

Steps the scene (square lattice, 2 threads) and writes ``n, nnz, dim`` (u64), the full
symmetric CSR arrays of ``Simulation.newton_matrix()`` (``indptr``, ``indices`` as u64,
``data`` as f64) and the fluid positions (f64, n × dim), all little-endian. The example
then compares fill-reducing orderings of that matrix: exact entries of the factor, its
flops and the single-precision factorisation time.
"""

from __future__ import annotations

import argparse

import numpy as np
from hpm_rs import scenes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--support", type=float, default=2.5)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--out", default="newton_matrix.bin")
    args = ap.parse_args()
    sim = scenes.standing_wave_simulation(spacing=args.dx, support=args.support, threads=2)
    sim.step(args.steps)
    indptr, indices, data = sim.newton_matrix()
    kinds = np.asarray(sim.kinds)
    pos = np.asarray(sim.positions, dtype=np.float64)[kinds == 0]
    n = len(indptr) - 1
    with open(args.out, "wb") as f:
        np.array([n, len(indices), pos.shape[1]], dtype="<u8").tofile(f)
        np.asarray(indptr, dtype="<u8").tofile(f)
        np.asarray(indices, dtype="<u8").tofile(f)
        np.asarray(data, dtype="<f8").tofile(f)
        pos.astype("<f8").tofile(f)
    info = sim.info()
    print(
        f"{args.out}: {n} rows, {len(indices)} entries; the run's factor: {info['factor_nnz']} stored"
    )


if __name__ == "__main__":
    main()
