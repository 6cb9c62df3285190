//! A fluid simulation advanced by RATTLE (paper §2(4)).
//!
//! One step, with `F = −∇U` (gravity), `A(q) = G(q) M⁻¹ G(q)ᵀ`:
//! 1. `p* = pⁿ + Δt/2 F`, `q* = qⁿ + Δt M⁻¹ p*`;
//! 2. Newton–Raphson for `λ^{n+1/2}`: `g(q* − Δt²/2 M⁻¹ G(qⁿ)ᵀ λ) = 0`, with the Newton
//!    matrix `Δt²/2 A(qⁿ)` (a quasi-Newton: the exact Jacobian is `G(q^{n+1}) M⁻¹ G(qⁿ)ᵀ`,
//!    which differs by O(Δt)); the factorisation of `A(qⁿ)` comes from the previous step;
//! 3. `p^{n+1/2} = p* − Δt/2 G(qⁿ)ᵀ λ^{n+1/2}`, `q^{n+1}` from the last Newton iterate;
//! 4. factorise `A(q^{n+1})` and solve for `λ^{n+1}` so that
//!    `G(q^{n+1}) M⁻¹ p^{n+1} = 0` with `p^{n+1} = p^{n+1/2} + Δt/2 F − Δt/2 G(q^{n+1})ᵀ λ^{n+1}`.
//!
//! Everything is computed into scratch and committed only when the step succeeded, so a
//! failed step leaves the simulation at its last good state.

use crate::diagnostics::{timed, PhaseTimers, StepDiagnostics};
use crate::domain::Domain;
use crate::error::{invalid, HpmError, Result};
use crate::fluid::{
    assemble_newton_matrix, newton_diagonal, newton_pattern, CoreRepulsion, FluidModel, Geometry,
    PlanarWall,
};
use crate::kernel::{Kernel, KernelKind};
use crate::neighbors::{CellScratch, NeighborList};
use crate::ordering::{self, nested_dissection};
use crate::solver::{
    Anderson, Bicgstab, Cholesky, FactorOrdering, LinearSolverKind, Pcg, Stopping, SymmetricMatrix,
};
use crate::Vector;
use faer::Par;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

/// How the free surface is treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FreeSurface {
    /// `ρ0_i = ρ_i(q⁰)`: every particle keeps its own initial density (smooth manifold).
    Reference,
    /// `ρ_i ≤ ρ0`, `λ_i ≥ 0`, complementarity; for flows whose topology changes.
    Unilateral,
    /// `ρ_i ≤ ρ0_i = ρ_i(q⁰)`, `λ_i ≥ 0`, complementarity: the reference densities of
    /// [`FreeSurface::Reference`] (every particle starts on its constraint, so the motion is
    /// the reference mode's while the fluid stays together), with the unilateral mode's
    /// release of a particle whose multiplier would pull, e.g. a drop leaving a crest.
    ReferenceUnilateral,
}

impl FreeSurface {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "reference" => Ok(Self::Reference),
            "unilateral" => Ok(Self::Unilateral),
            "reference-unilateral" => Ok(Self::ReferenceUnilateral),
            other => invalid(format!(
                "unknown free-surface mode {other:?}; expected \"reference\", \"unilateral\" \
                 or \"reference-unilateral\""
            )),
        }
    }
    /// Whether constraints are inequalities with an active set.
    pub fn is_unilateral(self) -> bool {
        matches!(self, Self::Unilateral | Self::ReferenceUnilateral)
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Unilateral => "unilateral",
            Self::ReferenceUnilateral => "reference-unilateral",
        }
    }
}

/// Parameters of a simulation.
#[derive(Clone, Debug)]
pub struct Config<const D: usize> {
    /// Time step.
    pub dt: f64,
    /// Gravitational acceleration.
    pub gravity: Vector<D>,
    /// Initial particle spacing (sets the kernel radius and the default volumes).
    pub spacing: f64,
    pub kernel: KernelKind,
    /// Kernel support radius in units of `spacing`.
    pub support: f64,
    /// Newton tolerance on `max_i |g_i|/V_i`.
    pub tolerance: f64,
    pub max_newton: usize,
    pub free_surface: FreeSurface,
    /// Rest density for the unilateral mode (default: the largest initial fluid density).
    pub rest_density: Option<f64>,
    pub linear_solver: LinearSolverKind,
    /// Fill-reducing ordering of the Cholesky factor.
    pub ordering: FactorOrdering,
    /// Verlet skin as a fraction of the support radius.
    pub skin: f64,
    /// Relative tolerance of the momentum-projection solve (PCG).
    pub projection_tolerance: f64,
    /// Relative tolerance of each Newton linear solve when no factor is kept (`cg`).
    pub newton_cg_tolerance: f64,
    pub cg_max_iterations: usize,
    /// Lagged Cholesky: refactorise when a step needed more Newton iterations than this…
    /// The default, 0, refactorises at `q^{n+1}` after every step that iterated: a stale
    /// factor costs the projection about a dozen extra PCG iterations, more than one
    /// (tree-parallel) factorisation (measured in `docs/method.md`, "Refactorisation policy").
    pub refactor_newton: u32,
    /// …or more projection PCG iterations than this…
    pub refactor_cg: u32,
    /// …or the factor is this many steps old.
    pub refactor_max_age: u64,
    /// Neighbour-list rebuilds across which the Cholesky factor's sparsity pattern and
    /// symbolic analysis are kept (0: analyse again after every rebuild). Pairs that entered
    /// the support since the analysis are left out of the factor, which only the Newton
    /// matrix and the preconditioner see; the solves use the exact operator.
    pub symbolic_reuse: u64,
    /// Run the Cholesky solves (Newton directions, projection preconditioner) in single
    /// precision on a rounded copy of the factor. The factorisation, the residuals and the
    /// projection's operator stay in double precision.
    pub single_precision_solves: bool,
    /// Run the tree-parallel Cholesky factorisation itself in single precision (the solves
    /// then run in single precision too). A factorisation that meets a non-positive pivot
    /// in single precision is redone in double precision, and a step whose Newton iteration
    /// fails with a single-precision factor is redone once with a double-precision one. The
    /// residuals and the projection's operator stay in double precision.
    pub single_precision_factor: bool,
    /// Worker threads (0: all cores).
    pub threads: usize,
    pub integrator: Integrator,
    /// Anderson-acceleration window of the Newton iteration (0: plain quasi-Newton).
    pub anderson: usize,
    /// Newton iterations after which the exact (nonsymmetric) Jacobian is used.
    pub exact_newton_after: usize,
    /// Radius of the core repulsion in units of `spacing` (0: off), see
    /// [`crate::fluid::CoreRepulsion`].
    pub core_radius: f64,
    /// Pressure scale of the core repulsion (Pa in SI units; 0: off).
    pub core_pressure: f64,
    /// The core's smooth profile `(1 − r²/r_c²)⁴` instead of `(1 − r/r_c)⁴`.
    pub core_smooth: bool,
}

impl<const D: usize> Config<D> {
    /// Defaults for a given spacing and time step.
    pub fn new(spacing: f64, dt: f64) -> Self {
        Self {
            dt,
            gravity: Vector::<D>::zeros(),
            spacing,
            kernel: KernelKind::WendlandC2,
            support: 2.5,
            tolerance: 1e-10,
            max_newton: 50,
            free_surface: FreeSurface::Reference,
            rest_density: None,
            linear_solver: LinearSolverKind::Cholesky,
            ordering: FactorOrdering::NestedDissection,
            skin: 0.3,
            projection_tolerance: 1e-12,
            newton_cg_tolerance: 1e-3,
            cg_max_iterations: 5000,
            refactor_newton: 0,
            refactor_cg: 12,
            refactor_max_age: 200,
            symbolic_reuse: 1,
            single_precision_solves: true,
            single_precision_factor: false,
            integrator: Integrator::Rattle,
            anderson: 4,
            exact_newton_after: 10,
            threads: 0,
            core_radius: 0.0,
            core_pressure: 0.0,
            core_smooth: false,
        }
    }

    fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return invalid(format!(
                "time step dt must be positive and finite, got {}",
                self.dt
            ));
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return invalid(format!(
                "spacing must be positive and finite, got {}",
                self.spacing
            ));
        }
        if !(self.support.is_finite() && self.support >= 1.0) {
            return invalid(format!(
                "kernel support radius must be at least one particle spacing, got {} spacings",
                self.support
            ));
        }
        if self.support > 20.0 {
            return invalid(format!(
                "kernel support of {} spacings is absurdly large",
                self.support
            ));
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return invalid("gravity must be finite");
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return invalid(format!(
                "Newton tolerance must lie in (0, 1), got {}",
                self.tolerance
            ));
        }
        if self.max_newton == 0 || self.max_newton > 10_000 {
            return invalid(format!(
                "max_newton must lie in 1..=10000, got {}",
                self.max_newton
            ));
        }
        // A step must be able to move particles within the skin: it cannot be zero.
        if !(self.skin.is_finite() && (0.02..=2.0).contains(&self.skin)) {
            return invalid(format!(
                "skin must lie in [0.02, 2] support radii, got {}",
                self.skin
            ));
        }
        for (name, v) in [
            ("projection_tolerance", self.projection_tolerance),
            ("newton_cg_tolerance", self.newton_cg_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return invalid(format!("{name} must lie in (0, 1), got {v}"));
            }
        }
        if self.cg_max_iterations == 0 {
            return invalid("cg_max_iterations must be positive");
        }
        if !(self.core_radius.is_finite() && (0.0..1.0).contains(&self.core_radius)) {
            return invalid(format!(
                "core radius must lie in [0, 1) particle spacings, got {}",
                self.core_radius
            ));
        }
        if !(self.core_pressure.is_finite() && self.core_pressure >= 0.0) {
            return invalid(format!(
                "core pressure must be finite and non-negative, got {}",
                self.core_pressure
            ));
        }
        if let Some(r) = self.rest_density {
            if !(r.is_finite() && r > 0.0) {
                return invalid(format!("rest density must be positive, got {r}"));
            }
        }
        Ok(())
    }
}

/// Particle kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Fluid,
    Wall,
}

/// Initial particle data, in the user's order.
#[derive(Clone, Debug)]
pub struct ParticleInput<const D: usize> {
    pub positions: Vec<Vector<D>>,
    pub velocities: Vec<Vector<D>>,
    pub masses: Vec<f64>,
    pub kinds: Vec<Kind>,
    /// Particle volumes `V_i` (default `spacing^D`).
    pub volumes: Option<Vec<f64>>,
}

/// Time integrators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// RATTLE (2nd order, symplectic, time-reversible).
    Rattle,
    /// Yoshida's triple jump of RATTLE: stages `w1 Δt, w0 Δt, w1 Δt` (4th order).
    Yoshida4,
}

impl Integrator {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "rattle" => Ok(Self::Rattle),
            "yoshida4" | "rattle4" => Ok(Self::Yoshida4),
            other => invalid(format!(
                "unknown integrator {other:?}; expected \"rattle\" or \"yoshida4\""
            )),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Rattle => "rattle",
            Self::Yoshida4 => "yoshida4",
        }
    }
}

/// Yoshida (1990): `w1 = 1/(2 − 2^{1/3})`, `w0 = 1 − 2 w1`.
const YOSHIDA4: [f64; 3] = [
    1.351_207_191_959_657_8,
    -1.702_414_383_919_315_5,
    1.351_207_191_959_657_8,
];

#[derive(Default, Clone, Copy)]
struct StageStats {
    newton: u32,
    solver: u32,
    sweeps: u32,
    rebuilt: bool,
}

/// The state of the fluid particles besides their positions.
#[derive(Clone)]
struct Dynamics<const D: usize> {
    /// Momenta of the fluid particles.
    p: Vec<Vector<D>>,
    /// `λ^{n+1/2}` of the last step (Newton warm start).
    lambda_half: Vec<f64>,
    /// `λ^{n−3/2}`, for the extrapolated warm start.
    lambda_half_prev: Vec<f64>,
    /// `λ^{n}`: the pressure from the last momentum projection.
    pressure: Vec<f64>,
    /// `λ^{n−1}`.
    pressure_prev: Vec<f64>,
    /// Which constraints are active (all of them in the reference mode).
    active: Vec<bool>,
}

/// What a composed step needs to roll back to.
struct SavedState<const D: usize> {
    q: Vec<Vector<D>>,
    dynamics: Dynamics<D>,
}

/// The preconditioner of the constraint solves.
enum Precond {
    /// Cholesky factor of `A(q_ref)` at an earlier configuration, refreshed when the
    /// iteration counts say it has gone stale (its symbolic analysis is redone with it,
    /// since the pattern is that of the pairs inside the support at `q_ref`).
    Cholesky {
        chol: Box<Cholesky>,
        matrix: SymmetricMatrix,
        age: u64,
        /// Neighbour-list rebuild count when the pattern was analysed.
        analysed_at: u64,
    },
    /// `diag(A(q))`, recomputed for every solve.
    Jacobi { inv_diag: Vec<f64> },
    /// Nothing built yet.
    Empty,
}

/// The configurations the Cholesky preconditioner was analysed and factorised at.
#[derive(Clone, Default)]
struct FactorRecord<const D: usize> {
    /// Mobile positions of the geometry the sparsity pattern was taken from.
    pattern_positions: Vec<Vector<D>>,
    /// Mobile positions of the geometry of the last numeric factorisation.
    factor_positions: Vec<Vector<D>>,
    /// Active set of the last numeric factorisation.
    factor_active: Vec<bool>,
}

/// How to rebuild the Cholesky preconditioner of a checkpoint exactly.
#[derive(Clone, Debug, PartialEq)]
pub struct FactorCheckpoint<const D: usize> {
    /// Mobile positions its sparsity pattern (and symbolic analysis) came from.
    pub pattern_positions: Vec<Vector<D>>,
    /// Mobile positions of its numeric factorisation.
    pub factor_positions: Vec<Vector<D>>,
    /// Active set of its numeric factorisation.
    pub factor_active: Vec<bool>,
    /// Steps since it was factorised.
    pub age: u64,
    /// Neighbour-list rebuilds since its pattern was analysed.
    pub rebuilds_since_analysis: u64,
}

/// Everything that determines the rest of a run: restoring it into a simulation built from
/// the same scene and parameters continues bit for bit as the uninterrupted run would.
/// Arrays cover the mobile (fluid) particles in the simulation's internal order.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint<const D: usize> {
    /// A hash of the scene and parameters; restoring into another scene is refused.
    pub fingerprint: u64,
    pub step: u64,
    pub time: f64,
    pub positions: Vec<Vector<D>>,
    pub momenta: Vec<Vector<D>>,
    pub lambda_half: Vec<f64>,
    pub lambda_half_prev: Vec<f64>,
    pub pressure: Vec<f64>,
    pub pressure_prev: Vec<f64>,
    pub active: Vec<bool>,
    pub rest_density: Vec<f64>,
    /// Positions the current geometry was computed at (unwrapped as they were).
    pub geometry_positions: Vec<Vector<D>>,
    /// Positions the current neighbour lists were built from.
    pub list_positions: Vec<Vector<D>>,
    pub rebuilds: u64,
    pub factorizations: u64,
    /// Of those, the ones made in single precision, and the single-precision ones that
    /// failed and were redone in double precision.
    pub single_factorizations: u64,
    pub single_factor_fallbacks: u64,
    /// Steps whose Newton iteration failed with a single-precision factor and was redone
    /// with a double-precision one.
    pub double_factor_retries: u64,
    pub symbolic_analyses: u64,
    pub refactor_due: bool,
    pub factor: Option<FactorCheckpoint<D>>,
}

/// Scratch for one step; reused, never reallocated while sizes hold.
#[derive(Default)]
struct Scratch<const D: usize> {
    q_star: Vec<Vector<D>>,
    q_new: Vec<Vector<D>>,
    p_half: Vec<Vector<D>>,
    p_new: Vec<Vector<D>>,
    force: Vec<Vector<D>>,
    rho: Vec<f64>,
    rhs: Vec<f64>,
    delta: Vec<f64>,
    lambda: Vec<f64>,
    mu: Vec<f64>,
    velocity: Vec<Vector<D>>,
    op_vec: Vec<Vector<D>>,
    op_x: Vec<f64>,
    saved_active: Vec<bool>,
}

/// The simulation: state, model, neighbour lists, linear solver and diagnostics.
pub struct Simulation<const D: usize> {
    config: Config<D>,
    model: FluidModel<D>,
    /// Internal index → user index.
    order: Vec<usize>,
    /// Positions of all particles (fluid first, then walls).
    q: Vec<Vector<D>>,
    /// Momenta, multipliers and the active set.
    dynamics: Dynamics<D>,
    all_active: bool,
    step: u64,
    time: f64,
    nl: NeighborList,
    cell_scratch: CellScratch,
    slot_owner: Vec<u32>,
    q_at_build: Vec<Vector<D>>,
    geom: Geometry<D>,
    geom_new: Geometry<D>,
    precond: Precond,
    /// How the Cholesky preconditioner was built, so that a checkpoint can rebuild it.
    factor_record: FactorRecord<D>,
    refactor_due: bool,
    pcg: Pcg,
    bicgstab: Bicgstab,
    anderson: Anderson,
    scratch: Scratch<D>,
    pool: Arc<rayon::ThreadPool>,
    /// Time step of the current RATTLE stage (`dt`, or a composition weight times it).
    stage_dt: f64,
    history: Vec<StepDiagnostics>,
    timers: PhaseTimers,
    rebuilds: u64,
    factorizations: u64,
    /// Factorisations made in single precision, and single-precision ones that failed and
    /// were redone in double precision.
    single_factorizations: u64,
    single_factor_fallbacks: u64,
    /// Steps whose Newton iteration failed with a single-precision factor and were redone
    /// with a double-precision one; and whether the current step is such a retry.
    double_factor_retries: u64,
    double_factor_for_step: bool,
    symbolic_analyses: u64,
}

/// Half kick by the forces of `U`: `p + Δt/2 (m g + F_core,i)`, the core repulsion's force
/// held by the geometry of the configuration (empty when it is off).
fn half_kick<const D: usize>(
    gravity: Vector<D>,
    dt: f64,
    geom: &Geometry<D>,
    i: usize,
    p: &Vector<D>,
    m: f64,
) -> Vector<D> {
    let p = p + gravity * (0.5 * dt * m);
    match geom.core_force.get(i) {
        Some(c) => p + c * (0.5 * dt),
        None => p,
    }
}

fn check_finite<const D: usize>(v: &[Vector<D>], what: &str, order: &[usize]) -> Result<()> {
    for (i, x) in v.iter().enumerate() {
        if !x.iter().all(|c| c.is_finite()) {
            return invalid(format!("{what} of particle {} are not finite", order[i]));
        }
    }
    Ok(())
}

/// `out = A x` with `A = P G_left M⁻¹ Gᵀ P + (I − P)`, `P` the active-constraint mask,
/// `G` at the configuration of `geom` and `G_left` at that of `geom_left` (the same for the
/// symmetric matrix; `G(q_k)` for the exact Newton Jacobian).
#[allow(clippy::too_many_arguments)]
fn apply_constraint_matrix<const D: usize>(
    model: &FluidModel<D>,
    nl: &NeighborList,
    geom: &Geometry<D>,
    geom_left: &Geometry<D>,
    active: &[bool],
    all_active: bool,
    x: &[f64],
    out: &mut [f64],
    tmp: &mut Vec<Vector<D>>,
    xm: &mut Vec<f64>,
) {
    let nm = model.n_mobile;
    tmp.resize(nm, Vector::<D>::zeros());
    let xs: &[f64] = if all_active {
        x
    } else {
        xm.resize(nm, 0.0);
        for i in 0..nm {
            xm[i] = if active[i] { x[i] } else { 0.0 };
        }
        xm
    };
    model.gradient_transpose(nl, geom, xs, tmp);
    tmp.par_iter_mut()
        .zip(model.mass.par_iter())
        .for_each(|(t, m)| *t /= *m);
    model.gradient_times(nl, geom_left, tmp, out);
    if !all_active {
        for i in 0..nm {
            if !active[i] {
                out[i] = x[i];
            }
        }
    }
}

/// `z = L⁻ᵀ L⁻¹ r` with the kept factor; inactive constraints pass through (identity rows).
fn apply_factor(chol: &mut Cholesky, active: &[bool], all_active: bool, r: &[f64], z: &mut [f64]) {
    z.copy_from_slice(r);
    chol.solve_in_place(z);
    if !all_active {
        for i in 0..z.len() {
            if !active[i] {
                z[i] = r[i];
            }
        }
    }
}

/// A rayon pool of `threads` workers (0: one per core), or a named error.
pub(crate) fn thread_pool(threads: usize) -> Result<rayon::ThreadPool> {
    let threads = if threads == 0 {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    } else {
        threads
    };
    if threads > 1024 {
        return invalid(format!("{threads} threads requested"));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| HpmError::InvalidInput(format!("cannot start {threads} threads: {e}")))
}

impl<const D: usize> Simulation<D> {
    /// Builds a simulation, validating every input.
    pub fn new(input: ParticleInput<D>, domain: Domain<D>, config: Config<D>) -> Result<Self> {
        Self::with_planar_walls(input, domain, config, Vec::new())
    }

    /// As [`Simulation::new`], with planar walls `(axis, position, side, layers)`; their
    /// particles weigh the mean fluid mass and sit at the configured spacing.
    pub fn with_planar_walls(
        input: ParticleInput<D>,
        domain: Domain<D>,
        config: Config<D>,
        walls: Vec<(usize, f64, i32, usize)>,
    ) -> Result<Self> {
        config.validate()?;
        let n = input.positions.len();
        if input.velocities.len() != n || input.masses.len() != n || input.kinds.len() != n {
            return invalid(format!(
                "particle arrays disagree in length: {} positions, {} velocities, {} masses, {} kinds",
                n,
                input.velocities.len(),
                input.masses.len(),
                input.kinds.len()
            ));
        }
        if let Some(v) = &input.volumes {
            if v.len() != n {
                return invalid(format!("{} volumes for {} particles", v.len(), n));
            }
        }
        // Fluid first, then walls; stable within each kind.
        let mut order: Vec<usize> = (0..n).filter(|&i| input.kinds[i] == Kind::Fluid).collect();
        let n_mobile = order.len();
        if n_mobile == 0 {
            return invalid("the scene has no fluid particles");
        }
        order.extend((0..n).filter(|&i| input.kinds[i] == Kind::Wall));
        let mut q: Vec<Vector<D>> = order.iter().map(|&i| input.positions[i]).collect();
        let vel: Vec<Vector<D>> = order[..n_mobile]
            .iter()
            .map(|&i| input.velocities[i])
            .collect();
        let mass: Vec<f64> = order.iter().map(|&i| input.masses[i]).collect();
        check_finite(&q, "positions", &order)?;
        check_finite(&vel, "velocities", &order)?;
        for (i, &m) in mass.iter().enumerate() {
            if !(m.is_finite() && m > 0.0) {
                return invalid(format!(
                    "mass of particle {} must be positive and finite, got {m}",
                    order[i]
                ));
            }
        }
        let default_volume = config.spacing.powi(D as i32);
        let volume: Vec<f64> = match &input.volumes {
            Some(v) => order[..n_mobile].iter().map(|&i| v[i]).collect(),
            None => vec![default_volume; n_mobile],
        };
        for (i, &v) in volume.iter().enumerate() {
            if !(v.is_finite() && v > 0.0) {
                return invalid(format!(
                    "volume of particle {} must be positive and finite, got {v}",
                    order[i]
                ));
            }
        }
        for (i, x) in q.iter().enumerate() {
            if !domain.contains_periodic(x) {
                return invalid(format!(
                    "particle {} at {:?} lies outside the periodic box [{:?}, {:?})",
                    order[i],
                    x.as_slice(),
                    domain.lo.as_slice(),
                    domain.hi.as_slice()
                ));
            }
        }
        for a in 0..D {
            if domain.periodic[a] && config.gravity[a] != 0.0 {
                return invalid(format!(
                    "gravity has a component along periodic axis {a}: the potential energy would \
                     not be single-valued"
                ));
            }
        }
        let mean_mass = mass[..n_mobile].iter().sum::<f64>() / n_mobile as f64;
        let mut planar_walls = Vec::new();
        for (axis, position, side, layers) in walls {
            if axis >= D {
                return invalid(format!(
                    "planar wall axis {axis} out of range for {D} dimensions"
                ));
            }
            if domain.periodic[axis] {
                return invalid(format!("planar wall normal to periodic axis {axis}"));
            }
            if !position.is_finite() || (side != 1 && side != -1) || layers == 0 || layers > 64 {
                return invalid(format!(
                    "planar wall needs a finite position, side ±1 and 1..=64 layers, got \
                     ({axis}, {position}, {side}, {layers})"
                ));
            }
            // The wall's first layer of (smeared) particles lies half a spacing inside its
            // plane. A fluid particle may sink a little past the plane (its density field is
            // smooth there, and a relaxed or running fluid does so), but one at or beyond the
            // first layer is inside the wall.
            let first_layer = position + side as f64 * 0.5 * config.spacing;
            for (i, x) in q[..n_mobile].iter().enumerate() {
                if (x[axis] - first_layer) * side as f64 >= 0.0 {
                    return invalid(format!(
                        "fluid particle {} at {:?} lies inside the planar wall at x[{axis}] = \
                         {position} (at or beyond its first layer, x[{axis}] = {first_layer})",
                        order[i],
                        x.as_slice()
                    ));
                }
            }
            planar_walls.push(PlanarWall {
                axis,
                position,
                side: side as f64,
                layers,
                spacing: config.spacing,
                mass: mean_mass,
            });
        }
        for x in q.iter_mut() {
            *x = domain.wrap(*x);
        }
        let kernel = Kernel::<D>::new(config.kernel, config.support * config.spacing)?;
        let pool = thread_pool(config.threads)?;
        let p: Vec<Vector<D>> = vel.iter().zip(&mass).map(|(v, m)| v * *m).collect();
        let model = FluidModel {
            kernel,
            domain,
            mass,
            n_mobile,
            volume,
            rho0: vec![0.0; n_mobile],
            planar_walls,
            core: (config.core_radius > 0.0 && config.core_pressure > 0.0).then_some(
                CoreRepulsion {
                    radius: config.core_radius * config.spacing,
                    pressure: config.core_pressure,
                    smooth: config.core_smooth,
                },
            ),
        };
        let config_anderson = config.anderson;
        let mut sim = Self {
            config,
            model,
            order,
            q,
            dynamics: Dynamics {
                p,
                lambda_half: vec![0.0; n_mobile],
                lambda_half_prev: vec![0.0; n_mobile],
                pressure: vec![0.0; n_mobile],
                pressure_prev: vec![0.0; n_mobile],
                active: vec![true; n_mobile],
            },
            all_active: true,
            step: 0,
            time: 0.0,
            nl: NeighborList::default(),
            cell_scratch: CellScratch::default(),
            slot_owner: Vec::new(),
            q_at_build: Vec::new(),
            geom: Geometry::default(),
            geom_new: Geometry::default(),
            precond: Precond::Empty,
            factor_record: FactorRecord::default(),
            refactor_due: true,
            pcg: Pcg::default(),
            bicgstab: Bicgstab::default(),
            anderson: Anderson::new(config_anderson),
            scratch: Scratch::default(),
            pool: Arc::new(pool),
            stage_dt: 0.0,
            history: Vec::new(),
            timers: PhaseTimers::default(),
            rebuilds: 0,
            factorizations: 0,
            single_factorizations: 0,
            single_factor_fallbacks: 0,
            double_factor_retries: 0,
            double_factor_for_step: false,
            symbolic_analyses: 0,
        };
        sim.stage_dt = sim.config.dt;
        let pool = sim.pool.clone();
        pool.install(|| sim.initialise())?;
        Ok(sim)
    }

    fn initialise(&mut self) -> Result<()> {
        self.rebuild_neighbors()?;
        // Coincident particles make ρ's gradient undefined: reject them.
        let tiny = 1e-6 * self.config.spacing;
        for i in 0..self.model.n_mobile {
            for s in self.nl.range(i) {
                let j = self.nl.index[s] as usize;
                if j != i {
                    let r = self.model.domain.min_image(self.q[j] - self.q[i]).norm();
                    if r < tiny {
                        return invalid(format!(
                            "particles {} and {} coincide (distance {r:e})",
                            self.order[i], self.order[j]
                        ));
                    }
                }
            }
        }
        let nm = self.model.n_mobile;
        self.model.rho0 = vec![1.0; nm];
        let mut rho = vec![0.0; nm];
        self.model.density(&self.q, &self.nl, &mut rho);
        match self.config.free_surface {
            // Each particle keeps its own initial density (as an equality or a bound).
            FreeSurface::Reference | FreeSurface::ReferenceUnilateral => {
                self.model.rho0.copy_from_slice(&rho)
            }
            FreeSurface::Unilateral => {
                let rest = self
                    .config
                    .rest_density
                    .unwrap_or_else(|| rho.iter().cloned().fold(0.0, f64::max));
                for (i, &r) in rho.iter().enumerate() {
                    if r > rest * (1.0 + 1e-9) {
                        return invalid(format!(
                            "particle {} starts compressed: density {r} above the rest density {rest}",
                            self.order[i]
                        ));
                    }
                }
                self.model.rho0 = vec![rest; nm];
                for (a, &r) in self.dynamics.active.iter_mut().zip(&rho) {
                    *a = r >= rest * (1.0 - self.config.tolerance);
                }
                self.all_active = self.dynamics.active.iter().all(|&a| a);
            }
        }
        let mut geom = std::mem::take(&mut self.geom);
        self.model
            .geometry(&self.q, &self.nl, &self.slot_owner, &mut geom);
        self.geom = geom;
        self.ensure_preconditioner(false)?;
        // Put the initial momenta on the tangent space (RATTLE's phase space T*M) …
        let dt = self.config.dt;
        let gravity = self.config.gravity;
        let v: Vec<Vector<D>> = (0..nm)
            .map(|i| self.dynamics.p[i] / self.model.mass[i])
            .collect();
        let mut b = vec![0.0; nm];
        self.model.gradient_times(&self.nl, &self.geom, &v, &mut b);
        self.mask(&mut b);
        if b.iter().any(|x| *x != 0.0) {
            let mut mu = vec![0.0; nm];
            self.projection_solve(false, &b, &mut mu)?;
            let mut f = vec![Vector::<D>::zeros(); nm];
            self.model
                .gradient_transpose(&self.nl, &self.geom, &mu, &mut f);
            for i in 0..nm {
                self.dynamics.p[i] -= f[i];
            }
        }
        // … and take the multiplier that keeps a half kick of gravity tangent as the
        // initial pressure and Newton warm start (hydrostatic for a fluid at rest).
        let g: Vec<Vector<D>> = (0..nm)
            .map(|i| {
                let g = gravity * (0.5 * dt);
                match self.geom.core_force.get(i) {
                    Some(c) => g + c * (0.5 * dt / self.model.mass[i]),
                    None => g,
                }
            })
            .collect();
        self.model.gradient_times(&self.nl, &self.geom, &g, &mut b);
        for x in b.iter_mut() {
            *x *= 2.0 / dt;
        }
        self.mask(&mut b);
        let mut mu = vec![0.0; nm];
        self.projection_solve(false, &b, &mut mu)?;
        self.dynamics.pressure.copy_from_slice(&mu);
        self.dynamics.pressure_prev.copy_from_slice(&mu);
        self.dynamics.lambda_half.copy_from_slice(&mu);
        self.dynamics.lambda_half_prev.copy_from_slice(&mu);
        let residual = rho_residual(&self.model, &self.geom.rho, &self.dynamics.active);
        let d = self.measure(&residual, 0, 0, 1, false);
        self.history.push(d);
        Ok(())
    }

    fn mask(&self, b: &mut [f64]) {
        if !self.all_active {
            for (x, &a) in b.iter_mut().zip(&self.dynamics.active) {
                if !a {
                    *x = 0.0;
                }
            }
        }
    }

    fn rebuild_neighbors(&mut self) -> Result<()> {
        let cutoff = self.model.kernel.radius() * (1.0 + self.config.skin);
        let t0 = Instant::now();
        self.nl.rebuild(
            &self.q,
            self.model.n_mobile,
            &self.model.domain,
            cutoff,
            &mut self.cell_scratch,
        )?;
        self.slot_owner.clear();
        for i in 0..self.nl.len() {
            let len = self.nl.range(i).len();
            self.slot_owner.extend(std::iter::repeat_n(i as u32, len));
        }
        self.q_at_build.clear();
        self.q_at_build
            .extend_from_slice(&self.q[..self.model.n_mobile]);
        self.timers.neighbor_search += t0.elapsed().as_secs_f64();
        self.rebuilds += 1;
        Ok(())
    }

    /// (Re)builds the Cholesky preconditioner at the configuration of `geom` (or
    /// `geom_new`) when due; the Jacobi one is refreshed for every solve anyway.
    fn ensure_preconditioner(&mut self, use_new: bool) -> Result<()> {
        match self.config.linear_solver {
            LinearSolverKind::Cg => {
                if !matches!(self.precond, Precond::Jacobi { .. }) {
                    self.precond = Precond::Jacobi {
                        inv_diag: Vec::new(),
                    };
                }
                self.refactor_due = false;
                Ok(())
            }
            LinearSolverKind::Cholesky => {
                if !self.refactor_due {
                    return Ok(());
                }
                // For `symbolic_reuse` list rebuilds, keep the symbolic analysis and the
                // pattern of the last one: pairs that entered the support since then are left
                // out of the preconditioner (their f' is near zero at the edge of the
                // support); the solves themselves always use the exact matrix-free operator.
                // (The pattern and the assembled values depend on the positions only, not on
                // which valid neighbour lists produced them.)
                let rebuilds = self.rebuilds;
                let max_age = self.config.symbolic_reuse;
                let (reuse, kept_at) = match &self.precond {
                    Precond::Cholesky { analysed_at, .. }
                        if rebuilds.wrapping_sub(*analysed_at) <= max_age =>
                    {
                        (true, *analysed_at)
                    }
                    _ => (false, rebuilds),
                };
                let old = std::mem::replace(&mut self.precond, Precond::Empty);
                let (mut chol, mut matrix) = match old {
                    Precond::Cholesky { chol, matrix, .. } if reuse => (chol, matrix),
                    _ => self.analyse_newton_pattern(use_new)?,
                };
                let mut result = self.factor_newton_matrix(use_new, &mut chol, &mut matrix);
                if result.is_err() && reuse {
                    // The truncated pattern lost definiteness: analyse the exact one.
                    (chol, matrix) = self.analyse_newton_pattern(use_new)?;
                    result = self.factor_newton_matrix(use_new, &mut chol, &mut matrix);
                    result?;
                    self.finish_factor(chol, matrix, rebuilds);
                    return Ok(());
                }
                result?;
                self.finish_factor(chol, matrix, kept_at);
                Ok(())
            }
        }
    }

    /// Whether the Cholesky factor in use was made at an earlier step.
    fn factor_is_stale(&self) -> bool {
        matches!(self.precond, Precond::Cholesky { age, .. } if age > 0)
    }

    /// Whether the Cholesky factor in use was made in single precision.
    fn factor_is_single(&self) -> bool {
        matches!(&self.precond, Precond::Cholesky { chol, .. } if chol.factored_in_single_precision())
    }

    fn finish_factor(&mut self, chol: Box<Cholesky>, matrix: SymmetricMatrix, analysed_at: u64) {
        self.factorizations += 1;
        self.precond = Precond::Cholesky {
            chol,
            matrix,
            age: 0,
            analysed_at,
        };
        self.refactor_due = false;
    }

    /// Pattern of `A` from the pairs inside the support, and its symbolic analysis.
    fn analyse_newton_pattern(
        &mut self,
        use_new: bool,
    ) -> Result<(Box<Cholesky>, SymmetricMatrix)> {
        let geom = if use_new { &self.geom_new } else { &self.geom };
        let rec = &mut self.factor_record;
        rec.pattern_positions.clone_from(&geom.source);
        let t0 = Instant::now();
        let matrix = newton_pattern(&self.nl, geom, self.model.n_mobile);
        let order = match self.config.ordering {
            FactorOrdering::Amd => None,
            FactorOrdering::NestedDissection => Some(nested_dissection(
                matrix.n,
                &matrix.col_ptr,
                &matrix.row_idx,
                // The pattern's own positions (recorded in the checkpoint), so a restored
                // run orders the factor exactly as the original did.
                &geom.source[..self.model.n_mobile],
                ordering::DEFAULT_LEAF,
            )),
        };
        let mut chol =
            Cholesky::analyse(&matrix, Par::Seq, order.as_deref()).map_err(|reason| {
                HpmError::LinearSolver {
                    step: self.step + 1,
                    reason,
                }
            })?;
        chol.set_single_precision_solves(self.config.single_precision_solves);
        self.timers.symbolic_analysis += t0.elapsed().as_secs_f64();
        self.symbolic_analyses += 1;
        Ok((Box::new(chol), matrix))
    }

    /// Assembles `A` on the stored pattern and factorises it.
    fn factor_newton_matrix(
        &mut self,
        use_new: bool,
        chol: &mut Cholesky,
        matrix: &mut SymmetricMatrix,
    ) -> Result<()> {
        let geom = if use_new { &self.geom_new } else { &self.geom };
        let rec = &mut self.factor_record;
        rec.factor_positions.clone_from(&geom.source);
        rec.factor_active.clone_from(&self.dynamics.active);
        timed(&mut self.timers.assembly, || {
            assemble_newton_matrix(&self.model, &self.nl, geom, &self.dynamics.active, matrix)
        });
        let t0 = Instant::now();
        // The configured precision, but double for a step being redone after a Newton failure.
        chol.set_single_precision_factor(
            self.config.single_precision_factor && !self.double_factor_for_step,
        );
        let fallbacks = chol.single_factor_fallbacks();
        let res = chol.factor(matrix);
        self.timers.factorization += t0.elapsed().as_secs_f64();
        self.single_factor_fallbacks += (chol.single_factor_fallbacks() - fallbacks) as u64;
        if res.is_ok() && chol.factored_in_single_precision() {
            self.single_factorizations += 1;
        }
        res.map_err(|reason| HpmError::LinearSolver {
            step: self.step + 1,
            reason,
        })
    }

    /// Solves `A(q) x = b` by PCG (`x` holds the initial guess), `q` the configuration of
    /// `geom` or `geom_new`. Returns the iterations.
    fn pcg_solve(
        &mut self,
        use_new: bool,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        abs_tol_max: f64,
    ) -> Result<u32> {
        let t0 = Instant::now();
        let geom = if use_new { &self.geom_new } else { &self.geom };
        let nm = self.model.n_mobile;
        if let Precond::Jacobi { inv_diag } = &mut self.precond {
            inv_diag.resize(nm, 0.0);
            newton_diagonal(&self.model, &self.nl, geom, &self.dynamics.active, inv_diag);
            for d in inv_diag.iter_mut() {
                *d = if *d > 0.0 { 1.0 / *d } else { 1.0 };
            }
        }
        let model = &self.model;
        let nl = &self.nl;
        let active = &self.dynamics.active;
        let all_active = self.all_active;
        let s = &mut self.scratch;
        let (op_vec, op_x) = (&mut s.op_vec, &mut s.op_x);
        let precond = &mut self.precond;
        let result = self.pcg.solve(
            |v, out| {
                apply_constraint_matrix(
                    model, nl, geom, geom, active, all_active, v, out, op_vec, op_x,
                )
            },
            |r, z| match precond {
                Precond::Cholesky { chol, .. } => apply_factor(chol, active, all_active, r, z),
                Precond::Jacobi { inv_diag } => {
                    z.iter_mut()
                        .zip(r)
                        .zip(inv_diag.iter())
                        .for_each(|((z, r), d)| *z = r * d);
                }
                Precond::Empty => z.copy_from_slice(r),
            },
            b,
            x,
            Stopping {
                relative: tol,
                max_abs: abs_tol_max,
                max_iterations: self.config.cg_max_iterations,
            },
        );
        self.timers.solves += t0.elapsed().as_secs_f64();
        result
            .map(|it| it as u32)
            .map_err(|reason| HpmError::LinearSolver {
                step: self.step + 1,
                reason,
            })
    }

    /// The projection is solved to the relative tolerance, or until the residual `r`
    /// leaves a constraint drift `Δt · (Δt/2) |r_i| / V_i` (from `G v^{n+1} = Δt/2 r`) below
    /// 1 % of the Newton tolerance over a step, whichever comes first.
    fn projection_solve(&mut self, use_new: bool, b: &[f64], x: &mut [f64]) -> Result<u32> {
        let tol = self.config.projection_tolerance;
        let dt = self.stage_dt.abs();
        let v_min = self
            .model
            .volume
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        let abs_tol = 0.01 * self.config.tolerance * 2.0 * v_min / (dt * dt);
        self.pcg_solve(use_new, b, x, tol, abs_tol)
    }

    /// An exact Newton direction: `G(q_k) M⁻¹ G(qⁿ)ᵀ δ = g` by BiCGSTAB to a relative 1e-3,
    /// preconditioned by the kept factor. Used when the quasi-Newton iteration is slow.
    fn exact_newton_direction(&mut self, rhs: &[f64], delta: &mut [f64]) -> Result<u32> {
        let t0 = Instant::now();
        let mut geom_k = std::mem::take(&mut self.geom_new);
        self.model
            .geometry(&self.scratch.q_new, &self.nl, &self.slot_owner, &mut geom_k);
        let model = &self.model;
        let nl = &self.nl;
        let geom = &self.geom;
        let active = &self.dynamics.active;
        let all_active = self.all_active;
        let s = &mut self.scratch;
        let (op_vec, op_x) = (&mut s.op_vec, &mut s.op_x);
        delta.iter_mut().for_each(|d| *d = 0.0);
        let result = match &mut self.precond {
            Precond::Cholesky { chol, .. } => self.bicgstab.solve(
                |v, out| {
                    apply_constraint_matrix(
                        model, nl, geom, &geom_k, active, all_active, v, out, op_vec, op_x,
                    )
                },
                |r, z| apply_factor(chol, active, all_active, r, z),
                rhs,
                delta,
                Stopping {
                    relative: 1e-3,
                    max_abs: 0.0,
                    max_iterations: 100,
                },
            ),
            _ => Err("exact Newton needs the Cholesky preconditioner".into()),
        };
        self.geom_new = geom_k;
        self.timers.solves += t0.elapsed().as_secs_f64();
        result
            .map(|it| 2 * it as u32)
            .map_err(|reason| HpmError::LinearSolver {
                step: self.step + 1,
                reason,
            })
    }

    /// One Newton update direction `δ ≈ A(qⁿ)⁻¹ g` (or the exact one when `exact`).
    fn newton_direction(&mut self, exact: bool) -> Result<u32> {
        let rhs = std::mem::take(&mut self.scratch.rhs);
        let mut delta = std::mem::take(&mut self.scratch.delta);
        let exact_out = if exact && matches!(self.precond, Precond::Cholesky { .. }) {
            Some(self.exact_newton_direction(&rhs, &mut delta))
        } else {
            None
        };
        let out = if let Some(Ok(it)) = exact_out {
            Ok(it)
        } else if let Precond::Cholesky { chol, .. } = &mut self.precond {
            let t0 = Instant::now();
            delta.copy_from_slice(&rhs);
            chol.solve_in_place(&mut delta);
            self.timers.solves += t0.elapsed().as_secs_f64();
            Ok(1)
        } else {
            delta.iter_mut().for_each(|d| *d = 0.0);
            let tol = self.config.newton_cg_tolerance;
            self.pcg_solve(false, &rhs, &mut delta, tol, 0.0)
        };
        self.mask(&mut delta);
        self.scratch.rhs = rhs;
        self.scratch.delta = delta;
        out
    }

    /// Advances `n` steps; stops at the first error with the state of the last good step.
    pub fn advance(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step_once()?;
        }
        Ok(())
    }

    /// One step: RATTLE, or its 4th-order composition (three RATTLE stages).
    pub fn step_once(&mut self) -> Result<()> {
        let pool = self.pool.clone();
        let t0 = Instant::now();
        let dt = self.config.dt;
        let weights: &[f64] = match self.config.integrator {
            Integrator::Rattle => &[1.0],
            Integrator::Yoshida4 => &YOSHIDA4,
        };
        let saved = (weights.len() > 1).then(|| self.save_state());
        // Reused buffer: the active set to fall back to if the step fails.
        let mut saved_active = std::mem::take(&mut self.scratch.saved_active);
        saved_active.clear();
        saved_active.extend_from_slice(&self.dynamics.active);
        let mut total = StageStats::default();
        let mut out = Ok(());
        for &w in weights {
            self.stage_dt = w * dt;
            let outcome = pool.install(|| self.step_inner(0));
            // A factor made in double precision for a retry and not replaced at the end of
            // the stage (unilateral modes, or a stage that failed even so) is made again in
            // the configured precision before the next one, as a run resumed from this state
            // would.
            if self.double_factor_for_step {
                self.refactor_due = true;
            }
            self.double_factor_for_step = false;
            match outcome {
                Ok(st) => {
                    total.newton += st.newton;
                    total.solver += st.solver;
                    total.sweeps += st.sweeps;
                    total.rebuilt |= st.rebuilt;
                }
                Err(e) => {
                    out = Err(e);
                    break;
                }
            }
        }
        self.stage_dt = dt;
        match out {
            Ok(()) => {
                self.step += 1;
                self.time = self.step as f64 * dt;
                let t1 = Instant::now();
                let residual = rho_residual(&self.model, &self.geom.rho, &self.dynamics.active);
                let d = self.measure(
                    &residual,
                    total.newton,
                    total.solver,
                    total.sweeps,
                    total.rebuilt,
                );
                self.history.push(d);
                self.timers.diagnostics += t1.elapsed().as_secs_f64();
            }
            Err(_) => {
                // Last good state. A single RATTLE stage commits nothing before it
                // succeeds; a composition may have committed earlier stages.
                if let Some(state) = saved {
                    pool.install(|| self.restore_state(state))?;
                } else if self.dynamics.active != saved_active {
                    self.dynamics.active.copy_from_slice(&saved_active);
                    self.all_active = self.dynamics.active.iter().all(|&a| a);
                    self.refactor_due = true;
                }
            }
        }
        self.scratch.saved_active = saved_active;
        self.timers.total += t0.elapsed().as_secs_f64();
        out
    }

    fn save_state(&self) -> SavedState<D> {
        SavedState {
            q: self.q[..self.model.n_mobile].to_vec(),
            dynamics: self.dynamics.clone(),
        }
    }

    fn restore_state(&mut self, s: SavedState<D>) -> Result<()> {
        let nm = self.model.n_mobile;
        self.q[..nm].copy_from_slice(&s.q);
        self.dynamics = s.dynamics;
        self.all_active = self.dynamics.active.iter().all(|&a| a);
        self.rebuild_neighbors()?;
        let mut geom = std::mem::take(&mut self.geom);
        self.model
            .geometry(&self.q, &self.nl, &self.slot_owner, &mut geom);
        self.geom = geom;
        self.refactor_due = true;
        Ok(())
    }

    fn max_displacement(&self, q: &[Vector<D>]) -> f64 {
        let dom = &self.model.domain;
        q[..self.model.n_mobile]
            .par_iter()
            .zip(self.q_at_build.par_iter())
            .map(|(a, b)| dom.min_image(a - b).norm())
            .reduce(|| 0.0, f64::max)
    }

    fn resize_scratch(&mut self) {
        let nm = self.model.n_mobile;
        let n = self.q.len();
        let s = &mut self.scratch;
        s.q_star.resize(nm, Vector::<D>::zeros());
        s.q_new.resize(n, Vector::<D>::zeros());
        s.p_half.resize(nm, Vector::<D>::zeros());
        s.p_new.resize(nm, Vector::<D>::zeros());
        s.force.resize(nm, Vector::<D>::zeros());
        s.velocity.resize(nm, Vector::<D>::zeros());
        for v in [
            &mut s.rho,
            &mut s.rhs,
            &mut s.delta,
            &mut s.lambda,
            &mut s.mu,
        ] {
            v.resize(nm, 0.0);
        }
    }

    /// `q* = qⁿ + Δt M⁻¹ (pⁿ + Δt/2 F(qⁿ))`, F from gravity and the core repulsion.
    fn free_flight(&mut self, dt: f64) {
        let gravity = self.config.gravity;
        let mass = &self.model.mass;
        let geom = &self.geom;
        timed(&mut self.timers.kicks, || {
            self.scratch
                .q_star
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, qs)| {
                    let p = half_kick(gravity, dt, geom, i, &self.dynamics.p[i], mass[i]);
                    *qs = self.q[i] + p * (dt / mass[i]);
                });
        });
    }

    fn step_inner(&mut self, attempt: u32) -> Result<StageStats> {
        let nm = self.model.n_mobile;
        let dt = self.stage_dt;
        let half_skin = 0.5 * self.config.skin * self.model.kernel.radius();
        let gravity = self.config.gravity;
        // Half kick by the forces of U at the configuration of `geom`.
        let kick = |geom: &Geometry<D>, i: usize, p: &Vector<D>, m: f64| {
            half_kick(gravity, dt, geom, i, p, m)
        };
        self.resize_scratch();
        // 1. Free flight: q* = qⁿ + Δt M⁻¹ (pⁿ + Δt/2 F(qⁿ)).
        self.free_flight(dt);
        // The lists must hold every pair that can come within the support during the step.
        let predicted = self.max_displacement(&self.scratch.q_star);
        if !predicted.is_finite() {
            return Err(HpmError::NonFinite {
                step: self.step + 1,
                what: "predicted positions".into(),
            });
        }
        let mut rebuilt = false;
        if predicted > 0.8 * half_skin || attempt > 0 {
            self.rebuild_neighbors()?;
            let mut geom = std::mem::take(&mut self.geom);
            timed(&mut self.timers.geometry, || {
                self.model
                    .geometry(&self.q, &self.nl, &self.slot_owner, &mut geom)
            });
            self.geom = geom;
            rebuilt = true;
            // F(qⁿ) from the new geometry, so that both half kicks use the same one.
            if self.model.core.is_some() {
                self.free_flight(dt);
            }
        }
        self.ensure_preconditioner(false)?;
        // 2. Newton–Raphson for λ^{n+1/2} (with an active set in the unilateral mode).
        // Warm start: linear extrapolation of the last two multipliers (O(Δt²) close).
        let mut lambda = std::mem::take(&mut self.scratch.lambda);
        for i in 0..nm {
            lambda[i] = 2.0 * self.dynamics.lambda_half[i] - self.dynamics.lambda_half_prev[i];
        }
        let result = self.newton(&mut lambda);
        let (newton_iterations, mut solver_iterations, sweeps) = match result {
            Ok(v) => v,
            Err(HpmError::NewtonNotConverged { .. })
                if attempt == 0 && (self.factor_is_stale() || self.factor_is_single()) =>
            {
                // A stale factor, or one too coarse in single precision, may be the cause:
                // refactorise at qⁿ (in double precision) and try once more.
                if self.factor_is_single() {
                    self.double_factor_for_step = true;
                    self.double_factor_retries += 1;
                }
                self.scratch.lambda = lambda;
                self.refactor_due = true;
                return self.step_inner(1);
            }
            Err(e) => {
                self.scratch.lambda = lambda;
                return Err(e);
            }
        };
        // The lists must still hold every pair for q^{n+1}; otherwise redo with fresh lists.
        if self.max_displacement(&self.scratch.q_new) > half_skin {
            self.scratch.lambda = lambda;
            if attempt > 1 {
                return Err(HpmError::Geometry(format!(
                    "step {}: particles move more than half the Verlet skin in one step; \
                     reduce dt or increase the skin",
                    self.step + 1
                )));
            }
            return self.step_inner(attempt + 1);
        }
        // 3. Half kick: p^{n+1/2} = p* − Δt/2 G(qⁿ)ᵀ λ^{n+1/2} (force holds Gᵀλ).
        let mass = &self.model.mass;
        timed(&mut self.timers.kicks, || {
            let s = &mut self.scratch;
            let geom = &self.geom;
            s.p_half.par_iter_mut().enumerate().for_each(|(i, ph)| {
                *ph = kick(geom, i, &self.dynamics.p[i], mass[i]) - s.force[i] * (0.5 * dt);
            });
        });
        // 4. Geometry at q^{n+1}, then the momentum projection for λ^{n+1}.
        let mut geom_new = std::mem::take(&mut self.geom_new);
        timed(&mut self.timers.geometry, || {
            self.model.geometry(
                &self.scratch.q_new,
                &self.nl,
                &self.slot_owner,
                &mut geom_new,
            )
        });
        self.geom_new = geom_new;
        // A factor that has gone stale in this step's Newton iteration (or is old) is
        // rebuilt now, at q^{n+1}: the projection below then converges in a few PCG
        // iterations, and the next step's Newton iteration starts with it fresh. (Not in
        // the unilateral modes: the projection may change the active set the factor holds.)
        let mut refactored_at_new = false;
        let unilateral = self.config.free_surface.is_unilateral();
        if let (Precond::Cholesky { age, .. }, false) = (&self.precond, unilateral) {
            // (After a retry in double precision the factor is made again in the configured
            // precision, so the factor a step leaves behind never depends on a retry.)
            if newton_iterations > self.config.refactor_newton
                || *age + 1 >= self.config.refactor_max_age
                || self.double_factor_for_step
            {
                self.double_factor_for_step = false;
                self.refactor_due = true;
                if let Err(e) = self.ensure_preconditioner(true) {
                    self.scratch.lambda = lambda;
                    return Err(e);
                }
                refactored_at_new = true;
            }
        }
        let mut mu = std::mem::take(&mut self.scratch.mu);
        for i in 0..nm {
            mu[i] = 2.0 * self.dynamics.pressure[i] - self.dynamics.pressure_prev[i];
        }
        let mut projection_sweeps = 0;
        let mut projection_iterations = 0;
        let outcome = loop {
            projection_sweeps += 1;
            // rhs = (2/Δt) G(q^{n+1}) M⁻¹ (p^{n+1/2} + Δt/2 F)
            {
                let mass = &self.model.mass;
                let s = &mut self.scratch;
                let geom = &self.geom_new;
                s.velocity
                    .par_iter_mut()
                    .enumerate()
                    .for_each(|(i, v)| *v = kick(geom, i, &s.p_half[i], mass[i]) / mass[i]);
                self.model
                    .gradient_times(&self.nl, &self.geom_new, &s.velocity, &mut s.rhs);
                s.rhs.iter_mut().for_each(|r| *r *= 2.0 / dt);
            }
            let mut rhs = std::mem::take(&mut self.scratch.rhs);
            self.mask(&mut rhs);
            self.mask(&mut mu);
            let res = self.projection_solve(true, &rhs, &mut mu);
            self.scratch.rhs = rhs;
            match res {
                Ok(it) => projection_iterations += it,
                Err(e) => break Err(e),
            }
            if !self.config.free_surface.is_unilateral() {
                break Ok(());
            }
            // Unilateral: a constraint whose multiplier would pull (μ < 0) is released, so
            // the particle may leave the surface; repeat until no multiplier is negative.
            let mut changed = false;
            for i in 0..nm {
                if self.dynamics.active[i] && mu[i] < 0.0 {
                    self.dynamics.active[i] = false;
                    changed = true;
                }
            }
            self.all_active = self.dynamics.active.iter().all(|&a| a);
            if !changed {
                break Ok(());
            }
            if projection_sweeps > 100 {
                break Err(HpmError::LinearSolver {
                    step: self.step + 1,
                    reason: "the momentum-projection active set did not settle in 100 sweeps"
                        .into(),
                });
            }
        };
        if let Err(e) = outcome {
            self.scratch.lambda = lambda;
            self.scratch.mu = mu;
            return Err(e);
        }
        solver_iterations += projection_iterations;
        self.mask(&mut mu);
        let mass = &self.model.mass;
        timed(&mut self.timers.kicks, || {
            self.model
                .gradient_transpose(&self.nl, &self.geom_new, &mu, &mut self.scratch.force);
            let s = &mut self.scratch;
            let geom = &self.geom_new;
            s.p_new.par_iter_mut().enumerate().for_each(|(i, pn)| {
                *pn = kick(geom, i, &s.p_half[i], mass[i]) - s.force[i] * (0.5 * dt);
            });
        });
        let finite = self
            .scratch
            .p_new
            .iter()
            .all(|p| p.iter().all(|c| c.is_finite()))
            && self.scratch.q_new[..nm]
                .iter()
                .all(|q| q.iter().all(|c| c.is_finite()));
        if !finite {
            self.scratch.lambda = lambda;
            self.scratch.mu = mu;
            return Err(HpmError::NonFinite {
                step: self.step + 1,
                what: "positions or momenta".into(),
            });
        }
        // Commit.
        let dom = &self.model.domain;
        for i in 0..nm {
            self.q[i] = dom.wrap(self.scratch.q_new[i]);
        }
        std::mem::swap(&mut self.dynamics.p, &mut self.scratch.p_new);
        std::mem::swap(
            &mut self.dynamics.lambda_half_prev,
            &mut self.dynamics.lambda_half,
        );
        self.dynamics.lambda_half.copy_from_slice(&lambda);
        self.scratch.lambda = lambda;
        std::mem::swap(
            &mut self.dynamics.pressure_prev,
            &mut self.dynamics.pressure,
        );
        self.dynamics.pressure.copy_from_slice(&mu);
        self.scratch.mu = mu;
        std::mem::swap(&mut self.geom, &mut self.geom_new);
        if let Precond::Cholesky { age, .. } = &mut self.precond {
            // A factor built at q^{n+1} is fresh for the next step (age 0).
            if !refactored_at_new {
                *age += 1;
                if newton_iterations > self.config.refactor_newton
                    || projection_iterations > self.config.refactor_cg
                    || *age >= self.config.refactor_max_age
                {
                    self.refactor_due = true;
                }
            }
        }
        Ok(StageStats {
            newton: newton_iterations,
            solver: solver_iterations,
            sweeps: sweeps + projection_sweeps - 1,
            rebuilt,
        })
    }

    /// Newton–Raphson on `g(q* − Δt²/2 M⁻¹ G(qⁿ)ᵀ λ) = 0`. Leaves `q_new` and
    /// `force = G(qⁿ)ᵀ λ`. Returns (Newton iterations, solver iterations, active-set sweeps).
    fn newton(&mut self, lambda: &mut [f64]) -> Result<(u32, u32, u32)> {
        let nm = self.model.n_mobile;
        let dt = self.stage_dt;
        let tol = self.config.tolerance;
        let unilateral = self.config.free_surface.is_unilateral();
        let mut total_it = 0u32;
        let mut solver_it = 0u32;
        let mut sweeps = 0u32;
        for (l, &a) in lambda.iter_mut().zip(&self.dynamics.active) {
            if !a || (unilateral && *l < 0.0) {
                *l = 0.0;
            }
        }
        loop {
            sweeps += 1;
            let mut it = 0usize;
            let mut best = f64::INFINITY;
            let mut last_res = f64::INFINITY;
            self.anderson.reset();
            loop {
                // q = q* − Δt²/2 M⁻¹ Gᵀ λ and its densities.
                {
                    let s = &mut self.scratch;
                    timed(&mut self.timers.kicks, || {
                        self.model
                            .gradient_transpose(&self.nl, &self.geom, lambda, &mut s.force);
                        let mass = &self.model.mass;
                        s.q_new[..nm]
                            .par_iter_mut()
                            .enumerate()
                            .for_each(|(i, qn)| {
                                *qn = s.q_star[i] - s.force[i] * (0.5 * dt * dt / mass[i]);
                            });
                    });
                    s.q_new[nm..].copy_from_slice(&self.q[nm..]);
                    timed(&mut self.timers.newton_density, || {
                        self.model.density(&s.q_new, &self.nl, &mut s.rho)
                    });
                }
                let model = &self.model;
                let active = &self.dynamics.active;
                let s = &mut self.scratch;
                let mut res = 0.0f64;
                let mut finite = true;
                for i in 0..nm {
                    let r = 1.0 - model.rho0[i] / s.rho[i];
                    finite &= r.is_finite();
                    s.rhs[i] = if active[i] { model.volume[i] * r } else { 0.0 };
                    if active[i] {
                        res = res.max(r.abs());
                    }
                }
                if !finite {
                    return Err(HpmError::NonFinite {
                        step: self.step + 1,
                        what: format!("density during Newton iteration {it}"),
                    });
                }
                if res <= tol {
                    break;
                }
                best = best.min(res);
                if it >= self.config.max_newton || (it > 5 && res > 1e3 * best) {
                    return Err(HpmError::NewtonNotConverged {
                        step: self.step,
                        residual: res,
                        iterations: total_it as usize + it,
                        tolerance: tol,
                    });
                }
                // Quasi-Newton with Anderson mixing first; exact Newton once it is slow.
                let exact = it >= self.config.exact_newton_after;
                solver_it += self.newton_direction(exact)?;
                let scale = 2.0 / (dt * dt);
                if res > last_res || exact {
                    self.anderson.reset();
                }
                last_res = res;
                for d in self.scratch.delta.iter_mut() {
                    *d *= scale;
                }
                if exact {
                    for (l, d) in lambda.iter_mut().zip(&self.scratch.delta) {
                        *l += d;
                    }
                } else {
                    self.anderson.step(lambda, &self.scratch.delta);
                }
                it += 1;
            }
            total_it += it as u32;
            if !unilateral {
                return Ok((total_it, solver_it, sweeps));
            }
            // Active-set update: release pulling constraints, add violated ones.
            let mut changed = false;
            for i in 0..nm {
                let r = 1.0 - self.model.rho0[i] / self.scratch.rho[i];
                if self.dynamics.active[i] && lambda[i] < 0.0 {
                    self.dynamics.active[i] = false;
                    lambda[i] = 0.0;
                    changed = true;
                } else if !self.dynamics.active[i] && r > tol {
                    self.dynamics.active[i] = true;
                    changed = true;
                }
            }
            self.all_active = self.dynamics.active.iter().all(|&a| a);
            if !changed {
                return Ok((total_it, solver_it, sweeps));
            }
            if sweeps >= 100 {
                return Err(HpmError::NewtonNotConverged {
                    step: self.step,
                    residual: f64::NAN,
                    iterations: total_it as usize,
                    tolerance: tol,
                });
            }
            // The Newton matrix must carry the new active set.
            if self.config.linear_solver == LinearSolverKind::Cholesky {
                self.refactor_due = true;
                self.ensure_preconditioner(false)?;
            }
        }
    }

    fn measure(
        &self,
        residual: &(f64, f64, u32),
        newton: u32,
        solver: u32,
        sweeps: u32,
        rebuilt: bool,
    ) -> StepDiagnostics {
        let nm = self.model.n_mobile;
        let g = self.config.gravity;
        let mut ek = 0.0;
        let mut ep = 0.0;
        let mut mom = [0.0; 3];
        let mut ang = [0.0; 3];
        // Sequential sums in index order: independent of the thread count.
        for i in 0..nm {
            let m = self.model.mass[i];
            let p = &self.dynamics.p[i];
            let q = &self.q[i];
            ek += p.norm_squared() / (2.0 * m);
            ep -= m * g.dot(q);
            for a in 0..D {
                mom[a] += p[a];
            }
            if D == 2 {
                ang[2] += q[0] * p[1] - q[1] * p[0];
            } else {
                ang[0] += q[1] * p[2] - q[2] * p[1];
                ang[1] += q[2] * p[0] - q[0] * p[2];
                ang[2] += q[0] * p[1] - q[1] * p[0];
            }
        }
        for e in &self.geom.core_energy {
            ep += e;
        }
        StepDiagnostics {
            step: self.step,
            time: self.time,
            e_kinetic: ek,
            e_potential: ep,
            e_total: ek + ep,
            momentum: mom,
            angular_momentum: ang,
            residual_max: residual.0,
            residual_rms: residual.1,
            newton_iterations: newton,
            solver_iterations: solver,
            active_set_sweeps: sweeps,
            active_constraints: residual.2,
            rebuilt,
        }
    }

    /// Negates every momentum (and the multipliers' warm starts stay as they are: the
    /// pressure is even under time reversal). RATTLE is time-reversible, so stepping on
    /// retraces the trajectory up to the Newton tolerance.
    pub fn reverse_momenta(&mut self) {
        self.set_momenta(|p| -p);
    }

    /// Replaces every momentum by `f(p)`; the warm starts of the multipliers lose their
    /// trend (the last two values are made equal).
    fn set_momenta(&mut self, f: impl Fn(Vector<D>) -> Vector<D>) {
        for p in self.dynamics.p.iter_mut() {
            *p = f(*p);
        }
        self.dynamics
            .lambda_half_prev
            .copy_from_slice(&self.dynamics.lambda_half);
        self.dynamics
            .pressure_prev
            .copy_from_slice(&self.dynamics.pressure);
    }

    /// Kinetic energy of the mobile particles.
    pub fn kinetic_energy(&self) -> f64 {
        let nm = self.model.n_mobile;
        self.dynamics.p[..nm]
            .iter()
            .zip(&self.model.mass[..nm])
            .map(|(p, &m)| p.norm_squared() / (2.0 * m))
            .sum()
    }

    /// Sets every momentum to zero (the warm starts forget their trend).
    pub fn zero_momenta(&mut self) {
        self.set_momenta(|_| Vector::<D>::zeros());
    }

    /// Particle relaxation by kinetic damping: `steps` steps of the constrained dynamics,
    /// with every momentum set to zero whenever the kinetic energy has passed a maximum.
    /// The particles settle into a nearby minimum of the potential energy on the
    /// constraint manifold (a stable equilibrium), which is what an initial state at
    /// rest should be: a lattice under pressure is not one (see `docs/method.md`).
    /// Returns the number of resets. Stops at the first failed step, with the state of
    /// the last good step.
    pub fn relax(&mut self, steps: u64) -> Result<u64> {
        let mut previous = self.kinetic_energy();
        let mut resets = 0;
        for _ in 0..steps {
            let (ke, reset) = self.relax_step(previous)?;
            previous = ke;
            resets += reset as u64;
        }
        Ok(resets)
    }

    /// One step of [`Self::relax`]: `previous` is the kinetic energy after the last step
    /// (0 after a reset). Returns the new one and whether the momenta were reset.
    pub fn relax_step(&mut self, previous: f64) -> Result<(f64, bool)> {
        self.step_once()?;
        let ke = self.kinetic_energy();
        if ke < previous {
            self.zero_momenta();
            Ok((0.0, true))
        } else {
            Ok((ke, false))
        }
    }

    // ---- checkpoints -----------------------------------------------------------------

    /// A hash of everything fixed at construction (parameters except the thread count,
    /// masses, volumes, rest densities, walls, box): restoring a checkpoint into a
    /// simulation with another fingerprint is refused.
    pub fn fingerprint(&self) -> u64 {
        let mut config = self.config.clone();
        config.threads = 0;
        // Fields added after checkpoints were first written enter only off their defaults,
        // so that those checkpoints still resume.
        let config = format!("{config:?}")
            .replace(", single_precision_factor: false", "")
            .replace(", core_smooth: false", "");
        let m = &self.model;
        let text = format!(
            "{D}|{}|{}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}",
            m.n_mobile,
            config,
            m.domain,
            m.planar_walls,
            m.mass,
            m.volume,
            m.rho0,
            &self.q[m.n_mobile..],
            m.kernel.radius()
        );
        // FNV-1a, 64 bit.
        text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    /// The dynamic state, including how the neighbour lists and the lagged
    /// preconditioner were built, so that [`Simulation::restore`] continues bit for bit.
    pub fn checkpoint(&self) -> Checkpoint<D> {
        let nm = self.model.n_mobile;
        let factor = match &self.precond {
            Precond::Cholesky {
                age, analysed_at, ..
            } => Some(FactorCheckpoint {
                pattern_positions: self.factor_record.pattern_positions.clone(),
                factor_positions: self.factor_record.factor_positions.clone(),
                factor_active: self.factor_record.factor_active.clone(),
                age: *age,
                rebuilds_since_analysis: self.rebuilds.wrapping_sub(*analysed_at),
            }),
            _ => None,
        };
        let d = &self.dynamics;
        Checkpoint {
            fingerprint: self.fingerprint(),
            step: self.step,
            time: self.time,
            positions: self.q[..nm].to_vec(),
            momenta: d.p.clone(),
            lambda_half: d.lambda_half.clone(),
            lambda_half_prev: d.lambda_half_prev.clone(),
            pressure: d.pressure.clone(),
            pressure_prev: d.pressure_prev.clone(),
            active: d.active.clone(),
            rest_density: self.model.rho0.clone(),
            geometry_positions: self.geom.source.clone(),
            list_positions: self.q_at_build.clone(),
            rebuilds: self.rebuilds,
            factorizations: self.factorizations,
            single_factorizations: self.single_factorizations,
            single_factor_fallbacks: self.single_factor_fallbacks,
            double_factor_retries: self.double_factor_retries,
            symbolic_analyses: self.symbolic_analyses,
            refactor_due: self.refactor_due,
            factor,
        }
    }

    /// Puts the simulation in the state of `c`, taken from a simulation built from the same
    /// scene and parameters (any thread count). On error the simulation is unchanged
    /// unless the error is a failed factorisation, after which it holds `c`'s state with a
    /// fresh preconditioner due.
    pub fn restore(&mut self, c: &Checkpoint<D>) -> Result<()> {
        let nm = self.model.n_mobile;
        if c.fingerprint != self.fingerprint() {
            return invalid(
                "the checkpoint belongs to another scene or other parameters (fingerprint \
                 mismatch)",
            );
        }
        let vec_ok =
            |v: &[Vector<D>]| v.len() == nm && v.iter().all(|x| x.iter().all(|c| c.is_finite()));
        let sc_ok = |v: &[f64]| v.len() == nm && v.iter().all(|x| x.is_finite());
        let mut ok = vec_ok(&c.positions)
            && vec_ok(&c.momenta)
            && vec_ok(&c.geometry_positions)
            && vec_ok(&c.list_positions)
            && sc_ok(&c.lambda_half)
            && sc_ok(&c.lambda_half_prev)
            && sc_ok(&c.pressure)
            && sc_ok(&c.pressure_prev)
            && sc_ok(&c.rest_density)
            && c.active.len() == nm
            && c.time.is_finite();
        if let Some(f) = &c.factor {
            ok &= vec_ok(&f.pattern_positions)
                && vec_ok(&f.factor_positions)
                && f.factor_active.len() == nm;
        }
        if !ok {
            return invalid(format!(
                "the checkpoint is inconsistent: its arrays must hold {nm} finite entries each"
            ));
        }
        let pool = self.pool.clone();
        pool.install(|| self.restore_inner(c))
    }

    fn restore_inner(&mut self, c: &Checkpoint<D>) -> Result<()> {
        let nm = self.model.n_mobile;
        self.model.rho0.copy_from_slice(&c.rest_density);
        self.precond = Precond::Empty;
        self.refactor_due = true;
        let mut geom = std::mem::take(&mut self.geom);
        let mut rebuilt_factor = None;
        if let (Some(f), LinearSolverKind::Cholesky) = (&c.factor, self.config.linear_solver) {
            // The preconditioner: pattern and values as they were built. Both depend on the
            // positions only (lists are sorted by index, pairs outside the support add exact
            // zeros), so fresh lists at those positions reproduce them bit for bit.
            self.q[..nm].copy_from_slice(&f.pattern_positions);
            self.rebuild_neighbors()?;
            self.model
                .geometry(&self.q, &self.nl, &self.slot_owner, &mut geom);
            self.geom = geom;
            let (mut chol, mut matrix) = self.analyse_newton_pattern(false)?;
            geom = std::mem::take(&mut self.geom);
            self.q[..nm].copy_from_slice(&f.factor_positions);
            self.rebuild_neighbors()?;
            self.model
                .geometry(&self.q, &self.nl, &self.slot_owner, &mut geom);
            self.geom = geom;
            self.dynamics.active.copy_from_slice(&f.factor_active);
            self.factor_newton_matrix(false, &mut chol, &mut matrix)?;
            geom = std::mem::take(&mut self.geom);
            rebuilt_factor = Some((chol, matrix, f.age, f.rebuilds_since_analysis));
        }
        // The current lists and geometry.
        self.q[..nm].copy_from_slice(&c.list_positions);
        self.rebuild_neighbors()?;
        self.q[..nm].copy_from_slice(&c.geometry_positions);
        self.model
            .geometry(&self.q, &self.nl, &self.slot_owner, &mut geom);
        self.geom = geom;
        self.rebuilds = c.rebuilds;
        if let Some((chol, matrix, age, since)) = rebuilt_factor {
            self.precond = Precond::Cholesky {
                chol,
                matrix,
                age,
                analysed_at: c.rebuilds.wrapping_sub(since),
            };
        } else if self.config.linear_solver == LinearSolverKind::Cg {
            self.precond = Precond::Jacobi {
                inv_diag: Vec::new(),
            };
        }
        // The state itself.
        self.q[..nm].copy_from_slice(&c.positions);
        let d = &mut self.dynamics;
        d.p.copy_from_slice(&c.momenta);
        d.lambda_half.copy_from_slice(&c.lambda_half);
        d.lambda_half_prev.copy_from_slice(&c.lambda_half_prev);
        d.pressure.copy_from_slice(&c.pressure);
        d.pressure_prev.copy_from_slice(&c.pressure_prev);
        d.active.copy_from_slice(&c.active);
        self.all_active = self.dynamics.active.iter().all(|&a| a);
        self.step = c.step;
        self.time = c.time;
        self.stage_dt = self.config.dt;
        self.factorizations = c.factorizations;
        self.single_factorizations = c.single_factorizations;
        self.single_factor_fallbacks = c.single_factor_fallbacks;
        self.double_factor_retries = c.double_factor_retries;
        self.symbolic_analyses = c.symbolic_analyses;
        self.refactor_due = c.refactor_due;
        self.history.clear();
        Ok(())
    }

    // ---- accessors -------------------------------------------------------------------

    pub fn config(&self) -> &Config<D> {
        &self.config
    }
    pub fn step_count(&self) -> u64 {
        self.step
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    pub fn n_particles(&self) -> usize {
        self.q.len()
    }
    pub fn n_fluid(&self) -> usize {
        self.model.n_mobile
    }
    pub fn history(&self) -> &[StepDiagnostics] {
        &self.history
    }
    pub fn clear_history(&mut self) {
        self.history.clear();
    }
    pub fn timers(&self) -> &PhaseTimers {
        &self.timers
    }
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }
    pub fn kernel(&self) -> &Kernel<D> {
        &self.model.kernel
    }
    pub fn domain(&self) -> &Domain<D> {
        &self.model.domain
    }
    /// The Newton matrix `A = G M⁻¹ Gᵀ` at the current configuration (`G = ∂g/∂q`, the
    /// RATTLE steps solve with `Δt²/2 A`), assembled exactly as the factor's is, with
    /// every pair inside the support: its lower triangle by columns, fluid particles in
    /// internal order ([`Self::order`]). An inactive constraint (unilateral modes) has an
    /// identity row and column. For inspection and validation; stepping never calls it.
    pub fn newton_matrix(&self) -> SymmetricMatrix {
        let mut a = newton_pattern(&self.nl, &self.geom, self.model.n_mobile);
        assemble_newton_matrix(
            &self.model,
            &self.nl,
            &self.geom,
            &self.dynamics.active,
            &mut a,
        );
        a
    }

    /// (rows, stored entries of `A`, entries of its Cholesky factor) of the last factorisation.
    pub fn matrix_stats(&self) -> (usize, usize, usize) {
        match &self.precond {
            Precond::Cholesky { chol, matrix, .. } => (matrix.n, matrix.nnz(), chol.factor_nnz()),
            _ => (self.model.n_mobile, 0, 0),
        }
    }
    /// Estimated flops of one numeric factorisation in the tree's pieces and its top.
    pub fn factor_flops(&self) -> Option<(f64, f64)> {
        match &self.precond {
            Precond::Cholesky { chol, .. } => chol.factor_flops(),
            _ => None,
        }
    }

    /// Factorisations made in single precision (`Config::single_precision_factor`).
    pub fn single_factorizations(&self) -> u64 {
        self.single_factorizations
    }

    /// Single-precision factorisations that met a non-positive pivot and were redone in
    /// double precision.
    pub fn single_factor_fallbacks(&self) -> u64 {
        self.single_factor_fallbacks
    }

    /// Steps whose Newton iteration failed with a single-precision factor and were redone
    /// with one in double precision (kept in checkpoints).
    pub fn double_factor_retries(&self) -> u64 {
        self.double_factor_retries
    }

    /// Number of numeric factorisations so far.
    pub fn factorizations(&self) -> u64 {
        self.factorizations
    }

    /// Number of symbolic analyses (sparsity pattern, ordering, symbolic factor) so far.
    pub fn symbolic_analyses(&self) -> u64 {
        self.symbolic_analyses
    }

    /// Internal index → user index.
    pub fn order(&self) -> &[usize] {
        &self.order
    }
    /// Positions in internal order (fluid first).
    pub fn positions_internal(&self) -> &[Vector<D>] {
        &self.q
    }
    /// Fluid momenta in internal order.
    pub fn momenta_internal(&self) -> &[Vector<D>] {
        &self.dynamics.p
    }
    pub fn masses_internal(&self) -> &[f64] {
        &self.model.mass
    }
    /// Pressure `λ^{n}` of the fluid particles, internal order.
    pub fn pressure_internal(&self) -> &[f64] {
        &self.dynamics.pressure
    }
    /// Density `ρ_i` of the fluid particles, internal order.
    pub fn density_internal(&self) -> &[f64] {
        &self.geom.rho
    }
    /// Reference density `ρ0_i`, internal order.
    pub fn rest_density_internal(&self) -> &[f64] {
        &self.model.rho0
    }
    /// Constraint activity, internal order.
    pub fn active_internal(&self) -> &[bool] {
        &self.dynamics.active
    }

    /// Values of a user-ordered per-particle quantity: `fluid` for fluid particles,
    /// `wall` for walls.
    pub fn gather_user<T: Copy>(&self, fluid: &[T], wall: T) -> Vec<T> {
        let mut out = vec![wall; self.q.len()];
        for (k, &u) in self.order.iter().enumerate() {
            if k < self.model.n_mobile {
                out[u] = fluid[k];
            }
        }
        out
    }

    /// Positions in the user's order.
    pub fn positions(&self) -> Vec<Vector<D>> {
        let mut out = vec![Vector::<D>::zeros(); self.q.len()];
        for (k, &u) in self.order.iter().enumerate() {
            out[u] = self.q[k];
        }
        out
    }

    /// Velocities in the user's order (walls zero).
    pub fn velocities(&self) -> Vec<Vector<D>> {
        let v: Vec<Vector<D>> = (0..self.model.n_mobile)
            .map(|i| self.dynamics.p[i] / self.model.mass[i])
            .collect();
        self.gather_user(&v, Vector::<D>::zeros())
    }

    /// Kernel-smoothed volume fraction `Σ_j V_j f(|x − q_j|)` at arbitrary points
    /// (fluid particles only), used to locate the free surface. Points outside the
    /// periodic box are wrapped into it.
    pub fn colour(&self, points: &[Vector<D>]) -> Result<Vec<f64>> {
        if let Some(i) = points.iter().position(|x| !x.iter().all(|c| c.is_finite())) {
            return invalid(format!("colour: point {i} is not finite"));
        }
        let k = self.model.kernel;
        let nm = self.model.n_mobile;
        let m = points.len();
        let dom = &self.model.domain;
        // One cell-list pass with the points as query particles and the fluid behind them.
        let mut all: Vec<Vector<D>> = points.iter().map(|x| dom.wrap(*x)).collect();
        all.extend_from_slice(&self.q[..nm]);
        let vol = &self.model.volume;
        self.pool.install(|| {
            let nl = NeighborList::build(&all, m, dom, k.radius())?;
            Ok((0..m)
                .into_par_iter()
                .map(|i| {
                    nl.of(i)
                        .iter()
                        .filter(|&&j| j as usize >= m)
                        .map(|&j| {
                            let j = j as usize;
                            let r = dom.min_image(all[j] - all[i]).norm();
                            vol[j - m] * k.value(r)
                        })
                        .sum()
                })
                .collect())
        })
    }
}

/// `(max |g_i|/V_i, rms g_i/V_i, active count)` over the active constraints.
fn rho_residual<const D: usize>(
    model: &FluidModel<D>,
    rho: &[f64],
    active: &[bool],
) -> (f64, f64, u32) {
    let mut mx = 0.0f64;
    let mut ss = 0.0;
    let mut n = 0u32;
    for i in 0..model.n_mobile {
        if active[i] {
            let r = 1.0 - model.rho0[i] / rho[i];
            mx = mx.max(r.abs());
            ss += r * r;
            n += 1;
        }
    }
    (mx, if n > 0 { (ss / n as f64).sqrt() } else { 0.0 }, n)
}
