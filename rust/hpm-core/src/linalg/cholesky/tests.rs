//! The scatter map against two references: the bucketing it replaced (kept here as it was)
//! and a search of every entry's row in its supernode's pattern.

use super::*;
use crate::geometry::ordering::nested_dissection;
use crate::math::Vector;
use faer::sparse::linalg::SupernodalThreshold;

/// The scatter map as it was before the packed counting sort: bucket the entries by
/// supernode through an index array, then mark each supernode's pattern.
fn scatter_map_by_buckets(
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
    let mut place = Vec::with_capacity(nnz);
    let (mut pos, mut owner) = (vec![0usize; n], vec![usize::MAX; n]);
    for s in 0..ns {
        let ncols = end[s] - begin[s];
        let pattern = sn.supernode(s).pattern();
        let nrows = ncols + pattern.len();
        for (l, &row) in pattern.iter().enumerate() {
            pos[row] = ncols + l;
            owner[row] = s;
        }
        for &e in &bucket[start[s]..start[s + 1]] {
            let (row, col) = entries[e];
            let local = if row < end[s] {
                row - begin[s]
            } else if owner[row] == s {
                pos[row]
            } else {
                return Err("entry outside the symbolic factor's pattern".to_string());
            };
            place.push((e, ptr[s] + (col - begin[s]) * nrows + local));
        }
    }
    Ok((start, place))
}

/// The scatter map entry by entry: a binary search of the row in its supernode's pattern,
/// the pairs then grouped by supernode by a stable sort.
fn scatter_map_by_search(
    a: &SymmetricMatrix,
    sn: &SymbolicSupernodalCholesky<usize>,
    inv: Option<&[usize]>,
) -> (Vec<usize>, Assembly) {
    let (begin, end, ptr) = (
        sn.supernode_begin(),
        sn.supernode_end(),
        sn.col_ptr_for_val(),
    );
    let ns = sn.n_supernodes();
    let new = |i: usize| inv.map_or(i, |p| p[i]);
    let mut tagged = Vec::new();
    for c in 0..a.n {
        for e in a.col_ptr[c]..a.col_ptr[c + 1] {
            let (i, j) = (new(a.row_idx[e]), new(c));
            let (row, col) = (i.max(j), i.min(j));
            let s = (0..ns).find(|&s| begin[s] <= col && col < end[s]).unwrap();
            let ncols = end[s] - begin[s];
            let pattern = sn.supernode(s).pattern();
            let local = if row < end[s] {
                row - begin[s]
            } else {
                ncols + pattern.binary_search(&row).unwrap()
            };
            let place = ptr[s] + (col - begin[s]) * (ncols + pattern.len()) + local;
            tagged.push((s, e, place));
        }
    }
    tagged.sort_by_key(|&(s, _, _)| s);
    let mut start = vec![0; ns + 1];
    for &(s, _, _) in &tagged {
        start[s + 1] += 1;
    }
    for s in 0..ns {
        start[s + 1] += start[s];
    }
    (start, tagged.into_iter().map(|(_, e, p)| (e, p)).collect())
}

/// All pairs within `reach` on an `m × m` grid, periodic in x when `periodic` (lower
/// triangle with diagonal), and the grid's points.
fn stencil(m: usize, reach: f64, periodic: bool) -> (SymmetricMatrix, Vec<Vector<2>>) {
    let n = m * m;
    let pts: Vec<Vector<2>> = (0..n)
        .map(|c| Vector::<2>::new((c % m) as f64, (c / m) as f64))
        .collect();
    let mut a = SymmetricMatrix {
        n,
        ..Default::default()
    };
    a.col_ptr.push(0);
    for c in 0..n {
        a.diag.push(a.row_idx.len());
        for r in c..n {
            let mut dx = (pts[r][0] - pts[c][0]).abs();
            if periodic {
                dx = dx.min(m as f64 - dx);
            }
            let dy = pts[r][1] - pts[c][1];
            if dx * dx + dy * dy <= reach * reach {
                a.row_idx.push(r);
                a.values.push(if r == c { 100.0 } else { -1.0 });
            }
        }
        a.col_ptr.push(a.row_idx.len());
    }
    (a, pts)
}

/// A permutation of `0..n` from a fixed linear congruential sequence.
fn shuffled(n: usize, seed: u64) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    let mut x = seed;
    for i in (1..n).rev() {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        p.swap(i, (x >> 33) as usize % (i + 1));
    }
    p
}

#[test]
fn scatter_map_matches_the_references() {
    let mut checked = 0;
    for (m, reach, periodic) in [
        (2, 1.5, false),
        (7, 1.0, false),
        (30, 2.5, true),
        (41, 3.2, false),
    ] {
        let (a, pts) = stencil(m, reach, periodic);
        let n = a.n;
        let natural: Vec<usize> = (0..n).collect();
        let nd = nested_dissection(n, &a.col_ptr, &a.row_idx, &pts, 16);
        let orders: [Option<Vec<usize>>; 4] =
            [None, Some(natural), Some(nd), Some(shuffled(n, m as u64))];
        for order in &orders {
            let sym = SymbolicSparseColMatRef::new_checked(n, n, &a.col_ptr, None, &a.row_idx);
            let inverse: Vec<usize> = order.as_ref().map_or(Vec::new(), |fwd| {
                let mut inv = vec![0; n];
                fwd.iter().enumerate().for_each(|(k, &v)| inv[v] = k);
                inv
            });
            let ordering = match order {
                Some(fwd) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, &inverse, n)),
                None => SymmetricOrdering::Amd,
            };
            let params = CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            };
            let symbolic = factorize_symbolic_cholesky(sym, Side::Lower, ordering, params).unwrap();
            let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() else {
                panic!("not supernodal");
            };
            let inv = symbolic.perm().map(|p| p.arrays().1);
            let fast = scatter_map(&a, sn, inv).unwrap();
            assert_eq!(fast, scatter_map_by_buckets(&a, sn, inv).unwrap());
            assert_eq!(fast, scatter_map_by_search(&a, sn, inv));
            // Every place of the factor is hit at most once.
            let mut places: Vec<usize> = fast.1.iter().map(|&(_, p)| p).collect();
            places.sort_unstable();
            assert!(places.windows(2).all(|w| w[0] < w[1]));
            checked += 1;
        }
    }
    assert_eq!(checked, 16);
}

#[test]
fn scatter_map_rejects_an_entry_outside_the_pattern() {
    // Analyse a tridiagonal pattern, then map a matrix with one more entry.
    let (a, _) = stencil(6, 1.0, false);
    let sym = SymbolicSparseColMatRef::new_checked(a.n, a.n, &a.col_ptr, None, &a.row_idx);
    let natural: Vec<usize> = (0..a.n).collect();
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
        ..Default::default()
    };
    let ordering = SymmetricOrdering::Custom(PermRef::new_checked(&natural, &natural, a.n));
    let symbolic = factorize_symbolic_cholesky(sym, Side::Lower, ordering, params).unwrap();
    let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() else {
        panic!("not supernodal");
    };
    let mut b = a.clone();
    // Column 0 gains row n − 1, outside the band and so outside L's pattern.
    b.row_idx.insert(b.col_ptr[1], a.n - 1);
    b.values.insert(b.col_ptr[1], -1.0);
    b.col_ptr[1..].iter_mut().for_each(|p| *p += 1);
    assert!(scatter_map(&b, sn, None).is_err());
    assert!(scatter_map_by_buckets(&b, sn, None).is_err());
}
