//! Checkpoints: the state with how the lists and the factor were built, in a versioned
//! layout, so that a restored run continues bit for bit.

use super::engine::Engine;
use crate::constraint::factor::{FactorState, Precond};
use crate::error::{invalid, Result};
use crate::linalg::LinearSolverKind;
use crate::math::Vector;
use crate::system::{At, ConstrainedSystem};

/// How to rebuild the Cholesky factor of a checkpoint exactly.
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

/// The layout of [`Checkpoint`] and of the fingerprints it is checked by: 1 was the
/// layout before the one integrator (no field), 2 the one before the solver options split
/// into the integrator's and the factor's, 3 the present one.
pub const CHECKPOINT_FORMAT: u32 = 3;

/// FNV-1a, 64 bit, of a text (the fingerprints of a scene's parameters).
pub fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Everything that determines the rest of a run: restoring it into a simulation built from
/// the same scene and parameters continues bit for bit as the uninterrupted run would.
/// Arrays cover the mobile particles (positions, momenta) and the constraints.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint<const D: usize> {
    /// [`CHECKPOINT_FORMAT`] of the build that wrote it.
    pub format: u32,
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
    /// The fluid's reference densities (empty for other systems).
    pub rest_density: Vec<f64>,
    /// Positions the current evaluation was made at (unwrapped as they were).
    pub geometry_positions: Vec<Vector<D>>,
    /// Positions the current neighbour lists were built from.
    pub list_positions: Vec<Vector<D>>,
    pub rebuilds: u64,
    pub factorizations: u64,
    pub single_factorizations: u64,
    pub single_factor_fallbacks: u64,
    pub double_factor_retries: u64,
    pub symbolic_analyses: u64,
    pub refactor_due: bool,
    pub factor: Option<FactorCheckpoint<D>>,
    /// The step of a momentum projection still deferred (the SHAKE form): `momenta` then
    /// hold `p^{n−1/2} + h/2 F(qⁿ)`, and the run continues from them as the uninterrupted
    /// one would.
    pub deferred_dt: Option<f64>,
}

impl<S: ConstrainedSystem<D>, const D: usize> Engine<S, D> {
    /// The dynamic state, including how the neighbour lists and the lagged factor were
    /// built, so that [`Self::restore_checkpoint`] continues bit for bit.
    pub fn checkpoint_with(&self, fingerprint: u64, rest_density: Vec<f64>) -> Checkpoint<D> {
        let nm = self.system.n_mobile();
        let factor = match &self.solver.precond {
            Precond::Cholesky {
                age, analysed_at, ..
            } => Some(FactorCheckpoint {
                pattern_positions: self.solver.record.pattern_positions.clone(),
                factor_positions: self.solver.record.factor_positions.clone(),
                factor_active: self.solver.record.factor_active.clone(),
                age: *age,
                rebuilds_since_analysis: self.system.list_epoch().wrapping_sub(*analysed_at),
            }),
            _ => None,
        };
        let s = &self.state;
        let c = &self.solver.counts;
        Checkpoint {
            format: CHECKPOINT_FORMAT,
            fingerprint,
            step: s.step,
            time: s.time,
            positions: s.q[..nm].to_vec(),
            momenta: s.p.clone(),
            lambda_half: s.lambda_half.clone(),
            lambda_half_prev: s.lambda_half_prev.clone(),
            pressure: s.pressure.clone(),
            pressure_prev: s.pressure_prev.clone(),
            active: s.active.clone(),
            rest_density,
            geometry_positions: self.system.evaluated_at(At::Current).to_vec(),
            list_positions: self.system.list_positions().to_vec(),
            rebuilds: self.system.list_epoch(),
            factorizations: c.factorizations,
            single_factorizations: c.single_factorizations,
            single_factor_fallbacks: c.single_factor_fallbacks,
            double_factor_retries: c.double_factor_retries,
            symbolic_analyses: c.symbolic_analyses,
            refactor_due: self.solver.is_due(),
            factor,
            deferred_dt: self.deferred_dt(),
        }
    }

    /// Checks that `c`'s arrays fit this engine and hold finite values.
    pub fn check_checkpoint(&self, c: &Checkpoint<D>) -> Result<()> {
        let nm = self.system.n_mobile();
        let nc = self.system.n_constraints();
        let nl = self.system.list_positions().len();
        let vec_ok = |v: &[Vector<D>], n: usize| {
            v.len() == n && v.iter().all(|x| x.iter().all(|c| c.is_finite()))
        };
        let sc_ok = |v: &[f64]| v.len() == nc && v.iter().all(|x| x.is_finite());
        let mut ok = vec_ok(&c.positions, nm)
            && vec_ok(&c.momenta, nm)
            && vec_ok(&c.geometry_positions, nm)
            && vec_ok(&c.list_positions, nl)
            && sc_ok(&c.lambda_half)
            && sc_ok(&c.lambda_half_prev)
            && sc_ok(&c.pressure)
            && sc_ok(&c.pressure_prev)
            && c.active.len() == nc
            && c.time.is_finite();
        if let Some(f) = &c.factor {
            ok &= vec_ok(&f.pattern_positions, nm)
                && vec_ok(&f.factor_positions, nm)
                && f.factor_active.len() == nc;
        }
        if !ok {
            return invalid(format!(
                "the checkpoint is inconsistent: its arrays must hold {nm} finite entries \
                 per particle and {nc} per constraint"
            ));
        }
        Ok(())
    }

    fn set_mobile(&mut self, q: &[Vector<D>]) {
        self.state.q[..q.len()].copy_from_slice(q);
    }

    pub(super) fn relist(&mut self) -> Result<()> {
        self.system.rebuild_lists(&self.state.q)
    }

    /// Puts the engine in the state of a checked checkpoint (see
    /// [`Self::check_checkpoint`]), rebuilding the factor as it was made.
    pub fn restore_checkpoint(&mut self, c: &Checkpoint<D>) -> Result<()> {
        let pool = self.pool.clone();
        pool.install(|| self.restore_inner(c))
    }

    fn restore_inner(&mut self, c: &Checkpoint<D>) -> Result<()> {
        self.solver.precond = Precond::Empty;
        super::factor_policy::invalidate(&mut self.solver);
        let mut rebuilt_factor = None;
        if let (Some(f), LinearSolverKind::Cholesky) =
            (&c.factor, self.options.factor.linear_solver)
        {
            // The factor: pattern and values as they were built. Both depend on the
            // positions only, so fresh lists at those positions reproduce them bit for bit.
            self.set_mobile(&f.pattern_positions);
            self.relist()?;
            self.system.evaluate(At::Current, &self.state.q)?;
            let mut cx = self.options.solve_context(&self.state, &mut self.timers);
            let (mut chol, mut matrix) = self.solver.analyse(&self.system, At::Current, &mut cx)?;
            self.set_mobile(&f.factor_positions);
            self.relist()?;
            self.system.evaluate(At::Current, &self.state.q)?;
            self.state.active.copy_from_slice(&f.factor_active);
            let mut cx = self.options.solve_context(&self.state, &mut self.timers);
            self.solver
                .factor(&self.system, At::Current, &mut chol, &mut matrix, &mut cx)?;
            rebuilt_factor = Some((chol, matrix, f.age, f.rebuilds_since_analysis));
        }
        // The current lists and evaluation.
        if !c.list_positions.is_empty() {
            self.set_mobile(&c.list_positions);
        }
        self.relist()?;
        self.set_mobile(&c.geometry_positions);
        self.system.evaluate(At::Current, &self.state.q)?;
        self.system.set_list_epoch(c.rebuilds);
        if let Some((chol, matrix, age, since)) = rebuilt_factor {
            self.solver.precond = Precond::Cholesky {
                chol,
                matrix,
                age,
                analysed_at: c.rebuilds.wrapping_sub(since),
            };
        } else if self.options.factor.linear_solver == LinearSolverKind::Cg {
            self.solver.precond = Precond::Jacobi {
                inv_diag: Vec::new(),
            };
        }
        // The state itself.
        self.set_mobile(&c.positions);
        let s = &mut self.state;
        s.p.copy_from_slice(&c.momenta);
        s.lambda_half.copy_from_slice(&c.lambda_half);
        s.lambda_half_prev.copy_from_slice(&c.lambda_half_prev);
        s.pressure.copy_from_slice(&c.pressure);
        s.pressure_prev.copy_from_slice(&c.pressure_prev);
        s.active.copy_from_slice(&c.active);
        s.step = c.step;
        s.time = c.time;
        let k = &mut self.solver.counts;
        k.factorizations = c.factorizations;
        k.single_factorizations = c.single_factorizations;
        k.single_factor_fallbacks = c.single_factor_fallbacks;
        k.double_factor_retries = c.double_factor_retries;
        k.symbolic_analyses = c.symbolic_analyses;
        self.solver.state = if c.refactor_due {
            FactorState::Due
        } else {
            FactorState::Kept
        };
        self.set_deferred_dt(c.deferred_dt);
        self.clear_history();
        Ok(())
    }
}
