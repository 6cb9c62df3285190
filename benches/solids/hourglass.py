"""Effect of the hourglass energy (kappa = 0, 0.1, 1) on an elastic scene: period or
restitution, energy error, hourglass energy and the RMS non-affine residual
|x_ij - F_i X_ij| / |X_ij| over reference pairs (docs/solids.md).

    python benches/solids/hourglass.py oscillating-plate dx=0.0033333333333333335
    python benches/solids/hourglass.py colliding-rings dx=0.002
"""

from __future__ import annotations

import sys
import time

import numpy as np
from hpm_rs import ElasticSimulation, scenes


def non_affine_residual(sim: ElasticSimulation, x_ref: np.ndarray, radius: float) -> float:
    x, f, body = sim.positions, sim.deformation_gradients, sim.body
    d = x_ref[None, :, :] - x_ref[:, None, :]
    r = np.linalg.norm(d, axis=2)
    mask = (r < radius) & (r > 0) & (body[None, :] == body[:, None])
    dx = x[None, :, :] - x[:, None, :]
    e = np.linalg.norm(dx - np.einsum("iab,ijb->ija", f, d), axis=2)
    return float(np.sqrt(np.mean((e[mask] / r[mask]) ** 2)))


def main(name: str, extra: dict[str, object]) -> None:
    spec = scenes.SCENES[name]
    unknown = sorted(set(extra) - set(spec.defaults()))
    if unknown:
        raise SystemExit(f"unknown parameter(s) of {name}: {', '.join(unknown)}")
    for kappa in (0.0, 0.1, 1.0):
        params = spec.defaults()
        params.update(extra)
        params["hourglass"] = kappa
        if "dt" not in extra:  # the scene's 0.3 dx / c for the spacing given
            params["dt"] = spec.step_for(params)
        sim = spec.build(params)
        ctx = spec.start(sim, params)
        x_ref, radius = sim.positions.copy(), float(sim.info()["support_radius"])
        n = int(np.ceil(params["t_end"] / sim.dt))
        every = max(1, n // 600)
        rows = [spec.sample(sim, params, ctx)]
        worst, done, t0 = 0.0, 0, time.time()
        while done < n:
            k = min(every, n - done)
            sim.step(k)
            done += k
            rows.append(spec.sample(sim, params, ctx))
            if done % (every * 60) == 0:
                worst = max(worst, non_affine_residual(sim, x_ref, radius))
        s = spec.summarize(sim, params, ctx, rows, {})
        keys = ("period_ratio", "restitution", "energy_error_max_rel", "min_jacobian")
        e_hg = max(r["e_hourglass"] for r in rows) / rows[0]["e_total"]
        print(
            f"{name} kappa={kappa}",
            {k: round(s[k], 6) for k in keys if k in s},
            f"residual end {non_affine_residual(sim, x_ref, radius):.3e} max {worst:.3e}",
            f"max E_hg/E0 {e_hg:.2e}  wall {time.time() - t0:.1f} s",
            flush=True,
        )


if __name__ == "__main__":
    pairs = (a.split("=", 1) for a in sys.argv[2:])
    main(sys.argv[1], {k: float(v) for k, v in pairs})
