//! Tree-parallel triangular solves with a supernodal Cholesky factor of faer.
//!
//! faer's supernodal solve visits the supernodes one after the other. With a
//! nested-dissection ordering the elimination tree splits into independent subtrees below
//! the top separators, so the forward and backward solves of those subtrees can run at
//! the same time. [`TreeSolve`] cuts the supernodal tree into pieces by a fixed rule
//! (pieces of at most 1/8 of the factor's entries, the separators above them forming the
//! sequential top), runs the pieces under rayon and the top after (forward) or before
//! (backward) them. Contributions of a piece to the top rows are accumulated in its own
//! buffer and added in piece order, so the result does not depend on the thread count.

use faer::linalg::matmul::matmul;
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

/// Per-piece scratch: the contributions to the top rows, and the pattern products.
#[derive(Clone, Debug, Default)]
struct PieceScratch {
    top: Vec<f64>,
    tmp: Vec<f64>,
}

/// The schedule and scratch of tree-parallel solves for one symbolic factor.
#[derive(Debug, Default)]
pub struct TreeSolve {
    pieces: Vec<Piece>,
    /// Supernodes of the top, ascending.
    top: Vec<usize>,
    /// Column → index among the top rows (`u32::MAX` for piece columns).
    top_index: Vec<u32>,
    /// The top rows, ascending.
    top_cols: Vec<usize>,
    scratch: Vec<PieceScratch>,
    top_tmp: Vec<f64>,
    top_x: Vec<f64>,
    /// The permuted right-hand side.
    x: Vec<f64>,
}

/// The largest share of the factor's entries one piece may hold.
const PIECE_SHARE: f64 = 1.0 / 8.0;

fn block<'a>(
    sym: &SymbolicSupernodalCholesky<usize>,
    values: &'a [f64],
    s: usize,
) -> MatRef<'a, f64> {
    let begin = sym.supernode_begin()[s];
    let end = sym.supernode_end()[s];
    let ncols = end - begin;
    let ptr = sym.col_ptr_for_val();
    let vals = &values[ptr[s]..ptr[s + 1]];
    MatRef::from_column_major_slice(vals, vals.len() / ncols, ncols)
}

/// Forward step of supernode `s`: `x_s ← L_ss⁻¹ x_s`, then `tmp ← L_below x_s` (to be
/// subtracted from the rows of the returned pattern).
fn forward_block<'a>(
    sym: &'a SymbolicSupernodalCholesky<usize>,
    values: &[f64],
    s: usize,
    xs: &mut [f64],
    tmp: &mut [f64],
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
        1.0,
        Par::Seq,
    );
    pattern
}

/// Backward step of supernode `s`, with `tmp` holding `x` at its pattern rows:
/// `x_s ← L_ssᵀ⁻¹ (x_s − L_belowᵀ tmp)`.
fn backward_block(
    sym: &SymbolicSupernodalCholesky<usize>,
    values: &[f64],
    s: usize,
    xs: &mut [f64],
    tmp: &[f64],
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
        -1.0,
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
        Some(Self {
            pieces,
            top,
            top_index,
            top_x: vec![0.0; top_cols.len()],
            top_cols,
            scratch,
            top_tmp: vec![0.0; max_pattern],
            x: vec![0.0; n],
        })
    }

    /// Number of independent pieces.
    pub fn pieces(&self) -> usize {
        self.pieces.len()
    }

    /// Solves `A x = b` in place, `A = P⁻¹ L Lᵀ P⁻ᵀ` with `perm` = (forward, inverse).
    pub fn solve_in_place(
        &mut self,
        sym: &SymbolicSupernodalCholesky<usize>,
        values: &[f64],
        perm: Option<(&[usize], &[usize])>,
        rhs: &mut [f64],
    ) {
        let n = rhs.len();
        let mut x = std::mem::take(&mut self.x);
        x.resize(n, 0.0);
        match perm {
            Some((fwd, _)) => {
                for (xi, &f) in x.iter_mut().zip(fwd) {
                    *xi = rhs[f];
                }
            }
            None => x.copy_from_slice(rhs),
        }
        self.forward(sym, values, &mut x);
        self.backward(sym, values, &mut x);
        match perm {
            Some((_, inv)) => {
                for (r, &i) in rhs.iter_mut().zip(inv) {
                    *r = x[i];
                }
            }
            None => rhs.copy_from_slice(&x),
        }
        self.x = x;
    }

    fn forward(&mut self, sym: &SymbolicSupernodalCholesky<usize>, values: &[f64], x: &mut [f64]) {
        let top_index = &self.top_index;
        // Pieces, in parallel; each writes its own columns and its own top buffer.
        run_pieces(&self.pieces, &mut self.scratch, x, 0, &|piece, scr, xl| {
            scr.top.iter_mut().for_each(|v| *v = 0.0);
            let c0 = piece.cols.start;
            for s in piece.sn.clone() {
                let pattern =
                    forward_block(sym, values, s, &mut xl[cols(sym, s, c0)], &mut scr.tmp);
                for (&r, &t) in pattern.iter().zip(&scr.tmp) {
                    if piece.cols.contains(&r) {
                        xl[r - c0] -= t;
                    } else {
                        scr.top[top_index[r] as usize] += t;
                    }
                }
            }
        });
        for scr in &self.scratch {
            for (&c, &v) in self.top_cols.iter().zip(&scr.top) {
                x[c] -= v;
            }
        }
        for &s in &self.top {
            let pattern = forward_block(sym, values, s, &mut x[cols(sym, s, 0)], &mut self.top_tmp);
            for (&r, &t) in pattern.iter().zip(&self.top_tmp) {
                x[r] -= t;
            }
        }
    }

    fn backward(&mut self, sym: &SymbolicSupernodalCholesky<usize>, values: &[f64], x: &mut [f64]) {
        for &s in self.top.iter().rev() {
            let pattern = sym.supernode(s).pattern();
            for (t, &r) in self.top_tmp.iter_mut().zip(pattern) {
                *t = x[r];
            }
            backward_block(sym, values, s, &mut x[cols(sym, s, 0)], &self.top_tmp);
        }
        for (v, &c) in self.top_x.iter_mut().zip(&self.top_cols) {
            *v = x[c];
        }
        let top_index = &self.top_index;
        let top_x = &self.top_x;
        run_pieces(&self.pieces, &mut self.scratch, x, 0, &|piece, scr, xl| {
            let c0 = piece.cols.start;
            for s in piece.sn.clone().rev() {
                let pattern = sym.supernode(s).pattern();
                for (t, &r) in scr.tmp.iter_mut().zip(pattern) {
                    *t = if piece.cols.contains(&r) {
                        xl[r - c0]
                    } else {
                        top_x[top_index[r] as usize]
                    };
                }
                backward_block(sym, values, s, &mut xl[cols(sym, s, c0)], &scr.tmp);
            }
        });
    }
}

/// Runs `f` on every piece with its columns of `x` (which starts at column `offset`),
/// splitting the list in halves under `rayon::join`.
fn run_pieces<F>(
    pieces: &[Piece],
    scratch: &mut [PieceScratch],
    x: &mut [f64],
    offset: usize,
    f: &F,
) where
    F: Fn(&Piece, &mut PieceScratch, &mut [f64]) + Sync,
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
    use crate::ordering::{nested_dissection, DEFAULT_LEAF};
    use crate::solver::{Cholesky, SymmetricMatrix};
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

    #[test]
    fn tree_solves_match_faer_and_do_not_depend_on_the_thread_count() {
        let (a, pts) = wide_grid(60);
        let order = nested_dissection(a.n, &a.col_ptr, &a.row_idx, &pts, DEFAULT_LEAF);
        let mut chol = Cholesky::analyse(&a, Par::Seq, Some(&order)).unwrap();
        chol.factor(&a).unwrap();
        assert!(chol.solve_pieces() >= 4, "{} pieces", chol.solve_pieces());
        let b: Vec<f64> = (0..a.n)
            .map(|i| ((i * 37 % 101) as f64 / 50.0) - 1.0)
            .collect();
        let mut reference = b.clone();
        chol.solve_in_place_sequential(&mut reference);
        let mut results = Vec::new();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut x = b.clone();
            pool.install(|| chol.solve_in_place(&mut x));
            results.push(x);
        }
        assert!(
            results[0] == results[1] && results[1] == results[2],
            "thread-count dependence"
        );
        let scale = reference.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let diff = results[0]
            .iter()
            .zip(&reference)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            diff <= 1e-12 * scale,
            "tree solve off by {diff} (scale {scale})"
        );
        // And it solves the system: A x = b.
        let x = &results[0];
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
}
