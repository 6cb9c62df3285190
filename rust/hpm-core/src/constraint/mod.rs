//! The constraint solver: `A x = b` with `A = P G M⁻¹ Gᵀ P + (I − P)` of a system, by a
//! kept (lagged) sparse Cholesky factor or by PCG, for RATTLE's Newton directions and its
//! momentum projection. It sits above the systems it solves for: it asks a
//! [`ConstrainedSystem`](crate::system::ConstrainedSystem) for `Gᵀy`, `Gv` and the values
//! of `A` on a pattern, and hands the linear algebra to [`crate::linalg`].
//!
//! - [`factor`]: the factor's life (analysis, numeric factorisation, its age, precision
//!   and counts);
//! - [`solves`]: the solves themselves (PCG, BiCGSTAB for the exact Newton direction);
//! - [`options`]: what both need ([`FactorOptions`]).
//!
//! *When* to remake the factor is not decided here but by the integrator's one factor
//! policy (`integrate::factor_policy`).

pub mod factor;
pub mod options;
pub mod solves;

use crate::diagnostics::PhaseTimers;
use crate::linalg::{Bicgstab, Pcg};
use crate::math::Vector;
use factor::{FactorCounts, FactorRecord, FactorState, Precision, Precond};
pub use options::FactorOptions;

/// The solver, its preconditioner and the record of how its factor was made.
pub struct ConstraintSolver<const D: usize> {
    pub(crate) precond: Precond,
    pub(crate) record: FactorRecord<D>,
    pub state: FactorState,
    pub precision: Precision,
    pub counts: FactorCounts,
    pcg: Pcg,
    bicgstab: Bicgstab,
    op_vec: Vec<Vector<D>>,
    op_x: Vec<f64>,
}

impl<const D: usize> Default for ConstraintSolver<D> {
    fn default() -> Self {
        Self {
            precond: Precond::Empty,
            record: FactorRecord::default(),
            state: FactorState::Due,
            precision: Precision::Configured,
            counts: FactorCounts::default(),
            pcg: Pcg::default(),
            bicgstab: Bicgstab::default(),
            op_vec: Vec::new(),
            op_x: Vec::new(),
        }
    }
}

/// What a solve needs besides its vectors.
pub struct SolveContext<'a> {
    pub options: &'a FactorOptions,
    /// The Newton tolerance (the projection's absolute stopping rule derives from it).
    pub newton_tolerance: f64,
    pub active: &'a [bool],
    pub all_active: bool,
    /// The step being made (for error messages).
    pub step: u64,
    pub timers: &'a mut PhaseTimers,
}

impl<'a> SolveContext<'a> {
    /// The context of a solve with the active set `active` during the step after `step`.
    pub fn new(
        options: &'a FactorOptions,
        newton_tolerance: f64,
        active: &'a [bool],
        step: u64,
        timers: &'a mut PhaseTimers,
    ) -> Self {
        Self {
            options,
            newton_tolerance,
            active,
            all_active: active.iter().all(|&a| a),
            step,
            timers,
        }
    }
}
