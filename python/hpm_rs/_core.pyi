"""Type stubs of the compiled extension ``hpm_rs._core`` (Rust, PyO3)."""

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .options import ElasticOptions, FluidOptions

__version__: str

class SimulationError(RuntimeError):
    """A step failed; the simulation stays at its last good state."""

class ConvergenceError(SimulationError):
    """Newton-Raphson for the position constraints did not converge."""

class SolverError(SimulationError):
    """A sparse factorisation or iterative solve failed."""

class NonFiniteError(SimulationError):
    """The state became NaN or infinite."""

class Simulation:
    """An incompressible Hamiltonian particle fluid advanced by RATTLE.

    Particles are given in any order; every per-particle array returned is in that order.
    ``kinds``: 0 = fluid (moves, carries one density constraint), 1 = wall (fixed).
    ``planar_walls``: ``(axis, position, side, layers)`` tuples; each is ``layers`` lattice
    layers of wall particles smeared uniformly along the other axes (side -1: the wall lies
    at coordinates below ``position``, +1: above), so the tangential momentum is an exact
    symmetry of the discrete Lagrangian.
    ``options``: the fluid's physics and solver (free surface, kernel, support, core
    repulsion, linear solver, precision, projection, …), a
    :class:`hpm_rs.options.FluidOptions`, whose fields' help says what each does; the core
    reads it field by field, by name. ``None`` takes the core's defaults, the same as
    ``FluidOptions()`` (``fluid_defaults()``); ``info()`` shows them.
    """

    def __init__(
        self,
        positions: ArrayLike,
        velocities: ArrayLike,
        masses: ArrayLike,
        kinds: ArrayLike,
        *,
        dt: float,
        spacing: float,
        box_lo: Sequence[float] | None = None,
        box_hi: Sequence[float] | None = None,
        periodic: Sequence[bool] | None = None,
        gravity: Sequence[float] | None = None,
        volumes: ArrayLike | None = None,
        planar_walls: Sequence[tuple[int, float, int, int]] | None = None,
        threads: int = 0,
        options: FluidOptions | None = None,
    ) -> None: ...
    @property
    def dim(self) -> int: ...
    @property
    def n_particles(self) -> int: ...
    @property
    def n_fluid(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def step_count(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def positions(self) -> NDArray[np.float64]: ...
    @property
    def velocities(self) -> NDArray[np.float64]: ...
    @property
    def masses(self) -> NDArray[np.float64]: ...
    @property
    def kinds(self) -> NDArray[np.int8]: ...
    @property
    def pressure(self) -> NDArray[np.float64]:
        """The raw multipliers λ (Pa; fluid, walls 0): exact, what the dynamics uses, speckled
        by their force-free (checkerboard) component."""
    @property
    def pressure_smoothed(self) -> NDArray[np.float64]:
        """Kernel-smoothed pressure for viewing (Pa; fluid, walls 0): the Shepard-normalised
        kernel average of ``pressure`` over the fluid neighbours within the support."""
    @property
    def density(self) -> NDArray[np.float64]: ...
    @property
    def rest_density(self) -> NDArray[np.float64]: ...
    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps with the GIL released; Ctrl-C stops between steps."""
    def state(self) -> dict[str, object]:
        """The full dynamic state (arrays and scalars) for a checkpoint."""
    def load_state(self, state: Mapping[str, object]) -> None:
        """Restore ``state()`` of a simulation of the same scene and parameters; the run
        continues bit for bit. Raises ``ValueError`` if it does not fit."""
    def zero_momenta(self) -> None:
        """Set every momentum to zero."""
    def kinetic_energy(self) -> float:
        """Kinetic energy of the fluid particles, J."""
    def relax(self, steps: int) -> int:
        """Particle relaxation by kinetic damping: ``steps`` steps (GIL released, Ctrl-C
        stops between steps), with every momentum zeroed whenever the kinetic energy has
        passed a maximum. Returns the number of resets."""
    def reverse_momenta(self) -> None:
        """Negate every momentum (time reversal: stepping on retraces the trajectory)."""
    def colour(self, points: ArrayLike) -> NDArray[np.float64]:
        """Kernel-smoothed fluid volume fraction ``sum_j V_j f(|x - q_j|)`` at ``points``."""
    def newton_matrix(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """The Newton matrix ``A = G M^-1 G^T`` (``G = dg/dq``; RATTLE solves with
        ``dt^2/2 A``) at the current configuration, as ``(indptr, indices, data)`` of a full
        symmetric CSR matrix, e.g. ``scipy.sparse.csr_matrix((data, indices, indptr))``.
        Row ``r`` is the ``r``-th fluid particle in the order of the constructor's arrays.
        An inactive constraint (unilateral modes) has an identity row and column."""
    def diagnostics(self) -> dict[str, NDArray[np.float64]]:
        """Per-step history since the start (or the last ``clear_diagnostics``)."""
    def last_diagnostics(self) -> dict[str, float]: ...
    def clear_diagnostics(self) -> None: ...
    def timers(self) -> dict[str, float]:
        """Accumulated wall time per phase in seconds."""
    def info(self) -> dict[str, object]:
        """Parameters and counters: dim, spacing, dt, support_radius, threads, every
        ``FluidOptions`` field (free_surface, kernel, support, rest_density, core_radius,
        core_pressure, core_shape, linear_solver, ordering, integrator, tolerance,
        max_newton, symbolic_reuse, solve_precision, refactor_newton, projection, skin), the
        solver's options under the core's names (``solver_defaults()``), gravity,
        n_particles, n_fluid, neighbor_rebuilds,
        factorizations, single_factorizations, single_factor_fallbacks, double_factor_retries
        (steps redone with a double-precision factor after a Newton failure with a
        single-precision one, since built or loaded), symbolic_analyses,
        matrix_rows, matrix_nnz, factor_nnz, box_lo, box_hi, periodic, and slab_thickness
        (3D slabs)."""

def solver_defaults() -> dict[str, object]:
    """The core's solver options' defaults (``SolverOptions``) under the core's names: the
    one set every simulation, the command line and the Python helpers take."""

def fluid_defaults() -> dict[str, object]:
    """The defaults of every ``FluidOptions`` field, from the core (``Config::new``): what
    a ``Simulation`` without ``options`` runs with."""

def elastic_defaults() -> dict[str, object]:
    """The defaults of every ``ElasticOptions`` field, from the core
    (``SolverOptions::default``): what an ``ElasticSimulation`` without ``options`` runs
    with."""

class ElasticSimulation:
    """Hyperelastic Hamiltonian particle bodies, 2D (plane strain) or 3D.

    Total Lagrangian: the given positions are the reference configuration and each
    particle's reference neighbours (within its body, radius ``support * spacing``) are
    found once. Compressible materials (``"stvk"``, ``"neo_hookean"``) advance by
    Störmer-Verlet; ``"incompressible_neo_hookean"`` by RATTLE with ``J_i - 1 = 0`` on
    every free particle. ``body``: integer body id per particle (elastic coupling only
    within a body, repulsive contact between bodies). ``prescribed``: particles that
    move with their initial velocity forever (zero: clamped). ``walls``: ``(normal,
    offset)`` pairs; particles are pushed back into ``normal . x >= offset``.
    ``hourglass``: dimensionless stiffness of the zero-energy-mode energy (0: off).
    ``options``: the integrator and the Newton iteration, a
    :class:`hpm_rs.options.ElasticOptions` read field by field, by name; ``None`` takes
    the core's defaults, the same as ``ElasticOptions()`` (``elastic_defaults()``).
    """

    def __init__(
        self,
        positions: ArrayLike,
        velocities: ArrayLike,
        masses: ArrayLike,
        *,
        dt: float,
        spacing: float,
        material: str = "neo_hookean",
        density: float,
        youngs_modulus: float,
        poisson_ratio: float,
        body: ArrayLike | None = None,
        prescribed: ArrayLike | None = None,
        gravity: Sequence[float] | None = None,
        support: float = 2.5,
        kernel: str = "wendland_c2",
        hourglass: float = 0.1,
        contact_stiffness: float | None = None,
        contact_distance: float = 1.0,
        walls: Sequence[tuple[Sequence[float], float]] | None = None,
        threads: int = 0,
        options: ElasticOptions | None = None,
    ) -> None: ...
    @property
    def dim(self) -> int: ...
    @property
    def n_particles(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def step_count(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def positions(self) -> NDArray[np.float64]: ...
    @property
    def velocities(self) -> NDArray[np.float64]: ...
    @property
    def masses(self) -> NDArray[np.float64]: ...
    @property
    def volumes(self) -> NDArray[np.float64]: ...
    @property
    def body(self) -> NDArray[np.int64]: ...
    @property
    def prescribed(self) -> NDArray[np.bool_]: ...
    @property
    def multipliers(self) -> NDArray[np.float64]:
        """Multipliers of ``J_i - 1 = 0`` (one per free particle; empty if unconstrained)."""
    @property
    def jacobians(self) -> NDArray[np.float64]:
        """``J_i = det F_i`` at the current positions."""
    @property
    def deformation_gradients(self) -> NDArray[np.float64]:
        """``F_i``, shape (N, D, D)."""
    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps with the GIL released; Ctrl-C stops between steps. A failed
        step raises a ``SimulationError`` subclass and leaves the last good state."""
    def zero_momenta(self) -> None:
        """Set every momentum to zero."""
    def kinetic_energy(self) -> float:
        """Kinetic energy of the particles, J."""
    def relax(self, steps: int) -> int:
        """Relaxation by kinetic damping over ``steps`` steps; returns the number of resets."""
    def reverse_momenta(self) -> None:
        """Negate every momentum (time reversal: stepping on retraces the trajectory)."""
    def potential_and_gradient(self, positions: ArrayLike) -> tuple[float, NDArray[np.float64]]:
        """Total potential ``U(q)`` and ``dU/dq`` at ``positions`` (state unchanged)."""
    def state(self) -> dict[str, NDArray[np.float64] | float | int]:
        """positions, momenta, multipliers, step_count, time."""
    def load_state(self, state: dict[str, NDArray[np.float64] | float | int]) -> None:
        """Restore a ``state()``; the continuation is bitwise identical."""
    def diagnostics(self) -> dict[str, NDArray[np.float64]]:
        """Per-step history from step 0: step, time, e_kinetic, e_strain, e_hourglass,
        e_potential (gravity, contact, walls), e_total, momentum_{x,y,z},
        angular_momentum_{x,y,z}, momentum and angular_momentum (n, 3), residual_max
        (max |J - 1|), newton_iterations, contact_pairs, min_jacobian."""
    def last_diagnostics(self) -> dict[str, float]:
        """The current state's diagnostics as scalars (momentum_x, … per axis)."""
    def clear_diagnostics(self) -> None: ...
    def timers(self) -> dict[str, float]:
        """Accumulated wall time per phase in seconds."""
    def info(self) -> dict[str, object]:
        """Material constants, discretisation, solver statistics (matrix_rows is 0 and
        constrained False when no constraint solver was built)."""
