//! Sparse symmetric positive definite solves of `G M⁻¹ Gᵀ x = b` (the Newton matrix and the
//! momentum-projection matrix of RATTLE) through faer.
//!
//! Two solvers share one matrix storage:
//! - [`Cholesky`]: faer's sparse `LLᵀ` (AMD or a given ordering, e.g. geometric nested
//!   dissection; simplicial or supernodal chosen by faer), with the symbolic analysis done
//!   once per sparsity pattern and only the numeric factorisation repeated; supernodal
//!   factors are solved with tree-parallel triangular solves ([`crate::linalg::treesolve`]);
//! - [`Pcg`]: preconditioned conjugate gradients on a matrix-free operator with
//!   deterministic (fixed-order) reductions; preconditioned by a lagged Cholesky factor
//!   or by the diagonal.

mod anderson;
mod cholesky;
mod krylov;
mod matrix;
#[cfg(test)]
mod tests;
pub mod treesolve;

pub use anderson::Anderson;
pub use cholesky::Cholesky;
pub use krylov::{dot, Bicgstab, Pcg, Stopping};
pub use matrix::{FactorOrdering, LinearSolverKind, SymmetricMatrix};
