//! The engine: a system, its state, the integrator's workspace and the constraint solver;
//! how it is built (momenta made tangent, the initial multipliers) and put back to a
//! state. The step is in [`super::step`], its stages in [`super::stage`].

use super::factor_policy;
use super::options::SolverOptions;
use super::workspace::Workspace;
use crate::constraint::ConstraintSolver;
use crate::diagnostics::PhaseTimers;
use crate::error::{invalid, HpmError, Result};
use crate::linalg::Anderson;
use crate::math::Vector;
use crate::state::State;
use crate::system::{At, ConstrainedSystem, StepCounts};
use std::sync::Arc;
use std::time::Instant;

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

/// A system advanced by the integrator. The [`State`] is what a step changes and a
/// checkpoint keeps; the workspace, the solver's factor and the system's evaluations are
/// derived from it.
pub struct Engine<S: ConstrainedSystem<D>, const D: usize> {
    pub(crate) system: S,
    pub(crate) state: State<D>,
    pub(crate) options: SolverOptions,
    pub(crate) dt: f64,
    /// Time step of the current stage (`dt`, or a composition weight times it).
    pub(super) stage_dt: f64,
    pub(crate) solver: ConstraintSolver<D>,
    pub(super) anderson: Anderson,
    pub(super) work: Workspace<D>,
    pub(crate) pool: Arc<rayon::ThreadPool>,
    pub(crate) history: Vec<S::Diagnostics>,
    pub(crate) timers: PhaseTimers,
    /// The step of the last stage when its momentum projection was deferred (the SHAKE
    /// form): `state.p` then holds `p^{n−1/2} + h/2 F(qⁿ)`, not yet tangent.
    pub(super) pending_h: Option<f64>,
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
        let anderson = Anderson::new(options.step.anderson);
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

    /// Makes the factor at slot `at` if it is due.
    pub(super) fn ensure_factor(&mut self, at: At) -> Result<()> {
        let mut cx = self.options.solve_context(&self.state, &mut self.timers);
        self.solver.ensure(&self.system, at, &mut cx)
    }

    /// `A μ = b` at the current configuration with the projection's stopping rule.
    fn initial_solve(&mut self, b: &[f64], mu: &mut [f64]) -> Result<u32> {
        let mut cx = self.options.solve_context(&self.state, &mut self.timers);
        self.solver
            .projection_solve(&self.system, At::Current, self.dt, b, mu, &mut cx)
    }

    fn initialise(&mut self) -> Result<()> {
        let nc = self.system.n_constraints();
        self.system.evaluate(At::Current, &self.state.q)?;
        if nc > 0 {
            self.ensure_factor(At::Current)?;
            self.tangent_momenta()?;
            self.initial_multipliers()?;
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

    /// Puts the initial momenta on the tangent space (RATTLE's phase space T*M).
    fn tangent_momenta(&mut self) -> Result<()> {
        let (nm, nc) = (self.system.n_mobile(), self.system.n_constraints());
        let mass = self.system.masses();
        let v: Vec<Vector<D>> = (0..nm).map(|i| self.state.p[i] / mass[i]).collect();
        let mut b = vec![0.0; nc];
        self.system.gradient_times(At::Current, &v, &mut b);
        super::active_set::mask(&self.state.active, &mut b);
        if b.iter().any(|x| *x != 0.0) {
            let mut mu = vec![0.0; nc];
            self.initial_solve(&b, &mut mu)?;
            let mut f = vec![Vector::<D>::zeros(); nm];
            self.system.gradient_transpose(At::Current, &mu, &mut f);
            for i in 0..nm {
                self.state.p[i] -= f[i];
            }
        }
        Ok(())
    }

    /// The multiplier that keeps a half kick of the external forces tangent: the initial
    /// pressure and Newton warm start.
    fn initial_multipliers(&mut self) -> Result<()> {
        let (nm, nc, dt) = (self.system.n_mobile(), self.system.n_constraints(), self.dt);
        let g: Vec<Vector<D>> = (0..nm)
            .map(|i| self.system.half_kick_velocity(At::Current, i, dt))
            .collect();
        let mut b = vec![0.0; nc];
        self.system.gradient_times(At::Current, &g, &mut b);
        for x in b.iter_mut() {
            *x *= 2.0 / dt;
        }
        super::active_set::mask(&self.state.active, &mut b);
        let mut mu = vec![0.0; nc];
        self.initial_solve(&b, &mut mu)?;
        let s = &mut self.state;
        s.pressure.copy_from_slice(&mu);
        s.pressure_prev.copy_from_slice(&mu);
        s.lambda_half.copy_from_slice(&mu);
        s.lambda_half_prev.copy_from_slice(&mu);
        Ok(())
    }

    /// Back to a saved state (a composition that failed after committing a stage).
    pub(super) fn restore_state(&mut self, s: State<D>) -> Result<()> {
        self.state = s;
        self.rebuild_lists()?;
        self.system.evaluate(At::Current, &self.state.q)?;
        factor_policy::invalidate(&mut self.solver);
        Ok(())
    }

    pub(super) fn rebuild_lists(&mut self) -> Result<()> {
        let t0 = Instant::now();
        let r = self.system.rebuild_lists(&self.state.q);
        self.timers.neighbor_search += t0.elapsed().as_secs_f64();
        r
    }

    pub(super) fn resize_work(&mut self) {
        let (nm, nc) = (self.system.n_mobile(), self.system.n_constraints());
        self.work.resize(nm, nc, &self.state.q);
    }
}
