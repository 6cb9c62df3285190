//! RATTLE's position stage: Newton–Raphson for `λ^{n+1/2}` on
//! `g(q* − h²/2 M⁻¹ G(qⁿ)ᵀ λ) = 0`, Anderson-mixed quasi-Newton steps with the factor of
//! `A(qⁿ)` first, exact Newton steps once that is slow, and (unilateral systems) the
//! active-set sweeps around it ([`super::active_set`]).

use super::active_set::{mask, Sweeps};
use super::factor_policy;
use super::options::SolverOptions;
use super::workspace::Workspace;
use crate::constraint::ConstraintSolver;
use crate::diagnostics::{timed, PhaseTimers};
use crate::error::{HpmError, Result};
use crate::linalg::Anderson;
use crate::state::State;
use crate::system::{At, ConstrainedSystem};
use rayon::prelude::*;

/// Iterations of one position stage.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct NewtonCounts {
    pub newton: u32,
    pub solver: u32,
    pub sweeps: u32,
}

/// What the position stage works with: the engine's parts, borrowed apart.
pub(crate) struct PositionStage<'a, S, const D: usize> {
    pub sys: &'a mut S,
    pub state: &'a mut State<D>,
    pub solver: &'a mut ConstraintSolver<D>,
    pub anderson: &'a mut Anderson,
    pub work: &'a mut Workspace<D>,
    pub options: &'a SolverOptions,
    pub timers: &'a mut PhaseTimers,
    /// The stage's step.
    pub h: f64,
}

impl<S: ConstrainedSystem<D>, const D: usize> PositionStage<'_, S, D> {
    /// Newton–Raphson for `λ` (warm start in `work.lambda`). Leaves `work.q_new` and
    /// `work.force = G(qⁿ)ᵀ λ`; may change the active set of the state.
    pub fn solve(&mut self) -> Result<NewtonCounts> {
        let unilateral = self.sys.unilateral();
        for (l, &a) in self.work.lambda.iter_mut().zip(&self.state.active) {
            if !a || (unilateral && *l < 0.0) {
                *l = 0.0;
            }
        }
        let mut counts = NewtonCounts::default();
        let mut sweeps = Sweeps::new("position stage");
        loop {
            sweeps.begin();
            counts.newton += self.iterate(counts.newton, &mut counts.solver)?;
            counts.sweeps = sweeps.count;
            if !unilateral {
                return Ok(counts);
            }
            let w = &mut *self.work;
            let violated = Some((&w.r[..], self.options.step.tolerance));
            let step = self.state.step;
            if !sweeps.update(
                &mut self.state.active,
                &mut w.lambda,
                violated,
                step,
                counts.newton,
            )? {
                return Ok(counts);
            }
            // The Newton matrix must carry the new active set.
            if factor_policy::active_set_changed(self.solver, &self.options.factor) {
                let mut cx = self.options.solve_context(self.state, self.timers);
                self.solver.ensure(&*self.sys, At::Current, &mut cx)?;
            }
        }
    }

    /// Newton iterations with the current active set until the residual is within the
    /// tolerance; returns their number (`done`: iterations of earlier sweeps).
    fn iterate(&mut self, done: u32, solver_iterations: &mut u32) -> Result<u32> {
        let o = &self.options.step;
        let h = self.h;
        let mut it = 0usize;
        let mut best = f64::INFINITY;
        let mut last_res = f64::INFINITY;
        self.anderson.reset();
        loop {
            let res = self.residual(it)?;
            if res <= o.tolerance {
                return Ok(it as u32);
            }
            best = best.min(res);
            if it >= o.max_newton || (it > 5 && res > 1e3 * best) {
                return Err(HpmError::NewtonNotConverged {
                    step: self.state.step,
                    residual: res,
                    iterations: done as usize + it,
                    tolerance: o.tolerance,
                });
            }
            // Quasi-Newton with Anderson mixing first; exact Newton once it is slow.
            let exact = it >= o.exact_newton_after;
            *solver_iterations += self.direction(exact)?;
            mask(&self.state.active, &mut self.work.delta);
            let scale = 2.0 / (h * h);
            if res > last_res || exact {
                self.anderson.reset();
            }
            last_res = res;
            let w = &mut *self.work;
            for d in w.delta.iter_mut() {
                *d *= scale;
            }
            if exact {
                for (l, d) in w.lambda.iter_mut().zip(&w.delta) {
                    *l += d;
                }
            } else {
                self.anderson.step(&mut w.lambda, &w.delta);
            }
            it += 1;
        }
    }

    /// The iterate `q = q* − h²/2 M⁻¹ Gᵀ λ`, its constraint values into `work.rhs` (zero
    /// for inactive constraints) and the largest active residual.
    fn residual(&mut self, it: usize) -> Result<f64> {
        let (sys, w, h) = (&mut *self.sys, &mut *self.work, self.h);
        let nm = sys.n_mobile();
        timed(&mut self.timers.kicks, || {
            sys.gradient_transpose(At::Current, &w.lambda, &mut w.force);
            let mass = sys.masses();
            let (q_star, force) = (&w.q_star, &w.force);
            w.q_new[..nm]
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, qn)| {
                    *qn = q_star[i] - force[i] * (0.5 * h * h / mass[i]);
                });
        });
        timed(&mut self.timers.newton_density, || {
            sys.constraint_values(&w.q_new, &mut w.g, &mut w.r)
        });
        let active = &self.state.active;
        let mut res = 0.0f64;
        let mut finite = true;
        for i in 0..w.r.len() {
            let r = w.r[i];
            finite &= r.is_finite();
            w.rhs[i] = if active[i] { w.g[i] } else { 0.0 };
            if active[i] {
                res = res.max(r.abs());
            }
        }
        if !finite {
            return Err(HpmError::NonFinite {
                step: self.state.step + 1,
                what: format!("{} during Newton iteration {it}", sys.constraint_name()),
            });
        }
        Ok(res)
    }

    /// The Newton direction into `work.delta`: exact (the Jacobian at the iterate, by
    /// BiCGSTAB with the kept factor) when asked and possible, else quasi-Newton with the
    /// factor of `A(qⁿ)`. Returns the linear-solver iterations.
    fn direction(&mut self, exact: bool) -> Result<u32> {
        if exact && self.solver.has_factor() {
            // G at the iterate, into the system's new slot (overwritten later).
            self.sys.evaluate(At::New, &self.work.q_new)?;
            let (sys, solver, w) = (&*self.sys, &mut *self.solver, &mut *self.work);
            let mut cx = self.options.solve_context(self.state, self.timers);
            if let Ok(n) = solver.exact_newton_direction(sys, &w.rhs, &mut w.delta, &mut cx) {
                return Ok(n);
            }
        }
        let (sys, solver, w) = (&*self.sys, &mut *self.solver, &mut *self.work);
        let mut cx = self.options.solve_context(self.state, self.timers);
        solver.newton_direction(sys, &w.rhs, &mut w.delta, &mut cx)
    }
}
