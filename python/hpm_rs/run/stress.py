"""``hpm-rs stress``: a numerical-stability battery for any registered scene.

Four measurements, written to ``stress.json`` and a short ``stress.txt`` report:

* **reversibility** — run ``n`` steps, negate the momenta, run ``n`` steps back; the largest
  distance of a particle from its initial position (minimum image on periodic axes), in
  spacings. RATTLE with a converged Newton iteration is time-reversible, so this sits near
  the Newton tolerance times the spacing; a stalled or sloppy solve shows up here first.
* **energy drift** — a long run; the least-squares slope of the total energy against time
  and the spread (standard deviation of the residual about the line), both relative to the
  scene's energy scale (the wave energy ρgA²λ/4 for the standing wave). A symplectic
  integrator has a bounded energy error: the drift over the run, ``|slope|·T``, should stay
  below the spread.
* **dt limit** — the largest time step at which a probe run of fixed simulated length
  completes with a converged Newton iteration and an energy error below
  ``energy_threshold`` of the scale, by doubling from the scene's dt until a failure and
  then bisection; with what failed beyond it.
* **constraints** — the largest constraint residual and the Newton iterations (mean, max)
  over the long run.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..scenes import SceneSpec
from ..util import describe, jsonable

__all__ = ["dt_limit", "energy_drift", "energy_scale", "reversibility", "stress"]


def _spacing(sim: Any, params: dict[str, Any]) -> float:
    info = dict(sim.info())
    value = info.get("spacing", params.get("dx"))
    return float(value) if value is not None else 1.0


def _periods(sim: Any) -> np.ndarray:
    info = dict(sim.info())
    lo, hi, per = info.get("box_lo"), info.get("box_hi"), info.get("periodic")
    dim = int(sim.dim)
    if lo is None or hi is None or per is None:
        return np.zeros(dim)
    length = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
    return np.where(np.asarray(per, dtype=bool), length, 0.0)


def _distance(a: np.ndarray, b: np.ndarray, periods: np.ndarray) -> np.ndarray:
    d = a - b
    for k, length in enumerate(periods):
        if length > 0.0:
            d[:, k] -= length * np.round(d[:, k] / length)
    return np.linalg.norm(d, axis=1)


def energy_scale(spec: SceneSpec, sim: Any, params: dict[str, Any]) -> float:
    """The energy the drift is measured against: the scene's own scale if it defines one
    (:meth:`SceneSpec.energy_scale`), else the initial kinetic (or strain, or total)
    energy."""
    value = float(spec.energy_scale(sim, params))
    if math.isfinite(value) and value > 0.0:
        return value
    d = dict(sim.last_diagnostics())
    for key in ("e_kinetic", "e_strain", "e_total"):
        v = abs(float(d.get(key, 0.0)))
        if math.isfinite(v) and v > 0.0:
            return v
    return 1.0


def reversibility(spec: SceneSpec, params: dict[str, Any], steps: int) -> dict[str, Any]:
    """Forward ``steps``, momenta reversed, ``steps`` back: the return error in spacings."""
    sim = spec.build(params)
    q0 = np.array(sim.positions, dtype=np.float64, copy=True)
    mobile = _mobile(sim)
    periods = _periods(sim)
    dx = _spacing(sim, params)
    t0 = time.perf_counter()
    sim.step(steps)
    moved = float(np.max(_distance(np.asarray(sim.positions)[mobile], q0[mobile], periods)))
    sim.reverse_momenta()
    sim.step(steps)
    back = float(np.max(_distance(np.asarray(sim.positions)[mobile], q0[mobile], periods)))
    return {
        "steps": steps,
        "moved_spacings": moved / dx,
        "reversibility_error": back / dx,
        "wall_time_s": time.perf_counter() - t0,
    }


def _mobile(sim: Any) -> np.ndarray:
    kinds = getattr(sim, "kinds", None)
    if kinds is None:
        return np.ones(int(sim.n_particles), dtype=bool)
    return np.asarray(kinds) == 0


def energy_drift(spec: SceneSpec, params: dict[str, Any], t_end: float) -> dict[str, Any]:
    """A long run: energy slope and spread relative to the energy scale, residuals, Newton."""
    sim = spec.build(params)
    scale = energy_scale(spec, sim, params)
    n = max(1, round(t_end / float(sim.dt)))
    t0 = time.perf_counter()
    # One step per call: every step's momenta projected, so every step's energy measured
    # (a deferred projection leaves the steps inside a call unmeasured).
    for _ in range(n):
        sim.step(1)
    wall = time.perf_counter() - t0
    h = {k: np.asarray(v, dtype=np.float64) for k, v in sim.diagnostics().items()}
    t, e = h["time"], (h["e_total"] - h["e_total"][0]) / scale
    slope, intercept = np.polyfit(t, e, 1)
    spread = float(np.std(e - (slope * t + intercept)))
    newton = h.get("newton_iterations", np.zeros(1))[1:]
    residual = h.get("residual_max", np.zeros(1))
    return {
        "t_end": float(t[-1]),
        "steps": n,
        "energy_scale": scale,
        "energy_error_max": float(np.max(np.abs(e))),
        "slope_per_s": float(slope),
        "spread": spread,
        "drift_over_run": float(abs(slope) * t[-1]),
        "drift_within_spread": bool(abs(slope) * t[-1] <= max(spread, 1e-300)),
        "residual_max": float(np.max(residual)),
        "newton_iterations_mean": float(np.mean(newton)) if newton.size else 0.0,
        "newton_iterations_max": int(np.max(newton)) if newton.size else 0,
        "wall_time_s": wall,
    }


def _probe(
    spec: SceneSpec,
    params: dict[str, Any],
    dt: float,
    t_probe: float,
    energy_threshold: float,
) -> tuple[bool, str]:
    p = {**params, "dt": dt}
    try:
        sim = spec.build(p)
        scale = energy_scale(spec, sim, p)
        e0 = float(sim.last_diagnostics()["e_total"])
        for _ in range(max(1, round(t_probe / dt))):
            sim.step(1)  # every step's energy measured
    except (_core.SimulationError, ValueError) as exc:
        return False, describe(exc)
    e = np.asarray(sim.diagnostics()["e_total"], dtype=np.float64)
    err = float(np.max(np.abs(e - e0))) / scale
    if not math.isfinite(err) or err > energy_threshold:
        return False, f"energy error {err:.3g} of the scale exceeds {energy_threshold:g}"
    return True, f"energy error {err:.3g} of the scale"


def dt_limit(
    spec: SceneSpec,
    params: dict[str, Any],
    t_probe: float,
    *,
    energy_threshold: float = 0.1,
    max_factor: float = 64.0,
    bisections: int = 4,
) -> dict[str, Any]:
    """Largest stable dt: doubling from the scene's dt, then ``bisections`` halvings of the
    bracket. Each probe runs ``t_probe`` simulated seconds."""
    dt0 = float(params["dt"])
    trials: list[dict[str, Any]] = []

    def probe(dt: float) -> bool:
        ok, why = _probe(spec, params, dt, t_probe, energy_threshold)
        trials.append({"dt": dt, "stable": ok, "outcome": why})
        return ok

    if not probe(dt0):
        return {
            "dt_limit": None,
            "note": "the scene's own dt fails the probe",
            "t_probe": t_probe,
            "trials": trials,
        }
    good, bad = dt0, None
    while good < dt0 * max_factor:
        trial = 2.0 * good
        if probe(trial):
            good = trial
        else:
            bad = trial
            break
    if bad is not None:
        for _ in range(bisections):
            mid = 0.5 * (good + bad)
            if probe(mid):
                good = mid
            else:
                bad = mid
    failure = next(
        (t["outcome"] for t in reversed(trials) if not t["stable"] and t["dt"] == bad), None
    )
    return {
        "dt_limit": good,
        "dt_limit_over_dt": good / dt0,
        "first_failure_dt": bad,
        "failure": failure,
        "t_probe": t_probe,
        "energy_threshold": energy_threshold,
        "trials": trials,
    }


def stress(
    spec: SceneSpec,
    params: dict[str, Any],
    out: Path,
    *,
    reverse_steps: int = 1000,
    long_t: float = 10.0,
    probe_t: float = 0.5,
    energy_threshold: float = 0.1,
    skip: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Runs the battery and writes ``stress.json`` and ``stress.txt`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = {"scene": spec.name, "parameters": params}
    t0 = time.perf_counter()
    if "reversibility" not in skip:
        result["reversibility"] = reversibility(spec, params, reverse_steps)
        result["reversibility_error"] = result["reversibility"]["reversibility_error"]
    if "energy" not in skip:
        result["energy_drift"] = energy_drift(spec, params, long_t)
    if "dt" not in skip:
        result["dt_limit"] = dt_limit(spec, params, probe_t, energy_threshold=energy_threshold)
    result["wall_time_s"] = time.perf_counter() - t0
    text = json.dumps(jsonable(result), indent=2, allow_nan=False) + "\n"
    (out / "stress.json").write_text(text, encoding="utf-8")
    (out / "stress.txt").write_text(report(result), encoding="utf-8")
    return result


def report(result: dict[str, Any]) -> str:
    """The human-readable summary of a stress result."""
    lines = [f"hpm-rs stress {result['scene']}"]
    rev = result.get("reversibility")
    if rev:
        lines.append(
            f"  reversibility: {rev['steps']} steps forward and back: returned to within "
            f"{rev['reversibility_error']:.2e} spacings (moved {rev['moved_spacings']:.2e})"
        )
    en = result.get("energy_drift")
    if en:
        verdict = "no drift" if en["drift_within_spread"] else "DRIFT beyond the spread"
        lines.append(
            f"  energy over {en['t_end']:g} s: max |E−E0| = {en['energy_error_max']:.2e}, "
            f"slope {en['slope_per_s']:.2e}/s, spread {en['spread']:.2e} "
            f"(of {en['energy_scale']:.4g} J): {verdict}"
        )
        lines.append(
            f"  constraints: max residual {en['residual_max']:.2e}; Newton iterations mean "
            f"{en['newton_iterations_mean']:.1f}, max {en['newton_iterations_max']}"
        )
    dl = result.get("dt_limit")
    if dl:
        if dl.get("dt_limit") is None:
            lines.append(f"  dt limit: {dl.get('note')}")
        else:
            beyond = (
                f"; at dt = {dl['first_failure_dt']:.4g}: {dl['failure']}"
                if dl.get("first_failure_dt")
                else " (no failure up to the largest dt tried)"
            )
            lines.append(
                f"  dt limit: {dl['dt_limit']:.4g} s ({dl['dt_limit_over_dt']:.3g}× the "
                f"scene's dt, {dl['t_probe']:g} s probes){beyond}"
            )
    lines.append(f"  wall time {result['wall_time_s']:.1f} s")
    return "\n".join(lines) + "\n"
