//! Systems: discrete Lagrangians `L = Σ m_i|q̇_i|²/2 − U(q) − Σ λ_i g_i(q)` as the
//! integrator sees them.
//!
//! A system owns its model (masses, kernels, materials), its neighbour lists and the
//! quantities it evaluates at two configurations, [`At::Current`] (`qⁿ`, the start of a
//! stage) and [`At::New`] (`q^{n+1}`, or a Newton iterate for the exact Jacobian). The
//! integrator ([`crate::integrate`]) owns the state (positions, momenta, multipliers) and
//! asks the system only for what the Lagrangian defines: the force of `U`, the constraint
//! values `g(q)`, the products `Gᵀy` and `Gv` with `G = ∂g/∂q`, and the values of the Newton
//! matrix `G M⁻¹ Gᵀ` on a pattern. It never knows whether it moves water or rubber.
//!
//! Positions cover every particle: the first [`ConstrainedSystem::n_mobile`] are moved by
//! the integrator, the rest (fixed wall particles) only enter the potential and the
//! constraints. Momenta cover the mobile particles. There is one constraint value per row
//! of `G`; a system without constraints is advanced by Störmer–Verlet.

pub mod elastic;
pub mod fluid;
pub mod sum;

use crate::error::Result;
use crate::linalg::SymmetricMatrix;
use crate::math::Vector;

/// Which of a system's two evaluated configurations an operation refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum At {
    /// `qⁿ`: the configuration a stage starts from.
    Current,
    /// `q^{n+1}` (or the Newton iterate the exact Jacobian is taken at).
    New,
}

/// Counts of one step, handed to the system's diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepCounts {
    pub newton: u32,
    pub solver: u32,
    pub sweeps: u32,
    pub rebuilt: bool,
    /// Whether the step's momentum projection was deferred (the SHAKE form): its energies
    /// and momenta are then not measured.
    pub deferred: bool,
}

/// A discrete Lagrangian with holonomic (possibly unilateral) constraints.
pub trait ConstrainedSystem<const D: usize>: Send + Sync {
    /// What one step reports (energies, momenta, residuals).
    type Diagnostics: Clone + std::fmt::Debug + Send;

    /// Particles moved by the integrator (the first ones of the positions).
    fn n_mobile(&self) -> usize;
    /// Rows of `G`: constraint values.
    fn n_constraints(&self) -> usize;
    /// Masses of the mobile particles.
    fn masses(&self) -> &[f64];
    /// Whether constraints are inequalities `g_i ≤ 0` with multipliers `λ_i ≥ 0`.
    fn unilateral(&self) -> bool {
        false
    }
    /// The smallest `s_i` of the constraints' scales, `g_i = s_i r_i` with `r_i` the
    /// dimensionless residual the tolerance applies to (the fluid's volumes).
    fn min_constraint_scale(&self) -> f64 {
        1.0
    }
    /// What the constraint values measure, for error messages ("density").
    fn constraint_name(&self) -> &'static str;

    // ---- configurations ---------------------------------------------------------------

    /// Evaluates everything that depends on the configuration (forces of `U`, `G`) at
    /// positions `q` (all particles) into slot `at`.
    fn evaluate(&mut self, at: At, q: &[Vector<D>]) -> Result<()>;
    /// The step is committed: the new configuration becomes the current one.
    fn commit(&mut self);
    /// Mobile positions slot `at` was evaluated at, exactly as given.
    fn evaluated_at(&self, at: At) -> &[Vector<D>];
    /// A position as stored after a step (wrapped into a periodic box).
    fn wrap(&self, q: Vector<D>) -> Vector<D> {
        q
    }

    // ---- the potential ------------------------------------------------------------------

    /// `p − h/2 ∂U/∂q_i` with the force of slot `at` (a half kick of a step `h`).
    fn half_kick(&self, at: At, i: usize, p: &Vector<D>, h: f64) -> Vector<D>;
    /// The velocity change of that half kick from rest.
    fn half_kick_velocity(&self, at: At, i: usize, h: f64) -> Vector<D> {
        self.half_kick(at, i, &Vector::<D>::zeros(), h) / self.masses()[i]
    }

    // ---- the constraints ------------------------------------------------------------------

    /// Constraint values `g(q)` and their dimensionless residuals `r = g/s` at positions
    /// `q` (all particles), without evaluating a slot: the Newton iteration's function.
    fn constraint_values(&mut self, q: &[Vector<D>], g: &mut [f64], r: &mut [f64]);
    /// `out = Gᵀ y` over the mobile particles, `G` of slot `at`.
    fn gradient_transpose(&self, at: At, y: &[f64], out: &mut [Vector<D>]);
    /// `out = G v` (the rate of change of `g` along velocities `v`), `G` of slot `at`.
    fn gradient_times(&self, at: At, v: &[Vector<D>], out: &mut [f64]);
    /// Lower-triangle pattern of `G M⁻¹ Gᵀ` at slot `at`.
    fn newton_pattern(&self, at: At) -> SymmetricMatrix;
    /// Values of `P G M⁻¹ Gᵀ P + (I − P)` on `matrix`'s pattern, `P` the active rows.
    fn assemble_newton_matrix(&self, at: At, active: &[bool], matrix: &mut SymmetricMatrix);
    /// The diagonal of that matrix.
    fn newton_diagonal(&self, at: At, active: &[bool], diag: &mut [f64]);
    /// A position per constraint row at slot `at` (for the factor's nested dissection).
    fn constraint_positions(&self, at: At) -> Vec<Vector<D>>;
    /// `(max |r_i|, rms r_i, count)` over the active constraints at the current slot.
    fn residual_stats(&self, active: &[bool]) -> (f64, f64, u32);

    // ---- neighbour lists ----------------------------------------------------------------

    /// How far (in length) positions may move from those the lists were built at before
    /// a pair inside the support can be missing (infinite: the lists never go stale).
    fn list_margin(&self) -> f64 {
        f64::INFINITY
    }
    /// Largest displacement of the mobile positions `q` from the lists' positions.
    fn list_displacement(&self, _q: &[Vector<D>]) -> f64 {
        0.0
    }
    /// Rebuilds the neighbour lists at `q` (all particles).
    fn rebuild_lists(&mut self, _q: &[Vector<D>]) -> Result<()> {
        Ok(())
    }
    /// Lists built so far (the Newton pattern changes only with them).
    fn list_epoch(&self) -> u64 {
        0
    }
    /// Sets the count of list rebuilds (a restored checkpoint's).
    fn set_list_epoch(&mut self, _epoch: u64) {}
    /// Mobile positions the lists were built from.
    fn list_positions(&self) -> &[Vector<D>] {
        &[]
    }

    // ---- diagnostics ---------------------------------------------------------------------

    /// The diagnostics of a state (positions, momenta and multipliers, at the current
    /// slot) after a step with `counts`.
    fn diagnose(
        &self,
        state: &crate::state::State<D>,
        residual: (f64, f64, u32),
        counts: StepCounts,
    ) -> Self::Diagnostics;
}
