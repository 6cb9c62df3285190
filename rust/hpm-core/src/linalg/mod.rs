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

pub mod constraint;
pub mod treesolve;

pub use constraint::ConstraintSolver;

use crate::error::HpmError;
use crate::linalg::treesolve::TreeSolve;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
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

    fn faer_ref(&self) -> SparseColMatRef<'_, usize, f64> {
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
    /// Geometric nested dissection on the particle positions (`crate::ordering`).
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

/// Sparse Cholesky with reusable symbolic analysis.
pub struct Cholesky {
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    /// The factor in single precision: `l_values` rounded, for the single-precision solves,
    /// or factored in single precision itself.
    l_single: Vec<f32>,
    /// Whether the tree-parallel solves run in single precision on `l_single`.
    single: bool,
    /// Whether the tree-parallel factorisation runs in single precision (into `l_single`;
    /// the solves then run in single precision too).
    single_factor: bool,
    /// Whether `l_single` holds the current factor (it survived the rounding, with no
    /// overflow and no underflow to 0, or was factored in single precision).
    single_ok: bool,
    /// Whether `l_values` holds the current factor (not after a single-precision one).
    double_ok: bool,
    /// Single-precision factorisations that failed (a non-positive pivot) and were redone
    /// in double precision.
    single_factor_fallbacks: usize,
    factor_mem: MemBuffer,
    solve_mem: MemBuffer,
    par: Par,
    factored: bool,
    /// Tree-parallel factorisation and solves (supernodal factors whose tree splits into
    /// pieces).
    tree: Option<TreeSolve>,
    /// Stored entries of the analysed pattern.
    nnz: usize,
}

impl Cholesky {
    /// Symbolic analysis (ordering, elimination tree, supernodes) of `a`'s pattern.
    /// `order` (the vertex eliminated k-th at `order[k]`) replaces AMD when given.
    pub fn analyse(a: &SymmetricMatrix, par: Par, order: Option<&[usize]>) -> Result<Self, String> {
        let sym = SymbolicSparseColMatRef::new_checked(a.n, a.n, &a.col_ptr, None, &a.row_idx);
        let mut inverse = Vec::new();
        let ordering = match order {
            Some(fwd) => {
                if fwd.len() != a.n {
                    return Err(format!(
                        "ordering has {} entries for a matrix of order {}",
                        fwd.len(),
                        a.n
                    ));
                }
                inverse.resize(a.n, usize::MAX);
                for (k, &v) in fwd.iter().enumerate() {
                    if v >= a.n || inverse[v] != usize::MAX {
                        return Err("ordering is not a permutation".into());
                    }
                    inverse[v] = k;
                }
                SymmetricOrdering::Custom(PermRef::new_checked(fwd, &inverse, a.n))
            }
            None => SymmetricOrdering::Amd,
        };
        let symbolic = factorize_symbolic_cholesky(
            sym,
            Side::Lower,
            ordering,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| format!("symbolic analysis failed: {e:?}"))?;
        let factor_req = symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default());
        let solve_req = symbolic.solve_in_place_scratch::<f64>(1, par);
        let factor_mem =
            MemBuffer::try_new(factor_req).map_err(|_| "out of memory for factorisation")?;
        let solve_mem = MemBuffer::try_new(solve_req).map_err(|_| "out of memory for solves")?;
        let l_values = vec![0.0; symbolic.len_val()];
        let tree = match symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(sn) => TreeSolve::new(sn),
            SymbolicCholeskyRaw::Simplicial(_) => None,
        };
        let mut tree = tree;
        if let (Some(t), SymbolicCholeskyRaw::Supernodal(sn)) = (tree.as_mut(), symbolic.raw()) {
            let inv = symbolic.perm().map(|p| p.arrays().1);
            let (ptr, assembly) = scatter_map(a, sn, inv)?;
            t.set_assembly(ptr, assembly);
        }
        let nnz = a.nnz();
        Ok(Self {
            symbolic,
            l_values,
            l_single: Vec::new(),
            single: false,
            single_factor: false,
            single_ok: false,
            double_ok: false,
            single_factor_fallbacks: 0,
            factor_mem,
            solve_mem,
            par,
            factored: false,
            tree,
            nnz,
        })
    }

    /// Entries of the factor `L`.
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }

    /// Estimated flops of the tree-parallel factorisation: (pieces, top).
    pub fn factor_flops(&self) -> Option<(f64, f64)> {
        match (&self.tree, self.symbolic.raw()) {
            (Some(t), SymbolicCholeskyRaw::Supernodal(sn)) => Some(t.factor_flops(sn)),
            _ => None,
        }
    }

    /// The values of the factor `L`, in faer's layout (`None` after a single-precision
    /// factorisation: see [`Self::factor_values_single`]).
    pub fn factor_values(&self) -> Option<&[f64]> {
        self.double_ok.then_some(&self.l_values[..])
    }

    /// The values of the factor `L` in single precision, where the solves use them.
    pub fn factor_values_single(&self) -> Option<&[f32]> {
        self.solves_in_single_precision()
            .then_some(&self.l_single[..])
    }

    /// For each stored value of a supernodal factor, whether it lies strictly above the
    /// diagonal of its supernode's diagonal block (workspace, not an entry of `L`).
    #[cfg(test)]
    pub(crate) fn diagonal_block_upper_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.l_values.len()];
        if let SymbolicCholeskyRaw::Supernodal(sn) = self.symbolic.raw() {
            let ptr = sn.col_ptr_for_val();
            for s in 0..sn.n_supernodes() {
                let w = sn.supernode_end()[s] - sn.supernode_begin()[s];
                let m = w + sn.supernode(s).pattern().len();
                for j in 0..w {
                    for i in 0..j {
                        mask[ptr[s] + j * m + i] = true;
                    }
                }
            }
        }
        mask
    }

    /// Numeric factorisation of `a` (same pattern as analysed): tree-parallel where the
    /// factor allows it (the same factor for any thread count), otherwise faer's.
    pub fn factor(&mut self, a: &SymmetricMatrix) -> Result<(), String> {
        self.factored = false;
        self.single_ok = false;
        self.double_ok = false;
        if let (Some(tree), SymbolicCholeskyRaw::Supernodal(sn)) =
            (self.tree.as_mut(), self.symbolic.raw())
        {
            if a.values.len() != self.nnz {
                return Err("the matrix's pattern is not the analysed one".into());
            }
            let mut fell_back = false;
            if self.single_factor && fits_single(a) {
                self.l_single.resize(self.l_values.len(), 0.0);
                // A non-positive pivot in single precision (a matrix too close to singular
                // for its rounding) is redone in double precision below, and that factor
                // is solved in double precision too.
                if tree.factor(sn, &a.values, &mut self.l_single).is_ok() {
                    self.single_ok = true;
                    self.factored = true;
                    return Ok(());
                }
                self.single_factor_fallbacks += 1;
                fell_back = true;
            }
            tree.factor(sn, &a.values, &mut self.l_values)
                .map_err(|c| {
                    format!(
                        "Cholesky factorisation failed (non-positive pivot in column {c}): \
                     matrix not positive definite"
                    )
                })?;
            self.double_ok = true;
            if self.single && !fell_back {
                self.round_to_single();
            }
            self.factored = true;
            return Ok(());
        }
        self.factor_sequential(a)
    }

    /// Factors in single precision (tree-parallel factorisations only; faer's stays in
    /// double precision), so that the solves run in single precision too. The dense block
    /// products, most of the factorisation's time, then run at twice the SIMD width. A
    /// factorisation that meets a non-positive pivot in single precision is redone in
    /// double precision ([`Self::single_factor_fallbacks`]), and that factor is solved in
    /// double precision. Takes effect at the next factorisation.
    pub fn set_single_precision_factor(&mut self, single: bool) {
        self.single_factor = single && self.tree.is_some();
    }

    /// Single-precision factorisations redone in double precision so far.
    pub fn single_factor_fallbacks(&self) -> usize {
        self.single_factor_fallbacks
    }

    /// Solves in single precision on a rounded copy of the factor (tree-parallel solves
    /// only; faer's solves stay in double precision). Half the memory traffic of the
    /// bandwidth-bound triangular sweeps, for a preconditioner perturbed at the 1e-7 level.
    /// A factor already made is rounded at once.
    pub fn set_single_precision_solves(&mut self, single: bool) {
        self.single = single && self.tree.is_some();
        if !self.single && !self.single_factor && self.double_ok {
            // (A factor made in single precision stays, as the only one there is.)
            self.l_single = Vec::new();
            self.single_ok = false;
        } else if self.single && self.factored && self.double_ok {
            self.round_to_single();
        }
    }

    /// Rounds the factor; a factor whose entries leave the single-precision range (an
    /// overflow, or a nonzero entry rounded to zero) is solved in double precision.
    fn round_to_single(&mut self) {
        self.l_single.resize(self.l_values.len(), 0.0);
        self.single_ok = self
            .l_single
            .par_chunks_mut(1 << 16)
            .zip(self.l_values.par_chunks(1 << 16))
            .map(|(s, d)| {
                let mut ok = true;
                for (s, &d) in s.iter_mut().zip(d) {
                    *s = d as f32;
                    ok &= s.is_finite() && (*s != 0.0 || d == 0.0);
                }
                ok
            })
            .reduce(|| true, |a, b| a && b);
    }

    /// Whether the current factor was made in single precision.
    pub fn factored_in_single_precision(&self) -> bool {
        self.factored && self.single_ok && !self.double_ok
    }

    /// Whether the solves of the current factor run in single precision.
    pub fn solves_in_single_precision(&self) -> bool {
        self.single_ok && (self.single || self.single_factor || !self.double_ok)
    }

    /// Numeric factorisation of `a` by faer's sequential (or `par`) factorisation.
    pub fn factor_sequential(&mut self, a: &SymmetricMatrix) -> Result<(), String> {
        self.factored = false;
        self.single_ok = false;
        self.double_ok = false;
        self.symbolic
            .factorize_numeric_llt(
                &mut self.l_values,
                a.faer_ref(),
                Side::Lower,
                LltRegularization::default(),
                self.par,
                MemStack::new(&mut self.factor_mem),
                Default::default(),
            )
            .map_err(|e| {
                format!("Cholesky factorisation failed ({e:?}): matrix not positive definite")
            })?;
        self.double_ok = true;
        self.factored = true;
        Ok(())
    }

    /// Number of independent pieces of the tree-parallel solves (0: faer's sequential solve).
    pub fn solve_pieces(&self) -> usize {
        self.tree.as_ref().map_or(0, |t| t.pieces())
    }

    /// Solves `A x = b` in place: by the tree-parallel solves where the factor allows them
    /// (the same result for any thread count), otherwise by faer's solve.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        debug_assert!(self.factored);
        let single = self.solves_in_single_precision();
        if let (Some(tree), SymbolicCholeskyRaw::Supernodal(sn)) =
            (self.tree.as_mut(), self.symbolic.raw())
        {
            let perm = self.symbolic.perm().map(|p| p.arrays());
            if single {
                tree.solve_in_place(sn, &self.l_single, perm, rhs);
            } else {
                tree.solve_in_place(sn, &self.l_values, perm, rhs);
            }
            return;
        }
        self.solve_in_place_sequential(rhs);
    }

    /// Solves `A x = b` in place by faer's sequential supernodal (or simplicial) solve.
    pub fn solve_in_place_sequential(&mut self, rhs: &mut [f64]) {
        debug_assert!(self.factored && self.double_ok);
        let n = rhs.len();
        let llt = LltRef::new(&self.symbolic, &self.l_values);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            self.par,
            MemStack::new(&mut self.solve_mem),
        );
    }
}

/// Whether `a` keeps its meaning in single precision: every entry finite and at most 1e30
/// in magnitude, every diagonal entry at least 1e-30, so that the factorisation's products
/// neither overflow nor lose a pivot to underflow. (Off-diagonal entries that round to
/// zero lie more than 1e-8 below their diagonal, under single precision's rounding.)
fn fits_single(a: &SymmetricMatrix) -> bool {
    a.values
        .par_chunks(1 << 16)
        .all(|c| c.iter().all(|&v| v.abs() <= 1e30))
        && a.diag.iter().all(|&k| a.values[k].abs() >= 1e-30)
}

/// Pairs `(entry of A, position in L)`, grouped by supernode.
type Assembly = Vec<(usize, usize)>;

/// Where each stored entry `(r, c)` (`r ≥ c`) of `a`'s lower triangle lands in the values of
/// the supernodal factor, after the symmetric permutation with inverse `inv`: pairs
/// `(entry, place)` grouped by supernode (supernode `s` owns `ptr[s]..ptr[s + 1]`), entries
/// ascending within each.
///
/// The entries are bucketed by the supernode of their (permuted) column; each supernode then
/// marks the rows of its pattern once, so an entry's place is a lookup, not a search.
fn scatter_map(
    a: &SymmetricMatrix,
    sn: &SymbolicSupernodalCholesky<usize>,
    inv: Option<&[usize]>,
) -> Result<(Vec<usize>, Assembly), String> {
    let n = a.n;
    let nnz = a.nnz();
    let begin = sn.supernode_begin();
    let end = sn.supernode_end();
    let ptr = sn.col_ptr_for_val();
    let ns = sn.n_supernodes();
    let mut sn_of_col = vec![0usize; n];
    for s in 0..ns {
        sn_of_col[begin[s]..end[s]].iter_mut().for_each(|v| *v = s);
    }
    let new = |i: usize| inv.map_or(i, |p| p[i]);
    // Permuted (row, col) of every entry, and a counting sort of the entries by supernode.
    let mut entries = Vec::with_capacity(nnz);
    let mut start = vec![0usize; ns + 1];
    for c in 0..n {
        for &r in &a.row_idx[a.col_ptr[c]..a.col_ptr[c + 1]] {
            let (i, j) = (new(r), new(c));
            let (row, col) = if i >= j { (i, j) } else { (j, i) };
            entries.push((row, col));
            start[sn_of_col[col] + 1] += 1;
        }
    }
    for s in 0..ns {
        start[s + 1] += start[s];
    }
    let mut fill = start.clone();
    let mut bucket = vec![0usize; nnz];
    for (e, &(_, col)) in entries.iter().enumerate() {
        let s = sn_of_col[col];
        bucket[fill[s]] = e;
        fill[s] += 1;
    }
    // Each supernode's places, in bucket order (supernodes in parallel).
    let mut place = vec![(0usize, 0usize); nnz];
    let mut chunks: Vec<(usize, &mut [(usize, usize)])> = Vec::with_capacity(ns);
    let mut rest: &mut [(usize, usize)] = &mut place;
    for s in 0..ns {
        let (head, tail) = rest.split_at_mut(start[s + 1] - start[s]);
        chunks.push((s, head));
        rest = tail;
    }
    // Few, large jobs: each allocates two row-indexed arrays.
    let min_len = ns.div_ceil(16).max(1);
    chunks
        .par_iter_mut()
        .with_min_len(min_len)
        .try_for_each_init(
            || (vec![0usize; n], vec![usize::MAX; n]),
            |(pos, owner), (s, out)| {
                let s = *s;
                let ncols = end[s] - begin[s];
                let pattern = sn.supernode(s).pattern();
                let nrows = ncols + pattern.len();
                for (l, &row) in pattern.iter().enumerate() {
                    pos[row] = ncols + l;
                    owner[row] = s;
                }
                for (slot, &e) in out.iter_mut().zip(&bucket[start[s]..start[s + 1]]) {
                    let (row, col) = entries[e];
                    let local = if row < end[s] {
                        row - begin[s]
                    } else if owner[row] == s {
                        pos[row]
                    } else {
                        return Err("entry outside the symbolic factor's pattern".to_string());
                    };
                    *slot = (e, ptr[s] + (col - begin[s]) * nrows + local);
                }
                Ok(())
            },
        )?;
    Ok((start, place))
}

/// Preconditioned conjugate gradients with reusable scratch. The operator and the
/// preconditioner are closures (`y = A x`, `z = P⁻¹ r`), so the matrix need not be
/// assembled: RATTLE applies `G M⁻¹ Gᵀ` matrix-free.
#[derive(Default)]
pub struct Pcg {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    ap: Vec<f64>,
}

/// Deterministic parallel dot product: fixed chunks, partial sums added in order.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    const CHUNK: usize = 4096;
    let partial: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(u, v)| u * v).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// When PCG stops: `|b − A x|₂ ≤ relative |b|₂` or `max_i |b − A x|_i ≤ max_abs`.
#[derive(Clone, Copy, Debug)]
pub struct Stopping {
    pub relative: f64,
    pub max_abs: f64,
    pub max_iterations: usize,
}

impl Pcg {
    /// Solves `A x = b` until `|b − A x|₂ ≤ tol |b|₂` or `max_i |b − A x|_i ≤ abs_tol_max`,
    /// `x` holding the initial guess. Returns the iterations.
    pub fn solve(
        &mut self,
        mut apply: impl FnMut(&[f64], &mut [f64]),
        mut precond: impl FnMut(&[f64], &mut [f64]),
        b: &[f64],
        x: &mut [f64],
        stop: Stopping,
    ) -> Result<usize, String> {
        let Stopping {
            relative: tol,
            max_abs: abs_tol_max,
            max_iterations,
        } = stop;
        let n = b.len();
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.ap] {
            v.resize(n, 0.0);
        }
        let bnorm = dot(b, b).sqrt();
        if bnorm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return Ok(0);
        }
        let target = tol * bnorm;
        apply(x, &mut self.ap);
        self.r
            .par_iter_mut()
            .zip(b.par_iter().zip(self.ap.par_iter()))
            .for_each(|(r, (b, ax))| *r = b - ax);
        let max_abs = |r: &[f64]| r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if dot(&self.r, &self.r).sqrt() <= target || max_abs(&self.r) <= abs_tol_max {
            return Ok(0);
        }
        precond(&self.r, &mut self.z);
        self.p.copy_from_slice(&self.z);
        let mut rz = dot(&self.r, &self.z);
        for it in 1..=max_iterations {
            apply(&self.p, &mut self.ap);
            let pap = dot(&self.p, &self.ap);
            if !(pap > 0.0 && rz.is_finite()) {
                return Err(format!("CG breakdown at iteration {it}: pᵀAp = {pap:e}"));
            }
            let alpha = rz / pap;
            x.par_iter_mut()
                .zip(self.p.par_iter())
                .for_each(|(x, p)| *x += alpha * p);
            self.r
                .par_iter_mut()
                .zip(self.ap.par_iter())
                .for_each(|(r, ap)| *r -= alpha * ap);
            let rnorm = dot(&self.r, &self.r).sqrt();
            if !rnorm.is_finite() {
                return Err(format!(
                    "CG produced a non-finite residual at iteration {it}"
                ));
            }
            if rnorm <= target || max_abs(&self.r) <= abs_tol_max {
                return Ok(it);
            }
            precond(&self.r, &mut self.z);
            let rz_new = dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            self.p
                .par_iter_mut()
                .zip(self.z.par_iter())
                .for_each(|(p, z)| *p = z + beta * *p);
        }
        Err(format!(
            "CG did not reach relative residual {tol:.1e} in {max_iterations} iterations \
             (reached {:.2e})",
            dot(&self.r, &self.r).sqrt() / bnorm
        ))
    }
}

/// Preconditioned BiCGSTAB (right preconditioning) for the nonsymmetric exact Newton
/// Jacobian `G(q_k) M⁻¹ G(qⁿ)ᵀ`; reusable scratch, deterministic reductions.
#[derive(Default)]
pub struct Bicgstab {
    r: Vec<f64>,
    r_hat: Vec<f64>,
    p: Vec<f64>,
    v: Vec<f64>,
    s: Vec<f64>,
    t: Vec<f64>,
    p_hat: Vec<f64>,
    s_hat: Vec<f64>,
}

impl Bicgstab {
    /// Solves `A x = b` from the guess in `x`; stops as [`Pcg::solve`] does.
    pub fn solve(
        &mut self,
        mut apply: impl FnMut(&[f64], &mut [f64]),
        mut precond: impl FnMut(&[f64], &mut [f64]),
        b: &[f64],
        x: &mut [f64],
        stop: Stopping,
    ) -> Result<usize, String> {
        let n = b.len();
        for v in [
            &mut self.r,
            &mut self.r_hat,
            &mut self.p,
            &mut self.v,
            &mut self.s,
            &mut self.t,
            &mut self.p_hat,
            &mut self.s_hat,
        ] {
            v.resize(n, 0.0);
        }
        let bnorm = dot(b, b).sqrt();
        if bnorm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return Ok(0);
        }
        let target = stop.relative * bnorm;
        apply(x, &mut self.t);
        for i in 0..n {
            self.r[i] = b[i] - self.t[i];
        }
        self.r_hat.copy_from_slice(&self.r);
        self.p.iter_mut().for_each(|v| *v = 0.0);
        self.v.iter_mut().for_each(|v| *v = 0.0);
        let (mut rho, mut alpha, mut omega) = (1.0f64, 1.0f64, 1.0f64);
        for it in 1..=stop.max_iterations {
            let rho_new = dot(&self.r_hat, &self.r);
            if rho_new == 0.0 || !rho_new.is_finite() || omega == 0.0 {
                return Err(format!("BiCGSTAB breakdown at iteration {it}"));
            }
            let beta = (rho_new / rho) * (alpha / omega);
            rho = rho_new;
            for i in 0..n {
                self.p[i] = self.r[i] + beta * (self.p[i] - omega * self.v[i]);
            }
            precond(&self.p, &mut self.p_hat);
            apply(&self.p_hat, &mut self.v);
            let rv = dot(&self.r_hat, &self.v);
            if rv == 0.0 || !rv.is_finite() {
                return Err(format!("BiCGSTAB breakdown at iteration {it}"));
            }
            alpha = rho / rv;
            for i in 0..n {
                self.s[i] = self.r[i] - alpha * self.v[i];
            }
            if dot(&self.s, &self.s).sqrt() <= target {
                for i in 0..n {
                    x[i] += alpha * self.p_hat[i];
                }
                return Ok(it);
            }
            precond(&self.s, &mut self.s_hat);
            apply(&self.s_hat, &mut self.t);
            let tt = dot(&self.t, &self.t);
            omega = if tt > 0.0 {
                dot(&self.t, &self.s) / tt
            } else {
                0.0
            };
            for i in 0..n {
                x[i] += alpha * self.p_hat[i] + omega * self.s_hat[i];
                self.r[i] = self.s[i] - omega * self.t[i];
            }
            let rn = dot(&self.r, &self.r).sqrt();
            if !rn.is_finite() {
                return Err(format!(
                    "BiCGSTAB produced a non-finite residual at iteration {it}"
                ));
            }
            if rn <= target {
                return Ok(it);
            }
        }
        Err(format!(
            "BiCGSTAB did not reach relative residual {:.1e} in {} iterations",
            stop.relative, stop.max_iterations
        ))
    }
}

/// Anderson acceleration (type II, window `m`) of a fixed-point iteration
/// `x ← x + f(x)`: the quasi-Newton iteration for the multipliers converges linearly, and
/// mixing the last few corrections removes most of the slow components. Buffers are kept
/// between steps (no allocation once warm); reductions are deterministic.
#[derive(Default)]
pub struct Anderson {
    m: usize,
    dx: Vec<Vec<f64>>,
    df: Vec<Vec<f64>>,
    x_prev: Vec<f64>,
    f_prev: Vec<f64>,
    len: usize,
    head: usize,
    have_prev: bool,
}

impl Anderson {
    pub fn new(m: usize) -> Self {
        Self {
            m,
            ..Default::default()
        }
    }

    /// Forgets the history (new system, or the iteration stalled).
    pub fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
        self.have_prev = false;
    }

    /// Replaces `x` by the accelerated next iterate, given the correction `f` at `x`.
    pub fn step(&mut self, x: &mut [f64], f: &[f64]) {
        let n = x.len();
        if self.m == 0 {
            x.iter_mut().zip(f).for_each(|(x, f)| *x += f);
            return;
        }
        if self.dx.len() != self.m || self.x_prev.len() != n {
            self.dx = vec![vec![0.0; n]; self.m];
            self.df = vec![vec![0.0; n]; self.m];
            self.x_prev = vec![0.0; n];
            self.f_prev = vec![0.0; n];
            self.reset();
        }
        if self.have_prev {
            let h = self.head;
            for i in 0..n {
                self.dx[h][i] = x[i] - self.x_prev[i];
                self.df[h][i] = f[i] - self.f_prev[i];
            }
            self.head = (h + 1) % self.m;
            self.len = (self.len + 1).min(self.m);
        }
        self.x_prev.copy_from_slice(x);
        self.f_prev.copy_from_slice(f);
        self.have_prev = true;
        let k = self.len;
        if k == 0 {
            x.iter_mut().zip(f).for_each(|(x, f)| *x += f);
            return;
        }
        // Normal equations of min |f − ΔF γ|, slightly regularised, solved by Gaussian
        // elimination (k ≤ m is tiny).
        let mut g = vec![0.0; k * k];
        let mut rhs = vec![0.0; k];
        for a in 0..k {
            rhs[a] = dot(&self.df[a], f);
            for b in 0..=a {
                let v = dot(&self.df[a], &self.df[b]);
                g[a * k + b] = v;
                g[b * k + a] = v;
            }
        }
        let trace: f64 = (0..k).map(|a| g[a * k + a]).sum();
        for a in 0..k {
            g[a * k + a] += 1e-12 * trace + f64::MIN_POSITIVE;
        }
        let gamma = match solve_small(&mut g, &mut rhs, k) {
            Some(()) => rhs,
            None => {
                self.reset();
                x.iter_mut().zip(f).for_each(|(x, f)| *x += f);
                return;
            }
        };
        for i in 0..n {
            let mut corr = 0.0;
            for a in 0..k {
                corr += gamma[a] * (self.dx[a][i] + self.df[a][i]);
            }
            x[i] += f[i] - corr;
        }
    }
}

/// Solves the dense `k × k` system in place (partial pivoting); `None` if singular.
fn solve_small(a: &mut [f64], b: &mut [f64], k: usize) -> Option<()> {
    for c in 0..k {
        let p = (c..k).max_by(|&i, &j| a[i * k + c].abs().total_cmp(&a[j * k + c].abs()))?;
        if a[p * k + c] == 0.0 || !a[p * k + c].is_finite() {
            return None;
        }
        if p != c {
            for j in 0..k {
                a.swap(c * k + j, p * k + j);
            }
            b.swap(c, p);
        }
        for r in c + 1..k {
            let f = a[r * k + c] / a[c * k + c];
            for j in c..k {
                a[r * k + j] -= f * a[c * k + j];
            }
            b[r] -= f * b[c];
        }
    }
    for c in (0..k).rev() {
        let mut v = b[c];
        for j in c + 1..k {
            v -= a[c * k + j] * b[j];
        }
        b[c] = v / a[c * k + c];
    }
    b.iter().all(|v| v.is_finite()).then_some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1D Laplacian plus a diagonal shift: SPD, tridiagonal.
    fn laplacian(n: usize) -> SymmetricMatrix {
        let mut m = SymmetricMatrix {
            n,
            ..Default::default()
        };
        m.col_ptr.push(0);
        for c in 0..n {
            m.diag.push(m.row_idx.len());
            m.row_idx.push(c);
            m.values.push(2.1);
            if c + 1 < n {
                m.row_idx.push(c + 1);
                m.values.push(-1.0);
            }
            m.col_ptr.push(m.row_idx.len());
        }
        m
    }

    #[test]
    fn cholesky_and_cg_solve_the_same_system() {
        let a = laplacian(200);
        let x_true: Vec<f64> = (0..200).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b = vec![0.0; 200];
        a.mul(&x_true, &mut b);
        let mut chol = Cholesky::analyse(&a, Par::Seq, None).unwrap();
        chol.factor(&a).unwrap();
        let mut x = b.clone();
        chol.solve_in_place(&mut x);
        let err = x
            .iter()
            .zip(&x_true)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "cholesky error {err}");
        let mut cg = Pcg::default();
        let mut y = vec![0.0; 200];
        let diag: Vec<f64> = a.diag.iter().map(|&d| a.values[d]).collect();
        let it = cg
            .solve(
                |x, y| a.mul(x, y),
                |r, z| {
                    z.iter_mut()
                        .zip(r)
                        .zip(&diag)
                        .for_each(|((z, r), d)| *z = r / d)
                },
                &b,
                &mut y,
                Stopping {
                    relative: 1e-12,
                    max_abs: 0.0,
                    max_iterations: 1000,
                },
            )
            .unwrap();
        assert!(it > 0);
        let err = y
            .iter()
            .zip(&x_true)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "cg error {err}");
    }

    #[test]
    fn anderson_accelerates_a_slow_linear_fixed_point() {
        // x ← x + f, f = b − M x with a poorly conditioned diagonal M.
        let n = 50;
        let diag: Vec<f64> = (0..n).map(|i| 0.02 + 0.9 * i as f64 / n as f64).collect();
        let b: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
        let run = |m: usize| {
            let mut acc = Anderson::new(m);
            let mut x = vec![0.0; n];
            let mut f = vec![0.0; n];
            for it in 0..2000 {
                for i in 0..n {
                    f[i] = b[i] - diag[i] * x[i];
                }
                if f.iter().map(|v| v.abs()).fold(0.0, f64::max) < 1e-10 {
                    return it;
                }
                acc.step(&mut x, &f);
            }
            2000
        };
        let (plain, accelerated) = (run(0), run(5));
        assert!(
            accelerated * 5 < plain,
            "{accelerated} vs {plain} iterations"
        );
    }

    #[test]
    fn bicgstab_solves_a_nonsymmetric_system() {
        // Tridiagonal, nonsymmetric, diagonally dominant.
        let n = 100;
        let apply = |x: &[f64], y: &mut [f64]| {
            for i in 0..n {
                let left = if i > 0 { x[i - 1] } else { 0.0 };
                let right = if i + 1 < n { x[i + 1] } else { 0.0 };
                y[i] = 3.0 * x[i] - 1.5 * left - 0.5 * right;
            }
        };
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.21).sin()).collect();
        let mut b = vec![0.0; n];
        apply(&x_true, &mut b);
        let mut x = vec![0.0; n];
        let stop = Stopping {
            relative: 1e-12,
            max_abs: 0.0,
            max_iterations: 500,
        };
        let it = Bicgstab::default()
            .solve(apply, |r, z| z.copy_from_slice(r), &b, &mut x, stop)
            .unwrap();
        assert!(it > 0);
        let err = x
            .iter()
            .zip(&x_true)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "error {err}");
    }

    #[test]
    fn cholesky_reports_indefinite_matrix() {
        let mut a = laplacian(10);
        a.values[a.diag[4]] = -5.0;
        let mut chol = Cholesky::analyse(&a, Par::Seq, None).unwrap();
        assert!(chol.factor(&a).is_err());
    }
}
