//! The state of a simulation: what a step changes and a checkpoint keeps.

use crate::math::Vector;

/// Positions, momenta and multipliers: everything that evolves (the system's evaluated
/// configurations and the integrator's workspace are derived from it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct State<const D: usize> {
    /// Positions of every particle (the mobile ones first; the rest never move).
    pub q: Vec<Vector<D>>,
    /// Momenta of the mobile particles.
    pub p: Vec<Vector<D>>,
    /// `λ^{n+1/2}` of the last position stage (the Newton warm start) …
    pub lambda_half: Vec<f64>,
    /// … and the one before it, for the extrapolated warm start.
    pub lambda_half_prev: Vec<f64>,
    /// `λ^{n}` from the last momentum projection, and `λ^{n−1}`.
    pub pressure: Vec<f64>,
    pub pressure_prev: Vec<f64>,
    /// Which constraints are active (all of them unless the system is unilateral).
    pub active: Vec<bool>,
    pub step: u64,
    pub time: f64,
}

impl<const D: usize> State<D> {
    /// Whether every constraint is active.
    pub fn all_active(&self) -> bool {
        self.active.iter().all(|&a| a)
    }
}
