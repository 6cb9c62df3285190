//! The fluid constraints' Jacobian: Gᵀλ and G v against finite differences of Σ λ_i g_i
//! (2D, 3D, with planar walls and across periodic seams), and the assembled Newton matrix.

use hpm_core::geometry::neighbors::NeighborList;
use hpm_core::system::fluid::{
    assemble_newton_matrix, assemble_newton_matrix_by_merge, newton_pattern, FluidModel, Geometry,
    PlanarWall,
};
use hpm_core::{Domain, Kernel, KernelKind, Vector};

/// Σ λ_i g_i(q) for the model, evaluated from scratch.
fn lagrange_term<const D: usize>(model: &FluidModel<D>, q: &[Vector<D>], lambda: &[f64]) -> f64 {
    let nl = NeighborList::build(q, model.n_mobile, &model.domain, model.kernel.radius()).unwrap();
    let mut rho = vec![0.0; model.n_mobile];
    model.density(q, &nl, &mut rho);
    (0..model.n_mobile)
        .map(|i| lambda[i] * model.volume[i] * (1.0 - model.rho0[i] / rho[i]))
        .sum()
}

fn jacobian_check<const D: usize>(walls: Vec<PlanarWall>, periodic: [bool; D]) {
    // A jittered lattice with a few wall particles, some pairs across the periodic seam.
    let dx = 0.1;
    let mut q = Vec::new();
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let n_side = 6;
    let total = if D == 2 {
        n_side * n_side
    } else {
        n_side * n_side * 4
    };
    for k in 0..total {
        let mut x = Vector::<D>::zeros();
        x[0] = (k % n_side) as f64 * dx + 0.3 * dx * rnd();
        x[1] = ((k / n_side) % n_side) as f64 * dx + 0.3 * dx * rnd() + 0.05;
        if D == 3 {
            x[2] = (k / (n_side * n_side)) as f64 * dx + 0.3 * dx * rnd();
        }
        q.push(x);
    }
    let n_mobile = q.len();
    for k in 0..n_side {
        let mut x = Vector::<D>::zeros();
        x[0] = k as f64 * dx;
        x[1] = -0.5 * dx;
        q.push(x); // wall particles
    }
    let mut hi = Vector::<D>::repeat(n_side as f64 * dx);
    if D == 3 {
        hi[2] = 4.0 * dx;
    }
    let lo = Vector::<D>::repeat(0.0) - Vector::<D>::repeat(0.5 * dx);
    let domain = Domain::new(lo, hi - Vector::<D>::repeat(0.5 * dx), periodic).unwrap();
    for x in q.iter_mut() {
        *x = domain.wrap(*x);
    }
    let kernel = Kernel::<D>::new(KernelKind::WendlandC4, 1.6 * dx).unwrap();
    let mut model = FluidModel {
        kernel,
        domain,
        mass: (0..q.len()).map(|i| 1.0 + 0.1 * (i % 3) as f64).collect(),
        n_mobile,
        volume: vec![dx.powi(D as i32); n_mobile],
        rho0: vec![1.0; n_mobile],
        planar_walls: walls,
        core: None,
    };
    let nl = NeighborList::build(&q, n_mobile, &model.domain, kernel.radius() * 1.2).unwrap();
    let mut rho = vec![0.0; n_mobile];
    model.density(&q, &nl, &mut rho);
    model.rho0 = rho.iter().map(|r| r * 1.05).collect();
    let owner: Vec<u32> = (0..n_mobile)
        .flat_map(|i| std::iter::repeat_n(i as u32, nl.range(i).len()))
        .collect();
    let mut geom = Geometry::<D>::default();
    model.geometry(&q, &nl, &owner, &mut geom);
    let lambda: Vec<f64> = (0..n_mobile)
        .map(|i| 1.0 + (i as f64 * 0.7).sin())
        .collect();
    let mut gt = vec![Vector::<D>::zeros(); n_mobile];
    model.gradient_transpose(&nl, &geom, &lambda, &mut gt);
    let h = 1e-6;
    let mut worst = 0.0f64;
    let scale = gt.iter().map(|v| v.norm()).fold(0.0, f64::max);
    for k in 0..n_mobile {
        for a in 0..D {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[k][a] += h;
            qm[k][a] -= h;
            let fd = (lagrange_term(&model, &qp, &lambda) - lagrange_term(&model, &qm, &lambda))
                / (2.0 * h);
            worst = worst.max((fd - gt[k][a]).abs());
        }
    }
    // The central difference's own error at h = 1e-6: measured 2.0e-10 (2D, with and
    // without the planar wall) and 1.8e-10 (3D) of the largest component.
    assert!(
        worst < 6e-10 * scale,
        "Gᵀλ vs finite differences: {worst:e} (scale {scale:e})"
    );
    // G v is the transpose: vᵀ(Gᵀλ) = λᵀ(G v).
    let v: Vec<Vector<D>> = (0..n_mobile)
        .map(|i| Vector::<D>::from_fn(|a, _| ((i * 3 + a) as f64 * 0.37).cos()))
        .collect();
    let mut gv = vec![0.0; n_mobile];
    model.gradient_times(&nl, &geom, &v, &mut gv);
    let lhs: f64 = v.iter().zip(&gt).map(|(a, b)| a.dot(b)).sum();
    let rhs: f64 = lambda.iter().zip(&gv).map(|(a, b)| a * b).sum();
    // Round-off: measured 0 and 5.6e-17.
    assert!(
        (lhs - rhs).abs() < 1e-14 * lhs.abs().max(1.0),
        "{lhs} vs {rhs}"
    );
    // The assembled Newton matrix: the column scatter equals the entry-by-entry merge bit
    // for bit (with some constraints inactive, and on a pattern from a moved
    // configuration), and A x = G M⁻¹ Gᵀ x.
    let pattern = newton_pattern(&nl, &geom, n_mobile);
    let entry_col: Vec<u32> = (0..pattern.n)
        .flat_map(|c| std::iter::repeat_n(c as u32, pattern.col_ptr[c + 1] - pattern.col_ptr[c]))
        .collect();
    let mut q_moved = q.clone();
    for (k, x) in q_moved.iter_mut().enumerate().take(n_mobile) {
        x[0] += 0.02 * dx * ((k as f64) * 1.3).sin();
        *x = model.domain.wrap(*x);
    }
    let mut geom_moved = Geometry::<D>::default();
    model.geometry(&q_moved, &nl, &owner, &mut geom_moved);
    for (g, active) in [
        (&geom, vec![true; n_mobile]),
        (
            &geom_moved,
            (0..n_mobile).map(|i| i % 5 != 2).collect::<Vec<bool>>(),
        ),
    ] {
        let mut fast = pattern.clone();
        let mut merge = pattern.clone();
        assemble_newton_matrix(&model, &nl, g, &active, &mut fast);
        assemble_newton_matrix_by_merge(&model, &nl, g, &active, &entry_col, &mut merge);
        assert!(
            fast.values
                .iter()
                .zip(&merge.values)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "scatter and merge assembly differ"
        );
    }
    let mut a = pattern.clone();
    assemble_newton_matrix(&model, &nl, &geom, &vec![true; n_mobile], &mut a);
    let x: Vec<f64> = (0..n_mobile).map(|i| (i as f64 * 0.91).cos()).collect();
    let mut ax = vec![0.0; n_mobile];
    a.mul(&x, &mut ax);
    let mut gtx = vec![Vector::<D>::zeros(); n_mobile];
    model.gradient_transpose(&nl, &geom, &x, &mut gtx);
    let minv: Vec<Vector<D>> = gtx.iter().zip(&model.mass).map(|(v, m)| v / *m).collect();
    let mut gmgx = vec![0.0; n_mobile];
    model.gradient_times(&nl, &geom, &minv, &mut gmgx);
    let scale = gmgx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = ax
        .iter()
        .zip(&gmgx)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    // Round-off: measured 2.9e-16 (2D) and 5.3e-16 (3D).
    assert!(
        worst < 1e-13 * scale,
        "A x vs G M⁻¹ Gᵀ x: {worst:e} of {scale:e}"
    );
}

#[test]
fn constraint_jacobian_matches_finite_differences_2d() {
    jacobian_check::<2>(Vec::new(), [true, false]);
    let wall = PlanarWall {
        axis: 1,
        position: -0.05,
        side: -1.0,
        layers: 2,
        spacing: 0.1,
        mass: 1.0,
    };
    jacobian_check::<2>(vec![wall], [true, false]);
}

#[test]
fn constraint_jacobian_matches_finite_differences_3d() {
    let wall = PlanarWall {
        axis: 1,
        position: -0.05,
        side: -1.0,
        layers: 2,
        spacing: 0.1,
        mass: 1.0,
    };
    jacobian_check::<3>(vec![wall], [true, false, true]);
}
