"""Violent and long runs (issue 5): a benchmark script, not a test. Prints a table and
writes ``benches/results/stress/stress_runs.json``.

    python benches/stability/stress_runs.py [--quick] [--only NAME ...]

* ``wave-50s``: the standing wave for 50 s at dx 0.04 m, dt 2e-3 s: energy slope and spread
  relative to the wave energy, residuals, Newton iterations;
* ``breaking-wave``: a standing wave of amplitude A = 0.3 h in the unilateral free-surface
  mode (the crest overturns and splashes): no NaN, no particle through the bottom wall,
  or a clear error naming the step;
* ``dam-break-2d`` / ``dam-break-3d``: the dam-break scene, where it is registered;
* ``reversibility``: the return error after n steps forward and back, for growing n, at
  two Newton tolerances: how fast round-off and the Newton tolerance are amplified.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
from hpm_rs import _core, cli, scenes
from hpm_rs.run import stress
from hpm_rs.util import describe, jsonable

OUT = Path(__file__).resolve().parents[1] / "results" / "stress"


def _params(spec: scenes.SceneSpec, argv: list[str]) -> dict[str, Any]:
    """The parameters of ``hpm-rs run NAME ARGV…``, on all cores."""
    return {**spec.run_parameters(spec.parser().parse_args(argv)), "threads": 0}


def wave_50s(quick: bool) -> dict[str, Any]:
    spec = scenes.SCENES["standing-wave"]
    params = _params(spec, ["--dx", "0.04", "--dt", "2e-3"])
    t_end = 10.0 if quick else 50.0
    return stress.energy_drift(spec, params, t_end)


def breaking_wave(quick: bool) -> dict[str, Any]:
    spec = scenes.SCENES["standing-wave"]
    params = _params(
        spec, ["--dx", "0.04", "--dt", "1e-3", "--amplitude", "0.3", "--free-surface", "unilateral"]
    )
    sim = spec.build(params)
    depth = params["depth"]
    t_end = 1.0 if quick else 4.0
    n = round(t_end / float(sim.dt))
    t0 = time.perf_counter()
    res: dict[str, Any] = {"amplitude": params["amplitude"], "dt": params["dt"]}
    try:
        for _ in range(n // 50):
            sim.step(50)
            q = np.asarray(sim.positions)
            if not np.isfinite(q).all():
                res["error"] = "non-finite positions (should have been an exception)"
                break
    except (_core.SimulationError, ValueError) as exc:
        res["error"] = describe(exc)
    q = np.asarray(sim.positions)
    h = sim.diagnostics()
    res.update(
        {
            "t_reached": float(sim.time),
            "wall_time_s": time.perf_counter() - t0,
            "finite": bool(np.isfinite(q).all()),
            "lowest_particle_above_wall": float(q[:, 1].min() + depth),
            "highest_particle": float(q[:, 1].max()),
            "residual_max": float(np.max(h["residual_max"])),
            "newton_iterations_max": int(np.max(h["newton_iterations"])),
            "active_constraints_min": int(np.min(h["active_constraints"])),
        }
    )
    return res


def dam_break(dim: int, quick: bool) -> dict[str, Any] | None:
    spec = scenes.SCENES.get("dam-break")
    if spec is None:
        return None
    out = OUT / f"dam-break-{dim}d"
    argv = ["run", "dam-break", "--dim", str(dim), "--quiet", "--out", str(out)]
    if quick:
        argv += ["--t-end", "0.2"]
    t0 = time.perf_counter()
    code = cli.main(argv)
    summary = json.loads((out / "summary.json").read_text())
    return {
        "exit_code": code,
        "wall_time_s": time.perf_counter() - t0,
        "t_reached": summary.get("t_reached"),
        "error": summary.get("error"),
        "particles": summary.get("particles"),
    }


def reversibility(quick: bool) -> list[dict[str, Any]]:
    spec = scenes.SCENES["standing-wave"]
    rows = []
    steps = (25, 50, 100, 200) if quick else (25, 50, 100, 200, 400, 1000)
    for tol in (1e-10, 1e-13):
        params = {**_params(spec, ["--dx", "0.04", "--dt", "2e-3"]), "tolerance": tol}
        for n in steps:
            r = stress.reversibility(spec, params, n)
            rows.append({"tolerance": tol, **r})
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short versions")
    parser.add_argument("--only", action="append", default=[], help="run only these")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    want = set(args.only) or {
        "wave-50s",
        "breaking-wave",
        "dam-break-2d",
        "dam-break-3d",
        "reversibility",
    }
    results: dict[str, Any] = {
        "machine": f"{platform.node()} ({platform.machine()}, {platform.processor() or '?'})",
        "quick": args.quick,
    }
    if "wave-50s" in want:
        r = wave_50s(args.quick)
        results["wave-50s"] = r
        print(
            f"wave-50s     t={r['t_end']:.0f}s  max|E-E0|/Ew={r['energy_error_max']:.2e}  "
            f"slope={r['slope_per_s']:.2e}/s  spread={r['spread']:.2e}  "
            f"drift<spread={r['drift_within_spread']}  res={r['residual_max']:.1e}  "
            f"newton mean/max={r['newton_iterations_mean']:.1f}/{r['newton_iterations_max']}  "
            f"wall={r['wall_time_s']:.0f}s"
        )
    if "breaking-wave" in want:
        r = breaking_wave(args.quick)
        results["breaking-wave"] = r
        print(
            f"breaking     t={r['t_reached']:.2f}s  finite={r['finite']}  "
            f"lowest above wall={r['lowest_particle_above_wall']:.3f} m  "
            f"top={r['highest_particle']:.3f} m  error={r.get('error')}  "
            f"wall={r['wall_time_s']:.0f}s"
        )
    for dim in (2, 3):
        if f"dam-break-{dim}d" in want:
            r = dam_break(dim, args.quick)
            if r is not None:
                results[f"dam-break-{dim}d"] = r
                print(
                    f"dam-break-{dim}d  exit={r['exit_code']}  t={r['t_reached']}  "
                    f"particles={r['particles']}  error={r['error']}  "
                    f"wall={r['wall_time_s']:.0f}s"
                )
    if "reversibility" in want:
        rows = reversibility(args.quick)
        results["reversibility"] = rows
        print("reversibility (dx 0.04, dt 2e-3): tolerance, steps, error [spacings], moved")
        for r in rows:
            print(
                f"  {r['tolerance']:.0e}  {r['steps']:5d}  {r['reversibility_error']:.2e}  "
                f"{r['moved_spacings']:.2f}"
            )
    path = OUT / "stress_runs.json"
    path.write_text(json.dumps(jsonable(results), indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
