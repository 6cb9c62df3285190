//! The tree-parallel factor and solves against faer's, on any thread count.

use crate::geometry::ordering::{nested_dissection, DEFAULT_LEAF};
use crate::linalg::{Cholesky, SymmetricMatrix};
use crate::math::Vector;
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
