//! The integrator's scratch: everything a stage computes before it commits, reused from
//! step to step and never serialised (the [`State`](crate::state::State) is what a
//! checkpoint keeps).

use crate::math::Vector;

/// Scratch of one stage; reused, never reallocated while sizes hold.
#[derive(Default)]
pub(crate) struct Workspace<const D: usize> {
    /// `q* = qⁿ + h M⁻¹ (pⁿ + h/2 F(qⁿ))`, the free flight.
    pub q_star: Vec<Vector<D>>,
    /// All positions (the fixed ones copied once): the Newton iterate, then `q^{n+1}`.
    pub q_new: Vec<Vector<D>>,
    pub p_half: Vec<Vector<D>>,
    pub p_new: Vec<Vector<D>>,
    /// `Gᵀλ` (the position stage's, then the projection's).
    pub force: Vec<Vector<D>>,
    pub velocity: Vec<Vector<D>>,
    /// Constraint values and their dimensionless residuals at the iterate.
    pub g: Vec<f64>,
    pub r: Vec<f64>,
    pub rhs: Vec<f64>,
    pub delta: Vec<f64>,
    /// `λ^{n+1/2}`, the position stage's multipliers.
    pub lambda: Vec<f64>,
    /// `λ^{n+1}`, the momentum projection's.
    pub mu: Vec<f64>,
    /// The active set a failed step falls back to.
    pub saved_active: Vec<bool>,
}

impl<const D: usize> Workspace<D> {
    /// Sizes for `nm` mobile particles, `nc` constraints and the positions `q` (all
    /// particles: the fixed ones are copied into `q_new` once).
    pub fn resize(&mut self, nm: usize, nc: usize, q: &[Vector<D>]) {
        if self.q_new.len() != q.len() {
            self.q_new.clear();
            self.q_new.extend_from_slice(q);
        }
        for v in [
            &mut self.q_star,
            &mut self.p_half,
            &mut self.p_new,
            &mut self.force,
            &mut self.velocity,
        ] {
            v.resize(nm, Vector::<D>::zeros());
        }
        for v in [
            &mut self.g,
            &mut self.r,
            &mut self.rhs,
            &mut self.delta,
            &mut self.lambda,
            &mut self.mu,
        ] {
            v.resize(nc, 0.0);
        }
    }
}
