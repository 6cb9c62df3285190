//! Physics and behaviour of the fluid solver: conservation, exact gradients, Newton,
//! hydrostatics, 2D and 3D, failure semantics.

use hpm_core::geometry::neighbors::NeighborList;
use hpm_core::scenes::StandingWave;
use hpm_core::system::fluid::{
    assemble_newton_matrix, assemble_newton_matrix_by_merge, newton_pattern, CoreRepulsion,
    FluidModel, Geometry, PlanarWall,
};
mod common;

use common::spinning_drop;
use hpm_core::{
    Config, Domain, HpmError, Kernel, KernelKind, Kind, ParticleInput, Simulation, Vector,
};

#[test]
fn free_drop_conserves_momentum_and_angular_momentum_to_round_off() {
    let dx = 0.05;
    let mut cfg = Config::<2>::new(dx, 2e-3);
    cfg.threads = 2;
    let mut sim = Simulation::new(spinning_drop(6, dx), Domain::open(), cfg).unwrap();
    sim.advance(100).unwrap();
    let h = sim.history();
    let (a, b) = (&h[0], h.last().unwrap());
    let pscale = a.momentum[0].abs() + a.momentum[1].abs();
    // Round-off: measured 0 and 3.1e-17 of the momentum (one ulp of p_y), 4.2e-16 of the
    // angular momentum.
    for k in 0..2 {
        assert!(
            (a.momentum[k] - b.momentum[k]).abs() < 1e-14 * pscale,
            "momentum {k}: {} -> {}",
            a.momentum[k],
            b.momentum[k]
        );
    }
    let lscale = a.angular_momentum[2].abs();
    assert!(lscale > 0.0);
    assert!(
        (a.angular_momentum[2] - b.angular_momentum[2]).abs() < 1e-13 * lscale,
        "angular momentum {} -> {}",
        a.angular_momentum[2],
        b.angular_momentum[2]
    );
    let emax = h
        .iter()
        .map(|d| (d.e_total - a.e_total).abs())
        .fold(0.0, f64::max);
    // Measured: 1.7e-8 of the kinetic energy over 100 steps.
    assert!(
        emax < 5e-8 * a.e_kinetic,
        "energy error {emax} of {}",
        a.e_kinetic
    );
    // The Newton tolerance (measured 8.5e-11).
    assert!(h.iter().all(|d| d.residual_max <= 1e-10));
}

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

/// The core repulsion's force is minus the gradient of its energy (central differences),
/// for fluid pairs, wall pairs and pairs across a periodic seam; it vanishes beyond `r_c`.
fn core_gradient_check<const D: usize>(smooth: bool) {
    let dx = 0.1;
    let mut seed = 987u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let n_side = 5;
    let layers = if D == 2 { 1 } else { 3 };
    let mut q = Vec::new();
    for k in 0..n_side * n_side * layers {
        let mut x = Vector::<D>::zeros();
        // Strong jitter: many pairs come closer than r_c = 0.9 dx.
        x[0] = (k % n_side) as f64 * dx + 0.8 * dx * rnd();
        x[1] = ((k / n_side) % n_side) as f64 * dx + 0.8 * dx * rnd() + 0.05;
        if D == 3 {
            x[2] = (k / (n_side * n_side)) as f64 * dx + 0.8 * dx * rnd();
        }
        q.push(x);
    }
    let n_mobile = q.len();
    for k in 0..n_side {
        let mut x = Vector::<D>::zeros();
        x[0] = k as f64 * dx + 0.3 * dx;
        x[1] = 0.0;
        q.push(x);
    }
    let mut periodic = [false; D];
    periodic[0] = true;
    let mut hi = Vector::<D>::repeat(10.0);
    hi[0] = n_side as f64 * dx;
    let lo = Vector::<D>::repeat(-10.0);
    let mut lo = lo;
    lo[0] = 0.0;
    let domain = Domain::new(lo, hi, periodic).unwrap();
    for x in q.iter_mut() {
        *x = domain.wrap(*x);
    }
    let core = CoreRepulsion {
        radius: 0.9 * dx,
        pressure: 250.0,
        smooth,
    };
    let model = FluidModel {
        kernel: Kernel::<D>::new(KernelKind::WendlandC2, 1.5 * dx).unwrap(),
        domain,
        mass: vec![1.0; q.len()],
        n_mobile,
        volume: (0..n_mobile)
            .map(|i| dx.powi(D as i32) * (1.0 + 0.2 * (i % 2) as f64))
            .collect(),
        rho0: vec![1.0; n_mobile],
        planar_walls: Vec::new(),
        core: Some(core),
    };
    let nl = NeighborList::build(&q, n_mobile, &model.domain, 1.5 * dx).unwrap();
    let energy = |q: &[Vector<D>]| {
        let (mut f, mut e) = (Vec::new(), Vec::new());
        model.core_forces(q, &nl, &mut f, &mut e);
        e.iter().sum::<f64>()
    };
    let (mut force, mut per) = (Vec::new(), Vec::new());
    model.core_forces(&q, &nl, &mut force, &mut per);
    let active = per.iter().filter(|&&e| e > 0.0).count();
    assert!(
        active > n_mobile / 4,
        "only {active} particles feel the core"
    );
    // Energy by brute force over all pairs (minimum image), fluid pairs once.
    let mut brute = 0.0;
    for i in 0..n_mobile {
        for j in (i + 1)..q.len() {
            let r = model.domain.min_image(q[j] - q[i]).norm();
            let (phi, _) = core.value_and_derivative(r);
            let vbar = if j < n_mobile {
                0.5 * (model.volume[i] + model.volume[j])
            } else {
                model.volume[i]
            };
            brute += vbar * phi;
        }
    }
    let total = energy(&q);
    // Round-off (another summation order): measured 2.1e-16 to 6.4e-16.
    assert!((total - brute).abs() <= 1e-13 * brute, "{total} vs {brute}");
    let h = 1e-7;
    let mut worst: f64 = 0.0;
    let scale = force.iter().map(|f| f.norm()).fold(0.0, f64::max);
    for i in 0..n_mobile {
        for a in 0..D {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[i][a] += h;
            qm[i][a] -= h;
            let fd = -(energy(&qp) - energy(&qm)) / (2.0 * h);
            worst = worst.max((fd - force[i][a]).abs());
        }
    }
    // The central difference's own error at h = 1e-7: measured 2.3e-11 and 9.4e-11 (2D,
    // cone and smooth), 1.2e-10 and 1.5e-10 (3D).
    assert!(
        worst < 5e-10 * scale,
        "core force off by {worst} (scale {scale})"
    );
    let off = CoreRepulsion {
        radius: 0.6 * dx,
        pressure: 0.0,
        smooth,
    };
    assert_eq!(off.value_and_derivative(0.1 * dx), (0.0, 0.0));
    assert_eq!(core.value_and_derivative(0.9 * dx), (0.0, 0.0));
}

#[test]
fn core_repulsion_force_is_the_exact_gradient_of_its_energy() {
    for smooth in [false, true] {
        core_gradient_check::<2>(smooth);
        core_gradient_check::<3>(smooth);
    }
}

/// Störmer–Verlet on two unit masses that feel only the core (radius 1, barrier 1), passing
/// each other at an impact parameter of `b` core radii with four times the barrier's energy:
/// the energy error left once the pair is out of the core again.
fn core_encounter_energy_error(smooth: bool, b: f64, dt: f64) -> f64 {
    let core = CoreRepulsion {
        radius: 1.0,
        pressure: 1.0,
        smooth,
    };
    // The relative coordinate, with the reduced mass 1/2.
    let mu: f64 = 0.5;
    let speed = (2.0 * 4.0 / mu).sqrt();
    let mut x = nalgebra::Vector2::new(-1.5, b);
    let mut v = nalgebra::Vector2::new(speed, 0.0);
    let force = |x: &nalgebra::Vector2<f64>| {
        let r = x.norm();
        let (_, dphi) = core.value_and_derivative(r);
        if r > 0.0 {
            -x * (dphi / r)
        } else {
            nalgebra::Vector2::zeros()
        }
    };
    let energy = |x: &nalgebra::Vector2<f64>, v: &nalgebra::Vector2<f64>| {
        0.5 * mu * v.norm_squared() + core.value_and_derivative(x.norm()).0
    };
    let e0 = energy(&x, &v);
    let mut f = force(&x);
    while x[0] < 0.0 || x.norm() < 1.5 {
        v += f * (0.5 * dt / mu);
        x += v * dt;
        f = force(&x);
        v += f * (0.5 * dt / mu);
    }
    (energy(&x, &v) - e0).abs()
}

#[test]
fn the_smooth_core_keeps_energy_through_a_near_coincidence_and_the_cone_does_not() {
    // 25 steps across the core's diameter at dt = 0.02, 100 at 0.005. The smooth core's
    // energy error is largest at b = 0.1 and does not grow as the pair nears coincidence:
    // measured 1.1e-5, 2.4e-6, 2.1e-6, 2.1e-6 at dt = 0.02 and 5.2e-8, 1.3e-8, 9.3e-9,
    // 9.2e-9 at dt = 0.005 (b = 0.1 … 1e-4); bounds 3× the largest.
    for (dt, bound) in [(0.02, 3.5e-5), (0.005, 1.6e-7)] {
        for b in [0.1, 1e-2, 1e-3, 1e-4] {
            let smooth = core_encounter_energy_error(true, b, dt);
            assert!(
                smooth < bound,
                "smooth core: energy error {smooth} at b = {b}, dt = {dt}"
            );
        }
        // The cone's force flips its direction within one step next to the axis: the pair
        // leaves with an energy error of 1–20 % of the barrier, which a smaller step does not
        // remove (0.22 at dt = 0.02, 0.013 at 0.005; 0.02 at 0.0025).
        let cone = core_encounter_energy_error(false, 1e-4, dt);
        let floor = if dt > 0.01 { 0.07 } else { 0.01 };
        assert!(cone > floor, "cone: energy error {cone} at dt = {dt}");
    }
}

/// The spinning drop with a pair pushed to 0.3 dx (0.6 r_c) and a core of either profile, run
/// for 0.1 s at `dt`: (largest energy error / initial kinetic energy, the pair's final
/// distance / dx, the initial potential energy). Momentum and angular momentum are checked
/// at every step.
fn core_drop(smooth: bool, dt: f64) -> (f64, f64, f64) {
    let dx = 0.05;
    let mut input = spinning_drop(6, dx);
    let n = input.positions.len();
    let (a, b) = (n / 2, n / 2 + 1);
    input.positions[b] = input.positions[a] + Vector::<2>::new(0.3 * dx, 0.0);
    let mut cfg = Config::<2>::new(dx, dt);
    cfg.physics.core_radius = 0.5;
    cfg.physics.core_pressure = 2000.0;
    cfg.physics.core_smooth = smooth;
    cfg.threads = 2;
    let mut sim = Simulation::new(input, Domain::open(), cfg).unwrap();
    sim.advance((0.1 / dt).round() as u64).unwrap();
    let h = sim.history();
    let first = &h[0];
    // Round-off (of p ≈ 113 and L ≈ 25 in SI units): measured 1.3e-13 and 4.3e-14 at most.
    for d in h {
        for k in 0..2 {
            assert!((first.momentum[k] - d.momentum[k]).abs() < 1e-11);
        }
        assert!((first.angular_momentum[2] - d.angular_momentum[2]).abs() < 1e-11);
    }
    let emax = h
        .iter()
        .map(|d| (d.e_total - first.e_total).abs())
        .fold(0.0, f64::max);
    let end = sim.positions();
    (
        emax / first.e_kinetic,
        (end[b] - end[a]).norm() / dx,
        first.e_potential,
    )
}

#[test]
fn the_smooth_core_keeps_energy_to_second_order_and_parts_close_particles() {
    // At 0.6 r_c the smooth profile pushes 4.9 times harder than the cone (1.26 against
    // 0.26 P_c/r_c), so its energy error at the same step is larger; it is a second-order
    // error of a smooth Hamiltonian, which halving the step cuts fourfold.
    let (e1, r1, _) = core_drop(true, 1e-3);
    let (e2, r2, _) = core_drop(true, 5e-4);
    // Measured: 3.2e-5 and 8.0e-6 of the kinetic energy, a ratio of 0.2499; the pair parts
    // to 0.92 dx at either step.
    assert!(e1 < 1e-4, "energy error {e1}");
    assert!(
        e2 > 0.2 * e1 && e2 < 0.3 * e1,
        "energy error {e1} then {e2}"
    );
    assert!(r1 > 0.5 && r2 > 0.5, "the pair stayed at {r1}, {r2} dx");
}

#[test]
fn core_repulsion_keeps_energy_and_momentum_and_parts_close_particles() {
    // A spinning drop with one particle pushed up against its neighbour, inside r_c, with
    // the cone (the smooth profile has its own test).
    let (emax, r1, e_potential) = core_drop(false, 1e-3);
    // Measured: 1.1e-6 of the kinetic energy; the pair parts to 0.66 dx.
    assert!(emax < 3.5e-6, "energy error {emax} of the kinetic energy");
    // The core energy is part of the potential from the start.
    assert!(e_potential > 0.0, "core energy {e_potential}");
    // Without the core the pair closes in further (to 0.23 dx); with it, it parts.
    assert!(r1 > 0.5, "the pair stayed at {r1} dx (from 0.3 dx)");
    let dx = 0.05;
    let mut cfg = Config::<2>::new(dx, 1e-3);
    cfg.physics.core_radius = 0.5;
    cfg.physics.core_pressure = 0.0;
    assert!(Simulation::new(spinning_drop(6, dx), Domain::open(), cfg).is_ok());
    let mut bad = Config::<2>::new(dx, 1e-3);
    bad.physics.core_radius = 1.0;
    let e = Simulation::new(spinning_drop(2, dx), Domain::open(), bad)
        .err()
        .unwrap();
    assert!(e.to_string().contains("core radius"), "{e}");
    let mut bad = Config::<2>::new(dx, 1e-3);
    bad.physics.core_pressure = f64::NAN;
    let e = Simulation::new(spinning_drop(2, dx), Domain::open(), bad)
        .err()
        .unwrap();
    assert!(e.to_string().contains("core pressure"), "{e}");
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

fn standing_wave_sim<const D: usize>(scene: &StandingWave, dt: f64, planar: bool) -> Simulation<D> {
    let (mut input, domain) = scene.build::<D>().unwrap();
    let walls = if planar {
        common::planar_bottom(&mut input, scene)
    } else {
        Vec::new()
    };
    let mut cfg = Config::<D>::new(scene.spacing, dt);
    cfg.physics.gravity[1] = -9.81;
    cfg.threads = 2;
    Simulation::with_planar_walls(input, domain, cfg, walls).unwrap()
}

#[test]
fn coarse_standing_wave_energy_is_bounded_without_drift() {
    let scene = StandingWave {
        spacing: 0.1,
        wall_layers: 3,
        ..Default::default()
    };
    let mut sim = standing_wave_sim::<2>(&scene, 4e-3, true);
    // About 3.5 periods (T ≈ 1.13 s).
    sim.advance(1000).unwrap();
    let h = sim.history();
    let e0 = h[0].e_total;
    let wave = 1000.0 * 9.81 * 0.1 * 0.1 * 2.0 / 4.0;
    let err: Vec<f64> = h.iter().map(|d| (d.e_total - e0) / wave).collect();
    let max = err.iter().map(|e| e.abs()).fold(0.0, f64::max);
    // Measured: 3.4e-3 of the wave energy.
    assert!(max < 5e-3, "energy error {max} of the wave energy");
    let half = err.len() / 2;
    let mean1: f64 = err[..half].iter().sum::<f64>() / half as f64;
    let mean2: f64 = err[half..].iter().sum::<f64>() / (err.len() - half) as f64;
    // Measured: mean error −1.47e-3 over the first half, −1.66e-3 over the second; their
    // difference is 0.053 of the largest error.
    assert!(
        (mean2 - mean1).abs() < 0.16 * max,
        "drift: {mean1} -> {mean2}"
    );
    // Planar walls: horizontal momentum is an exact symmetry (round-off: measured 1.3e-13).
    assert!(h.iter().all(|d| d.momentum[0].abs() < 1e-11), "x momentum");
    // The Newton tolerance (measured 9.98e-11).
    assert!(h.iter().all(|d| d.residual_max <= 1e-10));
    // Measured: 5 at most.
    let newton_max = h.iter().map(|d| d.newton_iterations).max().unwrap();
    assert!(newton_max <= 15, "Newton iterations {newton_max}");
}

#[test]
fn still_tank_stays_at_rest_with_pressure_balancing_gravity() {
    // The still tank is an exact equilibrium: the constraint forces Gᵀλ balance gravity
    // particle by particle, so nothing moves over these 50 steps. (It is an unstable one:
    // round-off grows at about 100/s; see `relaxation_turns_the_unstable_lattice_…`.) (Pointwise λ carries a row-alternating
    // component on the initial square lattice, a near-null mode of Gᵀ that exerts no
    // force; see the README. The mean over each pair of adjacent rows is hydrostatic in
    // the interior.)
    for planar in [true, false] {
        let scene = StandingWave {
            spacing: 0.05,
            amplitude: 0.0,
            depth: 0.5,
            wavelength: 0.5,
            wall_layers: 3,
            ..Default::default()
        };
        let mut sim = standing_wave_sim::<2>(&scene, 2e-3, planar);
        sim.advance(50).unwrap();
        let vmax = sim
            .momenta_internal()
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max);
        // Round-off grown by the instability: measured 2.9e-13 m/s (planar wall) and
        // 8.0e-12 m/s (wall particles).
        let bound = if planar { 3e-11 } else { 1e-9 };
        assert!(vmax < bound, "still tank moves: {vmax} (planar={planar})");
        let h = sim.history();
        // The Newton tolerance (measured 2.6e-14 and 7.5e-14: the tank hardly moves).
        assert!(h.iter().all(|d| d.residual_max <= 1e-10));
        // Pair-of-rows means in the interior against ρ g depth (measured: 0.040, 0.034 and
        // 0.024 ρ g h from the bottom up, with either wall).
        let q = sim.positions_internal();
        let p = sim.pressure_internal();
        let dx = scene.spacing;
        let rows = (scene.depth / dx).round() as usize;
        let mut row_mean = vec![0.0; rows];
        let mut row_n = vec![0.0; rows];
        for i in 0..sim.n_fluid() {
            let r = ((q[i][1] + scene.depth) / dx).floor() as usize;
            row_mean[r] += p[i];
            row_n[r] += 1.0;
        }
        let rho_g_h = 1000.0 * 9.81 * scene.depth;
        for r in (0..rows - 4).step_by(2) {
            let mean = 0.5 * (row_mean[r] / row_n[r] + row_mean[r + 1] / row_n[r + 1]);
            let depth = scene.depth - (r as f64 + 1.0) * dx;
            let exact = 1000.0 * 9.81 * depth;
            assert!(
                (mean - exact).abs() < 0.06 * rho_g_h,
                "rows {r},{}: {mean} vs {exact} (planar={planar})",
                r + 1
            );
        }
    }
}

#[test]
fn relaxation_makes_the_rest_state_an_order_of_magnitude_quieter() {
    // Under hydrostatic pressure the square lattice is an unstable equilibrium of the
    // discrete Lagrangian (the constraint forces' geometric stiffness Σ λ_i ∇²g_i is
    // negative for some particle-scale shear modes): round-off grows into tens of joules.
    // Kinetic damping settles the particles into a much quieter state; it is not a strictly
    // stable one either (its residual motion still grows, about threefold over 1.5 s here).
    let scene = StandingWave {
        spacing: 0.1,
        amplitude: 0.0,
        wall_layers: 3,
        ..Default::default()
    };
    let mut square = standing_wave_sim::<2>(&scene, 4e-3, true);
    let mut relaxed = standing_wave_sim::<2>(&scene, 4e-3, true);
    let resets = relaxed.relax(500).unwrap();
    assert!(resets > 10, "{resets} resets");
    relaxed.zero_momenta();
    assert_eq!(relaxed.kinetic_energy(), 0.0);
    // Kinetic energy averaged over the first and the last 50 of 375 steps, and its maximum.
    let mut ke = Vec::new();
    for sim in [&mut square, &mut relaxed] {
        sim.clear_history();
        sim.advance(375).unwrap();
        let h = sim.history();
        let mean = |d: &[hpm_core::StepDiagnostics]| {
            d.iter().map(|d| d.e_kinetic).sum::<f64>() / d.len() as f64
        };
        let max = h.iter().map(|d| d.e_kinetic).fold(0.0, f64::max);
        ke.push((mean(&h[..50]), mean(&h[h.len() - 50..]), max));
        assert!(h.iter().all(|d| d.residual_max <= 1e-10));
    }
    let (sq, rx) = (ke[0], ke[1]);
    // Measured: the square lattice 3.4e-15 J over the first 50 steps (round-off), 57.5 J
    // over the last (63.6 J at most); the relaxed one 0.22 J, 1.85 J and 1.95 J, which is
    // 0.034 and 0.032 of the square lattice's late mean.
    assert!(sq.0 < 1e-12 && sq.1 > 10.0, "square lattice {sq:?}");
    assert!(
        rx.2 < 0.15 * sq.1 && rx.1 < 0.1 * sq.1,
        "relaxed {rx:?} square {sq:?}"
    );
}

#[test]
fn three_dimensional_slab_runs_on_the_same_code_path() {
    let scene = StandingWave {
        spacing: 0.1,
        slab_layers: 7,
        ..Default::default()
    };
    let mut sim = standing_wave_sim::<3>(&scene, 4e-3, true);
    sim.advance(25).unwrap();
    let h = sim.history();
    // The Newton tolerance (measured 8.9e-11); horizontal momentum at round-off (measured
    // 1.5e-14).
    assert!(h.iter().all(|d| d.residual_max <= 1e-10));
    assert!(h
        .iter()
        .all(|d| d.momentum[0].abs() < 1e-12 && d.momentum[2].abs() < 1e-12));
    let e0 = h[0].e_total;
    let wave = 1000.0 * 9.81 * 0.01 * 2.0 / 4.0 * 0.7;
    let max = h
        .iter()
        .map(|d| (d.e_total - e0).abs() / wave)
        .fold(0.0, f64::max);
    // Measured: 2.3e-3 of the wave energy.
    assert!(max < 5e-3, "3D energy error {max}");
}

#[test]
fn newton_failure_names_the_step_and_keeps_the_last_good_state() {
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let (input, domain) = scene.build::<2>().unwrap();
    let mut cfg = Config::<2>::new(0.1, 4e-3);
    cfg.physics.gravity[1] = -9.81;
    cfg.solver.step.max_newton = 1;
    cfg.solver.step.tolerance = 1e-14;
    let mut sim = Simulation::new(input, domain, cfg).unwrap();
    // Step until the capped Newton iteration fails, keeping the state before each step.
    let mut failure = None;
    for _ in 0..5 {
        let before = sim.state().clone();
        if let Err(e) = sim.step_once() {
            failure = Some((e, before));
            break;
        }
    }
    let (err, before) = failure.expect("one Newton iteration to 1e-14 must fail within five steps");
    // The simulation is left exactly at the last good state, whatever step failed.
    assert_eq!(sim.state(), &before);
    match &err {
        HpmError::NewtonNotConverged {
            step, iterations, ..
        } => {
            assert_eq!(*step, before.step);
            assert!(*iterations >= 1);
        }
        other => panic!("unexpected error {other:?}"),
    }
    // The message names the step the simulation was left at.
    let message = err.to_string();
    assert!(
        message.contains(&format!("left at step {}", before.step)),
        "{message}"
    );
}

#[test]
fn a_composition_that_fails_in_a_later_stage_is_rolled_back() {
    // Yoshida-4 commits its first stage before the second (of weight −1.70 dt) runs; when
    // a later stage fails, the engine must put back the state from before the step.
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let mut rolled_back = 0;
    for max_newton in [2usize, 3, 4] {
        let (input, domain) = scene.build::<2>().unwrap();
        let mut cfg = Config::<2>::new(0.1, 4e-3);
        cfg.physics.gravity[1] = -9.81;
        cfg.solver.step.integrator = hpm_core::Integrator::Yoshida4;
        cfg.solver.step.max_newton = max_newton;
        cfg.solver.step.tolerance = 1e-13;
        let mut sim = Simulation::new(input, domain, cfg).unwrap();
        for _ in 0..20 {
            let before = sim.state().clone();
            let factorizations = sim.factorizations();
            if sim.step_once().is_err() {
                assert_eq!(sim.state(), &before, "max_newton {max_newton}");
                // A stage before the failing one ran (it factorised).
                if sim.factorizations() > factorizations + 1 {
                    rolled_back += 1;
                }
                break;
            }
        }
    }
    // Measured: the failure came after a committed stage in all three set-ups.
    assert!(
        rolled_back >= 1,
        "no failure after a committed stage: the test tests nothing"
    );
}

#[test]
fn bad_input_is_rejected_with_named_errors() {
    let ok = || spinning_drop(3, 0.1);
    let cfg = || Config::<2>::new(0.1, 1e-3);
    let is_invalid = |r: hpm_core::Result<Simulation<2>>, what: &str| match r {
        Err(HpmError::InvalidInput(m)) => assert!(m.contains(what), "{m:?} lacks {what:?}"),
        Err(e) => panic!("wrong error {e:?}"),
        Ok(_) => panic!("accepted bad input ({what})"),
    };
    let mut a = ok();
    a.positions[2][0] = f64::NAN;
    is_invalid(Simulation::new(a, Domain::open(), cfg()), "not finite");
    let mut a = ok();
    a.masses[1] = 0.0;
    is_invalid(Simulation::new(a, Domain::open(), cfg()), "mass");
    let mut a = ok();
    a.positions[1] = a.positions[0];
    is_invalid(Simulation::new(a, Domain::open(), cfg()), "coincide");
    let mut c = cfg();
    c.dt = -1.0;
    is_invalid(Simulation::new(ok(), Domain::open(), c), "dt");
    let mut c = cfg();
    c.physics.support = 0.5;
    is_invalid(Simulation::new(ok(), Domain::open(), c), "support");
    let mut a = ok();
    a.kinds = vec![Kind::Wall; a.kinds.len()];
    is_invalid(Simulation::new(a, Domain::open(), cfg()), "no fluid");
    let boxed = Domain::new(
        Vector::<2>::new(-0.2, -0.2),
        Vector::<2>::new(0.2, 0.2),
        [true, false],
    )
    .unwrap();
    let mut c = cfg();
    c.physics.support = 1.2;
    is_invalid(Simulation::new(ok(), boxed, c), "outside the periodic box");
    let mut a = ok();
    a.masses.pop();
    is_invalid(Simulation::new(a, Domain::open(), cfg()), "disagree");
}

/// A small dam break in a box of wall particles: the unilateral free surface.
fn dam_break(dx: f64) -> (ParticleInput<2>, Domain<2>) {
    let (a, tank) = (0.3, 1.2);
    let layers = 3;
    let mut positions = Vec::new();
    let mut kinds = Vec::new();
    let nx = (a / dx).round() as i32;
    let ny = (2.0 * a / dx).round() as i32;
    for i in 0..nx {
        for j in 0..ny {
            positions.push(Vector::<2>::new(
                (i as f64 + 0.5) * dx,
                (j as f64 + 0.5) * dx,
            ));
            kinds.push(Kind::Fluid);
        }
    }
    let nt = (tank / dx).round() as i32;
    for i in -layers..nt + layers {
        for j in -layers..ny + 4 {
            let inside_x = (0..nt).contains(&i);
            if j < 0 || !inside_x {
                positions.push(Vector::<2>::new(
                    (i as f64 + 0.5) * dx,
                    (j as f64 + 0.5) * dx,
                ));
                kinds.push(Kind::Wall);
            }
        }
    }
    let n = positions.len();
    (
        ParticleInput {
            positions,
            velocities: vec![Vector::<2>::zeros(); n],
            masses: vec![1000.0 * dx * dx; n],
            kinds,
            volumes: None,
        },
        Domain::open(),
    )
}

#[test]
fn unilateral_dam_break_keeps_densities_below_rest_and_pressures_non_negative() {
    let dx = 0.05;
    let (input, domain) = dam_break(dx);
    let mut cfg = Config::<2>::new(dx, 2e-3);
    cfg.physics.gravity[1] = -9.81;
    cfg.physics.free_surface = hpm_core::FreeSurface::Unilateral;
    cfg.threads = 2;
    let mut sim = Simulation::new(input, domain, cfg).unwrap();
    let rest = sim.rest_density_internal()[0];
    sim.advance(150).unwrap();
    let rho = sim.density_internal();
    let lam = sim.pressure_internal();
    // The Newton tolerance on 1 − ρ0/ρ (1e-10), doubled for rounding: measured ρ/ρ0 − 1
    // 1.1e-11 at most, and 1.5e-11 at most where λ > 0.
    assert!(
        rho.iter().all(|r| *r <= rest * (1.0 + 2e-10)),
        "compressed particle"
    );
    assert!(lam.iter().all(|l| *l >= 0.0), "negative pressure");
    for (i, (&r, &l)) in rho.iter().zip(lam).enumerate() {
        // Complementarity: pressure only where the density is at rest.
        if l > 0.0 {
            assert!(
                (r / rest - 1.0).abs() < 2e-10,
                "particle {i}: λ={l} but ρ/ρ0={}",
                r / rest
            );
        }
    }
    let q = sim.positions_internal();
    let ymin = q[..sim.n_fluid()]
        .iter()
        .map(|x| x[1])
        .fold(f64::INFINITY, f64::min);
    let xmin = q[..sim.n_fluid()]
        .iter()
        .map(|x| x[0])
        .fold(f64::INFINITY, f64::min);
    // The first layer of wall particles sits half a spacing outside the tank face. With
    // ρ ≤ ρ0 a particle may sink below the face until its density is restored (about a
    // quarter spacing here), but it must not pass the wall particles.
    assert!(
        ymin > -0.5 * dx && xmin > -0.5 * dx,
        "crossed a wall: xmin {xmin}, ymin {ymin}"
    );
    // The column has collapsed: the front moved right of the initial width.
    let front = q[..sim.n_fluid()].iter().map(|x| x[0]).fold(0.0, f64::max);
    assert!(front > 0.4, "front at {front}");
    // The Newton tolerance (measured 9.8e-11).
    let h = sim.history();
    assert!(h.iter().all(|d| d.residual_max <= 1e-10));
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let run = |threads: usize| {
        let (input, domain) = scene.build::<2>().unwrap();
        let mut cfg = Config::<2>::new(0.1, 4e-3);
        cfg.physics.gravity[1] = -9.81;
        cfg.threads = threads;
        let mut sim = Simulation::new(input, domain, cfg).unwrap();
        sim.advance(40).unwrap();
        (
            sim.positions(),
            sim.velocities(),
            sim.pressure_internal().to_vec(),
        )
    };
    let a = run(1);
    let b = run(2);
    let c = run(3);
    assert!(
        a == b && b == c,
        "results differ between 1, 2 and 3 threads"
    );
}

#[test]
fn colour_is_one_inside_and_zero_outside_the_fluid() {
    let scene = StandingWave {
        spacing: 0.05,
        amplitude: 0.0,
        depth: 0.5,
        wavelength: 0.5,
        ..Default::default()
    };
    let sim = standing_wave_sim::<2>(&scene, 2e-3, true);
    let pts = [
        Vector::<2>::new(0.0, -0.25),
        Vector::<2>::new(0.24, -0.3),
        Vector::<2>::new(0.26, -0.3), // wraps around the periodic seam
        Vector::<2>::new(0.1, 0.2),
        Vector::<2>::new(0.0, 0.0),
    ];
    let c = sim.colour(&pts).unwrap();
    for &v in &c[..3] {
        assert!((v - 1.0).abs() < 0.02, "interior colour {v}");
    }
    assert_eq!(c[3], 0.0);
    assert!((c[4] - 0.5).abs() < 0.05, "surface colour {}", c[4]);
    assert!(sim.colour(&[Vector::<2>::new(f64::NAN, 0.0)]).is_err());
}

#[test]
fn rattle_is_second_order_and_the_composition_fourth_order() {
    let scene = StandingWave {
        spacing: 0.1,
        amplitude: 0.1,
        ..Default::default()
    };
    let t_end = 0.16;
    let run = |integrator: hpm_core::Integrator, dt: f64| {
        let (input, domain) = scene.build::<2>().unwrap();
        let mut cfg = Config::<2>::new(scene.spacing, dt);
        cfg.physics.gravity[1] = -9.81;
        cfg.physics.kernel = KernelKind::WendlandC4;
        cfg.solver.step.tolerance = 1e-13;
        cfg.solver.step.integrator = integrator;
        let mut sim = Simulation::new(input, domain, cfg).unwrap();
        sim.advance((t_end / dt).round() as u64).unwrap();
        sim.positions()
    };
    use hpm_core::Integrator::{Rattle, Yoshida4};
    let reference = run(Yoshida4, 1e-3);
    let err = |q: &[Vector<2>]| {
        q.iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max)
    };
    let r1 = err(&run(Rattle, 8e-3));
    let r2 = err(&run(Rattle, 4e-3));
    let y1 = err(&run(Yoshida4, 8e-3));
    let y2 = err(&run(Yoshida4, 4e-3));
    let (pr, py) = ((r1 / r2).log2(), (y1 / y2).log2());
    println!("rattle {r1:.3e} {r2:.3e} order {pr:.2}; yoshida4 {y1:.3e} {y2:.3e} order {py:.2}");
    // Measured: orders 2.00 (3.56e-4, 8.89e-5) and 4.17 (6.81e-5, 3.78e-6).
    assert!(
        (1.7..2.4).contains(&pr),
        "RATTLE order {pr} ({r1:e}, {r2:e})"
    );
    assert!(
        (3.4..4.6).contains(&py),
        "composition order {py} ({y1:e}, {y2:e})"
    );
    assert!(y2 < r2, "the composition must be more accurate at equal dt");
}

#[test]
fn rattle_retraces_its_trajectory_when_the_momenta_are_reversed() {
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let mut sim = standing_wave_sim::<2>(&scene, 4e-3, true);
    let q0 = sim.positions();
    let n = 50;
    sim.advance(n).unwrap();
    let moved = sim
        .positions()
        .iter()
        .zip(&q0)
        .map(|(a, b)| sim.domain().min_image(a - b).norm())
        .fold(0.0, f64::max);
    sim.reverse_momenta();
    sim.advance(n).unwrap();
    let back = sim
        .positions()
        .iter()
        .zip(&q0)
        .map(|(a, b)| sim.domain().min_image(a - b).norm())
        .fold(0.0, f64::max);
    println!(
        "moved {moved:.3e}, returned to within {back:.3e} ({:.2e} spacings)",
        back / 0.1
    );
    assert!(moved > 1e-3, "nothing moved");
    // To the Newton tolerance: measured 4.0e-10 spacings (moved 1.35 spacings).
    assert!(
        back < 1.2e-9 * scene.spacing,
        "reversibility error {back:e}"
    );
}

/// Runs `total` steps, and `split` steps, a checkpoint, a fresh simulation restored from it
/// (with another thread count) and the remaining steps: the two must agree bit for bit.
fn assert_resume_is_bitwise(make: &dyn Fn(usize) -> Simulation<2>, split: u64, total: u64) {
    let mut straight = make(2);
    straight.advance(total).unwrap();
    let mut first = make(1);
    first.advance(split).unwrap();
    let cp = first.checkpoint();
    drop(first);
    let mut resumed = make(3);
    resumed.restore(&cp).unwrap();
    assert_eq!(resumed.step_count(), split);
    resumed.advance(total - split).unwrap();
    assert_eq!(resumed.time(), straight.time());
    assert!(
        resumed.positions() == straight.positions(),
        "positions differ"
    );
    assert!(
        resumed.velocities() == straight.velocities(),
        "velocities differ"
    );
    assert!(
        resumed.pressure_internal() == straight.pressure_internal(),
        "pressures differ"
    );
    // Also the per-step diagnostics of the resumed part.
    let n = resumed.history().len();
    let tail = &straight.history()[straight.history().len() - n..];
    for (a, b) in resumed.history().iter().zip(tail) {
        assert_eq!(a.e_total, b.e_total);
        assert_eq!(a.newton_iterations, b.newton_iterations);
    }
    // The preconditioner really was rebuilt as it stood: the factorisation count agrees.
    assert_eq!(resumed.factorizations(), straight.factorizations());
}

#[test]
fn a_restored_checkpoint_continues_bit_for_bit() {
    // Reference free surface, lagged Cholesky factor, Verlet lists that get rebuilt.
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let wave = |threads: usize| {
        let (input, domain) = scene.build::<2>().unwrap();
        let mut cfg = Config::<2>::new(0.1, 4e-3);
        cfg.physics.gravity[1] = -9.81;
        cfg.threads = threads;
        Simulation::new(input, domain, cfg).unwrap()
    };
    assert_resume_is_bitwise(&wave, 17, 45);
    // Unilateral dam break: the active set and a factor from older lists.
    let dam = |threads: usize| {
        let (input, domain) = dam_break(0.05);
        let mut cfg = Config::<2>::new(0.05, 2e-3);
        cfg.physics.gravity[1] = -9.81;
        cfg.physics.free_surface = hpm_core::FreeSurface::Unilateral;
        cfg.threads = threads;
        Simulation::new(input, domain, cfg).unwrap()
    };
    assert_resume_is_bitwise(&dam, 61, 110);
    // Jacobi-PCG and the 4th-order composition.
    let cg = |threads: usize| {
        let (input, domain) = scene.build::<2>().unwrap();
        let mut cfg = Config::<2>::new(0.1, 4e-3);
        cfg.physics.gravity[1] = -9.81;
        cfg.solver.factor.linear_solver = hpm_core::LinearSolverKind::Cg;
        cfg.solver.step.integrator = hpm_core::Integrator::Yoshida4;
        cfg.threads = threads;
        Simulation::new(input, domain, cfg).unwrap()
    };
    assert_resume_is_bitwise(&cg, 9, 20);
    // The core repulsion, active in the collapsing column (its force is part of the
    // restored geometry).
    let core = |threads: usize| {
        let (input, domain) = dam_break(0.05);
        let mut cfg = Config::<2>::new(0.05, 2e-3);
        cfg.physics.gravity[1] = -9.81;
        cfg.physics.free_surface = hpm_core::FreeSurface::Unilateral;
        cfg.physics.core_radius = 0.95;
        cfg.physics.core_pressure = 200.0;
        cfg.threads = threads;
        Simulation::new(input, domain, cfg).unwrap()
    };
    let mut probe = core(2);
    probe.advance(110).unwrap();
    let mut plain = dam(2);
    plain.advance(110).unwrap();
    assert!(
        probe.positions() != plain.positions(),
        "the core never acted"
    );
    assert_resume_is_bitwise(&core, 61, 110);
}

#[test]
fn the_symbolic_analysis_is_kept_across_list_rebuilds_and_resumes_bit_for_bit() {
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let wave = |threads: usize, reuse: u64| {
        let (input, domain) = scene.build::<2>().unwrap();
        let mut cfg = Config::<2>::new(0.1, 4e-3);
        cfg.physics.gravity[1] = -9.81;
        cfg.skin = 0.05;
        cfg.solver.factor.symbolic_reuse = reuse;
        cfg.threads = threads;
        Simulation::new(input, domain, cfg).unwrap()
    };
    let steps = 60;
    let mut every = wave(2, 0);
    every.advance(steps).unwrap();
    let mut kept = wave(2, 4);
    kept.advance(steps).unwrap();
    println!(
        "rebuilds {} / {}, analyses {} / {}, factorisations {} / {}",
        every.rebuilds(),
        kept.rebuilds(),
        every.symbolic_analyses(),
        kept.symbolic_analyses(),
        every.factorizations(),
        kept.factorizations()
    );
    assert!(every.rebuilds() >= 10, "too few rebuilds to test anything");
    // Without reuse, every rebuild is followed by an analysis; with it, at most one in
    // five (the truncated pattern may still force one if it loses definiteness).
    assert!(every.symbolic_analyses() >= every.rebuilds());
    assert!(5 * kept.symbolic_analyses() <= kept.rebuilds() + 5);
    // The truncated pattern is only the Newton matrix and the preconditioner: the
    // constraints are met to the same tolerance (measured 8.9e-11).
    for d in kept.history() {
        assert!(d.residual_max <= 1e-10, "residual {}", d.residual_max);
    }
    // A checkpoint taken while the factor's pattern is older than the lists resumes bit for
    // bit.
    let mut probe = wave(1, 4);
    let mut split = None;
    for s in 1..steps {
        probe.advance(1).unwrap();
        let since = probe
            .checkpoint()
            .factor
            .map_or(0, |f| f.rebuilds_since_analysis);
        if since >= 2 {
            split = Some(s);
            break;
        }
    }
    let split = split.expect("no step where the pattern is two rebuilds old");
    assert_resume_is_bitwise(&|t| wave(t, 4), split, steps);
}

#[test]
fn a_checkpoint_of_another_scene_is_refused() {
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let make = |dt: f64| {
        let (input, domain) = scene.build::<2>().unwrap();
        let mut cfg = Config::<2>::new(0.1, dt);
        cfg.physics.gravity[1] = -9.81;
        Simulation::new(input, domain, cfg).unwrap()
    };
    let mut a = make(4e-3);
    a.advance(3).unwrap();
    let cp = a.checkpoint();
    let mut b = make(2e-3);
    let before = b.positions();
    let err = b.restore(&cp).unwrap_err();
    assert!(matches!(err, HpmError::InvalidInput(ref m) if m.contains("fingerprint")));
    assert!(b.positions() == before && b.step_count() == 0);
    let mut bad = cp.clone();
    bad.momenta[0][0] = f64::NAN;
    let mut c = make(4e-3);
    assert!(matches!(c.restore(&bad), Err(HpmError::InvalidInput(_))));
}

/// A small deterministic generator (xorshift64*) for the randomized hostile-input test.
struct Rng(u64, f64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// `ordinary`, or with probability `self.1` a hostile number.
    fn value(&mut self, ordinary: f64) -> f64 {
        if self.uniform() >= self.1 {
            return ordinary;
        }
        match self.below(7) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => -f64::INFINITY,
            3 => 0.0,
            4 => 1e300,
            5 => -1e-300,
            _ => f64::MIN_POSITIVE,
        }
    }
}

#[test]
fn random_hostile_input_gives_errors_never_panics() {
    // The same inputs the Python fuzz tests throw, on the Rust side: every outcome is an
    // `HpmError` or a working simulation whose failed steps keep the last good state.
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15, 0.0);
    let mut built = 0;
    let mut refused = 0;
    let mut step_failures = 0;
    for case in 0..3000 {
        // Clean cases, nearly clean ones and hostile ones.
        rng.1 = [0.0, 0.01, 0.2][case % 3];
        let dx = 0.1;
        let n = rng.below(30) as usize;
        let mut positions = Vec::with_capacity(n);
        for k in 0..n {
            let (i, j) = ((k % 6) as f64, (k / 6) as f64);
            let mut x = Vector::<2>::new(i * dx, j * dx);
            if rng.below(4) == 0 {
                let axis = rng.below(2) as usize;
                let jitter = x[0] + 0.03 * rng.uniform();
                x[axis] = rng.value(jitter);
            }
            if rng.1 > 0.0 && rng.below(20) == 0 && k > 0 {
                x = positions[k - 1];
            }
            positions.push(x);
        }
        let velocities = (0..n)
            .map(|_| Vector::<2>::new(rng.value(0.1), rng.value(-0.1)))
            .collect();
        let masses = (0..n).map(|_| rng.value(10.0)).collect();
        let kinds = (0..n)
            .map(|_| {
                if rng.below(5) == 0 {
                    Kind::Wall
                } else {
                    Kind::Fluid
                }
            })
            .collect();
        let mut cfg = Config::<2>::new(rng.value(dx), rng.value(1e-3));
        cfg.physics.support = rng.value(2.5);
        cfg.solver.step.tolerance = rng.value(1e-10);
        cfg.skin = rng.value(0.3);
        cfg.physics.gravity = Vector::<2>::new(0.0, rng.value(-9.81));
        let hostile = rng.1 > 0.1;
        let pick = |rng: &mut Rng, k: u64| if hostile { rng.below(k) as usize } else { 2 };
        cfg.solver.step.max_newton = [0, 1, 50, 100_000][pick(&mut rng, 4)];
        cfg.threads = [0, 1, 2, 5000][pick(&mut rng, 4)];
        if rng.below(3) == 0 {
            cfg.physics.free_surface = hpm_core::FreeSurface::Unilateral;
        }
        if rng.below(3) == 0 {
            cfg.solver.factor.linear_solver = hpm_core::LinearSolverKind::Cg;
        }
        let domain = if rng.below(3) == 0 {
            let hi = rng.value(1.2);
            match Domain::new(
                Vector::<2>::new(0.0, 0.0),
                Vector::<2>::new(hi, hi),
                [true, false],
            ) {
                Ok(d) => d,
                Err(HpmError::InvalidInput(_)) => {
                    refused += 1;
                    continue;
                }
                Err(e) => panic!("case {case}: wrong error {e:?}"),
            }
        } else {
            Domain::open()
        };
        let input = ParticleInput {
            positions,
            velocities,
            masses,
            kinds,
            volumes: None,
        };
        let mut sim = match Simulation::new(input, domain, cfg) {
            Ok(s) => s,
            Err(e) => {
                assert!(!e.to_string().is_empty(), "case {case}: empty message");
                refused += 1;
                continue;
            }
        };
        built += 1;
        for _ in 0..3 {
            let (q, v, step) = (sim.positions(), sim.velocities(), sim.step_count());
            match sim.step_once() {
                Ok(()) => assert!(sim
                    .positions()
                    .iter()
                    .all(|x| x.iter().all(|c| c.is_finite()))),
                Err(e) => {
                    assert!(e.to_string().contains("step"), "case {case}: {e}");
                    assert!(sim.positions() == q && sim.velocities() == v);
                    assert_eq!(sim.step_count(), step);
                    step_failures += 1;
                    break;
                }
            }
        }
    }
    println!("built {built}, refused {refused}, step failures {step_failures}");
    assert!(
        built > 20 && refused > 100,
        "the generator lost its variety"
    );
}

#[test]
fn reference_unilateral_mode_releases_a_particle_thrown_off_the_surface() {
    // A tank at rest; one surface particle is thrown upwards. With the reference densities
    // as bounds (ρ_i ≤ ρ0_i, λ_i ≥ 0) the particle leaves the surface as a free body
    // instead of dragging the fluid or making Newton's problem infeasible.
    let scene = StandingWave {
        spacing: 0.1,
        amplitude: 0.0,
        depth: 0.6,
        ..Default::default()
    };
    let (mut input, domain) = scene.build::<2>().unwrap();
    let top = (0..input.positions.len())
        .filter(|&i| input.kinds[i] == Kind::Fluid)
        .max_by(|&a, &b| input.positions[a][1].total_cmp(&input.positions[b][1]))
        .unwrap();
    input.velocities[top] = Vector::<2>::new(0.0, 3.0);
    let y0 = input.positions[top][1];
    let mut cfg = Config::<2>::new(0.1, 2e-3);
    cfg.physics.gravity[1] = -9.81;
    cfg.physics.free_surface = hpm_core::FreeSurface::ReferenceUnilateral;
    cfg.threads = 2;
    let mut sim = Simulation::new(input, domain, cfg).unwrap();
    // Every particle starts on its constraint: the initial densities are the bounds.
    assert!(sim.active_internal().iter().all(|&a| a));
    let rho0 = sim.rest_density_internal().to_vec();
    let k = sim.order().iter().position(|&i| i == top).unwrap();
    sim.advance(100).unwrap();
    let rho = sim.density_internal();
    let lam = sim.pressure_internal();
    // The Newton tolerance on 1 − ρ0/ρ (1e-10), doubled for rounding: measured 7.3e-11.
    for i in 0..sim.n_fluid() {
        assert!(rho[i] <= rho0[i] * (1.0 + 2e-10), "particle {i} compressed");
        assert!(lam[i] >= 0.0, "particle {i} pulls: λ = {}", lam[i]);
    }
    assert!(
        !sim.active_internal()[k],
        "the thrown particle is still bound"
    );
    // It flies off: the initial projection onto the constraint manifold shares its upward
    // momentum with its neighbours (all constraints are active at t = 0), and what it keeps
    // carries it well above the surface.
    let y = sim.positions_internal()[k][1];
    println!("rose {:.3} m", y - y0);
    assert!(y - y0 > 1.5 * scene.spacing, "rose only {:.3} m", y - y0);
    // The Newton tolerance (measured 9.5e-11).
    assert!(sim.history().iter().all(|d| d.residual_max <= 1e-10));
}
