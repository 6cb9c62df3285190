//! Tests of the solvers against each other and of their failure reports.

use super::*;
use faer::Par;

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

fn laplacian_like(col_ptr: &[usize], row_idx: &[usize]) -> SymmetricMatrix {
    let n = col_ptr.len() - 1;
    // Diagonally dominant: the diagonal is one more than the row's off-diagonal count.
    let mut degree = vec![1.0; n];
    for c in 0..n {
        for &r in &row_idx[col_ptr[c] + 1..col_ptr[c + 1]] {
            degree[r] += 1.0;
            degree[c] += 1.0;
        }
    }
    let mut values = vec![-1.0; row_idx.len()];
    for c in 0..n {
        values[col_ptr[c]] = degree[c];
    }
    SymmetricMatrix {
        n,
        col_ptr: col_ptr.to_vec(),
        row_idx: row_idx.to_vec(),
        values,
        diag: col_ptr[..n].to_vec(),
    }
}

#[test]
fn nested_dissection_beats_amd_and_the_band_on_a_wide_stencil() {
    let m = 120;
    let n = m * m;
    let (col_ptr, row_idx, pts) = crate::geometry::ordering::tests::wide_grid(m, 5.0);
    let a = laplacian_like(&col_ptr, &row_idx);
    let natural: Vec<usize> = (0..n).collect();
    let nd = crate::geometry::ordering::nested_dissection(
        n,
        &col_ptr,
        &row_idx,
        &pts,
        crate::geometry::ordering::DEFAULT_LEAF,
    );
    let banded = Cholesky::analyse(&a, Par::Seq, Some(&natural)).unwrap();
    let amd = Cholesky::analyse(&a, Par::Seq, None).unwrap();
    let mut dissected = Cholesky::analyse(&a, Par::Seq, Some(&nd)).unwrap();
    eprintln!(
        "factor nnz: nd {} amd {} banded {}",
        dissected.factor_nnz(),
        amd.factor_nnz(),
        banded.factor_nnz()
    );
    assert!(dissected.factor_nnz() < amd.factor_nnz());
    assert!(dissected.factor_nnz() < banded.factor_nnz());
    // And it factors and solves.
    dissected.factor(&a).unwrap();
    let ones = vec![1.0; n];
    let mut x = vec![0.0; n];
    a.mul(&ones, &mut x);
    dissected.solve_in_place(&mut x);
    assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-10));
}
