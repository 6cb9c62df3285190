"""The fluid scenes' named set-ups (``--preset``) and what their runs take over the
:class:`~hpm_rs.options.FluidOptions` defaults: the one place a preset and the fields it
derives from the spacing and step are computed."""

from __future__ import annotations

from typing import Any

SCENE_TOLERANCE = 1e-8
"""The fluid scenes' Newton tolerance on ``max|g_i|/V_i``, from an energy budget. Stopping
at ``τ`` leaves the energy ``Σ|λ_i g_i| ≤ τ Σ|λ_i| V_i`` in the state (the diagnostics'
``constraint_energy``); over 5 s of the standing wave at dx 0.02 it stayed below 3.5e-7 of
the wave energy at 1e-8 (2.4e-8 at 1e-9, 6.4e-6 at 1e-7), 300 times under the strictest
energy target (1e-4), with the energy error unchanged from 1e-10's to 2e-4 of itself and
27 % fewer Newton iterations (``docs/results.md``, the record). The core's own default, which ``hpm_rs.Simulation`` and the scene builders take,
stays 1e-10."""
SCENE_OPTIONS: dict[str, Any] = {"tolerance": SCENE_TOLERANCE}
"""What every fluid scene's run (``hpm-rs run``, ``run_scene``, scene files) takes over the
:class:`FluidOptions` defaults, under the scene's own :attr:`fluid_defaults`."""

PRESETS = ("accurate", "paper")
"""Named set-ups of the fluid scenes (``--preset``; ``preset`` in a scene file)."""
DEFAULT_PRESET = "accurate"
"""The set-up of a fluid scene run without ``--preset``: the one that meets the accuracy
targets (``docs/results.md``); ``paper`` is the paper's set-up."""
PRESET_FIELDS = ("support", "core_radius", "core_pressure")
"""The :class:`FluidOptions` fields a preset sets (explicit values override it)."""


def preset_options(
    name: str, spacing: float, dt: float, density: float = 1000.0
) -> dict[str, float]:
    """The fluid options of preset ``name`` at ``spacing`` (dx) and step ``dt``: the one
    place a preset and the fields it derives (the core pressure) are computed.

    ``accurate``: support 4 dx and a core repulsion of radius 0.5 dx whose pressure
    ``ρ (dx/2)² / (100 dt²)`` puts its pair frequency at ``ω·dt ≈ 0.5`` (``ω² = 24 P/(ρ
    r_c²)``; 250 Pa at dx 0.01 and dt 1e-3). ``paper``: support 2.5 dx, no core (Suzuki &
    Koshizuka's set-up). The standing wave adds its start (relaxed or the square lattice).
    """
    if name == "paper":
        return {"support": 2.5, "core_radius": 0.0, "core_pressure": 0.0}
    if name == "accurate":
        pressure = density * (0.5 * spacing) ** 2 / (100.0 * dt * dt)
        return {"support": 4.0, "core_radius": 0.5, "core_pressure": pressure}
    raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {name!r}")
