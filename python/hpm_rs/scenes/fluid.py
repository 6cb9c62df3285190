"""What every fluid scene shares: :class:`FluidSceneSpec` (the flags of
:class:`~hpm_rs.options.FluidOptions`, snapshots with kinds and pressure, the conservation
summary) and :func:`particle_simulation`, which makes a :class:`hpm_rs.Simulation` of any
particle set."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from .. import _core, geometry, options
from ..options import FluidOptions
from .base import SceneSpec

__all__ = ["GRAVITY", "FluidSceneSpec", "fluid_options", "particle_simulation"]

GRAVITY = 9.81
"""Magnitude of gravity, m/s², pointing along −y."""


def fluid_options(
    options_: FluidOptions | None,
    overrides: dict[str, Any],
    defaults: dict[str, Any] | None = None,
) -> FluidOptions:
    """``options_`` (or the defaults with a scene's own ``defaults``) with the named fields
    replaced: the builders take either an options object or keyword arguments named like
    its fields."""
    base = options_ if options_ is not None else FluidOptions(**(defaults or {}))
    if not overrides:
        return base
    unknown = sorted(set(overrides) - {f for f in base.__dataclass_fields__})
    if unknown:
        raise TypeError(f"unknown fluid option(s): {', '.join(unknown)}")
    return options.from_params(FluidOptions, {**options.to_params(base), **overrides})


def particle_simulation(
    particles: geometry.ParticleSet,
    *,
    dt: float,
    spacing: float,
    gravity: Sequence[float] | None = None,
    box_lo: Sequence[float] | None = None,
    box_hi: Sequence[float] | None = None,
    periodic: Sequence[bool] | None = None,
    planar_walls: Sequence[tuple[int, float, int, int]] | None = None,
    threads: int = 0,
    options: FluidOptions | None = None,
    **option_overrides: Any,
) -> _core.Simulation:
    """A simulation of an arbitrary :class:`~hpm_rs.geometry.ParticleSet` (the path of
    scene files and of the dam break). ``gravity`` defaults to ``(0, −9.81[, 0])``; the
    fluid's physics and solver are ``options`` (:class:`~hpm_rs.options.FluidOptions`),
    or its fields as keyword arguments."""
    opts = fluid_options(options, option_overrides)
    dim = particles.dim
    if gravity is None:
        gravity = [0.0, -GRAVITY] + ([0.0] if dim == 3 else [])
    return _core.Simulation(
        particles.positions,
        particles.velocities,
        particles.masses,
        particles.kinds,
        dt=dt,
        spacing=spacing,
        box_lo=None if box_lo is None else [float(v) for v in box_lo],
        box_hi=None if box_hi is None else [float(v) for v in box_hi],
        periodic=None if periodic is None else [bool(p) for p in periodic],
        gravity=[float(g) for g in gravity],
        threads=threads,
        volumes=particles.volumes,
        planar_walls=None if planar_walls is None else list(planar_walls),
        options=opts,
    )


class FluidSceneSpec(SceneSpec):
    """A fluid scene: ``--preset`` and the flags of :class:`~hpm_rs.options.FluidOptions`
    (with the scene's own defaults in :attr:`fluid_defaults`), snapshots with the particle
    kinds and the pressure."""

    fluid_defaults: ClassVar[dict[str, Any]] = {}
    """The scene's defaults of :class:`~hpm_rs.options.FluidOptions` fields."""
    fluid_left: tuple[str, ...] = options.PRESET_FIELDS
    """Fluid flags whose default the scene fills from its other flags (the preset)."""
    preset_help: ClassVar[str] = ""
    """What the scene's presets set besides the fluid options (the standing wave's start)."""
    default_preset: ClassVar[str] = options.DEFAULT_PRESET
    """The scene's ``--preset`` when none is given: the most exact set-up per unit of run
    time that the scene's measurements support (``docs/results.md``)."""

    def add_fluid_arguments(self, parser: argparse.ArgumentParser) -> None:
        group = parser.add_argument_group("fluid and solver options")
        group.add_argument(
            "--preset",
            choices=options.PRESETS,
            default=self.default_preset,
            help="accurate: support 4 dx and a core repulsion of radius 0.5 dx and pressure "
            f"ρ(dx/2)²/(100 dt²){self.preset_help}, the set-up that meets the accuracy "
            "targets; paper: the paper's set-up, support 2.5 dx and no core. Flags given "
            "explicitly override the preset; --support, --core-radius and --core-pressure "
            f"default to it ({self.default_preset})",
        )
        options.add_arguments(group, FluidOptions, self.run_defaults_fluid(), leave=self.fluid_left)

    def run_defaults_fluid(self) -> dict[str, Any]:
        """The defaults of a run's fluid options: the fluid scenes' shared ones
        (:data:`~hpm_rs.options.SCENE_OPTIONS`) under the scene's own."""
        return {**options.SCENE_OPTIONS, **self.fluid_defaults}

    def fluid_from_args(
        self,
        args: argparse.Namespace,
        spacing: float,
        dt: float | None,
        density: float = 1000.0,
    ) -> FluidOptions:
        """The fluid options of parsed flags: explicit flags, else the preset's values at
        ``spacing`` and step ``dt`` (the scene's default step when ``None``), else the
        scene's defaults."""
        step = self.default_dt if dt is None else dt
        preset = options.preset_options(args.preset, spacing, step, density)
        return options.from_namespace(FluidOptions, args, **{**self.run_defaults_fluid(), **preset})

    def fluid(self, params: dict[str, Any]) -> FluidOptions:
        """The checked fluid options of a parameter dict."""
        return options.from_params(FluidOptions, params, self.run_defaults_fluid())

    def snapshot(self, sim: Any, params: dict[str, Any], t_nominal: float) -> dict[str, Any]:
        snap = super().snapshot(sim, params, t_nominal)
        snap["kinds"] = np.array(sim.kinds, copy=True)
        snap["pressure"] = np.array(sim.pressure, dtype=np.float64, copy=True)
        return snap
