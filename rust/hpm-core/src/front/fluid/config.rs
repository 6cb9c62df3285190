//! The parameters of a fluid run: the physics of its Lagrangian, the solver, the skin of
//! the neighbour lists and the threads.

use crate::error::{invalid, Result};
use crate::integrate::options::SolverOptions;
use crate::system::fluid::physics::FluidPhysics;

/// Parameters of a fluid simulation: the physics, the solver, the execution.
#[derive(Clone, Debug)]
pub struct Config<const D: usize> {
    /// Time step.
    pub dt: f64,
    pub physics: FluidPhysics<D>,
    pub solver: SolverOptions,
    /// Verlet skin of the neighbour lists as a fraction of the support radius (a cost:
    /// the lists hold every pair that can enter the support before they are rebuilt).
    pub skin: f64,
    /// Worker threads (0: all cores). Results do not depend on it.
    pub threads: usize,
}

impl<const D: usize> Config<D> {
    /// Defaults for a given spacing and time step.
    pub fn new(spacing: f64, dt: f64) -> Self {
        Self {
            dt,
            physics: FluidPhysics::new(spacing),
            solver: SolverOptions::default(),
            skin: 0.3,
            threads: 0,
        }
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return invalid(format!(
                "time step dt must be positive and finite, got {}",
                self.dt
            ));
        }
        self.physics.validate()?;
        self.solver.validate()?;
        // A step must be able to move particles within the skin: it cannot be zero.
        if !(self.skin.is_finite() && (0.02..=2.0).contains(&self.skin)) {
            return invalid(format!(
                "skin must lie in [0.02, 2] support radii, got {}",
                self.skin
            ));
        }
        Ok(())
    }
}
