"""The elastic scenes of :mod:`hpm_rs.solids` in the command line's scene registry
(``hpm-rs run oscillating-plate|colliding-rings|spinning-plate``): flags, the generic run
loop, checkpoints and ``hpm-rs resume`` come from :mod:`hpm_rs.runner`."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import runner, solids

__all__ = ["SolidSpec"]

# Options the runner's common flags provide (or that the run loop itself consumes).
_COMMON = {"dt", "t_end", "samples", "threads"}
_HELP = {"hourglass": "dimensionless hourglass stiffness kappa, 0 = off"}
#: The core's integrators (``--integrator``): RATTLE (Störmer–Verlet without constraints)
#: and Yoshida's fourth-order composition of it.
INTEGRATORS = ("rattle", "yoshida4")


class SolidSpec(runner.SceneSpec):
    """A :class:`hpm_rs.solids.SolidScene` as a registry scene."""

    def __init__(self, scene: solids.SolidScene) -> None:
        self.scene = scene
        self.name = scene.name
        self.description = scene.description
        self.default_dt = solids.default_dt(scene.name)
        self.default_t_end = float(scene.defaults["t_end"])
        self.default_output_every = self.default_t_end / float(scene.defaults["samples"])

    def _own(self) -> dict[str, Any]:
        return {k: v for k, v in self.scene.defaults.items() if k not in _COMMON}

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        for key, default in self._own().items():
            flag = "--" + key.replace("_", "-")
            text = self.scene.help.get(key, _HELP.get(key, "") + f" ({default})")
            if key == "material":
                parser.add_argument(
                    flag, choices=solids.MATERIAL_NAMES, default=default, help=f"model ({default})"
                )
            elif key == "integrator":
                parser.add_argument(
                    flag,
                    choices=INTEGRATORS,
                    default=default,
                    help="time integrator: RATTLE (Störmer–Verlet for compressible materials) "
                    f"or its fourth-order Yoshida composition ({default})",
                )
            elif isinstance(default, str):
                parser.add_argument(flag, default=default, help=text)
            elif isinstance(default, int):
                parser.add_argument(flag, type=int, default=default, help=text)
            else:
                parser.add_argument(flag, type=float, default=default, help=text)
        parser.epilog = (
            f"Without --dt the step is 0.3 dx / c for the chosen --dx and material "
            f"({self.default_dt:.3g} s at the defaults)."
        )

    def parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        return {k: getattr(args, k) for k in self._own()}

    def step_for(self, params: dict[str, Any]) -> float:
        own = {k: params.get(k) for k in self._own()}
        return solids.default_dt(self.name, **own)

    def _options(self, params: dict[str, Any]) -> dict[str, Any]:
        opts = {k: params[k] for k in self._own() if params.get(k) is not None}
        opts["dt"] = params["dt"]
        opts["threads"] = int(params.get("threads", 0) or 0)
        return opts

    def build(self, params: dict[str, Any]) -> Any:
        return self.scene.build(**self._options(params))

    def start(self, sim: Any, params: dict[str, Any]) -> Any:
        return self.scene.context(sim, **self._options(params))

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        return ["t", *self.scene.columns]

    def sample(self, sim: Any, params: dict[str, Any], ctx: Any) -> dict[str, float]:
        row = self.scene.row(sim, ctx)
        row["t"] = row["time"]
        return row

    def energy_scale(self, sim: Any, params: dict[str, Any]) -> float:
        d = dict(sim.last_diagnostics())
        return max(abs(float(d["e_total"])), float(d["e_kinetic"]))

    def snapshot_times(self, params: dict[str, Any]) -> tuple[float, ...]:
        return (float(params["t_end"]),)

    def snapshot(self, sim: Any, params: dict[str, Any], t_nominal: float) -> dict[str, Any]:
        snap = solids.snapshot(sim)
        snap["t_nominal"] = float(t_nominal)
        return snap

    def summarize(
        self,
        sim: Any,
        params: dict[str, Any],
        ctx: Any,
        rows: list[dict[str, float]],
        history: dict[str, NDArray[np.float64]],
    ) -> dict[str, Any]:
        if not rows:
            return {}
        return self.scene.summarize(sim, ctx, rows)

    def plots(
        self,
        out: Path,
        params: dict[str, Any],
        rows: list[dict[str, float]],
        snapshots: list[dict[str, Any]],
        summary: dict[str, Any],
    ) -> list[str]:
        if len(rows) < 2:
            return []
        snap = snapshots[-1] if snapshots else None
        clean = {k: v for k, v in summary.items() if not (isinstance(v, float) and math.isnan(v))}
        return self.scene.plots(out, rows, clean, snap)


for _scene in solids.SCENES.values():
    runner.register(SolidSpec(_scene))
