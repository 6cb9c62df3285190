//! Sparse Cholesky with a reusable symbolic analysis (faer), factored and solved
//! tree-parallel where the factor allows, in single or double precision.

use super::treesolve::TreeSolve;
use super::SymmetricMatrix;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::SymbolicSparseColMatRef;
use faer::{Conj, MatMut, Par, Side};
use rayon::prelude::*;

mod scatter;

use scatter::scatter_map;
// Named by the scatter map's tests (`cholesky/tests.rs`).
#[cfg(test)]
use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;
#[cfg(test)]
use scatter::Assembly;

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
            SymbolicCholeskyRaw::Supernodal(sn) => {
                // The schedule and the scatter map side by side (the map serves only a
                // schedule, and fails only then).
                let inv = symbolic.perm().map(|p| p.arrays().1);
                match rayon::join(|| TreeSolve::new(sn), || scatter_map(a, sn, inv)) {
                    (Some(mut t), map) => {
                        let (ptr, assembly) = map?;
                        t.set_assembly(ptr, assembly);
                        Some(t)
                    }
                    (None, _) => None,
                }
            }
            SymbolicCholeskyRaw::Simplicial(_) => None,
        };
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

#[cfg(test)]
mod tests;
