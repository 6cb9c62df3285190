//! Tree-parallel numeric factorisation and triangular solves with a supernodal Cholesky
//! factor of faer.
//!
//! faer's supernodal factorisation and solve visit the supernodes one after the other. With a
//! nested-dissection ordering the elimination tree splits into independent subtrees below
//! the top separators, so the forward and backward solves of those subtrees can run at
//! the same time. [`TreeSolve`] cuts the supernodal tree into pieces by a fixed rule
//! (pieces of at most 1/8 of the factor's entries, the separators above them forming the
//! sequential top), runs the pieces under rayon and the top after (forward) or before
//! (backward) them. Contributions of a piece to the top rows are accumulated in its own
//! buffer and added in piece order, so the result does not depend on the thread count.
//!
//! The numeric factorisation ([`TreeSolve::factor`]) is faer's left-looking supernodal
//! `LLᵀ` with the same layout of the values: each supernode gathers the updates of the
//! supernodes below it, then factors its diagonal block and solves its panel. Every
//! descendant of a piece's supernode lies in the same piece, so the pieces are factored at
//! the same time and the top after them; each block is computed by the same operations in
//! the same order whatever the schedule, so the factor does not depend on the thread count.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    cholesky_in_place, cholesky_in_place_scratch, LltRegularization,
};
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;
use faer::{Accum, MatMut, MatRef, Par};

/// A subtree of supernodes `sn` whose columns are `cols` (contiguous, in postorder).
#[derive(Clone, Debug)]
struct Piece {
    sn: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
}

/// The precisions the factorisation and the solves run in: `f64`, or `f32` (half the
/// memory traffic of the bandwidth-bound solves, and twice the SIMD width of the dense
/// block products of the factorisation).
pub trait SolveScalar:
    faer::traits::ComplexField
    + Copy
    + Default
    + Send
    + Sync
    + std::ops::SubAssign
    + std::ops::AddAssign
{
    const ONE: Self;
    const MINUS_ONE: Self;
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    /// The solve scratch of `t` in this precision.
    #[doc(hidden)]
    fn scratch(t: &mut TreeSolve) -> &mut SolveScratch<Self>;
    /// The update-product buffer of `b` in this precision.
    #[doc(hidden)]
    fn update_buf(b: &mut UpdateBuf) -> &mut [Self];
}

impl SolveScalar for f64 {
    const ONE: Self = 1.0;
    const MINUS_ONE: Self = -1.0;
    fn from_f64(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn scratch(t: &mut TreeSolve) -> &mut SolveScratch<Self> {
        &mut t.s64
    }
    fn update_buf(b: &mut UpdateBuf) -> &mut [Self] {
        &mut b.f64
    }
}

impl SolveScalar for f32 {
    const ONE: Self = 1.0;
    const MINUS_ONE: Self = -1.0;
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn scratch(t: &mut TreeSolve) -> &mut SolveScratch<Self> {
        let s64 = &t.s64;
        t.s32.get_or_insert_with(|| SolveScratch::sized_like(s64))
    }
    fn update_buf(b: &mut UpdateBuf) -> &mut [Self] {
        // Made on the first single-precision factorisation, the size of the f64 buffer.
        if b.f32.len() != b.f64.len() {
            b.f32 = vec![0.0; b.f64.len()];
        }
        &mut b.f32
    }
}

/// The update product of one descendant (column-major), in either precision.
#[derive(Default)]
pub struct UpdateBuf {
    f64: Vec<f64>,
    /// Made on first use, the size of `f64`.
    f32: Vec<f32>,
}

impl UpdateBuf {
    fn new(len: usize) -> Self {
        Self {
            f64: vec![0.0; len],
            f32: Vec::new(),
        }
    }
}

/// Per-piece scratch: the contributions to the top rows, and the pattern products.
#[derive(Clone, Debug, Default)]
struct PieceScratch<T> {
    top: Vec<T>,
    tmp: Vec<T>,
}

/// Scratch of the solves in one precision.
#[derive(Clone, Debug, Default)]
pub struct SolveScratch<T> {
    pieces: Vec<PieceScratch<T>>,
    top_tmp: Vec<T>,
    top_x: Vec<T>,
    /// The permuted right-hand side.
    x: Vec<T>,
}

impl<T: SolveScalar> SolveScratch<T> {
    fn sized_like<U>(other: &SolveScratch<U>) -> Self {
        Self {
            pieces: other
                .pieces
                .iter()
                .map(|p| PieceScratch {
                    top: vec![T::default(); p.top.len()],
                    tmp: vec![T::default(); p.tmp.len()],
                })
                .collect(),
            top_tmp: vec![T::default(); other.top_tmp.len()],
            top_x: vec![T::default(); other.top_x.len()],
            x: vec![T::default(); other.x.len()],
        }
    }
}

/// Per-piece scratch of the factorisation: a row map, the update products, the dense
/// Cholesky workspace.
struct FactorScratch {
    /// Row (in the factor's numbering) → local row of the current supernode's block.
    local: Vec<usize>,
    /// The update product of one descendant.
    update: UpdateBuf,
    /// Runs of one descendant's rows that land on consecutive local rows ([`Runs`]).
    runs: Runs,
    mem: MemBuffer,
}

/// Runs `(first row index in the update, first local row, length)` of a descendant's rows
/// whose local rows in the target block are consecutive, so that each column's update is
/// subtracted slice by slice.
type Runs = Vec<(usize, usize, usize)>;

impl FactorScratch {
    fn new(n: usize, max_update: usize, max_width: usize, max_pattern: usize) -> Self {
        let req = cholesky_in_place_scratch::<f64>(max_width, Par::Seq, Default::default()).or(
            cholesky_in_place_scratch::<f32>(max_width, Par::Seq, Default::default()),
        );
        Self {
            local: vec![usize::MAX; n],
            update: UpdateBuf::new(max_update),
            runs: Vec::with_capacity(max_pattern),
            mem: MemBuffer::new(req),
        }
    }
}

/// The schedule and scratch of tree-parallel solves for one symbolic factor.
pub struct TreeSolve {
    pieces: Vec<Piece>,
    /// Supernodes of the top, ascending.
    top: Vec<usize>,
    /// Column → index among the top rows (`u32::MAX` for piece columns).
    top_index: Vec<u32>,
    /// The top rows, ascending.
    top_cols: Vec<usize>,
    /// Scratch of the double- and (made on first use) single-precision solves.
    s64: SolveScratch<f64>,
    s32: Option<SolveScratch<f32>>,
    /// For each supernode `s`, the supernodes below it that update it (ascending):
    /// `updaters[updaters_ptr[s]..updaters_ptr[s + 1]]`.
    updaters_ptr: Vec<usize>,
    updaters: Vec<usize>,
    /// Factorisation scratch, one per piece and one for the top (last).
    fscratch: Vec<FactorScratch>,
    /// Update products of the top, one per column block of its widest supernode.
    top_update: Vec<(UpdateBuf, Runs)>,
    /// Assembly of each supernode's block: pairs (entry of `A`, position in `L`) of
    /// supernode `s` at `assembly[assembly_ptr[s]..assembly_ptr[s + 1]]`.
    assembly_ptr: Vec<usize>,
    assembly: Vec<(usize, usize)>,
    /// Per-piece outcome of the factorisation.
    results: Vec<Result<(), usize>>,
}

/// The largest share of the factor's entries one piece may hold.
const PIECE_SHARE: f64 = 1.0 / 8.0;

/// Column block of the top's factorisation: the unit of its parallel work, fixed so that
/// the factor does not depend on the thread count.
const NB: usize = 64;

/// Row chunk of the top's panel solves.
const ROW_CHUNK: usize = 256;

fn block<'a, T: SolveScalar>(
    sym: &SymbolicSupernodalCholesky<usize>,
    values: &'a [T],
    s: usize,
) -> MatRef<'a, T> {
    let begin = sym.supernode_begin()[s];
    let end = sym.supernode_end()[s];
    let ncols = end - begin;
    let ptr = sym.col_ptr_for_val();
    let vals = &values[ptr[s]..ptr[s + 1]];
    MatRef::from_column_major_slice(vals, vals.len() / ncols, ncols)
}

/// Forward step of supernode `s`: `x_s ← L_ss⁻¹ x_s`, then `tmp ← L_below x_s` (to be
/// subtracted from the rows of the returned pattern).
fn forward_block<'a, T: SolveScalar>(
    sym: &'a SymbolicSupernodalCholesky<usize>,
    values: &[T],
    s: usize,
    xs: &mut [T],
    tmp: &mut [T],
) -> &'a [usize] {
    let l = block(sym, values, s);
    let size = l.ncols();
    let pattern = sym.supernode(s).pattern();
    let (l_top, l_bot) = l.split_at_row(size);
    let mut xt = MatMut::from_column_major_slice_mut(xs, size, 1);
    solve_lower_triangular_in_place(l_top, xt.as_mut(), Par::Seq);
    matmul(
        MatMut::from_column_major_slice_mut(&mut tmp[..pattern.len()], pattern.len(), 1),
        Accum::Replace,
        l_bot,
        xt.as_ref(),
        T::ONE,
        Par::Seq,
    );
    pattern
}

/// Backward step of supernode `s`, with `tmp` holding `x` at its pattern rows:
/// `x_s ← L_ssᵀ⁻¹ (x_s − L_belowᵀ tmp)`.
fn backward_block<T: SolveScalar>(
    sym: &SymbolicSupernodalCholesky<usize>,
    values: &[T],
    s: usize,
    xs: &mut [T],
    tmp: &[T],
) {
    let l = block(sym, values, s);
    let size = l.ncols();
    let np = sym.supernode(s).pattern().len();
    let (l_top, l_bot) = l.split_at_row(size);
    let mut xt = MatMut::from_column_major_slice_mut(xs, size, 1);
    matmul(
        xt.as_mut(),
        Accum::Add,
        l_bot.transpose(),
        MatRef::from_column_major_slice(&tmp[..np], np, 1),
        T::MINUS_ONE,
        Par::Seq,
    );
    solve_upper_triangular_in_place(l_top.transpose(), xt.as_mut(), Par::Seq);
}

/// Columns of supernode `s`, relative to `offset`.
fn cols(
    sym: &SymbolicSupernodalCholesky<usize>,
    s: usize,
    offset: usize,
) -> std::ops::Range<usize> {
    sym.supernode_begin()[s] - offset..sym.supernode_end()[s] - offset
}

impl TreeSolve {
    /// The schedule for `sym`; `None` when the tree offers no independent pieces.
    pub fn new(sym: &SymbolicSupernodalCholesky<usize>) -> Option<Self> {
        let ns = sym.n_supernodes();
        let n = sym.nrows();
        if ns < 2 {
            return None;
        }
        let begin = sym.supernode_begin();
        let end = sym.supernode_end();
        let mut sn_of_col = vec![0usize; n];
        for s in 0..ns {
            for c in begin[s]..end[s] {
                sn_of_col[c] = s;
            }
        }
        // Supernodal elimination tree: the parent holds the first row below the block.
        let mut parent = vec![usize::MAX; ns];
        let mut work = vec![0.0f64; ns];
        let ptr = sym.col_ptr_for_val();
        for s in 0..ns {
            work[s] = (ptr[s + 1] - ptr[s]) as f64;
            if let Some(&r) = sym.supernode(s).pattern().iter().min() {
                let p = sn_of_col[r];
                if p <= s {
                    return None; // not a postordered tree
                }
                parent[s] = p;
            }
        }
        // Subtree work and first supernode (in postorder a subtree is the range first..=s).
        let mut subtree = work.clone();
        let mut first: Vec<usize> = (0..ns).collect();
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); ns];
        for s in 0..ns {
            if parent[s] != usize::MAX {
                let p = parent[s];
                subtree[p] += subtree[s];
                first[p] = first[p].min(first[s]);
                children[p].push(s);
            }
        }
        let total: f64 = work.iter().sum();
        let limit = PIECE_SHARE * total;
        let mut candidates: Vec<usize> = (0..ns).filter(|&s| parent[s] == usize::MAX).collect();
        let mut top = Vec::new();
        // Split the heaviest splittable subtree until every piece is light enough.
        while let Some((k, &c)) = candidates
            .iter()
            .enumerate()
            .filter(|(_, &c)| subtree[c] > limit && !children[c].is_empty())
            .max_by(|a, b| subtree[*a.1].total_cmp(&subtree[*b.1]).then(b.1.cmp(a.1)))
        {
            candidates.swap_remove(k);
            top.push(c);
            candidates.extend_from_slice(&children[c]);
        }
        if top.is_empty() || candidates.len() < 2 {
            return None;
        }
        candidates.sort_unstable();
        let mut pieces = Vec::with_capacity(candidates.len());
        for &c in &candidates {
            let sn = first[c]..c + 1;
            let cols = begin[sn.start]..end[c];
            pieces.push(Piece { sn, cols });
        }
        // The pieces and the top must partition the supernodes.
        let mut covered = vec![false; ns];
        for p in &pieces {
            for s in p.sn.clone() {
                if covered[s] {
                    return None;
                }
                covered[s] = true;
            }
        }
        for &s in &top {
            if covered[s] {
                return None;
            }
            covered[s] = true;
        }
        if !covered.iter().all(|&c| c) {
            return None;
        }
        top.sort_unstable();
        let mut top_index = vec![u32::MAX; n];
        let mut top_cols = Vec::new();
        for &s in &top {
            for c in begin[s]..end[s] {
                top_index[c] = top_cols.len() as u32;
                top_cols.push(c);
            }
        }
        // Everything below a piece's blocks lies in the piece or in the top.
        for p in &pieces {
            for s in p.sn.clone() {
                for &r in sym.supernode(s).pattern() {
                    if !p.cols.contains(&r) && top_index[r] == u32::MAX {
                        return None;
                    }
                }
            }
        }
        let max_pattern = (0..ns)
            .map(|s| sym.supernode(s).pattern().len())
            .max()
            .unwrap_or(0);
        let scratch = vec![
            PieceScratch {
                top: vec![0.0; top_cols.len()],
                tmp: vec![0.0; max_pattern],
            };
            pieces.len()
        ];
        // Who updates whom: d updates s when d's pattern holds a column of s.
        let mut lists: Vec<Vec<usize>> = vec![Vec::new(); ns];
        // The largest update product each supernode receives (sizes the pieces' buffers).
        let mut update_of = vec![0usize; ns];
        for d in 0..ns {
            let pattern = sym.supernode(d).pattern();
            let mut last = usize::MAX;
            for (k, &r) in pattern.iter().enumerate() {
                let t = sn_of_col[r];
                if t != last {
                    lists[t].push(d);
                    last = t;
                    let mid = pattern[k..].partition_point(|&x| x < end[t]);
                    update_of[t] = update_of[t].max((pattern.len() - k) * mid);
                }
            }
        }
        let mut updaters_ptr = Vec::with_capacity(ns + 1);
        let mut updaters = Vec::new();
        updaters_ptr.push(0);
        for l in &lists {
            updaters.extend_from_slice(l);
            updaters_ptr.push(updaters.len());
        }
        // Each piece's scratch fits its own supernodes; the top's gathers into `top_update`.
        let mut fscratch: Vec<FactorScratch> = pieces
            .iter()
            .map(|p| {
                let update = p.sn.clone().map(|s| update_of[s]).max().unwrap_or(0);
                let width = p.sn.clone().map(|s| end[s] - begin[s]).max().unwrap_or(0);
                FactorScratch::new(n, update, width, max_pattern)
            })
            .collect();
        let top_width = top.iter().map(|&s| end[s] - begin[s]).max().unwrap_or(0);
        fscratch.push(FactorScratch::new(n, 0, top_width.min(NB), 0));
        let pieces_len = pieces.len();
        let top_rows = top
            .iter()
            .map(|&s| end[s] - begin[s] + sym.supernode(s).pattern().len())
            .max()
            .unwrap_or(0);
        let top_update = (0..top_width.div_ceil(NB))
            .map(|_| {
                (
                    UpdateBuf::new(top_rows * NB),
                    Vec::with_capacity(max_pattern),
                )
            })
            .collect();
        Some(Self {
            pieces,
            top,
            top_index,
            s64: SolveScratch {
                pieces: scratch,
                top_tmp: vec![0.0; max_pattern],
                top_x: vec![0.0; top_cols.len()],
                x: vec![0.0; n],
            },
            s32: None,
            top_cols,
            updaters_ptr,
            updaters,
            fscratch,
            top_update,
            assembly_ptr: vec![0; ns + 1],
            assembly: Vec::new(),
            results: vec![Ok(()); pieces_len],
        })
    }

    /// Estimated floating-point operations of the numeric factorisation in the pieces and
    /// in the top.
    pub fn factor_flops(&self, sym: &SymbolicSupernodalCholesky<usize>) -> (f64, f64) {
        let begin = sym.supernode_begin();
        let end = sym.supernode_end();
        let flops = |s: usize| {
            let w = (end[s] - begin[s]) as f64;
            let p = sym.supernode(s).pattern().len() as f64;
            let mut f = w * w * w / 3.0 + w * w * p;
            for &d in &self.updaters[self.updaters_ptr[s]..self.updaters_ptr[s + 1]] {
                let dp = sym.supernode(d).pattern();
                let start = dp.partition_point(|&r| r < begin[s]);
                let mid = dp[start..].partition_point(|&r| r < end[s]);
                f += 2.0 * ((dp.len() - start) * mid * (end[d] - begin[d])) as f64;
            }
            f
        };
        let pieces = self
            .pieces
            .iter()
            .flat_map(|p| p.sn.clone())
            .map(flops)
            .sum();
        let top = self.top.iter().map(|&s| flops(s)).sum();
        (pieces, top)
    }

    /// Sets where the matrix's entries go: `assembly[ptr[s]..ptr[s + 1]]` holds the pairs
    /// `(k, t)` of supernode `s`, `t` the position in the factor's values of the `k`-th
    /// stored entry of `A` (after the permutation).
    pub fn set_assembly(&mut self, ptr: Vec<usize>, assembly: Vec<(usize, usize)>) {
        debug_assert_eq!(ptr.last().copied(), Some(assembly.len()));
        self.assembly_ptr = ptr;
        self.assembly = assembly;
    }

    /// Numeric factorisation of the matrix with stored entries `a` (the pattern given to
    /// [`TreeSolve::set_assembly`]) into `values`. Fails with the column (in the factor's
    /// numbering) of a non-positive pivot.
    pub fn factor<T: SolveScalar>(
        &mut self,
        sym: &SymbolicSupernodalCholesky<usize>,
        a: &[f64],
        values: &mut [T],
    ) -> Result<(), usize> {
        let ptr = sym.col_ptr_for_val();
        let (ups_ptr, ups) = (&self.updaters_ptr, &self.updaters);
        let updaters = |s: usize| &ups[ups_ptr[s]..ups_ptr[s + 1]];
        let (asm_ptr, asm) = (&self.assembly_ptr, &self.assembly);
        let assemble = |s: usize, vals: &mut [T], base: usize| {
            vals[ptr[s] - base..ptr[s + 1] - base]
                .iter_mut()
                .for_each(|v| *v = T::default());
            for &(k, t) in &asm[asm_ptr[s]..asm_ptr[s + 1]] {
                vals[t - base] += T::from_f64(a[k]);
            }
        };
        let np = self.pieces.len();
        let (piece_scratch, top_scratch) = self.fscratch.split_at_mut(np);
        self.results.iter_mut().for_each(|r| *r = Ok(()));
        run_split(
            &self.pieces,
            piece_scratch,
            &mut self.results,
            values,
            0,
            &|p: &Piece| ptr[p.sn.start]..ptr[p.sn.end],
            &|piece, scr, result, vals| {
                let base = ptr[piece.sn.start];
                for s in piece.sn.clone() {
                    assemble(s, vals, base);
                    if let Err(c) = factor_supernode(sym, s, updaters(s), vals, base, scr) {
                        *result = Err(c);
                        return;
                    }
                }
            },
        );
        for r in &self.results {
            (*r)?;
        }
        for &s in &self.top {
            assemble(s, values, 0);
            factor_top_supernode(
                sym,
                s,
                updaters(s),
                values,
                &mut top_scratch[0],
                &mut self.top_update,
            )?;
        }
        Ok(())
    }

    /// Number of independent pieces.
    pub fn pieces(&self) -> usize {
        self.pieces.len()
    }

    /// Solves `A x = b` in place, `A = P⁻¹ L Lᵀ P⁻ᵀ` with `perm` = (forward, inverse), in
    /// the precision of `values` (`f64`, or an `f32` copy of the factor's values).
    pub fn solve_in_place<T: SolveScalar>(
        &mut self,
        sym: &SymbolicSupernodalCholesky<usize>,
        values: &[T],
        perm: Option<(&[usize], &[usize])>,
        rhs: &mut [f64],
    ) {
        let n = rhs.len();
        let mut scr = std::mem::take(T::scratch(self));
        scr.x.resize(n, T::default());
        match perm {
            Some((fwd, _)) => {
                for (xi, &f) in scr.x.iter_mut().zip(fwd) {
                    *xi = T::from_f64(rhs[f]);
                }
            }
            None => {
                for (xi, &r) in scr.x.iter_mut().zip(rhs.iter()) {
                    *xi = T::from_f64(r);
                }
            }
        }
        self.forward(sym, values, &mut scr);
        self.backward(sym, values, &mut scr);
        match perm {
            Some((_, inv)) => {
                for (r, &i) in rhs.iter_mut().zip(inv) {
                    *r = scr.x[i].to_f64();
                }
            }
            None => {
                for (r, &x) in rhs.iter_mut().zip(&scr.x) {
                    *r = x.to_f64();
                }
            }
        }
        *T::scratch(self) = scr;
    }

    fn forward<T: SolveScalar>(
        &self,
        sym: &SymbolicSupernodalCholesky<usize>,
        values: &[T],
        scr: &mut SolveScratch<T>,
    ) {
        let top_index = &self.top_index;
        let x = &mut scr.x;
        // Pieces, in parallel; each writes its own columns and its own top buffer.
        run_pieces(&self.pieces, &mut scr.pieces, x, 0, &|piece, ps, xl| {
            ps.top.iter_mut().for_each(|v| *v = T::default());
            let c0 = piece.cols.start;
            for s in piece.sn.clone() {
                let pattern = forward_block(sym, values, s, &mut xl[cols(sym, s, c0)], &mut ps.tmp);
                for (&r, &t) in pattern.iter().zip(&ps.tmp) {
                    if piece.cols.contains(&r) {
                        xl[r - c0] -= t;
                    } else {
                        ps.top[top_index[r] as usize] += t;
                    }
                }
            }
        });
        for ps in &scr.pieces {
            for (&c, &v) in self.top_cols.iter().zip(&ps.top) {
                x[c] -= v;
            }
        }
        for &s in &self.top {
            let pattern = forward_block(sym, values, s, &mut x[cols(sym, s, 0)], &mut scr.top_tmp);
            for (&r, &t) in pattern.iter().zip(&scr.top_tmp) {
                x[r] -= t;
            }
        }
    }

    fn backward<T: SolveScalar>(
        &self,
        sym: &SymbolicSupernodalCholesky<usize>,
        values: &[T],
        scr: &mut SolveScratch<T>,
    ) {
        let x = &mut scr.x;
        for &s in self.top.iter().rev() {
            let pattern = sym.supernode(s).pattern();
            for (t, &r) in scr.top_tmp.iter_mut().zip(pattern) {
                *t = x[r];
            }
            backward_block(sym, values, s, &mut x[cols(sym, s, 0)], &scr.top_tmp);
        }
        for (v, &c) in scr.top_x.iter_mut().zip(&self.top_cols) {
            *v = x[c];
        }
        let top_index = &self.top_index;
        let top_x = &scr.top_x;
        run_pieces(&self.pieces, &mut scr.pieces, x, 0, &|piece, ps, xl| {
            let c0 = piece.cols.start;
            for s in piece.sn.clone().rev() {
                let pattern = sym.supernode(s).pattern();
                for (t, &r) in ps.tmp.iter_mut().zip(pattern) {
                    *t = if piece.cols.contains(&r) {
                        xl[r - c0]
                    } else {
                        top_x[top_index[r] as usize]
                    };
                }
                backward_block(sym, values, s, &mut xl[cols(sym, s, c0)], &ps.tmp);
            }
        });
    }
}

/// Subtracts from columns `c0..c1` of supernode `s` (`block`: those columns of its
/// `m`-row block, column-major) the updates of its `updaters`, whose values `head` holds
/// from offset `base` on; `local` maps the rows of `s`'s pattern to its local rows. Each
/// updater's rows are mapped once into `runs` of consecutive local rows, and every column
/// subtracts its update run by run (the same subtractions in the same order as entry by
/// entry).
#[allow(clippy::too_many_arguments)]
fn gather_updates<T: SolveScalar>(
    sym: &SymbolicSupernodalCholesky<usize>,
    s: usize,
    updaters: &[usize],
    head: &[T],
    base: usize,
    cols: std::ops::Range<usize>,
    block: &mut [T],
    local: &[usize],
    buf: &mut [T],
    runs: &mut Runs,
) {
    let ptr = sym.col_ptr_for_val();
    let s_begin = sym.supernode_begin()[s];
    let s_end = sym.supernode_end()[s];
    let m = s_end - s_begin + sym.supernode(s).pattern().len();
    for &d in updaters {
        let d_begin = sym.supernode_begin()[d];
        let d_ncols = sym.supernode_end()[d] - d_begin;
        let d_pattern = sym.supernode(d).pattern();
        let d_vals = &head[ptr[d] - base..ptr[d + 1] - base];
        let ld = MatRef::from_column_major_slice(d_vals, d_vals.len() / d_ncols, d_ncols);
        let start = d_pattern.partition_point(|&r| r < cols.start);
        let rows = &d_pattern[start..];
        let mid = rows.partition_point(|&r| r < cols.end);
        if mid == 0 {
            continue;
        }
        let (_, below) = ld.split_at_row(d_ncols + start);
        let (middle, _) = below.split_at_row(mid);
        let nr = rows.len();
        let upd = &mut buf[..nr * mid];
        matmul(
            MatMut::from_column_major_slice_mut(upd, nr, mid),
            Accum::Replace,
            below,
            middle.transpose(),
            T::ONE,
            Par::Seq,
        );
        runs.clear();
        for (ii, &ri) in rows.iter().enumerate() {
            let row = if ri < s_end { ri - s_begin } else { local[ri] };
            match runs.last_mut() {
                Some((i0, r0, len)) if *i0 + *len == ii && *r0 + *len == row => *len += 1,
                _ => runs.push((ii, row, 1)),
            }
        }
        for (jj, &cj) in rows[..mid].iter().enumerate() {
            let col = cj - cols.start;
            let target = &mut block[col * m..(col + 1) * m];
            let source = &upd[jj * nr..(jj + 1) * nr];
            // Rows from `jj` on: the first run that reaches `jj`, cut at `jj`, then the rest.
            let first = runs.partition_point(|&(i0, _, len)| i0 + len <= jj);
            for &(i0, r0, len) in &runs[first..] {
                let skip = jj.saturating_sub(i0);
                let t = &mut target[r0 + skip..r0 + len];
                let src = &source[i0 + skip..i0 + len];
                for (a, &b) in t.iter_mut().zip(src) {
                    *a -= b;
                }
            }
        }
    }
}

/// Left-looking step of supernode `s` on `vals`, which holds the factor's values from
/// offset `base` on (`s`'s block and those of all its updaters): gathers the updates, then
/// factors the diagonal block and solves the panel below it.
fn factor_supernode<T: SolveScalar>(
    sym: &SymbolicSupernodalCholesky<usize>,
    s: usize,
    updaters: &[usize],
    vals: &mut [T],
    base: usize,
    scr: &mut FactorScratch,
) -> Result<(), usize> {
    let ptr = sym.col_ptr_for_val();
    let s_begin = sym.supernode_begin()[s];
    let s_end = sym.supernode_end()[s];
    let s_ncols = s_end - s_begin;
    let s_pattern = sym.supernode(s).pattern();
    let s_nrows = s_ncols + s_pattern.len();
    for (k, &r) in s_pattern.iter().enumerate() {
        scr.local[r] = s_ncols + k;
    }
    let (head, tail) = vals.split_at_mut(ptr[s] - base);
    let ls = &mut tail[..ptr[s + 1] - ptr[s]];
    gather_updates(
        sym,
        s,
        updaters,
        head,
        base,
        s_begin..s_end,
        ls,
        &scr.local,
        T::update_buf(&mut scr.update),
        &mut scr.runs,
    );
    let mut l = MatMut::from_column_major_slice_mut(ls, s_nrows, s_ncols);
    let (mut l_top, l_bot) = l.as_mut().split_at_row_mut(s_ncols);
    let factored = cholesky_in_place(
        l_top.as_mut(),
        LltRegularization::default(),
        Par::Seq,
        MemStack::new(&mut scr.mem),
        Default::default(),
    );
    for &r in s_pattern {
        scr.local[r] = usize::MAX;
    }
    if let Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) = factored
    {
        return Err(s_begin + index);
    }
    solve_lower_triangular_in_place(l_top.as_ref(), l_bot.transpose_mut(), Par::Seq);
    Ok(())
}

/// [`factor_supernode`] for a (wide) supernode of the top, parallel inside: the updates are
/// gathered by column blocks of `NB` (each block takes its updates in the same order), and
/// the diagonal block and panel are factored by a blocked right-looking Cholesky whose
/// panel solves and trailing updates run by fixed row chunks and column blocks.
fn factor_top_supernode<T: SolveScalar>(
    sym: &SymbolicSupernodalCholesky<usize>,
    s: usize,
    updaters: &[usize],
    vals: &mut [T],
    scr: &mut FactorScratch,
    bufs: &mut [(UpdateBuf, Runs)],
) -> Result<(), usize> {
    use rayon::prelude::*;
    let ptr = sym.col_ptr_for_val();
    let s_begin = sym.supernode_begin()[s];
    let s_end = sym.supernode_end()[s];
    let w = s_end - s_begin;
    let s_pattern = sym.supernode(s).pattern();
    let m = w + s_pattern.len();
    for (k, &r) in s_pattern.iter().enumerate() {
        scr.local[r] = w + k;
    }
    let (head, tail) = vals.split_at_mut(ptr[s]);
    let head: &[T] = head;
    let ls = &mut tail[..ptr[s + 1] - ptr[s]];
    let local = &scr.local;
    ls.par_chunks_mut(NB * m)
        .zip(bufs.par_iter_mut())
        .enumerate()
        .for_each(|(b, (block, (buf, runs)))| {
            let c0 = s_begin + b * NB;
            let c1 = (c0 + NB).min(s_end);
            let buf = T::update_buf(buf);
            gather_updates(sym, s, updaters, head, 0, c0..c1, block, local, buf, runs);
        });
    for &r in s_pattern {
        scr.local[r] = usize::MAX;
    }
    // Blocked right-looking Cholesky of the m × w panel.
    for k in (0..w).step_by(NB) {
        let kb = NB.min(w - k);
        let (left, right) = ls.split_at_mut((k + kb) * m);
        let mut panel = MatMut::from_column_major_slice_mut(&mut left[k * m..], m, kb);
        let (_, rest) = panel.as_mut().split_at_row_mut(k);
        let (mut diag, below) = rest.split_at_row_mut(kb);
        if let Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) =
            cholesky_in_place(
                diag.as_mut(),
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut scr.mem),
                Default::default(),
            )
        {
            return Err(s_begin + k + index);
        }
        let diag = diag.as_ref();
        let mut chunks = Vec::new();
        let mut below = below;
        while below.nrows() > ROW_CHUNK {
            let (a, b) = below.split_at_row_mut(ROW_CHUNK);
            chunks.push(a);
            below = b;
        }
        chunks.push(below);
        chunks.into_par_iter().for_each(|c| {
            solve_lower_triangular_in_place(diag, c.transpose_mut(), Par::Seq);
        });
        let panel = MatRef::from_column_major_slice(&left[k * m..], m, kb);
        right
            .par_chunks_mut(NB * m)
            .enumerate()
            .for_each(|(b, block)| {
                let j0 = k + kb + b * NB;
                let nb = block.len() / m;
                let dst = MatMut::from_column_major_slice_mut(block, m, nb);
                let (_, dst) = dst.split_at_row_mut(j0);
                let (dst_top, dst_bot) = dst.split_at_row_mut(nb);
                let (_, src) = panel.split_at_row(j0);
                let (src_top, src_bot) = src.split_at_row(nb);
                triangular::matmul(
                    dst_top,
                    BlockStructure::TriangularLower,
                    Accum::Add,
                    src_top,
                    BlockStructure::Rectangular,
                    src_top.transpose(),
                    BlockStructure::Rectangular,
                    T::MINUS_ONE,
                    Par::Seq,
                );
                matmul(
                    dst_bot,
                    Accum::Add,
                    src_bot,
                    src_top.transpose(),
                    T::MINUS_ONE,
                    Par::Seq,
                );
            });
    }
    Ok(())
}

/// Runs `f` on every piece with its own scratch, its own result and its own range
/// `range(piece)` of `data` (which starts at index `offset`), splitting the list in halves
/// under `rayon::join`.
#[allow(clippy::too_many_arguments)]
fn run_split<S, R, T, K, F>(
    pieces: &[Piece],
    scratch: &mut [S],
    results: &mut [R],
    data: &mut [T],
    offset: usize,
    range: &K,
    f: &F,
) where
    S: Send,
    R: Send,
    T: Send,
    K: Fn(&Piece) -> std::ops::Range<usize> + Sync,
    F: Fn(&Piece, &mut S, &mut R, &mut [T]) + Sync,
{
    match pieces.len() {
        0 => {}
        1 => {
            let r = range(&pieces[0]);
            f(
                &pieces[0],
                &mut scratch[0],
                &mut results[0],
                &mut data[r.start - offset..r.end - offset],
            );
        }
        len => {
            let mid = len / 2;
            let split = range(&pieces[mid]).start - offset;
            let (da, db) = data.split_at_mut(split);
            let (sa, sb) = scratch.split_at_mut(mid);
            let (ra, rb) = results.split_at_mut(mid);
            let (pa, pb) = pieces.split_at(mid);
            rayon::join(
                || run_split(pa, sa, ra, da, offset, range, f),
                || run_split(pb, sb, rb, db, offset + split, range, f),
            );
        }
    }
}

/// Runs `f` on every piece with its columns of `x` (which starts at column `offset`),
/// splitting the list in halves under `rayon::join`.
fn run_pieces<T: Send, F>(
    pieces: &[Piece],
    scratch: &mut [PieceScratch<T>],
    x: &mut [T],
    offset: usize,
    f: &F,
) where
    F: Fn(&Piece, &mut PieceScratch<T>, &mut [T]) + Sync,
{
    match pieces.len() {
        0 => {}
        1 => {
            let p = &pieces[0];
            f(
                p,
                &mut scratch[0],
                &mut x[p.cols.start - offset..p.cols.end - offset],
            );
        }
        len => {
            let mid = len / 2;
            let split = pieces[mid].cols.start - offset;
            let (xa, xb) = x.split_at_mut(split);
            let (sa, sb) = scratch.split_at_mut(mid);
            let (pa, pb) = pieces.split_at(mid);
            rayon::join(
                || run_pieces(pa, sa, xa, offset, f),
                || run_pieces(pb, sb, xb, offset + split, f),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::geometry::ordering::{nested_dissection, DEFAULT_LEAF};
    use crate::linalg::{Cholesky, SymmetricMatrix};
    use crate::Vector;
    use faer::Par;

    /// An SPD matrix with a wide stencil on an `m × m` grid (pairs within distance 2.9),
    /// like the Newton matrix: a graph Laplacian plus a small diagonal shift.
    fn wide_grid(m: usize) -> (SymmetricMatrix, Vec<Vector<2>>) {
        let n = m * m;
        let reach = 2.9f64;
        let k = reach.floor() as i64;
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        let mut values = Vec::new();
        let mut diag = Vec::new();
        let mut pts = Vec::new();
        let mut degree = vec![0.0; n];
        for c in 0..n {
            let (i, j) = ((c % m) as i64, (c / m) as i64);
            for dj in -k..=k {
                for di in -k..=k {
                    let (a, b) = (i + di, j + dj);
                    let d2 = (di * di + dj * dj) as f64;
                    let inside = a >= 0 && b >= 0 && (a as usize) < m && (b as usize) < m;
                    if (di, dj) != (0, 0) && d2 <= reach * reach && inside {
                        degree[c] += 1.0 / d2;
                    }
                }
            }
        }
        for c in 0..n {
            let (i, j) = ((c % m) as i64, (c / m) as i64);
            diag.push(row_idx.len());
            row_idx.push(c);
            values.push(degree[c] + 0.01 + 0.001 * (c % 7) as f64);
            let mut below = Vec::new();
            for dj in 0..=k {
                for di in -k..=k {
                    let (a, b) = (i + di, j + dj);
                    let r = b * m as i64 + a;
                    let d2 = (di * di + dj * dj) as f64;
                    if r as usize > c
                        && d2 <= reach * reach
                        && a >= 0
                        && (a as usize) < m
                        && (b as usize) < m
                    {
                        below.push((r as usize, -1.0 / d2));
                    }
                }
            }
            below.sort_by_key(|e| e.0);
            for (r, v) in below {
                row_idx.push(r);
                values.push(v);
            }
            col_ptr.push(row_idx.len());
            pts.push(Vector::<2>::new(i as f64, j as f64));
        }
        (
            SymmetricMatrix {
                n,
                col_ptr,
                row_idx,
                values,
                diag,
            },
            pts,
        )
    }

    /// Factors `a` on 1, 2 and 3 threads and returns what `read` takes of the factor,
    /// checked to agree bit for bit.
    fn factor_on_threads<T: PartialEq>(
        chol: &mut Cholesky,
        a: &SymmetricMatrix,
        read: impl Fn(&Cholesky) -> Vec<T>,
    ) -> Vec<T> {
        let mut factors = Vec::new();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| chol.factor(a)).unwrap();
            factors.push(read(chol));
        }
        assert!(
            factors[0] == factors[1] && factors[1] == factors[2],
            "thread-count dependence"
        );
        factors.swap_remove(0)
    }

    #[test]
    fn tree_factor_matches_faer_and_does_not_depend_on_the_thread_count() {
        let (a, pts) = wide_grid(60);
        let order = nested_dissection(a.n, &a.col_ptr, &a.row_idx, &pts, DEFAULT_LEAF);
        let mut chol = Cholesky::analyse(&a, Par::Seq, Some(&order)).unwrap();
        assert!(chol.solve_pieces() >= 4, "{} pieces", chol.solve_pieces());
        chol.factor_sequential(&a).unwrap();
        let reference = chol.factor_values().unwrap().to_vec();
        let factor = factor_on_threads(&mut chol, &a, |c| c.factor_values().unwrap().to_vec());
        let factors = [factor];
        let scale = reference.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let diff = factors[0]
            .iter()
            .zip(&reference)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            diff <= 1e-13 * scale,
            "factor off by {diff} (scale {scale})"
        );
        // An indefinite matrix is refused, with the failing column named.
        let mut bad = a.clone();
        let k = bad.diag[a.n / 2];
        bad.values[k] = -1.0;
        let err = chol.factor(&bad).unwrap_err();
        assert!(err.contains("not positive definite"), "{err}");
    }

    /// The analysed and factored wide grid, a right-hand side, and faer's sequential
    /// double-precision solution of it.
    fn factored_grid(single: bool) -> (SymmetricMatrix, Cholesky, Vec<f64>, Vec<f64>) {
        let (a, pts) = wide_grid(60);
        let order = nested_dissection(a.n, &a.col_ptr, &a.row_idx, &pts, DEFAULT_LEAF);
        let mut chol = Cholesky::analyse(&a, Par::Seq, Some(&order)).unwrap();
        chol.set_single_precision_solves(single);
        chol.factor(&a).unwrap();
        assert!(chol.solve_pieces() >= 4, "{} pieces", chol.solve_pieces());
        let b: Vec<f64> = (0..a.n)
            .map(|i| ((i * 37 % 101) as f64 / 50.0) - 1.0)
            .collect();
        let mut reference = b.clone();
        chol.solve_in_place_sequential(&mut reference);
        (a, chol, b, reference)
    }

    /// Tree solves of `b` on 1, 2 and 3 threads, checked to agree bit for bit.
    fn solve_on_threads(chol: &mut Cholesky, b: &[f64]) -> Vec<f64> {
        let mut results = Vec::new();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut x = b.to_vec();
            pool.install(|| chol.solve_in_place(&mut x));
            results.push(x);
        }
        assert!(
            results[0] == results[1] && results[1] == results[2],
            "thread-count dependence"
        );
        results.swap_remove(0)
    }

    /// Largest absolute difference, and the largest entry of `reference`.
    fn max_diff(x: &[f64], reference: &[f64]) -> (f64, f64) {
        let scale = reference.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let diff = x
            .iter()
            .zip(reference)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        (diff, scale)
    }

    /// A difference `diff` from double precision (on entries of size `scale`) that is
    /// single precision's rounding (2^-24 ≈ 6e-8) grown by this well-conditioned system,
    /// and not exact, or nothing was computed in single precision.
    fn assert_single_precision(what: &str, diff: f64, scale: f64) {
        println!(
            "single-precision {what} off by {:.2e} of its scale",
            diff / scale
        );
        assert!(diff <= 1e-5 * scale, "{what} off by {diff} (scale {scale})");
        assert!(diff > 1e-12 * scale, "{what}: no rounding at all ({diff})");
    }

    #[test]
    fn tree_solves_match_faer_and_do_not_depend_on_the_thread_count() {
        let (a, mut chol, b, reference) = factored_grid(false);
        let x = solve_on_threads(&mut chol, &b);
        let (diff, scale) = max_diff(&x, &reference);
        assert!(
            diff <= 1e-12 * scale,
            "tree solve off by {diff} (scale {scale})"
        );
        // And it solves the system: A x = b.
        let mut ax = vec![0.0; a.n];
        for c in 0..a.n {
            for p in a.col_ptr[c]..a.col_ptr[c + 1] {
                let r = a.row_idx[p];
                ax[r] += a.values[p] * x[c];
                if r != c {
                    ax[c] += a.values[p] * x[r];
                }
            }
        }
        let res = ax
            .iter()
            .zip(&b)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max);
        assert!(res < 1e-10, "residual {res}");
    }

    #[test]
    fn single_precision_solves_are_close_and_do_not_depend_on_the_thread_count() {
        let (_, mut chol, b, reference) = factored_grid(true);
        assert!(chol.solves_in_single_precision());
        let x = solve_on_threads(&mut chol, &b);
        let (diff, scale) = max_diff(&x, &reference);
        assert_single_precision("solve", diff, scale);
        // Switching back solves in double precision again.
        chol.set_single_precision_solves(false);
        assert!(!chol.solves_in_single_precision());
        let mut x = b.clone();
        chol.solve_in_place(&mut x);
        let (diff, _) = max_diff(&x, &reference);
        assert!(
            diff <= 1e-12 * scale,
            "double-precision solve off by {diff}"
        );
    }

    #[test]
    fn single_precision_factor_is_close_and_does_not_depend_on_the_thread_count() {
        let (a, pts) = wide_grid(60);
        let order = nested_dissection(a.n, &a.col_ptr, &a.row_idx, &pts, DEFAULT_LEAF);
        let mut chol = Cholesky::analyse(&a, Par::Seq, Some(&order)).unwrap();
        chol.factor_sequential(&a).unwrap();
        let reference = chol.factor_values().unwrap().to_vec();
        let b: Vec<f64> = (0..a.n)
            .map(|i| ((i * 53 % 97) as f64 / 48.0) - 1.0)
            .collect();
        let mut x_ref = b.clone();
        chol.solve_in_place_sequential(&mut x_ref);
        chol.set_single_precision_factor(true);
        let factor = factor_on_threads(&mut chol, &a, |c| {
            assert!(c.factor_values().is_none(), "no double factor was made");
            c.factor_values_single().unwrap().to_vec()
        });
        let factors = [factor];
        assert_eq!(chol.single_factor_fallbacks(), 0);
        assert!(chol.solves_in_single_precision());
        // Compared on the factor's entries: the strictly upper triangles of the supernodes'
        // diagonal blocks are workspace that the solves never read.
        let upper = chol.diagonal_block_upper_mask();
        let entries = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(&upper)
                .map(|(&x, &u)| if u { 0.0 } else { x })
                .collect()
        };
        let reference = entries(&reference);
        let widened: Vec<f64> = factors[0].iter().map(|&v| v as f64).collect();
        let widened = entries(&widened);
        let (diff, scale) = max_diff(&widened, &reference);
        assert_single_precision("factor", diff, scale);
        let x = solve_on_threads(&mut chol, &b);
        let (diff, scale) = max_diff(&x, &x_ref);
        assert_single_precision("solve on a single-precision factor", diff, scale);
    }

    #[test]
    fn a_failed_single_precision_factor_is_redone_and_solved_in_double_precision() {
        // The wide grid with two neighbouring unknowns p, q cut off from the others and
        // coupled by the block [[1, 1 − 1e-9], [1 − 1e-9, 1]]: positive definite (its small
        // eigenvalue is 1e-9), but rounded to single precision it is [[1, 1], [1, 1]], and
        // the second of the two pivots is exactly zero in any elimination order.
        let (mut a, pts) = wide_grid(60);
        let (p, q) = (a.n / 2, a.n / 2 + 1);
        for c in 0..a.n {
            for k in a.col_ptr[c]..a.col_ptr[c + 1] {
                let r = a.row_idx[k];
                if r != c && (r == p || r == q || c == p || c == q) {
                    a.values[k] = if (r, c) == (q, p) { 1.0 - 1e-9 } else { 0.0 };
                }
            }
        }
        // The other rows lose their couplings to p and q: keep them diagonally dominant.
        for c in 0..a.n {
            if c != p && c != q {
                a.values[a.diag[c]] += 2.0;
            }
        }
        a.values[a.diag[p]] = 1.0;
        a.values[a.diag[q]] = 1.0;
        let order = nested_dissection(a.n, &a.col_ptr, &a.row_idx, &pts, DEFAULT_LEAF);
        let mut chol = Cholesky::analyse(&a, Par::Seq, Some(&order)).unwrap();
        chol.factor_sequential(&a).unwrap();
        let reference = chol.factor_values().unwrap().to_vec();
        chol.set_single_precision_factor(true);
        chol.factor(&a).unwrap();
        assert_eq!(chol.single_factor_fallbacks(), 1);
        let (diff, scale) = max_diff(chol.factor_values().unwrap(), &reference);
        assert!(
            diff <= 1e-13 * scale,
            "factor off by {diff} (scale {scale})"
        );
        assert!(!chol.solves_in_single_precision());
        // The solve sees the small eigenvalue: b = e_p gives x_p − x_q = 1e9·(1 − ...) / 2.
        let mut x = vec![0.0; a.n];
        x[p] = 1.0;
        chol.solve_in_place(&mut x);
        let exact = 1.0 / (1.0 - (1.0 - 1e-9f64).powi(2));
        assert!(
            (x[p] - exact).abs() <= 1e-6 * exact,
            "x_p = {} against {exact}",
            x[p]
        );
    }
}
