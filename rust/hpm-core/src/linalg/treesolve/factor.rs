//! The supernodes' numeric factorisation and the parallel schedule of the pieces.

use super::*;

/// Subtracts from columns `c0..c1` of supernode `s` (`block`: those columns of its
/// `m`-row block, column-major) the updates of its `updaters`, whose values `head` holds
/// from offset `base` on; `local` maps the rows of `s`'s pattern to its local rows. Each
/// updater's rows are mapped once into `runs` of consecutive local rows, and every column
/// subtracts its update run by run (the same subtractions in the same order as entry by
/// entry).
#[allow(clippy::too_many_arguments)]
pub(super) fn gather_updates<T: SolveScalar>(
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
pub(super) fn factor_supernode<T: SolveScalar>(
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
pub(super) fn factor_top_supernode<T: SolveScalar>(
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
pub(super) fn run_split<S, R, T, K, F>(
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
pub(super) fn run_pieces<T: Send, F>(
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
