//! The step: one RATTLE stage, or the composition's three ([`Integrator::weights`]), with
//! the deferred momentum projection (the SHAKE form) between steps and the fall back to
//! the last good state when a stage fails.
//!
//! [`Integrator::weights`]: super::options::Integrator::weights

use super::engine::Engine;
use super::factor_policy;
use crate::error::Result;
use crate::state::State;
use crate::system::{At, ConstrainedSystem, StepCounts};
use std::time::Instant;

impl<S: ConstrainedSystem<D>, const D: usize> Engine<S, D> {
    /// Advances `n` steps; stops at the first error with the state of the last good step.
    ///
    /// With [`StepOptions::defer_projection`] (and a system whose projection cannot
    /// change its active set) the steps before the last skip the momentum projection:
    /// RATTLE and SHAKE give the same positions (Leimkuhler & Skeel 1994), because the
    /// projection's multiplier only adds to the next stage's in the same direction
    /// `Gᵀ(q)`. The momenta are projected at the end (or at the last good state when a
    /// step fails), so between calls the state is RATTLE's at an integer time; the skipped
    /// steps' diagnostics carry no energies or momenta (NaN).
    ///
    /// [`StepOptions::defer_projection`]: super::options::StepOptions::defer_projection
    pub fn advance(&mut self, n: u64) -> Result<()> {
        for k in 0..n {
            self.advance_one(k + 1 == n)?;
        }
        Ok(())
    }

    /// Whether the stages may defer their projection at all.
    fn may_defer(&self) -> bool {
        self.options.step.defer_projection
            && self.system.n_constraints() > 0
            && !self.system.unilateral()
    }

    /// One step of an [`Engine::advance`]: its projection deferred unless it is the `last`
    /// (then the momenta are RATTLE's at its end). A step that fails leaves the last good
    /// state with its momenta projected.
    pub fn advance_one(&mut self, last: bool) -> Result<()> {
        let defer = !last && self.may_defer();
        match self.step_with(defer) {
            Ok(()) if defer => Ok(()),
            Ok(()) => self.finalize(),
            Err(e) => {
                // The last good state gets its momenta projected like any other end.
                let _ = self.finalize();
                Err(e)
            }
        }
    }

    /// One step: one stage, or the composition's three.
    pub fn step_once(&mut self) -> Result<()> {
        self.finalize()?;
        self.step_with(false)
    }

    /// The step of the projection a deferred step left pending (see [`Engine::advance`]).
    pub fn deferred_dt(&self) -> Option<f64> {
        self.pending_h
    }

    /// Marks the state's momenta as deferred by a step of `h` (a restored checkpoint's).
    pub fn set_deferred_dt(&mut self, h: Option<f64>) {
        self.pending_h = h.filter(|h| h.is_finite() && *h != 0.0);
    }

    /// The deferred momentum projection, if a step left one (see [`Engine::advance`]).
    pub fn finalize(&mut self) -> Result<()> {
        let Some(h) = self.pending_h.take() else {
            return Ok(());
        };
        let pool = self.pool.clone();
        pool.install(|| {
            self.resize_work();
            self.ensure_factor(At::Current)?;
            self.projection(h).deferred()
        })
    }

    /// One step, its projection deferred when `defer`.
    fn step_with(&mut self, defer: bool) -> Result<()> {
        let t0 = Instant::now();
        let weights = self.options.step.integrator.weights();
        let saved = (weights.len() > 1).then(|| (self.state.clone(), self.pending_h));
        // The active set to fall back to if the step fails (a reused buffer).
        self.work.saved_active.clear();
        self.work.saved_active.extend_from_slice(&self.state.active);
        let out = self.stages(weights, defer);
        self.stage_dt = self.dt;
        match &out {
            Ok(total) => self.record(*total),
            Err(_) => self.fall_back(saved)?,
        }
        self.timers.total += t0.elapsed().as_secs_f64();
        out.map(|_| ())
    }

    /// The stages of one step with the composition's `weights`.
    fn stages(&mut self, weights: &[f64], defer: bool) -> Result<StepCounts> {
        let pool = self.pool.clone();
        let mut total = StepCounts::default();
        let may_defer = self.may_defer();
        for (k, &w) in weights.iter().enumerate() {
            self.stage_dt = w * self.dt;
            // Within a composition the stages before the last defer as well.
            let stage_defers = may_defer && (defer || k + 1 < weights.len());
            let outcome = pool.install(|| self.stage(stage_defers));
            factor_policy::end_of_stage(&mut self.solver);
            let st = outcome?;
            total.newton += st.newton;
            total.solver += st.solver;
            total.sweeps += st.sweeps;
            total.rebuilt |= st.rebuilt;
            total.deferred = st.deferred;
        }
        Ok(total)
    }

    /// A step done: its diagnostics.
    fn record(&mut self, total: StepCounts) {
        self.state.step += 1;
        self.state.time = self.state.step as f64 * self.dt;
        let t1 = Instant::now();
        let residual = self.system.residual_stats(&self.state.active);
        let d = self.system.diagnose(&self.state, residual, total);
        self.history.push(d);
        self.timers.diagnostics += t1.elapsed().as_secs_f64();
    }

    /// A step failed: back to the last good state. A single stage commits nothing before
    /// it succeeds; a composition may have committed earlier stages.
    fn fall_back(&mut self, saved: Option<(State<D>, Option<f64>)>) -> Result<()> {
        if let Some((state, pending)) = saved {
            self.pending_h = pending;
            let pool = self.pool.clone();
            pool.install(|| self.restore_state(state))?;
        } else if self.state.active != self.work.saved_active {
            self.state.active.copy_from_slice(&self.work.saved_active);
            factor_policy::invalidate(&mut self.solver);
        }
        Ok(())
    }
}
