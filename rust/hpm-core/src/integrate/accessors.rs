//! State changes and accessors of the engine, for every system alike.

use super::engine::Engine;
use super::options::SolverOptions;
use crate::diagnostics::PhaseTimers;
use crate::error::{invalid, Result};
use crate::math::Vector;
use crate::state::State;
use crate::system::{At, ConstrainedSystem};

impl<S: ConstrainedSystem<D>, const D: usize> Engine<S, D> {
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
        super::factor_policy::invalidate(&mut self.solver);
        // Its momenta are integer-time ones (a restored deferred projection is set after).
        self.set_deferred_dt(None);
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
        // The momenta a caller sees and changes are integer-time ones. (A deferred
        // projection that cannot be made leaves the momenta as they are.)
        let _ = self.finalize();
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
        SolverOptions,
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
    pub fn options(&self) -> &SolverOptions {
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
