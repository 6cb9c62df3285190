//! The core repulsion: its force is the exact gradient of its energy, the smooth profile
//! keeps energy through near coincidences, and it parts close particles.

use hpm_core::geometry::neighbors::NeighborList;
use hpm_core::system::fluid::{CoreRepulsion, FluidModel};
mod common;

use common::spinning_drop;
use hpm_core::{Config, Domain, Kernel, KernelKind, Simulation, Vector};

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
