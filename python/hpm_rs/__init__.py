"""hpm_rs: the Hamiltonian particle method of Suzuki & Koshizuka for incompressible
free-surface flow and nonlinear elastic solids, with a Rust core (``hpm_rs._core``) and a
Python front.

* :class:`Simulation` — the particle fluid advanced by RATTLE (compiled extension);
* :class:`ElasticSimulation` — hyperelastic particle solids (Verlet / RATTLE);
* :mod:`hpm_rs.options` — every shared option and its one default
  (:class:`~hpm_rs.options.FluidOptions`, :class:`~hpm_rs.options.ElasticOptions`: the
  simulations' ``options``; :class:`~hpm_rs.options.RunOptions`);
* :mod:`hpm_rs.scenes` — the built-in scenes and their builders
  (``standing_wave_simulation``, ``dam_break_simulation``, …), the one registry
  ``SCENES`` and scene files (``load_scene``);
* :mod:`hpm_rs.solids` — materials and body builders for elastic solids;
* :mod:`hpm_rs.analysis` — wave theory and the nonlinear reference, the free-surface
  estimator, the thin-plate theory;
* :func:`run_scene` — run a built-in scene into a folder as ``hpm-rs run`` does;
* :func:`load` — a run's frames and diagnostics (HDF5 or VTK) as numpy arrays;
* ``hpm-rs`` / ``python -m hpm_rs`` — the command line (:mod:`hpm_rs.cli`).
"""

# The extension first: the package is useless without it.
from ._core import (  # noqa: I001
    ConvergenceError,
    ElasticSimulation,
    NonFiniteError,
    Simulation,
    SimulationError,
    SolverError,
    __version__,
)
from . import analysis, options, scenes, solids
from .io.frames import RunData, load
from .options import ElasticOptions, FluidOptions, RunOptions
from .run.runner import RunFailed, run_scene

__all__ = [
    "ConvergenceError",
    "ElasticOptions",
    "ElasticSimulation",
    "FluidOptions",
    "NonFiniteError",
    "RunData",
    "RunFailed",
    "RunOptions",
    "Simulation",
    "SimulationError",
    "SolverError",
    "__version__",
    "analysis",
    "load",
    "options",
    "run_scene",
    "scenes",
    "solids",
]
