"""Iterations of conjugate gradients on the Newton matrix ``A = G M⁻¹ Gᵀ`` of the standing
wave with Jacobi and algebraic-multigrid preconditioners, against the Cholesky factor the
solver uses (one triangular solve per linear solve).

    python benches/preconditioners.py                       # the paper's case at t = 0
    python benches/preconditioners.py --run benches/results/standing-wave-dx0.01-accurate-dt2e-3-smooth --spectrum

Needs ``scipy`` and ``pyamg`` (``pip install scipy pyamg``); they are not dependencies of
``hpm_rs``. The matrix is the solver's own (``Simulation.newton_matrix``). Without ``--run``
it is taken on the paper's square lattice (support ``--support``, spacing ``--dx``); with
``--run DIR`` the scene is rebuilt from ``DIR/summary.json`` (from a copy of the folder, so
nothing in it is rewritten) and, unless ``--start``, set to the state of ``DIR/checkpoint.npz``.

Two right-hand sides: ``random`` (normal entries: every mode) and ``pressure`` (``A λ`` for
the current pressure field ``λ``, the kind of solution Newton and the projection look for).
Prints one row per preconditioner and right-hand side: set-up time, CG iterations to a
relative residual ``--tol`` (capped at ``--maxiter``), solve time, levels and operator
complexity of the hierarchy. ``--spectrum`` adds the smallest eigenvalues of ``A`` relative to
its largest and how localised their eigenvectors are (participation ratio: the fraction of
the particles an eigenvector is spread over).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

try:
    import pyamg
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla
except ImportError as exc:  # pragma: no cover - optional bench dependencies
    raise SystemExit(f"this bench needs scipy and pyamg: pip install scipy pyamg ({exc})")

from hpm_rs import scenes
from hpm_rs.io.checkpoint import CHECKPOINT, load_checkpoint
from saved_runs import run_parameters


def simulation(args: argparse.Namespace) -> tuple[Any, str]:
    if args.run is None:
        sim = scenes.standing_wave_simulation(spacing=args.dx, support=args.support, threads=2)
        return sim, f"square lattice, dx {args.dx:g}, support {args.support:g}, t = 0"
    folder = Path(args.run)
    params = run_parameters(json.loads((folder / "summary.json").read_text())["parameters"])
    with tempfile.TemporaryDirectory() as tmp:
        if (folder / "relaxed_start.npz").exists():
            shutil.copy(folder / "relaxed_start.npz", tmp)
        sim = scenes.SCENES["standing-wave"].build_in(params, Path(tmp))
    where = "t = 0"
    if not args.start:
        state = load_checkpoint(folder / CHECKPOINT)["state"]
        sim.load_state(state)
        where = f"t = {sim.time:.3f} s (checkpoint)"
    return sim, f"{folder.name}, {where}"


def cg(a: Any, b: np.ndarray, m: Any, tol: float, maxiter: int) -> tuple[int, float, float]:
    count = [0]

    def tick(_: np.ndarray) -> None:
        count[0] += 1

    t0 = time.perf_counter()
    x, _ = sla.cg(a, b, rtol=tol, maxiter=maxiter, M=m, callback=tick)
    elapsed = time.perf_counter() - t0
    return count[0], elapsed, float(np.linalg.norm(a @ x - b) / np.linalg.norm(b))


def hierarchies(a: Any) -> list[tuple[str, Any]]:
    gs = ("gauss_seidel", {"sweep": "symmetric", "iterations": 2})
    return [
        ("SA", lambda: pyamg.smoothed_aggregation_solver(a, max_coarse=500)),
        (
            "SA θ=0, 2 SGS",
            lambda: pyamg.smoothed_aggregation_solver(
                a,
                max_coarse=500,
                strength=("symmetric", {"theta": 0.0}),
                presmoother=gs,
                postsmoother=gs,
            ),
        ),
        ("Ruge-Stüben", lambda: pyamg.ruge_stuben_solver(a, max_coarse=500)),
        (
            "adaptive SA (4)",
            lambda: pyamg.aggregation.adaptive_sa_solver(
                a,
                num_candidates=4,
                candidate_iters=5,
                max_coarse=500,
                strength=("symmetric", {"theta": 0.0}),
            )[0],
        ),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--support", type=float, default=2.5)
    ap.add_argument("--run", help="a run folder with summary.json and checkpoint.npz")
    ap.add_argument("--start", action="store_true", help="with --run: the scene at t = 0")
    ap.add_argument("--tol", type=float, default=1e-8)
    ap.add_argument("--maxiter", type=int, default=3000)
    ap.add_argument("--spectrum", action="store_true")
    args = ap.parse_args()

    sim, label = simulation(args)
    indptr, indices, data = sim.newton_matrix()
    a = sp.csr_matrix((data, indices, indptr))
    n = a.shape[0]
    print(f"{label}: {n} rows, {a.nnz / n:.1f} entries per row")
    # The solver's own cost for comparison: factorise and solve by stepping.
    before = sim.timers()
    fac0 = int(sim.info()["factorizations"])
    sim.step(2)
    after = sim.timers()
    facs = int(sim.info()["factorizations"]) - fac0
    if facs:
        per = (after["factorization"] - before["factorization"]) / facs
        print(f"Cholesky factor (the solver's, 2 steps): {per:.3f} s per factorisation")

    fluid = np.flatnonzero(np.asarray(sim.kinds) == 0)
    pressure = np.asarray(sim.pressure)[fluid]
    rhs = {
        "random": np.random.default_rng(0).standard_normal(n),
        "pressure": a @ pressure,
    }
    print("\n| preconditioner | rhs | set-up s | CG iterations | solve s | levels | complexity |")
    print("|---|---|---|---|---|---|---|")
    for name, b in rhs.items():
        it, t, res = cg(a, b, None, args.tol, args.maxiter)
        print(
            f"| none | {name} | 0 | {it}{'' if res <= args.tol else ' (not converged)'} | {t:.2f} | | |"
        )
        jac = sp.diags(1.0 / a.diagonal())
        it, t, res = cg(a, b, jac, args.tol, args.maxiter)
        print(
            f"| Jacobi | {name} | 0 | {it}{'' if res <= args.tol else ' (not converged)'} | {t:.2f} | | |"
        )
        for label_h, make in hierarchies(a):
            t0 = time.perf_counter()
            ml = make()
            setup = time.perf_counter() - t0
            it, t, res = cg(a, b, ml.aspreconditioner(cycle="V"), args.tol, args.maxiter)
            done = "" if res <= args.tol else " (not converged)"
            print(
                f"| {label_h} | {name} | {setup:.2f} | {it}{done} | {t:.2f} | {len(ml.levels)} "
                f"| {ml.operator_complexity():.2f} |",
                flush=True,
            )
    if args.spectrum:
        top = sla.eigsh(a, k=1, which="LA", return_eigenvectors=False)[0]
        vals, vecs = sla.eigsh(a, k=12, sigma=0, which="LM")
        part = 1.0 / np.sum(vecs**4, axis=0) / n
        print(f"\nlargest eigenvalue {top:.4e}; smallest 12 relative to it, participation ratio:")
        for v, p in zip(vals, part):
            print(f"  {v / top:.3e}  {p:.4f}")


if __name__ == "__main__":
    main()
