//! RATTLE's momentum projection: `λ^{n+1}` such that `G(q^{n+1}) M⁻¹ p^{n+1} = 0` with
//! `p^{n+1} = p^{n+1/2} + h/2 F(q^{n+1}) − h/2 G(q^{n+1})ᵀ λ^{n+1}`, by PCG with the kept
//! factor; for unilateral systems inside the active-set loop of [`super::active_set`]
//! (a constraint whose multiplier would pull is released). The deferred form (SHAKE's
//! positions, the momenta made tangent only at the end) projects the state's momenta at
//! `qⁿ` instead.

use super::active_set::{mask, Sweeps};
use super::engine::Engine;
use super::options::SolverOptions;
use super::workspace::Workspace;
use crate::constraint::ConstraintSolver;
use crate::diagnostics::{timed, PhaseTimers};
use crate::error::Result;
use crate::state::State;
use crate::system::{At, ConstrainedSystem};
use rayon::prelude::*;

/// Iterations of one projection.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ProjectionCounts {
    pub iterations: u32,
    pub sweeps: u32,
}

/// What the projection works with: the engine's parts, borrowed apart.
pub(crate) struct Projection<'a, S, const D: usize> {
    pub sys: &'a S,
    pub state: &'a mut State<D>,
    pub solver: &'a mut ConstraintSolver<D>,
    pub work: &'a mut Workspace<D>,
    pub options: &'a SolverOptions,
    pub timers: &'a mut PhaseTimers,
    /// The stage's step.
    pub h: f64,
}

impl<S: ConstrainedSystem<D>, const D: usize> Projection<'_, S, D> {
    /// `A(q) μ = work.rhs` at slot `at` from the warm start in `work.mu`.
    fn solve(&mut self, at: At) -> Result<u32> {
        let mut cx = self.options.solve_context(self.state, self.timers);
        let w = &mut *self.work;
        self.solver
            .projection_solve(self.sys, at, self.h, &w.rhs, &mut w.mu, &mut cx)
    }

    /// The warm start `μ = 2 λⁿ − λ^{n−1}`.
    fn warm_start(&mut self) {
        let s = &*self.state;
        for (i, m) in self.work.mu.iter_mut().enumerate() {
            *m = 2.0 * s.pressure[i] - s.pressure_prev[i];
        }
    }

    /// The stage's projection at `q^{n+1}` into `work.mu` (masked by the final active set).
    pub fn at_new(&mut self) -> Result<ProjectionCounts> {
        self.warm_start();
        let mut counts = ProjectionCounts {
            iterations: 0,
            sweeps: 0,
        };
        let mut sweeps = Sweeps::new("momentum projection");
        loop {
            sweeps.begin();
            counts.sweeps = sweeps.count;
            self.new_rhs();
            mask(&self.state.active, &mut self.work.rhs);
            mask(&self.state.active, &mut self.work.mu);
            counts.iterations += self.solve(At::New)?;
            if !self.sys.unilateral() {
                break;
            }
            let step = self.state.step;
            let (active, mu) = (&mut self.state.active, &mut self.work.mu);
            if !sweeps.update(active, mu, None, step, counts.iterations)? {
                break;
            }
        }
        mask(&self.state.active, &mut self.work.mu);
        Ok(counts)
    }

    /// `rhs = (2/h) G(q^{n+1}) M⁻¹ (p^{n+1/2} + h/2 F(q^{n+1}))`.
    fn new_rhs(&mut self) {
        let (sys, h) = (self.sys, self.h);
        let mass = sys.masses();
        let w = &mut *self.work;
        let p_half = &w.p_half;
        w.velocity.par_iter_mut().enumerate().for_each(|(i, v)| {
            *v = sys.half_kick(At::New, i, &p_half[i], h) / mass[i];
        });
        sys.gradient_times(At::New, &w.velocity, &mut w.rhs);
        w.rhs.iter_mut().for_each(|r| *r *= 2.0 / h);
    }

    /// The deferred projection of the state's momenta at `qⁿ`: `pⁿ = p̃ − h/2 G(qⁿ)ᵀ μ`
    /// with `μ` making `pⁿ` tangent, as RATTLE's last half kick; `μ` becomes `λⁿ`.
    pub fn deferred(&mut self) -> Result<()> {
        let h = self.h;
        self.warm_start();
        {
            let sys = self.sys;
            let mass = sys.masses();
            let w = &mut *self.work;
            let p = &self.state.p;
            w.velocity
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = p[i] / mass[i]);
            sys.gradient_times(At::Current, &w.velocity, &mut w.rhs);
            w.rhs.iter_mut().for_each(|r| *r *= 2.0 / h);
        }
        self.solve(At::Current)?;
        let (sys, w) = (self.sys, &mut *self.work);
        sys.gradient_transpose(At::Current, &w.mu, &mut w.force);
        let force = &w.force;
        timed(&mut self.timers.kicks, || {
            self.state
                .p
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, p)| *p -= force[i] * (0.5 * h));
        });
        let s = &mut *self.state;
        std::mem::swap(&mut s.pressure_prev, &mut s.pressure);
        s.pressure.copy_from_slice(&w.mu);
        Ok(())
    }
}

impl<S: ConstrainedSystem<D>, const D: usize> Engine<S, D> {
    /// The projection of a stage of step `h` over the engine's parts.
    pub(super) fn projection(&mut self, h: f64) -> Projection<'_, S, D> {
        Projection {
            sys: &self.system,
            state: &mut self.state,
            solver: &mut self.solver,
            work: &mut self.work,
            options: &self.options,
            timers: &mut self.timers,
            h,
        }
    }
}
