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

mod factor;
mod pieces;
mod solve;
#[cfg(test)]
mod tests;

use factor::{factor_supernode, factor_top_supernode, run_pieces, run_split};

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

/// Columns of supernode `s`, relative to `offset`.
fn cols(
    sym: &SymbolicSupernodalCholesky<usize>,
    s: usize,
    offset: usize,
) -> std::ops::Range<usize> {
    sym.supernode_begin()[s] - offset..sym.supernode_end()[s] - offset
}

impl TreeSolve {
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
}
