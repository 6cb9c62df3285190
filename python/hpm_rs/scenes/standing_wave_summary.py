"""The standing wave's measurements (:class:`~.standing_wave.StandingWave`): the
centre-elevation probe, the time-series columns and the ``summary.json`` entries (RMS
errors against theory, conservation statistics)."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..analysis import surface, theory
from .base import series as _series

__all__ = [
    "RMS_WINDOWS",
    "accuracy",
    "columns",
    "conservation",
    "info_float",
    "probe",
    "slab_thickness",
    "summary",
    "wave_energy",
]

RMS_WINDOWS = (3.4, 5.0)
"""Upper ends of the windows ``[0, t_max]`` of the RMS errors against theory, s."""


def info_float(info: dict[str, Any], key: str, default: float) -> float:
    value = info.get(key)
    return default if value is None else float(value)


def columns(dim: int) -> list[str]:
    cols = [
        "t",
        "step",
        "eta_centre",
        "eta_centre_raw",
        "e_kinetic",
        "e_potential",
        "e_total",
        "momentum_x",
        "momentum_y",
    ]
    if dim == 3:
        cols.append("momentum_z")
    cols.append("angular_momentum")
    if dim == 3:
        cols += ["angular_momentum_x", "angular_momentum_y"]
    cols += [
        "residual_max",
        "residual_rms",
        "constraint_energy",
        "newton_iterations",
        "solver_iterations",
        "active_set_sweeps",
        "active_constraints",
        "rebuilt",
    ]
    return cols


def accuracy(args: argparse.Namespace, rows: list[dict[str, float]]) -> dict[str, Any]:
    """RMS errors of ``eta_centre/A`` against the theories over ``[0, t_max]``."""
    t = _series(rows, "t")
    eta = _series(rows, "eta_centre")
    amp, h, lam = args.amplitude, args.depth, args.wavelength
    if t.size == 0 or amp == 0.0:
        return {"rms_error_over_amplitude": None}
    nonlinear = theory.nonlinear_reference(amp, h, lam)
    out: dict[str, Any] = {}
    for window in RMS_WINDOWS:
        t_max = min(window, float(t[-1]))
        entry: dict[str, Any] = {"t_max": t_max}
        entry["linear"] = (
            theory.rms_error(t, eta, t, theory.linear_eta(0.0, t, amp, h, lam), t_max) / amp
        )
        entry["second_order"] = (
            theory.rms_error(t, eta, t, theory.second_order_eta(0.0, t, amp, h, lam), t_max) / amp
        )
        if nonlinear is not None:
            entry["nonlinear"] = theory.rms_error(t, eta, *nonlinear, min(t_max, 5.0)) / amp
        else:
            entry["nonlinear"] = None
        out[f"0-{window:g}s"] = entry
    return {"rms_error_over_amplitude": out}


def slab_thickness(info: dict[str, Any], args: argparse.Namespace, dim: int) -> float:
    if dim != 3:
        return 1.0
    if info.get("slab_thickness") is not None:
        return info_float(info, "slab_thickness", 1.0)
    return args.slab_layers * info_float(info, "spacing", args.dx)


def conservation(
    hist: dict[str, NDArray[np.float64]],
    args: argparse.Namespace,
    info: dict[str, Any],
    rows: list[dict[str, float]],
    dim: int,
    density: float,
) -> dict[str, Any]:
    """Energy, momentum, residual and Newton statistics over every step (or every sample)."""
    source = "steps" if hist.get("e_total", np.empty(0)).size else "samples"
    if source == "samples":
        hist = {k: _series(rows, k) for k in columns(dim)}
    e_wave = theory.wave_energy(args.amplitude, args.wavelength, density)
    e_wave *= slab_thickness(info, args, dim)
    res: dict[str, Any] = {"statistics_over": source, "wave_energy": e_wave}
    e = hist.get("e_total", np.empty(0))
    if e.size and e_wave > 0:
        rel = (e - e[0]) / e_wave
        res["energy_error_max"] = float(np.nanmax(np.abs(rel)))
        res["energy_error_final"] = float(rel[-1])
    else:
        res["energy_error_max"] = None
    work = hist.get("constraint_energy", np.empty(0))
    # The energy the constraints' residuals leave (Σ|λ g|), relative to the wave's: the
    # bound on what stopping Newton at the tolerance costs in energy.
    res["constraint_energy_max"] = (
        float(np.nanmax(work)) / e_wave if work.size and e_wave > 0 else None
    )
    for key, name in (("momentum_x", "momentum_x_max"), ("residual_max", "residual_max_max")):
        v = hist.get(key, np.empty(0))
        res[name] = float(np.nanmax(np.abs(v))) if v.size else None
    newton = hist.get("newton_iterations", np.empty(0))
    step = hist.get("step", np.arange(newton.size, dtype=np.float64))
    newton = newton[step > 0] if step.shape == newton.shape else newton
    res["newton_iterations_mean"] = float(np.mean(newton)) if newton.size else None
    res["newton_iterations_max"] = int(np.max(newton)) if newton.size else None
    return res


def probe(sim: Any, params: dict[str, Any]) -> surface.SurfaceProbe:
    """The centre-elevation probe of a run (:meth:`~.standing_wave.StandingWave.start`)."""
    info = dict(sim.info())
    spacing = info_float(info, "spacing", params["dx"])
    support_radius = info_float(info, "support_radius", params["support"] * spacing)
    half = 1.5 * abs(params["amplitude"]) + 2.0 * support_radius
    y_lo = max(-half, -params["depth"] + 0.5 * support_radius)
    level = None
    if params.get("lattice", "square") == "relaxed":
        # Stretched columns hold exactly the volume under η0: the level at x = 0 is η0(0).
        level = float(
            theory.linear_eta(0.0, 0.0, params["amplitude"], params["depth"], params["wavelength"])
        )
    return surface.SurfaceProbe(
        sim, params["depth"], y_lo, half, spacing=spacing, column_level=level
    )


def summary(
    sim: Any,
    params: dict[str, Any],
    ctx: Any,
    rows: list[dict[str, float]],
    history: dict[str, NDArray[np.float64]],
    density: float,
) -> dict[str, Any]:
    """The standing wave's entries of ``summary.json``
    (:meth:`~.standing_wave.StandingWave.summarize`)."""
    args = argparse.Namespace(**params)
    info = dict(sim.info())
    out: dict[str, Any] = {
        "fluid_particles": int(sim.n_fluid),
        "surface_estimator": ctx.as_dict() if ctx is not None else None,
    }
    out.update(accuracy(args, rows))
    out.update(conservation(history, args, info, rows, int(sim.dim), density))
    return out


def wave_energy(sim: Any, params: dict[str, Any], density: float) -> float:
    """The wave energy ρgA²λ/4 (times the slab thickness in 3D)."""
    e = theory.wave_energy(params["amplitude"], params["wavelength"], density)
    info = dict(sim.info())
    return e * slab_thickness(info, argparse.Namespace(**params), int(sim.dim))
