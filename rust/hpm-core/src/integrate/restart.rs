//! Checkpoints, state changes and accessors of the engine, for every system alike.

use super::engine::{Checkpoint, Engine, FactorCheckpoint, CHECKPOINT_FORMAT};
use crate::diagnostics::PhaseTimers;
use crate::error::{invalid, Result};
use crate::linalg::constraint::{FactorState, Precond, SolveContext};
use crate::linalg::LinearSolverKind;
use crate::state::State;
use crate::system::{At, ConstrainedSystem};
use crate::Vector;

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

    fn relist(&mut self) -> Result<()> {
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
        self.solver.mark_due();
        let mut rebuilt_factor = None;
        if let (Some(f), LinearSolverKind::Cholesky) = (&c.factor, self.options.linear_solver) {
            // The factor: pattern and values as they were built. Both depend on the
            // positions only, so fresh lists at those positions reproduce them bit for bit.
            self.set_mobile(&f.pattern_positions);
            self.relist()?;
            self.system.evaluate(At::Current, &self.state.q)?;
            let mut cx = SolveContext::new(
                &self.options,
                &self.state.active,
                self.state.step,
                &mut self.timers,
            );
            let (mut chol, mut matrix) = self.solver.analyse(&self.system, At::Current, &mut cx)?;
            self.set_mobile(&f.factor_positions);
            self.relist()?;
            self.system.evaluate(At::Current, &self.state.q)?;
            self.state.active.copy_from_slice(&f.factor_active);
            let mut cx = SolveContext::new(
                &self.options,
                &self.state.active,
                self.state.step,
                &mut self.timers,
            );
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
        } else if self.options.linear_solver == LinearSolverKind::Cg {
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
        self.clear_history();
        Ok(())
    }

    /// Replaces the state by `state` (same sizes, finite), re-evaluating the system; the
    /// factor is made again before the next stage. On error nothing changes.
    pub fn load_state(&mut self, state: State<D>) -> Result<()> {
        let s = &self.state;
        if state.q.len() != s.q.len()
            || state.p.len() != s.p.len()
            || state.lambda_half.len() != s.lambda_half.len()
            || state.lambda_half_prev.len() != s.lambda_half.len()
            || state.pressure.len() != s.lambda_half.len()
            || state.pressure_prev.len() != s.lambda_half.len()
            || state.active.len() != s.active.len()
        {
            return invalid(format!(
                "state has {} positions, {} momenta and {} multipliers; this simulation has \
                 {}, {} and {}",
                state.q.len(),
                state.p.len(),
                state.lambda_half.len(),
                s.q.len(),
                s.p.len(),
                s.lambda_half.len()
            ));
        }
        let finite = state
            .q
            .iter()
            .chain(&state.p)
            .all(|v| v.iter().all(|x| x.is_finite()))
            && [
                &state.lambda_half,
                &state.lambda_half_prev,
                &state.pressure,
                &state.pressure_prev,
            ]
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()))
            && state.time.is_finite();
        if !finite {
            return invalid("state contains non-finite values");
        }
        let old = std::mem::replace(&mut self.state, state);
        let pool = self.pool.clone();
        let r = pool.install(|| -> Result<()> {
            self.relist()?;
            self.system.evaluate(At::Current, &self.state.q)
        });
        if let Err(e) = r {
            self.state = old;
            let _ = pool.install(|| -> Result<()> {
                self.relist()?;
                self.system.evaluate(At::Current, &self.state.q)
            });
            return invalid(format!("cannot load state: {e}"));
        }
        self.solver.mark_due();
        Ok(())
    }

    // ---- momenta ------------------------------------------------------------------------

    /// Negates every momentum (the multipliers' warm starts stay: the pressure is even
    /// under time reversal). RATTLE is time-reversible, so stepping on retraces the
    /// trajectory up to the Newton tolerance.
    pub fn reverse_momenta(&mut self) {
        self.set_momenta(|p| -p);
    }

    /// Replaces every momentum by `f(p)`; the warm starts of the multipliers lose their
    /// trend (the last two values are made equal).
    pub fn set_momenta(&mut self, f: impl Fn(Vector<D>) -> Vector<D>) {
        let s = &mut self.state;
        for p in s.p.iter_mut() {
            *p = f(*p);
        }
        s.lambda_half_prev.copy_from_slice(&s.lambda_half);
        s.pressure_prev.copy_from_slice(&s.pressure);
    }

    /// Kinetic energy of the mobile particles.
    pub fn kinetic_energy(&self) -> f64 {
        self.state
            .p
            .iter()
            .zip(self.system.masses())
            .map(|(p, &m)| p.norm_squared() / (2.0 * m))
            .sum()
    }

    /// Sets every momentum to zero (the warm starts forget their trend).
    pub fn zero_momenta(&mut self) {
        self.set_momenta(|_| Vector::<D>::zeros());
    }

    /// Relaxation by kinetic damping: `steps` steps, with every momentum set to zero
    /// whenever the kinetic energy has passed a maximum. Returns the number of resets.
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

    // ---- accessors ------------------------------------------------------------------------

    /// The system, its state, the options, the time step and the thread pool, e.g. to put
    /// the system into a [`crate::system::sum::Sum`] with another.
    pub fn into_parts(
        self,
    ) -> (
        S,
        State<D>,
        crate::integrate::SolverOptions,
        f64,
        std::sync::Arc<rayon::ThreadPool>,
    ) {
        (self.system, self.state, self.options, self.dt, self.pool)
    }

    pub fn system(&self) -> &S {
        &self.system
    }
    pub fn state(&self) -> &State<D> {
        &self.state
    }
    pub fn options(&self) -> &crate::integrate::SolverOptions {
        &self.options
    }
    pub fn dt(&self) -> f64 {
        self.dt
    }
    pub fn step_count(&self) -> u64 {
        self.state.step
    }
    pub fn time(&self) -> f64 {
        self.state.time
    }
    pub fn history(&self) -> &[S::Diagnostics] {
        &self.history
    }
    pub fn clear_history(&mut self) {
        self.history.clear();
    }
    pub fn timers(&self) -> &PhaseTimers {
        &self.timers
    }
    /// Multipliers `λ^{n+1/2}` of the last position stage.
    pub fn multipliers(&self) -> &[f64] {
        &self.state.lambda_half
    }
    /// Numeric factorisations so far.
    pub fn factorizations(&self) -> u64 {
        self.solver.counts.factorizations
    }
    /// Factorisations made in single precision.
    pub fn single_factorizations(&self) -> u64 {
        self.solver.counts.single_factorizations
    }
    /// Single-precision factorisations redone in double precision.
    pub fn single_factor_fallbacks(&self) -> u64 {
        self.solver.counts.single_factor_fallbacks
    }
    /// Stages redone with a double-precision factor after a Newton failure.
    pub fn double_factor_retries(&self) -> u64 {
        self.solver.counts.double_factor_retries
    }
    /// Symbolic analyses (pattern, ordering, symbolic factor) so far.
    pub fn symbolic_analyses(&self) -> u64 {
        self.solver.counts.symbolic_analyses
    }
    /// Neighbour-list builds so far.
    pub fn rebuilds(&self) -> u64 {
        self.system.list_epoch()
    }
    /// (rows, stored entries of `A`, entries of its factor) of the last factorisation.
    pub fn matrix_stats(&self) -> (usize, usize, usize) {
        let nc = self.system.n_constraints();
        match self.solver.matrix_stats(nc) {
            (_, 0, 0) if nc == 0 => (0, 0, 0),
            s => s,
        }
    }
    /// Estimated flops of one numeric factorisation (tree pieces, top).
    pub fn factor_flops(&self) -> Option<(f64, f64)> {
        self.solver.factor_flops()
    }
}
