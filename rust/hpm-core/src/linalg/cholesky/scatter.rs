//! Where the entries of `A` land in the values of a supernodal Cholesky factor: the
//! scatter map the tree-parallel factorisation assembles each supernode's block from.

use crate::linalg::matrix::SymmetricMatrix;
use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;
use rayon::prelude::*;

/// A pair `(entry of A, position in L)`.
type Pair = (usize, usize);

/// Pairs `(entry of A, position in L)`, grouped by supernode.
pub(super) type Assembly = Vec<Pair>;

/// Where each stored entry `(r, c)` (`r ≥ c`) of `a`'s lower triangle lands in the values of
/// the supernodal factor, after the symmetric permutation with inverse `inv`: pairs
/// `(entry, place)` grouped by supernode (supernode `s` owns `ptr[s]..ptr[s + 1]`), entries
/// ascending within each.
///
/// A counting sort buckets the entries by the supernode of their (permuted) column, straight
/// into the returned pairs, each holding its permuted row and column packed in one word
/// (runs of columns in parallel, each run writing its own stretch of every bucket, so the
/// entries stay ascending); then each supernode (runs of supernodes in parallel) marks the
/// rows of its pattern once and turns every packed word into its place, a lookup, not a
/// search. The only large array is the result.
pub(super) fn scatter_map(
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
    // A permuted (row, col) packed as `row << bits | col`.
    let bits = usize::BITS - n.saturating_sub(1).leading_zeros();
    if 2 * bits > usize::BITS {
        return Err("matrix too large for the scatter map".into());
    }
    let low = (1usize << bits) - 1;
    let mut sn_of_col = vec![0u32; n];
    for s in 0..ns {
        sn_of_col[begin[s]..end[s]].fill(s as u32);
    }
    let identity: Vec<usize>;
    let inv = match inv {
        Some(p) => p,
        None => {
            identity = (0..n).collect();
            &identity
        }
    };
    let jobs = 4 * rayon::current_num_threads();
    // Runs of columns of about equal entry counts: each counts its entries per supernode.
    let cols = even_runs(&a.col_ptr, jobs);
    let counts: Vec<Vec<usize>> = cols
        .par_windows(2)
        .map(|w| {
            let mut count = vec![0usize; ns];
            for_each_entry(a, inv, w[0]..w[1], |_, col| {
                count[sn_of_col[col] as usize] += 1
            });
            count
        })
        .collect();
    let mut start = vec![0usize; ns + 1];
    for s in 0..ns {
        start[s + 1] = start[s] + counts.iter().map(|c| c[s]).sum::<usize>();
    }
    // Each run's stretch of each bucket, in run order.
    let mut place = vec![(0usize, 0usize); nnz];
    let mut stretches: Vec<Vec<&mut [Pair]>> =
        counts.iter().map(|_| Vec::with_capacity(ns)).collect();
    let mut rest: &mut [Pair] = &mut place;
    for s in 0..ns {
        for (count, stretch) in counts.iter().zip(&mut stretches) {
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(count[s]);
            stretch.push(head);
            rest = tail;
        }
    }
    drop(counts);
    cols.par_windows(2)
        .zip(&mut stretches)
        .for_each(|(w, stretch)| {
            let mut e = a.col_ptr[w[0]];
            for_each_entry(a, inv, w[0]..w[1], |row, col| {
                let slot = &mut stretch[sn_of_col[col] as usize];
                if let Some((first, tail)) = std::mem::take(slot).split_first_mut() {
                    *first = (e, row << bits | col);
                    *slot = tail;
                }
                e += 1;
            });
        });
    drop(stretches);
    // Runs of supernodes of about equal entry counts, one row-indexed array each.
    let sns = even_runs(&start, jobs);
    let mut runs: Vec<(usize, usize, &mut [Pair])> = Vec::with_capacity(sns.len());
    let mut rest: &mut [Pair] = &mut place;
    for w in sns.windows(2) {
        let (head, tail) = rest.split_at_mut(start[w[1]] - start[w[0]]);
        runs.push((w[0], w[1], head));
        rest = tail;
    }
    runs.par_iter_mut().try_for_each(|(s0, s1, out)| {
        // `pos[row]`: the row's place in the pattern of the supernode last marked.
        let mut pos = vec![0u32; n];
        let mut out: &mut [Pair] = out;
        for s in *s0..*s1 {
            let ncols = end[s] - begin[s];
            let pattern = sn.supernode(s).pattern();
            let nrows = ncols + pattern.len();
            for (l, &row) in pattern.iter().enumerate() {
                pos[row] = l as u32;
            }
            let (mine, tail) = std::mem::take(&mut out).split_at_mut(start[s + 1] - start[s]);
            out = tail;
            for slot in mine {
                let (row, col) = (slot.1 >> bits, slot.1 & low);
                let local = if row < end[s] {
                    row - begin[s]
                } else {
                    let l = pos[row] as usize;
                    if pattern.get(l) != Some(&row) {
                        return Err("entry outside the symbolic factor's pattern".to_string());
                    }
                    ncols + l
                };
                slot.1 = ptr[s] + (col - begin[s]) * nrows + local;
            }
        }
        Ok(())
    })?;
    Ok((start, place))
}

/// Splits `0..ptr.len() - 1` into at most `jobs` runs `b[k]..b[k + 1]` of about equal
/// `ptr[b[k + 1]] - ptr[b[k]]` (`ptr` ascending from 0): the bounds `b`, from 0 to the end.
fn even_runs(ptr: &[usize], jobs: usize) -> Vec<usize> {
    let m = ptr.len().saturating_sub(1);
    let total = ptr.last().copied().unwrap_or(0);
    let jobs = jobs.max(1);
    let mut b: Vec<usize> = (0..jobs)
        .map(|k| ptr.partition_point(|&p| p < total * k / jobs).min(m))
        .collect();
    b.push(m);
    b.dedup();
    if b.len() == 1 {
        b.push(m);
    }
    b
}

/// Calls `f(row, col)` for every stored entry of `a`'s columns `cols`, ascending, with
/// `(row, col)` its place in the lower triangle after the symmetric permutation with
/// inverse `inv`.
#[inline]
fn for_each_entry(
    a: &SymmetricMatrix,
    inv: &[usize],
    cols: std::ops::Range<usize>,
    mut f: impl FnMut(usize, usize),
) {
    for c in cols {
        let j = inv[c];
        for &r in &a.row_idx[a.col_ptr[c]..a.col_ptr[c + 1]] {
            let i = inv[r];
            if i >= j {
                f(i, j);
            } else {
                f(j, i);
            }
        }
    }
}
