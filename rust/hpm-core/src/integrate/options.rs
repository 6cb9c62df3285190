//! The integrator's and the constraint solver's options: one set of defaults for every
//! system, the command line and the Python constructors.

use crate::error::{invalid, Result};
use crate::linalg::{FactorOrdering, LinearSolverKind};

/// Time integrators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// RATTLE, or Störmer–Verlet without constraints (2nd order, symplectic, reversible).
    Rattle,
    /// Yoshida's triple jump of RATTLE: stages `w1 h, w0 h, w1 h` (4th order).
    Yoshida4,
}

impl Integrator {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "rattle" | "verlet" => Ok(Self::Rattle),
            "yoshida4" | "rattle4" => Ok(Self::Yoshida4),
            other => invalid(format!(
                "unknown integrator {other:?}; expected \"rattle\" or \"yoshida4\""
            )),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Rattle => "rattle",
            Self::Yoshida4 => "yoshida4",
        }
    }
    /// The stages' weights.
    pub fn weights(self) -> &'static [f64] {
        match self {
            Self::Rattle => &[1.0],
            Self::Yoshida4 => &YOSHIDA4,
        }
    }
}

/// Yoshida (1990): `w1 = 1/(2 − 2^{1/3})`, `w0 = 1 − 2 w1`.
pub const YOSHIDA4: [f64; 3] = [
    1.351_207_191_959_657_8,
    -1.702_414_383_919_315_5,
    1.351_207_191_959_657_8,
];

/// How the position constraints and the momentum projection are solved.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverOptions {
    /// Newton tolerance on the dimensionless residual `max_i |r_i|` (`|g_i|/V_i` for the
    /// fluid, `|J_i − 1|` for an incompressible solid).
    pub tolerance: f64,
    pub max_newton: usize,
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
    pub integrator: Integrator,
    /// Anderson-acceleration window of the Newton iteration (0: plain quasi-Newton).
    pub anderson: usize,
    /// Newton iterations after which the exact (nonsymmetric) Jacobian is used.
    pub exact_newton_after: usize,
    /// Skip the momentum projection on the steps of an `advance(n)` before its last (the
    /// SHAKE form: the same positions, fewer solves); not where the projection may change
    /// a unilateral active set. Off by default: the skipped steps' energies and momenta
    /// are not measured, and its gain is measured in `docs/results.md`.
    pub defer_projection: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_newton: 50,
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
            integrator: Integrator::Rattle,
            anderson: 4,
            exact_newton_after: 10,
            defer_projection: false,
        }
    }
}

impl SolverOptions {
    pub fn validate(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return invalid(format!(
                "Newton tolerance must lie in (0, 1), got {}",
                self.tolerance
            ));
        }
        if self.max_newton == 0 || self.max_newton > 10_000 {
            return invalid(format!(
                "max_newton must lie in 1..=10000, got {}",
                self.max_newton
            ));
        }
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
