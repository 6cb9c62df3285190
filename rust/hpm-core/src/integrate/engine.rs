//! The engine: a system, its state, the integrator's workspace and the constraint solver.

use super::newton::{self, NewtonCounts};
use super::SolverOptions;
use crate::diagnostics::{timed, PhaseTimers};
use crate::error::{invalid, HpmError, Result};
use crate::linalg::constraint::{ConstraintSolver, Precision, SolveContext};
use crate::linalg::Anderson;
use crate::state::State;
use crate::system::{At, ConstrainedSystem, StepCounts};
use crate::Vector;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

/// Scratch of one stage; reused, never reallocated while sizes hold.
#[derive(Default)]
pub(crate) struct Workspace<const D: usize> {
    pub q_star: Vec<Vector<D>>,
    /// All positions (the fixed ones copied once).
    pub q_new: Vec<Vector<D>>,
    pub p_half: Vec<Vector<D>>,
    pub p_new: Vec<Vector<D>>,
    pub force: Vec<Vector<D>>,
    pub velocity: Vec<Vector<D>>,
    pub g: Vec<f64>,
    pub r: Vec<f64>,
    pub rhs: Vec<f64>,
    pub delta: Vec<f64>,
    pub lambda: Vec<f64>,
    pub mu: Vec<f64>,
    pub saved_active: Vec<bool>,
}

/// A rayon pool of `threads` workers (0: one per core), or a named error.
pub fn thread_pool(threads: usize) -> Result<rayon::ThreadPool> {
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

/// A system advanced by the integrator.
pub struct Engine<S: ConstrainedSystem<D>, const D: usize> {
    pub(crate) system: S,
    pub(crate) state: State<D>,
    pub(crate) options: SolverOptions,
    pub(crate) dt: f64,
    /// Time step of the current stage (`dt`, or a composition weight times it).
    stage_dt: f64,
    pub(crate) solver: ConstraintSolver<D>,
    anderson: Anderson,
    work: Workspace<D>,
    pub(crate) pool: Arc<rayon::ThreadPool>,
    pub(crate) history: Vec<S::Diagnostics>,
    pub(crate) timers: PhaseTimers,
    /// The step of the last stage when its momentum projection was deferred (the SHAKE
    /// form): `state.p` then holds `p^{n−1/2} + h/2 F(qⁿ)`, not yet tangent.
    pending_h: Option<f64>,
}

fn mask(active: &[bool], b: &mut [f64]) {
    if !active.iter().all(|&a| a) {
        for (x, &a) in b.iter_mut().zip(active) {
            if !a {
                *x = 0.0;
            }
        }
    }
}

impl<S: ConstrainedSystem<D>, const D: usize> Engine<S, D> {
    /// Puts `system` with positions `q` (all particles), momenta `p` (mobile particles) and
    /// the active set `active` under the integrator: the momenta are made tangent to the
    /// constraints and the initial multipliers are those that keep a half kick of the
    /// external forces tangent (hydrostatic pressure for a fluid at rest).
    pub fn build(
        system: S,
        q: Vec<Vector<D>>,
        p: Vec<Vector<D>>,
        active: Vec<bool>,
        options: SolverOptions,
        dt: f64,
        pool: Arc<rayon::ThreadPool>,
    ) -> Result<Self> {
        options.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return invalid(format!(
                "time step dt must be positive and finite, got {dt}"
            ));
        }
        let nc = system.n_constraints();
        if p.len() != system.n_mobile() || active.len() != nc || q.len() < p.len() {
            return invalid("state arrays do not match the system");
        }
        let anderson = Anderson::new(options.anderson);
        let mut engine = Self {
            system,
            state: State {
                q,
                p,
                lambda_half: vec![0.0; nc],
                lambda_half_prev: vec![0.0; nc],
                pressure: vec![0.0; nc],
                pressure_prev: vec![0.0; nc],
                active,
                step: 0,
                time: 0.0,
            },
            options,
            dt,
            stage_dt: dt,
            solver: ConstraintSolver::default(),
            anderson,
            work: Workspace::default(),
            pool: pool.clone(),
            history: Vec::new(),
            timers: PhaseTimers::default(),
            pending_h: None,
        };
        pool.install(|| engine.initialise())?;
        Ok(engine)
    }

    fn ensure_factor(&mut self, at: At) -> Result<()> {
        let mut cx = SolveContext::new(
            &self.options,
            &self.state.active,
            self.state.step,
            &mut self.timers,
        );
        self.solver.ensure(&self.system, at, &mut cx)
    }

    fn projection_solve(&mut self, at: At, b: &[f64], x: &mut [f64]) -> Result<u32> {
        let h = self.stage_dt;
        let mut cx = SolveContext::new(
            &self.options,
            &self.state.active,
            self.state.step,
            &mut self.timers,
        );
        self.solver
            .projection_solve(&self.system, at, h, b, x, &mut cx)
    }

    fn initialise(&mut self) -> Result<()> {
        let nm = self.system.n_mobile();
        let nc = self.system.n_constraints();
        self.system.evaluate(At::Current, &self.state.q)?;
        if nc > 0 {
            self.ensure_factor(At::Current)?;
            // Put the initial momenta on the tangent space (RATTLE's phase space T*M) …
            let dt = self.dt;
            let mass = self.system.masses();
            let v: Vec<Vector<D>> = (0..nm).map(|i| self.state.p[i] / mass[i]).collect();
            let mut b = vec![0.0; nc];
            self.system.gradient_times(At::Current, &v, &mut b);
            mask(&self.state.active, &mut b);
            if b.iter().any(|x| *x != 0.0) {
                let mut mu = vec![0.0; nc];
                self.projection_solve(At::Current, &b, &mut mu)?;
                let mut f = vec![Vector::<D>::zeros(); nm];
                self.system.gradient_transpose(At::Current, &mu, &mut f);
                for i in 0..nm {
                    self.state.p[i] -= f[i];
                }
            }
            // … and take the multiplier that keeps a half kick of the external forces
            // tangent as the initial pressure and Newton warm start.
            let g: Vec<Vector<D>> = (0..nm)
                .map(|i| self.system.half_kick_velocity(At::Current, i, dt))
                .collect();
            self.system.gradient_times(At::Current, &g, &mut b);
            for x in b.iter_mut() {
                *x *= 2.0 / dt;
            }
            mask(&self.state.active, &mut b);
            let mut mu = vec![0.0; nc];
            self.projection_solve(At::Current, &b, &mut mu)?;
            let s = &mut self.state;
            s.pressure.copy_from_slice(&mu);
            s.pressure_prev.copy_from_slice(&mu);
            s.lambda_half.copy_from_slice(&mu);
            s.lambda_half_prev.copy_from_slice(&mu);
        }
        let residual = self.system.residual_stats(&self.state.active);
        let counts = StepCounts {
            sweeps: 1,
            ..Default::default()
        };
        let d = self.system.diagnose(&self.state, residual, counts);
        self.history.push(d);
        Ok(())
    }

    /// Advances `n` steps; stops at the first error with the state of the last good step.
    ///
    /// With [`SolverOptions::defer_projection`] (and a system whose projection cannot
    /// change its active set) the steps before the last skip the momentum projection:
    /// RATTLE and SHAKE give the same positions (Leimkuhler & Skeel 1994), because the
    /// projection's multiplier only adds to the next stage's in the same direction
    /// `Gᵀ(q)`. The momenta are projected at the end (or at the last good state when a
    /// step fails), so between calls the state is RATTLE's at an integer time; the skipped
    /// steps' diagnostics carry no energies or momenta (NaN).
    pub fn advance(&mut self, n: u64) -> Result<()> {
        for k in 0..n {
            self.advance_one(k + 1 == n)?;
        }
        Ok(())
    }

    /// One step of an [`Engine::advance`]: its projection deferred unless it is the `last`
    /// (then the momenta are RATTLE's at its end). A step that fails leaves the last good
    /// state with its momenta projected.
    pub fn advance_one(&mut self, last: bool) -> Result<()> {
        let defer = !last
            && self.options.defer_projection
            && self.system.n_constraints() > 0
            && !self.system.unilateral();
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

    /// The deferred momentum projection, if a step left one (see [`Engine::advance`]):
    /// `pⁿ = p̃ − h/2 G(qⁿ)ᵀ μ` with `μ` making `pⁿ` tangent, as RATTLE's last half kick.
    pub fn finalize(&mut self) -> Result<()> {
        let Some(h) = self.pending_h.take() else {
            return Ok(());
        };
        let pool = self.pool.clone();
        pool.install(|| {
            let nc = self.system.n_constraints();
            self.stage_dt = h;
            self.resize_work();
            let result = (|| {
                self.ensure_factor(At::Current)?;
                let mut mu = std::mem::take(&mut self.work.mu);
                for i in 0..nc {
                    mu[i] = 2.0 * self.state.pressure[i] - self.state.pressure_prev[i];
                }
                {
                    let sys = &self.system;
                    let mass = sys.masses();
                    let w = &mut self.work;
                    let p = &self.state.p;
                    w.velocity
                        .par_iter_mut()
                        .enumerate()
                        .for_each(|(i, v)| *v = p[i] / mass[i]);
                    sys.gradient_times(At::Current, &w.velocity, &mut w.rhs);
                    w.rhs.iter_mut().for_each(|r| *r *= 2.0 / h);
                }
                let rhs = std::mem::take(&mut self.work.rhs);
                let res = self.projection_solve(At::Current, &rhs, &mut mu);
                self.work.rhs = rhs;
                if let Err(e) = res {
                    self.work.mu = mu;
                    return Err(e);
                }
                {
                    let sys = &self.system;
                    let w = &mut self.work;
                    sys.gradient_transpose(At::Current, &mu, &mut w.force);
                    let force = &w.force;
                    self.state
                        .p
                        .par_iter_mut()
                        .enumerate()
                        .for_each(|(i, p)| *p -= force[i] * (0.5 * h));
                }
                let s = &mut self.state;
                std::mem::swap(&mut s.pressure_prev, &mut s.pressure);
                s.pressure.copy_from_slice(&mu);
                self.work.mu = mu;
                Ok(())
            })();
            self.stage_dt = self.dt;
            result
        })
    }

    /// One step, its projection deferred when `defer`.
    fn step_with(&mut self, defer: bool) -> Result<()> {
        let pool = self.pool.clone();
        let t0 = Instant::now();
        let dt = self.dt;
        let weights = self.options.integrator.weights();
        let saved = (weights.len() > 1).then(|| (self.state.clone(), self.pending_h));
        // Reused buffer: the active set to fall back to if the step fails.
        let mut saved_active = std::mem::take(&mut self.work.saved_active);
        saved_active.clear();
        saved_active.extend_from_slice(&self.state.active);
        let mut total = StepCounts::default();
        let mut out = Ok(());
        let mut deferred = false;
        for (k, &w) in weights.iter().enumerate() {
            self.stage_dt = w * dt;
            // Within a composition the stages before the last defer as well.
            let stage_defers = self.options.defer_projection
                && self.system.n_constraints() > 0
                && !self.system.unilateral()
                && (defer || k + 1 < weights.len());
            let outcome = pool.install(|| self.stage(stage_defers));
            // A factor made in double precision for a retry and not replaced at the end of
            // the stage is made again in the configured precision before the next one, as
            // a run resumed from this state would.
            if self.solver.precision == Precision::Double {
                self.solver.mark_due();
            }
            self.solver.precision = Precision::Configured;
            match outcome {
                Ok(st) => {
                    total.newton += st.newton;
                    total.solver += st.solver;
                    total.sweeps += st.sweeps;
                    total.rebuilt |= st.rebuilt;
                    deferred = st.deferred;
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
                self.state.step += 1;
                self.state.time = self.state.step as f64 * dt;
                let t1 = Instant::now();
                let residual = self.system.residual_stats(&self.state.active);
                total.deferred = deferred;
                let d = self.system.diagnose(&self.state, residual, total);
                self.history.push(d);
                self.timers.diagnostics += t1.elapsed().as_secs_f64();
            }
            Err(_) => {
                // Last good state. A single stage commits nothing before it succeeds; a
                // composition may have committed earlier stages.
                if let Some((state, pending)) = saved {
                    self.pending_h = pending;
                    pool.install(|| self.restore_state(state))?;
                } else if self.state.active != saved_active {
                    self.state.active.copy_from_slice(&saved_active);
                    self.solver.mark_due();
                }
            }
        }
        self.work.saved_active = saved_active;
        self.timers.total += t0.elapsed().as_secs_f64();
        out
    }

    fn restore_state(&mut self, s: State<D>) -> Result<()> {
        self.state = s;
        self.rebuild_lists()?;
        self.system.evaluate(At::Current, &self.state.q)?;
        self.solver.mark_due();
        Ok(())
    }

    fn rebuild_lists(&mut self) -> Result<()> {
        let t0 = Instant::now();
        let r = self.system.rebuild_lists(&self.state.q);
        self.timers.neighbor_search += t0.elapsed().as_secs_f64();
        r
    }

    fn resize_work(&mut self) {
        let nm = self.system.n_mobile();
        let nc = self.system.n_constraints();
        let n = self.state.q.len();
        let w = &mut self.work;
        w.q_star.resize(nm, Vector::<D>::zeros());
        if w.q_new.len() != n {
            w.q_new.clone_from(&self.state.q);
        }
        w.p_half.resize(nm, Vector::<D>::zeros());
        w.p_new.resize(nm, Vector::<D>::zeros());
        w.force.resize(nm, Vector::<D>::zeros());
        w.velocity.resize(nm, Vector::<D>::zeros());
        for v in [
            &mut w.g,
            &mut w.r,
            &mut w.rhs,
            &mut w.delta,
            &mut w.lambda,
            &mut w.mu,
        ] {
            v.resize(nc, 0.0);
        }
    }

    /// `q* = qⁿ + h M⁻¹ (pⁿ + h/2 F(qⁿ))`.
    fn free_flight(&mut self, h: f64) {
        let sys = &self.system;
        let mass = sys.masses();
        let (q, p) = (&self.state.q, &self.state.p);
        timed(&mut self.timers.kicks, || {
            self.work
                .q_star
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, qs)| {
                    let p = sys.half_kick(At::Current, i, &p[i], h);
                    *qs = q[i] + p * (h / mass[i]);
                });
        });
    }

    /// One stage, redone (at most twice) when the lists or the factor were the cause of a
    /// failure.
    fn stage(&mut self, defer: bool) -> Result<StepCounts> {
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
        let nm = self.system.n_mobile();
        let nc = self.system.n_constraints();
        let h = self.stage_dt;
        let margin = self.system.list_margin();
        let step = self.state.step;
        self.resize_work();
        // 1. Free flight.
        self.free_flight(h);
        // The lists must hold every pair that can come within the support during the stage.
        let predicted = self.system.list_displacement(&self.work.q_star);
        if !predicted.is_finite() {
            return Err(HpmError::NonFinite {
                step: step + 1,
                what: "predicted positions".into(),
            });
        }
        let mut rebuilt = false;
        if predicted > 0.8 * margin || attempt > 0 {
            self.rebuild_lists()?;
            let (sys, q) = (&mut self.system, &self.state.q);
            timed(&mut self.timers.geometry, || sys.evaluate(At::Current, q))?;
            rebuilt = true;
            // F(qⁿ) from the new evaluation, so that both half kicks use the same one.
            self.free_flight(h);
        }
        // 2. Newton–Raphson for λ^{n+1/2} (with an active set for unilateral systems).
        let mut lambda = std::mem::take(&mut self.work.lambda);
        let counts = if nc > 0 {
            self.ensure_factor(At::Current)?;
            // Warm start: linear extrapolation of the last two multipliers (O(h²) close).
            for i in 0..nc {
                lambda[i] = 2.0 * self.state.lambda_half[i] - self.state.lambda_half_prev[i];
            }
            let result = newton::solve(
                &mut self.system,
                &mut self.state,
                &mut self.solver,
                &mut self.anderson,
                &mut self.work,
                &mut lambda,
                &self.options,
                h,
                &mut self.timers,
            );
            match result {
                Ok(c) => c,
                Err(HpmError::NewtonNotConverged { .. })
                    if attempt == 0
                        && (self.solver.factor_is_stale() || self.solver.factor_is_single()) =>
                {
                    // A stale factor, or one too coarse in single precision, may be the
                    // cause: refactorise at qⁿ (in double precision) and try once more.
                    if self.solver.factor_is_single() {
                        self.solver.precision = Precision::Double;
                        self.solver.counts.double_factor_retries += 1;
                    }
                    self.work.lambda = lambda;
                    self.solver.mark_due();
                    return Ok(None);
                }
                Err(e) => {
                    self.work.lambda = lambda;
                    return Err(e);
                }
            }
        } else {
            let w = &mut self.work;
            w.q_new[..nm].copy_from_slice(&w.q_star);
            NewtonCounts {
                newton: 0,
                solver: 0,
                sweeps: 1,
            }
        };
        // The lists must still hold every pair for q^{n+1}; otherwise redo with fresh lists.
        if self.system.list_displacement(&self.work.q_new[..nm]) > margin {
            self.work.lambda = lambda;
            if attempt > 1 {
                return Err(HpmError::Geometry(format!(
                    "step {}: particles move more than half the Verlet skin in one step; \
                     reduce dt or increase the skin",
                    step + 1
                )));
            }
            return Ok(None);
        }
        // 3. Half kick: p^{n+1/2} = p* − h/2 G(qⁿ)ᵀ λ^{n+1/2} (force holds Gᵀλ).
        {
            let sys = &self.system;
            let w = &mut self.work;
            let p = &self.state.p;
            timed(&mut self.timers.kicks, || {
                if nc > 0 {
                    let force = &w.force;
                    w.p_half.par_iter_mut().enumerate().for_each(|(i, ph)| {
                        *ph = sys.half_kick(At::Current, i, &p[i], h) - force[i] * (0.5 * h);
                    });
                } else {
                    w.p_half.par_iter_mut().enumerate().for_each(|(i, ph)| {
                        *ph = sys.half_kick(At::Current, i, &p[i], h);
                    });
                }
            });
        }
        // 4. Evaluation at q^{n+1}, then the momentum projection for λ^{n+1}.
        {
            let (sys, q_new) = (&mut self.system, &self.work.q_new);
            let r = timed(&mut self.timers.geometry, || sys.evaluate(At::New, q_new));
            if let Err(e) = r {
                self.work.lambda = lambda;
                return Err(e);
            }
        }
        if defer {
            return Ok(Some(self.commit_deferred(lambda, counts, rebuilt)?));
        }
        let mut refactored_at_new = false;
        let mut projection_sweeps = 1;
        let mut projection_iterations = 0;
        let mut mu = std::mem::take(&mut self.work.mu);
        if nc > 0 {
            // A factor that has gone stale in this stage's Newton iteration (or is old) is
            // rebuilt now, at q^{n+1}: the projection then converges in a few PCG
            // iterations, and the next stage starts with it fresh. (Not for unilateral
            // systems: the projection may change the active set the factor holds.)
            let unilateral = self.system.unilateral();
            if let (Some(age), false) = (self.solver.factor_age(), unilateral) {
                // (After a retry in double precision the factor is made again in the
                // configured precision, so the factor a stage leaves never depends on it.)
                if counts.newton > self.options.refactor_newton
                    || age + 1 >= self.options.refactor_max_age
                    || self.solver.precision == Precision::Double
                {
                    self.solver.precision = Precision::Configured;
                    self.solver.mark_due();
                    if let Err(e) = self.ensure_factor(At::New) {
                        self.work.lambda = lambda;
                        self.work.mu = mu;
                        return Err(e);
                    }
                    refactored_at_new = true;
                }
            }
            for i in 0..nc {
                mu[i] = 2.0 * self.state.pressure[i] - self.state.pressure_prev[i];
            }
            projection_sweeps = 0;
            let outcome = loop {
                projection_sweeps += 1;
                // rhs = (2/h) G(q^{n+1}) M⁻¹ (p^{n+1/2} + h/2 F)
                {
                    let sys = &self.system;
                    let mass = sys.masses();
                    let w = &mut self.work;
                    let p_half = &w.p_half;
                    w.velocity.par_iter_mut().enumerate().for_each(|(i, v)| {
                        *v = sys.half_kick(At::New, i, &p_half[i], h) / mass[i];
                    });
                    sys.gradient_times(At::New, &w.velocity, &mut w.rhs);
                    w.rhs.iter_mut().for_each(|r| *r *= 2.0 / h);
                }
                let mut rhs = std::mem::take(&mut self.work.rhs);
                mask(&self.state.active, &mut rhs);
                mask(&self.state.active, &mut mu);
                let res = self.projection_solve(At::New, &rhs, &mut mu);
                self.work.rhs = rhs;
                match res {
                    Ok(it) => projection_iterations += it,
                    Err(e) => break Err(e),
                }
                if !self.system.unilateral() {
                    break Ok(());
                }
                // Unilateral: a constraint whose multiplier would pull (μ < 0) is released,
                // so the particle may leave the surface; repeat until none is negative.
                let mut changed = false;
                for i in 0..nc {
                    if self.state.active[i] && mu[i] < 0.0 {
                        self.state.active[i] = false;
                        changed = true;
                    }
                }
                if !changed {
                    break Ok(());
                }
                if projection_sweeps > 100 {
                    break Err(HpmError::LinearSolver {
                        step: step + 1,
                        reason: "the momentum-projection active set did not settle in 100 \
                                 sweeps"
                            .into(),
                    });
                }
            };
            if let Err(e) = outcome {
                self.work.lambda = lambda;
                self.work.mu = mu;
                return Err(e);
            }
            mask(&self.state.active, &mut mu);
        }
        {
            let sys = &self.system;
            let w = &mut self.work;
            timed(&mut self.timers.kicks, || {
                if nc > 0 {
                    sys.gradient_transpose(At::New, &mu, &mut w.force);
                    let (force, p_half) = (&w.force, &w.p_half);
                    w.p_new.par_iter_mut().enumerate().for_each(|(i, pn)| {
                        *pn = sys.half_kick(At::New, i, &p_half[i], h) - force[i] * (0.5 * h);
                    });
                } else {
                    let p_half = &w.p_half;
                    w.p_new.par_iter_mut().enumerate().for_each(|(i, pn)| {
                        *pn = sys.half_kick(At::New, i, &p_half[i], h);
                    });
                }
            });
        }
        let finite = self.stage_is_finite();
        if !finite {
            self.work.lambda = lambda;
            self.work.mu = mu;
            return Err(HpmError::NonFinite {
                step: step + 1,
                what: "positions or momenta".into(),
            });
        }
        // Commit.
        let s = &mut self.state;
        for i in 0..nm {
            s.q[i] = self.system.wrap(self.work.q_new[i]);
        }
        std::mem::swap(&mut s.p, &mut self.work.p_new);
        if nc > 0 {
            std::mem::swap(&mut s.lambda_half_prev, &mut s.lambda_half);
            s.lambda_half.copy_from_slice(&lambda);
            std::mem::swap(&mut s.pressure_prev, &mut s.pressure);
            s.pressure.copy_from_slice(&mu);
        }
        self.work.lambda = lambda;
        self.work.mu = mu;
        self.system.commit();
        if !refactored_at_new {
            // A factor built at q^{n+1} is fresh for the next stage (age 0).
            if let Some(age) = self.solver.age_factor() {
                if counts.newton > self.options.refactor_newton
                    || projection_iterations > self.options.refactor_cg
                    || age >= self.options.refactor_max_age
                {
                    self.solver.mark_due();
                }
            }
        }
        self.pending_h = None;
        Ok(Some(StepCounts {
            newton: counts.newton,
            solver: counts.solver + projection_iterations,
            sweeps: counts.sweeps + projection_sweeps - 1,
            rebuilt,
            deferred: false,
        }))
    }

    /// Whether the stage's new positions and momenta are finite.
    fn stage_is_finite(&self) -> bool {
        let nm = self.system.n_mobile();
        let finite = |v: &[Vector<D>]| v.iter().all(|x| x.iter().all(|c| c.is_finite()));
        finite(&self.work.p_new) && finite(&self.work.q_new[..nm])
    }

    /// The end of a stage whose projection is deferred (the SHAKE form): `p̃^{n+1} =
    /// p^{n+1/2} + h/2 F(q^{n+1})` is kept for the next stage's kick, whose Newton
    /// multiplier then absorbs the projection's.
    fn commit_deferred(
        &mut self,
        lambda: Vec<f64>,
        counts: NewtonCounts,
        rebuilt: bool,
    ) -> Result<StepCounts> {
        let nm = self.system.n_mobile();
        let h = self.stage_dt;
        {
            let sys = &self.system;
            let w = &mut self.work;
            let p_half = &w.p_half;
            timed(&mut self.timers.kicks, || {
                w.p_new.par_iter_mut().enumerate().for_each(|(i, pn)| {
                    *pn = sys.half_kick(At::New, i, &p_half[i], h);
                });
            });
        }
        let finite = self.stage_is_finite();
        if !finite {
            self.work.lambda = lambda;
            return Err(HpmError::NonFinite {
                step: self.state.step + 1,
                what: "positions or momenta".into(),
            });
        }
        let s = &mut self.state;
        for i in 0..nm {
            s.q[i] = self.system.wrap(self.work.q_new[i]);
        }
        std::mem::swap(&mut s.p, &mut self.work.p_new);
        std::mem::swap(&mut s.lambda_half_prev, &mut s.lambda_half);
        s.lambda_half.copy_from_slice(&lambda);
        self.work.lambda = lambda;
        self.system.commit();
        self.pending_h = Some(h);
        // The next stage's Newton runs at q^{n+1}: a factor made there, unless the lag
        // policy keeps this one.
        if let Some(age) = self.solver.age_factor() {
            if counts.newton > self.options.refactor_newton || age >= self.options.refactor_max_age
            {
                self.solver.mark_due();
            }
        }
        Ok(StepCounts {
            newton: counts.newton,
            solver: counts.solver,
            sweeps: counts.sweeps,
            rebuilt,
            deferred: true,
        })
    }
}
