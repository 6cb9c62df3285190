"""What every solid scene shares: :class:`SolidSceneSpec` — flags generated from the scene's
own defaults, the time step ``0.3 dx / c`` when none is given, the common time-series
columns, the summary (energy error, constraint residual, smallest Jacobian) and the energy
and final-state figures."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .._core import ElasticSimulation
from ..flags import NON_NEGATIVE, POSITIVE, Number
from ..options import INTEGRATORS  # the core's integrators (``--integrator``)
from ..solids import MATERIAL_NAMES, Material
from .base import SceneSpec

__all__ = ["BASE_COLUMNS", "INTEGRATORS", "SolidSceneSpec", "line_plot", "series", "whole"]


CFL = 0.3
"""The time step without ``--dt``: ``CFL · dx / c`` with ``c`` the fastest wave speed."""

BASE_COLUMNS = [
    "step",
    "e_kinetic",
    "e_strain",
    "e_hourglass",
    "e_potential",
    "e_total",
    "momentum_x",
    "momentum_y",
    "momentum_z",
    "angular_momentum_z",
    "residual_max",
    "newton_iterations",
    "min_jacobian",
]

DIMS = (2, 3)
"""The values of a solid scene's ``--dim``."""

CHECKS: dict[str, Number] = {"dx": POSITIVE, "hourglass": NON_NEGATIVE}
"""What the options every solid scene shares accept (:class:`~hpm_rs.flags.Number`); a
scene's own are in its :attr:`SolidSceneSpec.checks`."""

_HELP = {
    "hourglass": "dimensionless hourglass stiffness kappa, 0 = off",
    "material": "constitutive model",
    "integrator": "time integrator: RATTLE (Störmer–Verlet for compressible materials) or "
    "its fourth-order Yoshida composition",
}


def whole(n: float) -> int:
    """A particle count (``inf`` from a bad spacing becomes a count no machine holds)."""
    return int(min(n, 2.0**62)) + 1


def series(rows: list[dict[str, float]], key: str) -> NDArray[np.float64]:
    return np.array([r[key] for r in rows], dtype=np.float64)


def line_plot(
    out: Path,
    name: str,
    x: NDArray[Any],
    ys: dict[str, NDArray[Any]],
    xlabel: str,
    ylabel: str,
    title: str,
) -> str:
    """One figure of one or more lines, written to ``out / name``."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    for label, y in ys.items():
        ax.plot(x, y, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if len(ys) > 1:
        ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    return name


class SolidSceneSpec(SceneSpec):
    """A solid scene. A subclass sets :attr:`own` (its options and their defaults),
    :attr:`samples`, the material and the builder; the rest is shared."""

    own: ClassVar[dict[str, Any]] = {}
    """The scene's own options and defaults (one flag each)."""
    help: ClassVar[dict[str, str]] = {}
    """Help texts of the scene's own options."""
    checks: ClassVar[dict[str, Number]] = {}
    """What each numeric option of :attr:`own` accepts, beyond the shared :data:`CHECKS`
    (every numeric option declares one: its flag's type and check)."""
    extra_columns: ClassVar[list[str]] = []
    samples: int = 400
    title: str = ""

    def __init__(self) -> None:
        self.default_output_every = self.default_t_end / self.samples
        self.default_dt = self.step_for(dict(self.own))

    # ---- what a subclass provides --------------------------------------------------------

    def material(self, params: dict[str, Any]) -> Material:
        raise NotImplementedError

    def make(self, **options: Any) -> ElasticSimulation:
        """The simulation from the scene's own options, ``dt`` and ``threads``."""
        raise NotImplementedError

    def context(self, sim: ElasticSimulation, params: dict[str, Any]) -> dict[str, Any]:
        return {}

    def row(self, sim: ElasticSimulation, ctx: dict[str, Any]) -> dict[str, float]:
        return {}

    def summary(
        self, sim: ElasticSimulation, ctx: dict[str, Any], rows: list[dict[str, float]]
    ) -> dict[str, Any]:
        return {}

    def figures(
        self, out: Path, rows: list[dict[str, float]], summary: dict[str, Any]
    ) -> list[str]:
        return []

    # ---- the scene contract ---------------------------------------------------------------

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        for key, default in self.own.items():
            flag = "--" + key.replace("_", "-")
            text = f"{self.help.get(key, _HELP.get(key, key))} ({default})"
            if key == "material":
                parser.add_argument(flag, choices=MATERIAL_NAMES, default=default, help=text)
            elif key == "integrator":
                parser.add_argument(flag, choices=INTEGRATORS, default=default, help=text)
            elif key == "dim":
                parser.add_argument(flag, type=int, choices=DIMS, default=default, help=text)
            elif isinstance(default, str):
                parser.add_argument(flag, default=default, help=text)
            else:
                check = {**CHECKS, **self.checks}.get(key)
                if check is None:
                    raise TypeError(f"{self.name}: the option {key!r} declares no check")
                parser.add_argument(flag, type=check, default=default, help=text)
        parser.epilog = (
            f"Without --dt the step is {CFL} dx / c for the chosen --dx and material "
            f"({self.default_dt:.3g} s at the defaults)."
        )

    def parameters(self, args: argparse.Namespace) -> dict[str, Any]:
        return {k: getattr(args, k) for k in self.own}

    def step_for(self, params: dict[str, Any]) -> float:
        p = {**self.own, **{k: v for k, v in params.items() if v is not None}}
        return CFL * float(p["dx"]) / self.material(p).wave_speed

    def _options(self, params: dict[str, Any]) -> dict[str, Any]:
        opts = {k: params[k] for k in self.own if params.get(k) is not None}
        opts["dt"] = params["dt"]
        opts["threads"] = int(params.get("threads", 0) or 0)
        return opts

    def build(self, params: dict[str, Any]) -> ElasticSimulation:
        return self.make(**self._options(params))

    def start(self, sim: Any, params: dict[str, Any]) -> Any:
        return self.context(sim, {**self.own, **self._options(params)})

    def columns(self, sim: Any, params: dict[str, Any]) -> list[str]:
        return ["t", *BASE_COLUMNS, *self.extra_columns]

    def sample(self, sim: Any, params: dict[str, Any], ctx: Any) -> dict[str, float]:
        d = sim.last_diagnostics()
        row = {k: float(d[k]) for k in BASE_COLUMNS[1:]}
        row.update({"t": float(sim.time), "step": float(sim.step_count)})
        row.update(self.row(sim, ctx))
        return row

    def energy_scale(self, sim: Any, params: dict[str, Any]) -> float:
        d = dict(sim.last_diagnostics())
        return max(abs(float(d["e_total"])), float(d["e_kinetic"]))

    def snapshot_times(self, params: dict[str, Any]) -> tuple[float, ...]:
        return (float(params["t_end"]),)

    def snapshot(self, sim: Any, params: dict[str, Any], t_nominal: float) -> dict[str, Any]:
        return {
            "t": float(sim.time),
            "t_nominal": float(t_nominal),
            "positions": np.array(sim.positions, copy=True),
            "body": np.array(sim.body, copy=True),
            "prescribed": np.array(sim.prescribed, copy=True),
        }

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
        e = series(rows, "e_total")
        scale = max(abs(e[0]), float(series(rows, "e_kinetic").max()), 1e-300)
        info = sim.info()
        out = {
            "n_particles": sim.n_particles,
            "dt": sim.dt,
            "material": info["material"],
            "spacing": info["spacing"],
            "hourglass": info["hourglass"],
            "energy_initial": float(e[0]),
            "energy_error_max_rel": float(np.max(np.abs(e - e[0])) / scale),
            "residual_max": float(series(rows, "residual_max").max()),
            "min_jacobian": float(series(rows, "min_jacobian").min()),
        }
        out.update(self.summary(sim, ctx, rows))
        return out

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
        clean = {k: v for k, v in summary.items() if not (isinstance(v, float) and math.isnan(v))}
        t = series(rows, "t")
        cols = ("e_kinetic", "e_strain", "e_hourglass", "e_potential", "e_total")
        energy = line_plot(
            out,
            "energy.png",
            t,
            {c: series(rows, c) for c in cols},
            "t (s)",
            "energy (J; per metre of thickness in 2D)",
            "energies",
        )
        written = [*self.figures(out, rows, clean), energy]
        if snapshots:
            written.append(self._final(out, snapshots[-1]))
        return written

    def _final(self, out: Path, snap: dict[str, Any]) -> str:
        from matplotlib.figure import Figure

        q = np.asarray(snap["positions"])
        colour = np.where(np.asarray(snap["prescribed"], dtype=bool), -1, snap["body"])
        fig = Figure(figsize=(6, 5))
        ax = fig.add_subplot()
        ax.scatter(q[:, 0], q[:, 1], c=colour, s=4, cmap="viridis")
        ax.set_aspect("equal")
        ax.set_title(f"{self.title or self.name}, t = {float(snap['t']):.4g} s")
        fig.tight_layout()
        fig.savefig(out / "final.png", dpi=110)
        return "final.png"
