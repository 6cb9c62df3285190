//! One RATTLE stage as a sequence of named stages, each computed into the workspace; the
//! state changes only in [`Engine::commit`], once the stage succeeded:
//!
//! 1. [`free_flight`](Engine::free_flight): `q* = qⁿ + h M⁻¹ (pⁿ + h/2 F(qⁿ))`, with the
//!    neighbour lists rebuilt first when `q*` could leave them ([`Engine::refresh_lists`]);
//! 2. [`position_stage`](Engine::position_stage): Newton–Raphson for `λ^{n+1/2}` (the
//!    drift alone without constraints);
//! 3. [`first_kick`](Engine::first_kick): `p^{n+1/2} = p* − h/2 G(qⁿ)ᵀ λ^{n+1/2}`, and the
//!    system evaluated at `q^{n+1}`;
//! 4. [`projection_stage`](Engine::projection_stage): `λ^{n+1}` making the momenta
//!    tangent (skipped in the deferred form);
//! 5. [`second_kick`](Engine::second_kick): `p^{n+1} = p^{n+1/2} + h/2 F(q^{n+1}) −
//!    h/2 G(q^{n+1})ᵀ λ^{n+1}`;
//! 6. [`commit`](Engine::commit), and the factor policy's verdict on the factor.

use super::engine::Engine;
use super::factor_policy;
use super::position::{NewtonCounts, PositionStage};
use super::projection::ProjectionCounts;
use crate::diagnostics::timed;
use crate::error::{HpmError, Result};
use crate::math::Vector;
use crate::system::{At, ConstrainedSystem, StepCounts};
use rayon::prelude::*;

impl<S: ConstrainedSystem<D>, const D: usize> Engine<S, D> {
    /// One stage, redone (at most twice) when the lists or the factor were the cause of a
    /// failure.
    pub(super) fn stage(&mut self, defer: bool) -> Result<StepCounts> {
        let mut attempt = 0;
        loop {
            if let Some(counts) = self.stage_attempt(attempt, defer)? {
                return Ok(counts);
            }
            attempt += 1;
        }
    }

    /// One try at a stage: `None` when it must be redone.
    fn stage_attempt(&mut self, attempt: u32, defer: bool) -> Result<Option<StepCounts>> {
        self.resize_work();
        let rebuilt = self.refresh_lists(attempt)?;
        let Some(newton) = self.position_stage(attempt)? else {
            return Ok(None);
        };
        if !self.lists_hold(attempt)? {
            return Ok(None);
        }
        self.first_kick()?;
        if defer {
            self.second_kick(false);
            self.check_finite()?;
            self.commit(true);
            factor_policy::age_after_stage(
                &mut self.solver,
                &self.options.factor,
                newton.newton,
                None,
            );
            return Ok(Some(StepCounts {
                newton: newton.newton,
                solver: newton.solver,
                sweeps: newton.sweeps,
                rebuilt,
                deferred: true,
            }));
        }
        let refactored = self.refactor_at_new(newton.newton)?;
        let projection = self.projection_stage()?;
        self.second_kick(projection.is_some());
        self.check_finite()?;
        self.commit(false);
        let projection = projection.unwrap_or(ProjectionCounts {
            iterations: 0,
            sweeps: 1,
        });
        if !refactored {
            // (A factor built at q^{n+1} is fresh for the next stage: age 0.)
            factor_policy::age_after_stage(
                &mut self.solver,
                &self.options.factor,
                newton.newton,
                Some(projection.iterations),
            );
        }
        Ok(Some(StepCounts {
            newton: newton.newton,
            solver: newton.solver + projection.iterations,
            sweeps: newton.sweeps + projection.sweeps - 1,
            rebuilt,
            deferred: false,
        }))
    }

    /// `q* = qⁿ + h M⁻¹ (pⁿ + h/2 F(qⁿ))`.
    fn free_flight(&mut self) {
        let (sys, h) = (&self.system, self.stage_dt);
        let mass = sys.masses();
        let (q, p) = (&self.state.q, &self.state.p);
        let q_star = &mut self.work.q_star;
        timed(&mut self.timers.kicks, || {
            q_star.par_iter_mut().enumerate().for_each(|(i, qs)| {
                let p = sys.half_kick(At::Current, i, &p[i], h);
                *qs = q[i] + p * (h / mass[i]);
            });
        });
    }

    /// The free flight, with the lists rebuilt (and the system evaluated again at `qⁿ`)
    /// when it could take a pair past them, or when the stage is redone. Returns whether
    /// they were rebuilt.
    fn refresh_lists(&mut self, attempt: u32) -> Result<bool> {
        self.free_flight();
        // The lists must hold every pair that can come within the support during the stage.
        let predicted = self.system.list_displacement(&self.work.q_star);
        if !predicted.is_finite() {
            return Err(HpmError::NonFinite {
                step: self.state.step + 1,
                what: "predicted positions".into(),
            });
        }
        if predicted <= 0.8 * self.system.list_margin() && attempt == 0 {
            return Ok(false);
        }
        self.rebuild_lists()?;
        let (sys, q) = (&mut self.system, &self.state.q);
        timed(&mut self.timers.geometry, || sys.evaluate(At::Current, q))?;
        // F(qⁿ) from the new evaluation, so that both half kicks use the same one.
        self.free_flight();
        Ok(true)
    }

    /// Newton–Raphson for `λ^{n+1/2}` into `work.lambda`, `q^{n+1}` into `work.q_new`
    /// (the drift `q*` without constraints). `None` when the factor policy redoes the
    /// stage after a failure.
    fn position_stage(&mut self, attempt: u32) -> Result<Option<NewtonCounts>> {
        let nm = self.system.n_mobile();
        if self.system.n_constraints() == 0 {
            let w = &mut self.work;
            w.q_new[..nm].copy_from_slice(&w.q_star);
            return Ok(Some(NewtonCounts {
                newton: 0,
                solver: 0,
                sweeps: 1,
            }));
        }
        self.ensure_factor(At::Current)?;
        // Warm start: linear extrapolation of the last two multipliers (O(h²) close).
        let s = &self.state;
        for (i, l) in self.work.lambda.iter_mut().enumerate() {
            *l = 2.0 * s.lambda_half[i] - s.lambda_half_prev[i];
        }
        let result = PositionStage {
            sys: &mut self.system,
            state: &mut self.state,
            solver: &mut self.solver,
            anderson: &mut self.anderson,
            work: &mut self.work,
            options: &self.options,
            timers: &mut self.timers,
            h: self.stage_dt,
        }
        .solve();
        match result {
            Ok(counts) => Ok(Some(counts)),
            Err(HpmError::NewtonNotConverged { .. })
                if attempt == 0 && factor_policy::retry_after_newton_failure(&mut self.solver) =>
            {
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// Whether the lists still hold every pair for `q^{n+1}` (otherwise the stage is
    /// redone with fresh ones, twice at most).
    fn lists_hold(&self, attempt: u32) -> Result<bool> {
        let nm = self.system.n_mobile();
        if self.system.list_displacement(&self.work.q_new[..nm]) <= self.system.list_margin() {
            return Ok(true);
        }
        if attempt > 1 {
            return Err(HpmError::Geometry(format!(
                "step {}: particles move more than half the Verlet skin in one step; \
                 reduce dt or increase the skin",
                self.state.step + 1
            )));
        }
        Ok(false)
    }

    /// `p^{n+1/2} = p* − h/2 G(qⁿ)ᵀ λ^{n+1/2}` (`work.force` holds `Gᵀλ`), then the
    /// system evaluated at `q^{n+1}`.
    fn first_kick(&mut self) -> Result<()> {
        let (sys, h) = (&self.system, self.stage_dt);
        let constrained = sys.n_constraints() > 0;
        let w = &mut self.work;
        let p = &self.state.p;
        timed(&mut self.timers.kicks, || {
            let force = &w.force;
            w.p_half.par_iter_mut().enumerate().for_each(|(i, ph)| {
                let kicked = sys.half_kick(At::Current, i, &p[i], h);
                *ph = if constrained {
                    kicked - force[i] * (0.5 * h)
                } else {
                    kicked
                };
            });
        });
        let (sys, q_new) = (&mut self.system, &self.work.q_new);
        timed(&mut self.timers.geometry, || sys.evaluate(At::New, q_new))
    }

    /// The factor policy's choice to remake the factor at `q^{n+1}` before the projection
    /// (and the making of it); returns whether it was remade.
    fn refactor_at_new(&mut self, newton_iterations: u32) -> Result<bool> {
        if self.system.n_constraints() == 0 {
            return Ok(false);
        }
        let unilateral = self.system.unilateral();
        let (solver, options) = (&mut self.solver, &self.options.factor);
        if !factor_policy::refactor_before_projection(
            solver,
            options,
            newton_iterations,
            unilateral,
        ) {
            return Ok(false);
        }
        self.ensure_factor(At::New)?;
        Ok(true)
    }

    /// `λ^{n+1}` into `work.mu` (`None` without constraints).
    fn projection_stage(&mut self) -> Result<Option<ProjectionCounts>> {
        if self.system.n_constraints() == 0 {
            return Ok(None);
        }
        let h = self.stage_dt;
        self.projection(h).at_new().map(Some)
    }

    /// `p^{n+1} = p^{n+1/2} + h/2 F(q^{n+1})`, less `h/2 G(q^{n+1})ᵀ λ^{n+1}` when
    /// `projected` (in the deferred form the next stage's multiplier absorbs it).
    fn second_kick(&mut self, projected: bool) {
        let (sys, h) = (&self.system, self.stage_dt);
        let w = &mut self.work;
        timed(&mut self.timers.kicks, || {
            if projected {
                sys.gradient_transpose(At::New, &w.mu, &mut w.force);
            }
            let (force, p_half) = (&w.force, &w.p_half);
            w.p_new.par_iter_mut().enumerate().for_each(|(i, pn)| {
                let kicked = sys.half_kick(At::New, i, &p_half[i], h);
                *pn = if projected {
                    kicked - force[i] * (0.5 * h)
                } else {
                    kicked
                };
            });
        });
    }

    /// The stage's new positions and momenta must be finite.
    fn check_finite(&self) -> Result<()> {
        let nm = self.system.n_mobile();
        let finite = |v: &[Vector<D>]| v.iter().all(|x| x.iter().all(|c| c.is_finite()));
        if finite(&self.work.p_new) && finite(&self.work.q_new[..nm]) {
            return Ok(());
        }
        Err(HpmError::NonFinite {
            step: self.state.step + 1,
            what: "positions or momenta".into(),
        })
    }

    /// The stage's results become the state: `q^{n+1}`, `p^{n+1}` (or, `deferred`,
    /// `p̃^{n+1} = p^{n+1/2} + h/2 F(q^{n+1})` with the projection pending), `λ^{n+1/2}`
    /// and (unless `deferred`) `λ^{n+1}`.
    fn commit(&mut self, deferred: bool) {
        let nm = self.system.n_mobile();
        let constrained = self.system.n_constraints() > 0;
        let (s, w) = (&mut self.state, &mut self.work);
        for i in 0..nm {
            s.q[i] = self.system.wrap(w.q_new[i]);
        }
        std::mem::swap(&mut s.p, &mut w.p_new);
        if constrained {
            std::mem::swap(&mut s.lambda_half_prev, &mut s.lambda_half);
            s.lambda_half.copy_from_slice(&w.lambda);
        }
        if constrained && !deferred {
            std::mem::swap(&mut s.pressure_prev, &mut s.pressure);
            s.pressure.copy_from_slice(&w.mu);
        }
        self.system.commit();
        self.pending_h = deferred.then_some(self.stage_dt);
    }
}
