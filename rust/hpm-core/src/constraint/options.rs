//! What the constraint solver needs: the linear solver, its factor and when to remake it.

use crate::error::{invalid, Result};
use crate::linalg::{FactorOrdering, LinearSolverKind};

/// How the constraint solver solves `A x = b` and when it remakes its factor.
#[derive(Clone, Debug, PartialEq)]
pub struct FactorOptions {
    pub linear_solver: LinearSolverKind,
    /// Fill-reducing ordering of the Cholesky factor.
    pub ordering: FactorOrdering,
    /// Relative tolerance of the momentum-projection solve (PCG).
    pub projection_tolerance: f64,
    /// Relative tolerance of each Newton linear solve when no factor is kept (`cg`).
    pub newton_cg_tolerance: f64,
    pub cg_max_iterations: usize,
    /// Lagged Cholesky: refactorise when a step needed more Newton iterations than this…
    /// The default, 0, refactorises at `q^{n+1}` after every step that iterated.
    pub refactor_newton: u32,
    /// …or more projection PCG iterations than this…
    pub refactor_cg: u32,
    /// …or the factor is this many steps old.
    pub refactor_max_age: u64,
    /// Neighbour-list rebuilds across which the factor's pattern and symbolic analysis
    /// are kept (0: analyse again after every rebuild).
    pub symbolic_reuse: u64,
    /// Run the Cholesky solves in single precision on a rounded copy of the factor.
    pub single_precision_solves: bool,
    /// Run the tree-parallel factorisation itself in single precision (a non-positive
    /// pivot is redone in double precision, and a stage whose Newton iteration fails with
    /// a single-precision factor is redone once with a double-precision one). On by
    /// default: the paper's case and the accurate preset meet their targets with it
    /// (`docs/method.md`), at half the factorisation's time.
    pub single_precision_factor: bool,
}

impl Default for FactorOptions {
    fn default() -> Self {
        Self {
            linear_solver: LinearSolverKind::Cholesky,
            ordering: FactorOrdering::NestedDissection,
            projection_tolerance: 1e-12,
            newton_cg_tolerance: 1e-3,
            cg_max_iterations: 5000,
            refactor_newton: 0,
            refactor_cg: 12,
            refactor_max_age: 200,
            symbolic_reuse: 1,
            single_precision_solves: true,
            single_precision_factor: true,
        }
    }
}

impl FactorOptions {
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("projection_tolerance", self.projection_tolerance),
            ("newton_cg_tolerance", self.newton_cg_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return invalid(format!("{name} must lie in (0, 1), got {v}"));
            }
        }
        if self.cg_max_iterations == 0 {
            return invalid("cg_max_iterations must be positive");
        }
        Ok(())
    }
}
