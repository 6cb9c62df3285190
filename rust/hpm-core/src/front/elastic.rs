//! The elastic simulation: an [`ElasticSystem`] under the [`Engine`], built from bodies
//! with the run's parameters in one [`ElasticConfig`]. The front keeps the parameters;
//! the system keeps none.

use crate::diagnostics::PhaseTimers;
use crate::error::{invalid, Result};
use crate::integrate::engine::{thread_pool, Engine};
use crate::integrate::options::SolverOptions;
use crate::kernel::Kernel;
use crate::math::Vector;
use crate::system::elastic::{
    BodyInput, ElasticDiagnostics, ElasticPhysics, ElasticSystem, Energies, Mat, Material,
};
use crate::system::{ConstrainedSystem, StepCounts};
use std::ops::{Deref, DerefMut};
use std::sync::Arc;

/// Parameters of an elastic simulation: the physics, the solver, the execution.
#[derive(Clone, Debug)]
pub struct ElasticConfig<const D: usize> {
    pub dt: f64,
    pub physics: ElasticPhysics<D>,
    /// The integrator and the constraint solver (incompressible material); the Newton
    /// tolerance applies to `max_i |J_i − 1|`.
    pub solver: SolverOptions,
    /// Worker threads (0: all cores). Results do not depend on it.
    pub threads: usize,
}

impl<const D: usize> ElasticConfig<D> {
    /// Defaults for a spacing and a time step.
    pub fn new(spacing: f64, dt: f64) -> Self {
        Self {
            dt,
            physics: ElasticPhysics::new(spacing),
            solver: SolverOptions::default(),
            threads: 0,
        }
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return invalid(format!("dt must be positive and finite, got {}", self.dt));
        }
        self.physics.validate()?;
        self.solver.validate()
    }
}

/// A set of hyperelastic bodies advanced by Störmer–Verlet (compressible) or RATTLE
/// (incompressible), or their fourth-order composition: the engine of an
/// [`ElasticSystem`] (every engine method applies, by `Deref`) with its parameters.
pub struct ElasticSimulation<const D: usize> {
    engine: Engine<ElasticSystem<D>, D>,
    config: ElasticConfig<D>,
}

impl<const D: usize> Deref for ElasticSimulation<D> {
    type Target = Engine<ElasticSystem<D>, D>;
    fn deref(&self) -> &Self::Target {
        &self.engine
    }
}

impl<const D: usize> DerefMut for ElasticSimulation<D> {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.engine
    }
}

fn check_input<const D: usize>(input: &BodyInput<D>) -> Result<()> {
    let n = input.positions.len();
    if n == 0 {
        return invalid("an elastic simulation needs at least one particle");
    }
    if input.velocities.len() != n
        || input.masses.len() != n
        || input.body.len() != n
        || input.prescribed.len() != n
    {
        return invalid(format!(
            "positions ({n}), velocities ({}), masses ({}), body ({}) and prescribed ({}) \
             must have the same length",
            input.velocities.len(),
            input.masses.len(),
            input.body.len(),
            input.prescribed.len()
        ));
    }
    for i in 0..n {
        if input.positions[i].iter().any(|x| !x.is_finite()) {
            return invalid(format!("positions[{i}] is not finite"));
        }
        if input.velocities[i].iter().any(|x| !x.is_finite()) {
            return invalid(format!("velocities[{i}] is not finite"));
        }
        let m = input.masses[i];
        if !(m.is_finite() && m > 0.0) {
            return invalid(format!("masses[{i}] must be positive and finite, got {m}"));
        }
    }
    Ok(())
}

impl<const D: usize> ElasticSimulation<D> {
    /// Builds the bodies, their reference neighbours and (incompressible material only)
    /// the constraint rows; records the step-0 diagnostics.
    pub fn new(input: BodyInput<D>, material: Material, config: ElasticConfig<D>) -> Result<Self> {
        config.validate()?;
        check_input(&input)?;
        let pool = Arc::new(thread_pool(config.threads)?);
        let (system, nc) =
            pool.install(|| ElasticSystem::new(&input, material, &config.physics))?;
        let p: Vec<Vector<D>> = input
            .velocities
            .iter()
            .zip(&input.masses)
            .map(|(v, m)| v * *m)
            .collect();
        let options = config.solver.clone();
        let engine = Engine::build(
            system,
            input.positions,
            p,
            vec![true; nc],
            options,
            config.dt,
            pool,
        )?;
        Ok(Self { engine, config })
    }

    /// The engine, e.g. to put the system into a [`crate::system::sum::Sum`] with another.
    pub fn into_engine(self) -> Engine<ElasticSystem<D>, D> {
        self.engine
    }

    /// Total potential `U(q)` (strain + hourglass + gravity + contact) and its gradient at
    /// arbitrary positions (for tests and analysis; the state is not changed).
    pub fn potential_at(&self, q: &[Vector<D>]) -> Result<(f64, Vec<Vector<D>>)> {
        self.pool.install(|| self.system.potential_at(q))
    }

    /// Diagnostics of the current state (the last entry of the history).
    pub fn measure(&self) -> ElasticDiagnostics {
        let sys = &self.system;
        let residual = sys.residual_stats(&self.state.active);
        let newton = self.history.last().map_or(0, |d| d.newton_iterations);
        sys.diagnose(
            &self.state,
            residual,
            StepCounts {
                newton,
                ..Default::default()
            },
        )
    }
    /// Deformation gradients at the current positions.
    pub fn deformation_gradients(&self) -> Vec<Mat<D>> {
        self.system.deformation_gradients()
    }
    /// `J_i = det F_i`.
    pub fn jacobians(&self) -> Vec<f64> {
        self.system.jacobians()
    }
    /// Energies at the current positions.
    pub fn energies(&self) -> Energies {
        self.system.energies()
    }
    pub fn positions(&self) -> &[Vector<D>] {
        &self.state.q
    }
    /// Velocities `p/m` (prescribed particles: their prescribed velocity).
    pub fn velocities(&self) -> Vec<Vector<D>> {
        let mass = self.system.particle_masses();
        self.state.p.iter().zip(mass).map(|(p, m)| p / *m).collect()
    }
    /// Advance `n` steps.
    pub fn run(&mut self, n: u64) -> Result<()> {
        self.advance(n)
    }
    pub fn masses(&self) -> &[f64] {
        self.system.particle_masses()
    }
    pub fn volumes(&self) -> &[f64] {
        self.system.volumes()
    }
    pub fn bodies(&self) -> &[u32] {
        self.system.bodies()
    }
    pub fn prescribed(&self) -> Vec<bool> {
        self.system.free().iter().map(|f| !f).collect()
    }
    pub fn n_particles(&self) -> usize {
        self.state.q.len()
    }
    pub fn config(&self) -> &ElasticConfig<D> {
        &self.config
    }
    pub fn material(&self) -> &Material {
        self.system.material()
    }
    pub fn kernel(&self) -> &Kernel<D> {
        self.system.kernel()
    }
    /// Whether a constraint solver exists (incompressible material only).
    pub fn has_constraints(&self) -> bool {
        self.system.has_constraints()
    }
    /// Reference neighbour pairs (self included).
    pub fn reference_pairs(&self) -> usize {
        self.system.reference_pairs()
    }
    /// Per-phase timers.
    pub fn phase_timers(&self) -> &PhaseTimers {
        self.timers()
    }
}
