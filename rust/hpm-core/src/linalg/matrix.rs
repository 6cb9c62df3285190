//! The matrix storage and the names of the solvers and orderings.

use crate::error::HpmError;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use rayon::prelude::*;

/// A symmetric matrix stored as its lower triangle in compressed sparse columns
/// (equivalently: the upper triangle by rows), row indices sorted within each column.
#[derive(Clone, Debug, Default)]
pub struct SymmetricMatrix {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub values: Vec<f64>,
    /// Position of the diagonal entry of each column (the first entry of the column).
    pub diag: Vec<usize>,
}

impl SymmetricMatrix {
    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    pub(crate) fn faer_ref(&self) -> SparseColMatRef<'_, usize, f64> {
        let sym = SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        SparseColMatRef::new(sym, &self.values)
    }

    /// `y = A x` using both triangles; rows in parallel, deterministic.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        // y_i = Σ_{j≥i} A_ji x_j (column i of the lower part)  +  Σ_{j<i} A_ij x_j.
        // The second sum needs the transpose; form it column by column sequentially
        // into y first (deterministic), then add the parallel column dots.
        y.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..self.n {
            let xc = x[c];
            for s in self.col_ptr[c] + 1..self.col_ptr[c + 1] {
                y[self.row_idx[s]] += self.values[s] * xc;
            }
        }
        y.par_iter_mut().enumerate().for_each(|(c, yc)| {
            let mut acc = 0.0;
            for s in self.col_ptr[c]..self.col_ptr[c + 1] {
                acc += self.values[s] * x[self.row_idx[s]];
            }
            *yc += acc;
        });
    }
}

/// Which linear solver to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinearSolverKind {
    Cholesky,
    Cg,
}

impl LinearSolverKind {
    pub fn parse(name: &str) -> Result<Self, HpmError> {
        match name {
            "cholesky" | "direct" | "llt" => Ok(Self::Cholesky),
            "cg" | "pcg" => Ok(Self::Cg),
            other => Err(HpmError::InvalidInput(format!(
                "unknown linear solver {other:?}; expected \"cholesky\" or \"cg\""
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Cholesky => "cholesky",
            Self::Cg => "cg",
        }
    }
}

/// Fill-reducing ordering of the sparse Cholesky factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FactorOrdering {
    /// faer's approximate minimum degree.
    Amd,
    /// Geometric nested dissection on the particle positions (`crate::geometry::ordering`).
    NestedDissection,
}

impl FactorOrdering {
    pub fn parse(name: &str) -> Result<Self, HpmError> {
        match name {
            "amd" => Ok(Self::Amd),
            "nd" | "nested-dissection" | "nested_dissection" => Ok(Self::NestedDissection),
            other => Err(HpmError::InvalidInput(format!(
                "unknown factor ordering {other:?}; expected \"amd\" or \"nested-dissection\""
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Amd => "amd",
            Self::NestedDissection => "nested-dissection",
        }
    }
}
