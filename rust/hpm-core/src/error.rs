//! Error types of the core. Every failure a user can reach is one of these; the Python
//! bindings map them to exception classes.

use thiserror::Error;

/// Everything that can go wrong in set-up or stepping.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HpmError {
    /// Bad input: shapes, non-finite values, non-physical parameters.
    #[error("{0}")]
    InvalidInput(String),
    /// Newton–Raphson for the position constraints `g(q^{n+1}) = 0` failed.
    #[error(
        "Newton-Raphson did not converge in the step after step {step}: residual max|g|/V = \
         {residual:.3e} after {iterations} iterations (tolerance {tolerance:.1e}); the simulation \
         was left at step {step}"
    )]
    NewtonNotConverged {
        /// The last good step, at which the simulation was left (the failed one is `step + 1`).
        step: u64,
        residual: f64,
        iterations: usize,
        tolerance: f64,
    },
    /// The active set of the unilateral constraints did not settle (in the position
    /// stage's Newton iteration or in the momentum projection: one rule for both).
    #[error(
        "the active set of the unilateral constraints did not settle in the {stage} of the \
         step after step {step}: {sweeps} sweeps, {iterations} iterations; the simulation was \
         left at step {step}"
    )]
    ActiveSetNotSettled {
        /// The last good step, at which the simulation was left (the failed one is `step + 1`).
        step: u64,
        /// Which solve: "position stage" (Newton) or "momentum projection" (PCG).
        stage: &'static str,
        sweeps: u32,
        iterations: usize,
    },
    /// The sparse factorisation or an iterative solve failed.
    #[error("linear solver failed at step {step}: {reason}")]
    LinearSolver { step: u64, reason: String },
    /// The state became non-finite (NaN or inf).
    #[error("non-finite state at step {step}: {what}; the simulation was left at step {step}")]
    NonFinite { step: u64, what: String },
    /// A particle pair came closer than the geometry allows.
    #[error("{0}")]
    Geometry(String),
}

/// Result alias.
pub type Result<T> = std::result::Result<T, HpmError>;

/// Shorthand for an `InvalidInput` error.
pub(crate) fn invalid<T>(msg: impl Into<String>) -> Result<T> {
    Err(HpmError::InvalidInput(msg.into()))
}
