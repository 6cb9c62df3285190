//! The one factor policy: every decision to (re)make the constraint solver's factor is
//! taken here, from the [`FactorOptions`] thresholds and what the stage measured. The
//! solver itself only makes a factor when it is due ([`ConstraintSolver::ensure`]).
//!
//! - a stage whose Newton iteration failed with an old or single-precision factor is
//!   redone once with a fresh one, in double precision if it was single
//!   ([`retry_after_newton_failure`]);
//! - a factor gone stale in a stage's Newton iteration (or old) is remade at `q^{n+1}`
//!   before the projection, which then converges in a few PCG iterations and leaves the
//!   next stage a fresh factor ([`refactor_before_projection`]);
//! - otherwise the factor ages by a step and is due when the stage's Newton or
//!   projection iterations, or its age, pass their thresholds ([`age_after_stage`]);
//! - a double-precision factor never outlives its stage ([`end_of_stage`]); a changed
//!   active set or a replaced state makes the factor due ([`invalidate`]).

use crate::constraint::factor::Precision;
use crate::constraint::{ConstraintSolver, FactorOptions};
use crate::linalg::LinearSolverKind;

/// After a Newton failure in a stage's first attempt: whether to redo the stage with a
/// fresh factor (a stale factor, or one too coarse in single precision, may be the cause).
pub(crate) fn retry_after_newton_failure<const D: usize>(solver: &mut ConstraintSolver<D>) -> bool {
    if !(solver.factor_is_stale() || solver.factor_is_single()) {
        return false;
    }
    if solver.factor_is_single() {
        solver.precision = Precision::Double;
        solver.counts.double_factor_retries += 1;
    }
    solver.mark_due();
    true
}

/// Before the momentum projection: whether the factor is to be remade at `q^{n+1}` (it is
/// marked due; the caller makes it). Not for unilateral systems: the projection may
/// change the active set the factor holds. After a retry in double precision the factor
/// is made again in the configured precision, so the factor a stage leaves never depends
/// on it.
pub(crate) fn refactor_before_projection<const D: usize>(
    solver: &mut ConstraintSolver<D>,
    options: &FactorOptions,
    newton_iterations: u32,
    unilateral: bool,
) -> bool {
    let Some(age) = solver.factor_age() else {
        return false;
    };
    if unilateral {
        return false;
    }
    if newton_iterations > options.refactor_newton
        || age + 1 >= options.refactor_max_age
        || solver.precision == Precision::Double
    {
        solver.precision = Precision::Configured;
        solver.mark_due();
        return true;
    }
    false
}

/// After a committed stage whose factor was not made at `q^{n+1}`: the factor ages by one
/// step and is due when a threshold passed (`projection_iterations`: `None` for a stage
/// whose projection was deferred).
pub(crate) fn age_after_stage<const D: usize>(
    solver: &mut ConstraintSolver<D>,
    options: &FactorOptions,
    newton_iterations: u32,
    projection_iterations: Option<u32>,
) {
    if let Some(age) = solver.age_factor() {
        if newton_iterations > options.refactor_newton
            || projection_iterations.is_some_and(|it| it > options.refactor_cg)
            || age >= options.refactor_max_age
        {
            solver.mark_due();
        }
    }
}

/// At the end of every stage: a factor made in double precision for a retry and not
/// replaced is made again in the configured precision before the next one, as a run
/// resumed from this state would.
pub(crate) fn end_of_stage<const D: usize>(solver: &mut ConstraintSolver<D>) {
    if solver.precision == Precision::Double {
        solver.mark_due();
    }
    solver.precision = Precision::Configured;
}

/// The factor no longer matches the matrix (a replaced state or a restored one).
pub(crate) fn invalidate<const D: usize>(solver: &mut ConstraintSolver<D>) {
    solver.mark_due();
}

/// The active set changed in the position stage: a Cholesky factor must carry the new one
/// (whether it is to be made now).
pub(crate) fn active_set_changed<const D: usize>(
    solver: &mut ConstraintSolver<D>,
    options: &FactorOptions,
) -> bool {
    if options.linear_solver == LinearSolverKind::Cholesky {
        solver.mark_due();
        return true;
    }
    false
}
