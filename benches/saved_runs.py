"""Reading the parameters of run folders saved by older builds (the benches that replay
them import this)."""

from __future__ import annotations

from typing import Any

from hpm_rs import scenes


def run_parameters(saved: dict[str, Any]) -> dict[str, Any]:
    """The parameters of a saved standing-wave run in the present keys: the scene's
    defaults, then the saved ones. Folders written before the options were gathered in
    ``hpm_rs.options.FluidOptions`` name the linear solver ``solver``, and those written
    before ``solve_precision`` and ``skin`` existed ran with ``"single"`` and 0.3."""
    params = scenes.SCENES["standing-wave"].defaults()
    params.update({"solve_precision": "single", "skin": 0.3})
    params.update(saved)
    solver = params.pop("solver", None)
    if solver is not None and "linear_solver" not in saved:
        params["linear_solver"] = solver
    return params
