//! The factor's life: a small state machine ([`FactorState`]): it is *due* (none, or the
//! last one is unusable) or *kept* (made at the configuration it serves, or aged within
//! the factor policy). The precision it is made in is the configured one, except for a
//! stage being redone after a Newton failure with a single-precision factor
//! ([`Precision::Double`] for that stage only).

use super::{ConstraintSolver, SolveContext};
use crate::diagnostics::timed;
use crate::error::{HpmError, Result};
use crate::geometry::ordering::{self, nested_dissection};
use crate::linalg::{Cholesky, FactorOrdering, LinearSolverKind, SymmetricMatrix};
use crate::math::Vector;
use crate::system::{At, ConstrainedSystem};
use faer::Par;
use std::time::Instant;

/// The preconditioner of the constraint solves.
pub(crate) enum Precond {
    /// Cholesky factor of `A(q_ref)` at an earlier configuration.
    Cholesky {
        chol: Box<Cholesky>,
        matrix: SymmetricMatrix,
        age: u64,
        /// List epoch of the system when the pattern was analysed.
        analysed_at: u64,
    },
    /// `diag(A(q))`, recomputed for every solve.
    Jacobi { inv_diag: Vec<f64> },
    /// Nothing built yet.
    Empty,
}

/// Where the factor stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FactorState {
    /// A factor must be made before the next solve.
    Due,
    /// The factor in use is current (made at the configuration it serves, or aged within
    /// the refactorisation policy).
    Kept,
}

/// The precision of the next factorisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// As configured.
    Configured,
    /// Double precision for the stage being redone after a Newton failure.
    Double,
}

/// The configurations the Cholesky factor was analysed and factorised at.
#[derive(Clone, Default)]
pub(crate) struct FactorRecord<const D: usize> {
    pub pattern_positions: Vec<Vector<D>>,
    pub factor_positions: Vec<Vector<D>>,
    pub factor_active: Vec<bool>,
}

/// Counts of the factor's work (kept in checkpoints).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FactorCounts {
    pub factorizations: u64,
    /// Of those, the ones made in single precision, and the single-precision ones that
    /// met a non-positive pivot and were redone in double precision.
    pub single_factorizations: u64,
    pub single_factor_fallbacks: u64,
    /// Stages whose Newton iteration failed with a single-precision factor and were redone
    /// with one in double precision.
    pub double_factor_retries: u64,
    pub symbolic_analyses: u64,
}

pub(crate) fn solver_error(step: u64) -> impl Fn(String) -> HpmError {
    move |reason| HpmError::LinearSolver { step, reason }
}

impl<const D: usize> ConstraintSolver<D> {
    /// Whether a Cholesky factor is in use.
    pub fn has_factor(&self) -> bool {
        matches!(self.precond, Precond::Cholesky { .. })
    }
    /// Whether the factor in use was made at an earlier step.
    pub fn factor_is_stale(&self) -> bool {
        matches!(self.precond, Precond::Cholesky { age, .. } if age > 0)
    }
    /// Whether the factor in use was made in single precision.
    pub fn factor_is_single(&self) -> bool {
        matches!(&self.precond, Precond::Cholesky { chol, .. } if chol.factored_in_single_precision())
    }
    /// Steps since the factor was made.
    pub fn factor_age(&self) -> Option<u64> {
        match self.precond {
            Precond::Cholesky { age, .. } => Some(age),
            _ => None,
        }
    }
    /// Ages the factor by one step.
    pub fn age_factor(&mut self) -> Option<u64> {
        match &mut self.precond {
            Precond::Cholesky { age, .. } => {
                *age += 1;
                Some(*age)
            }
            _ => None,
        }
    }
    pub fn mark_due(&mut self) {
        self.state = FactorState::Due;
    }
    pub fn is_due(&self) -> bool {
        self.state == FactorState::Due
    }

    /// (Re)builds the preconditioner at slot `at` when due; the Jacobi one is refreshed for
    /// every solve anyway.
    pub fn ensure<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        cx: &mut SolveContext<'_>,
    ) -> Result<()> {
        match cx.options.linear_solver {
            LinearSolverKind::Cg => {
                if !matches!(self.precond, Precond::Jacobi { .. }) {
                    self.precond = Precond::Jacobi {
                        inv_diag: Vec::new(),
                    };
                }
                self.state = FactorState::Kept;
                Ok(())
            }
            LinearSolverKind::Cholesky => {
                if self.state != FactorState::Due {
                    return Ok(());
                }
                // For `symbolic_reuse` list rebuilds, keep the symbolic analysis and the
                // pattern of the last one: pairs that entered the support since then are left
                // out of the preconditioner (their f' is near zero at the edge of the
                // support); the solves themselves always use the exact matrix-free operator.
                let epoch = sys.list_epoch();
                let max_age = cx.options.symbolic_reuse;
                let (reuse, kept_at) = match &self.precond {
                    Precond::Cholesky { analysed_at, .. }
                        if epoch.wrapping_sub(*analysed_at) <= max_age =>
                    {
                        (true, *analysed_at)
                    }
                    _ => (false, epoch),
                };
                let old = std::mem::replace(&mut self.precond, Precond::Empty);
                let (mut chol, mut matrix) = match old {
                    Precond::Cholesky { chol, matrix, .. } if reuse => (chol, matrix),
                    _ => self.analyse(sys, at, cx)?,
                };
                let mut result = self.factor(sys, at, &mut chol, &mut matrix, cx);
                if result.is_err() && reuse {
                    // The truncated pattern lost definiteness: analyse the exact one.
                    (chol, matrix) = self.analyse(sys, at, cx)?;
                    result = self.factor(sys, at, &mut chol, &mut matrix, cx);
                    result?;
                    self.finish(chol, matrix, epoch);
                    return Ok(());
                }
                result?;
                self.finish(chol, matrix, kept_at);
                Ok(())
            }
        }
    }

    fn finish(&mut self, chol: Box<Cholesky>, matrix: SymmetricMatrix, analysed_at: u64) {
        self.counts.factorizations += 1;
        self.precond = Precond::Cholesky {
            chol,
            matrix,
            age: 0,
            analysed_at,
        };
        self.state = FactorState::Kept;
    }

    /// Pattern of `A` at slot `at` and its symbolic analysis.
    pub(crate) fn analyse<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        cx: &mut SolveContext<'_>,
    ) -> Result<(Box<Cholesky>, SymmetricMatrix)> {
        self.record
            .pattern_positions
            .clone_from_slice_or_vec(sys.evaluated_at(at));
        let t0 = Instant::now();
        let matrix = sys.newton_pattern(at);
        let order = match cx.options.ordering {
            FactorOrdering::Amd => None,
            FactorOrdering::NestedDissection => Some(nested_dissection(
                matrix.n,
                &matrix.col_ptr,
                &matrix.row_idx,
                // The pattern's own positions (recorded in the checkpoint), so a restored
                // run orders the factor exactly as the original did.
                &sys.constraint_positions(at),
                ordering::DEFAULT_LEAF,
            )),
        };
        let mut chol = Cholesky::analyse(&matrix, Par::Seq, order.as_deref())
            .map_err(solver_error(cx.step + 1))?;
        chol.set_single_precision_solves(cx.options.single_precision_solves);
        cx.timers.symbolic_analysis += t0.elapsed().as_secs_f64();
        self.counts.symbolic_analyses += 1;
        Ok((Box::new(chol), matrix))
    }

    /// Assembles `A` at slot `at` on the stored pattern and factorises it.
    pub(crate) fn factor<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        chol: &mut Cholesky,
        matrix: &mut SymmetricMatrix,
        cx: &mut SolveContext<'_>,
    ) -> Result<()> {
        self.record
            .factor_positions
            .clone_from_slice_or_vec(sys.evaluated_at(at));
        self.record.factor_active.clone_from_slice_or_vec(cx.active);
        timed(&mut cx.timers.assembly, || {
            sys.assemble_newton_matrix(at, cx.active, matrix)
        });
        let t0 = Instant::now();
        chol.set_single_precision_factor(
            cx.options.single_precision_factor && self.precision == Precision::Configured,
        );
        let fallbacks = chol.single_factor_fallbacks();
        let res = chol.factor(matrix);
        cx.timers.factorization += t0.elapsed().as_secs_f64();
        self.counts.single_factor_fallbacks += (chol.single_factor_fallbacks() - fallbacks) as u64;
        if res.is_ok() && chol.factored_in_single_precision() {
            self.counts.single_factorizations += 1;
        }
        res.map_err(solver_error(cx.step + 1))
    }
    /// (rows, stored entries of `A`, entries of the factor) of the last factorisation.
    pub fn matrix_stats(&self, n: usize) -> (usize, usize, usize) {
        match &self.precond {
            Precond::Cholesky { chol, matrix, .. } => (matrix.n, matrix.nnz(), chol.factor_nnz()),
            _ => (n, 0, 0),
        }
    }
    /// Estimated flops of one numeric factorisation in the tree's pieces and its top.
    pub fn factor_flops(&self) -> Option<(f64, f64)> {
        match &self.precond {
            Precond::Cholesky { chol, .. } => chol.factor_flops(),
            _ => None,
        }
    }
}

/// `clone_from` for a `Vec` from a slice, reusing its storage.
trait CloneFromSlice<T: Clone> {
    fn clone_from_slice_or_vec(&mut self, src: &[T]);
}

impl<T: Clone> CloneFromSlice<T> for Vec<T> {
    fn clone_from_slice_or_vec(&mut self, src: &[T]) {
        self.clear();
        self.extend_from_slice(src);
    }
}
