//! The hyperelastic particle solids (`hpm_core::elastic`) in motion: conservation, the
//! energy error's order (RATTLE, the Yoshida composition), J = 1 for the incompressible
//! material, reversibility, the exact Newton fallback, clamped and prescribed particles.

use hpm_core::system::elastic::MaterialKind;
use hpm_core::{ElasticConfig, ElasticSimulation, Integrator, Vector};
mod common;

use common::elastic::{block, input, material, spinning, KINDS};

#[test]
fn free_body_conserves_linear_and_angular_momentum() {
    for kind in KINDS {
        let mut sim = spinning::<2>(kind, 8, 2e-5);
        sim.run(200).unwrap();
        let h = sim.history();
        let (a, b) = (&h[0], &h[h.len() - 1]);
        let l0 = a.angular_momentum[2];
        let rel = (b.angular_momentum[2] - l0).abs() / l0.abs();
        // Round-off: measured 2.1e-16 to 4.1e-16 of L, and 8.7e-17 to 6.1e-16 of |p|.
        assert!(rel < 1e-13, "{kind:?}: angular momentum drift {rel:.2e}");
        let p_scale = a.momentum[0].abs() + a.momentum[1].abs();
        for ax in 0..2 {
            let dp = (b.momentum[ax] - a.momentum[ax]).abs();
            assert!(
                dp < 1e-13 * p_scale,
                "{kind:?}: momentum[{ax}] drift {dp:.2e}"
            );
        }
        // The body did deform (the test is not trivially rigid): the strain energy reaches
        // 0.020 (St Venant–Kirchhoff, neo-Hookean) and 0.013 (incompressible) of the kinetic.
        assert!(h.iter().map(|d| d.e_strain).fold(0.0, f64::max) > 4e-3 * b.e_kinetic);
    }
    let mut sim = spinning::<3>(MaterialKind::NeoHookean, 4, 2e-5);
    sim.run(100).unwrap();
    let h = sim.history();
    let (a, b) = (&h[0], &h[h.len() - 1]);
    let rel = (b.angular_momentum[2] - a.angular_momentum[2]).abs() / a.angular_momentum[2].abs();
    // Round-off: measured 3.4e-16.
    assert!(rel < 1e-13, "3D angular momentum drift {rel:.2e}");
}

fn max_energy_error<const D: usize>(kind: MaterialKind, dt: f64, t_end: f64) -> f64 {
    let mut sim = spinning::<D>(kind, 6, dt);
    sim.run((t_end / dt).round() as u64).unwrap();
    let h = sim.history();
    let e0 = h[0].e_total;
    h.iter().map(|d| (d.e_total - e0).abs()).fold(0.0, f64::max)
}

#[test]
fn energy_error_is_second_order_in_dt() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let t = 4e-3;
        let e1 = max_energy_error::<2>(kind, 4e-5, t);
        let e2 = max_energy_error::<2>(kind, 2e-5, t);
        let ratio = e1 / e2;
        // Measured: 6.30e-5 / 1.56e-5 = 4.03 (neo-Hookean), 1.52e-5 / 3.78e-6 = 4.02
        // (incompressible).
        assert!(
            (3.2..4.8).contains(&ratio),
            "{kind:?}: energy errors {e1:.3e}, {e2:.3e}, ratio {ratio:.2}"
        );
    }
}

#[test]
fn incompressible_material_keeps_j_at_one_every_step() {
    let mut sim = spinning::<2>(MaterialKind::IncompressibleNeoHookean, 8, 2e-5);
    assert!(sim.has_constraints());
    let tol = sim.config().solver.step.tolerance;
    // The Newton tolerance: measured 7.8e-11 at most over the steps, |J − 1| 3.5e-12 at the
    // end.
    sim.run(150).unwrap();
    for d in sim.history() {
        assert!(
            d.residual_max <= tol,
            "step {}: |J − 1| = {:.2e}",
            d.step,
            d.residual_max
        );
    }
    let worst = sim
        .jacobians()
        .iter()
        .map(|j| (j - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst <= tol);
    // The compressible model under the same motion changes volume by far more.
    let mut c = spinning::<2>(MaterialKind::NeoHookean, 8, 2e-5);
    assert!(!c.has_constraints());
    assert_eq!(c.matrix_stats(), (0, 0, 0));
    c.run(150).unwrap();
    let dev = c
        .history()
        .iter()
        .map(|d| (d.min_jacobian - 1.0).abs())
        .fold(0.0, f64::max);
    // Measured: 1.8e-3.
    assert!(dev > 6e-4, "compressible |J−1| {dev:.2e}");
}

#[test]
fn clamped_particles_stay_and_prescribed_ones_move() {
    let dx = 0.01;
    let q0 = block::<2>([8, 3], dx, Vector::<2>::zeros());
    let mut inp = input(q0.clone(), dx, |x| {
        Vector::<2>::new(0.0, if x[0] < 0.02 { 0.0 } else { 0.5 })
    });
    for (k, x) in q0.iter().enumerate() {
        inp.prescribed[k] = x[0] < 0.02 || x[0] > 0.07;
        if x[0] > 0.07 {
            inp.velocities[k] = Vector::<2>::new(0.1, 0.0);
        }
    }
    let mut cfg = ElasticConfig::<2>::new(dx, 1e-5);
    cfg.physics.gravity = Vector::<2>::new(0.0, -9.81);
    let mut sim =
        ElasticSimulation::new(inp, material(MaterialKind::StVenantKirchhoff), cfg).unwrap();
    sim.run(100).unwrap();
    for (k, x) in q0.iter().enumerate() {
        let y = sim.positions()[k];
        if x[0] < 0.02 {
            assert_eq!(y, *x, "clamped particle {k} moved");
        } else if x[0] > 0.07 {
            // Round-off: measured 9.7e-17 m.
            assert!((y - (x + Vector::<2>::new(0.1 * sim.time(), 0.0))).amax() < 1e-15);
        }
    }
}

#[test]
fn reversing_the_momenta_retraces_the_trajectory() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let mut sim = spinning::<2>(kind, 6, 2e-5);
        let q0 = sim.positions().to_vec();
        sim.run(100).unwrap();
        let moved = sim
            .positions()
            .iter()
            .zip(&q0)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        sim.reverse_momenta();
        sim.run(100).unwrap();
        let back = sim
            .positions()
            .iter()
            .zip(&q0)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        // Verlet is reversible to rounding (measured 5.4e-15 of the distance moved); RATTLE
        // to the Newton tolerance (measured 3.5e-11).
        let bound = if sim.has_constraints() {
            1.1e-10
        } else {
            1e-12
        };
        assert!(
            back < bound * moved,
            "{kind:?}: moved {moved:.2e}, back {back:.2e}"
        );
    }
}

#[test]
fn exact_newton_fallback_converges_to_the_same_solution() {
    let run = |after: usize| {
        let dx = 0.01;
        let q0 = block::<2>([6, 6], dx, Vector::<2>::repeat(-0.03));
        let inp = input(q0, dx, |x| {
            Vector::<2>::new(-40.0 * x[1] + 8.0 * x[0], 40.0 * x[0])
        });
        let mut cfg = ElasticConfig::<2>::new(dx, 2e-4);
        cfg.solver.step.exact_newton_after = after;
        cfg.threads = 1;
        let mut sim =
            ElasticSimulation::new(inp, material(MaterialKind::IncompressibleNeoHookean), cfg)
                .unwrap();
        sim.run(20).unwrap();
        let h = sim.history();
        let iters: u32 = h.iter().map(|d| d.newton_iterations).sum();
        // The Newton tolerance (measured 9.0e-11 quasi-Newton, 3.9e-12 exact).
        assert!(h.iter().all(|d| d.residual_max <= 1e-10));
        (sim.positions().to_vec(), iters)
    };
    let (q_quasi, it_quasi) = run(1000);
    let (q_exact, it_exact) = run(0);
    eprintln!("newton iterations over 20 steps: quasi {it_quasi}, exact {it_exact}");
    let diff = q_quasi
        .iter()
        .zip(&q_exact)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    // Same constraint manifold point up to the Newton tolerance (1e-10 on J, some 1e-12 m
    // at dx = 0.01): measured 1.4e-12 m.
    assert!(diff < 4e-12, "positions differ by {diff:.2e}");
    assert!(
        it_exact < it_quasi,
        "exact {it_exact} vs quasi {it_quasi} iterations"
    );
}

fn energy_error_with(kind: MaterialKind, dt: f64, t_end: f64, integrator: Integrator) -> f64 {
    let dx = 0.01;
    let n = 6;
    let side = n as f64 * dx;
    let q0 = block::<2>([n; 2], dx, Vector::<2>::repeat(-0.5 * side));
    let inp = input(q0, dx, |x| {
        Vector::<2>::new(-20.0 * x[1] + 0.3 + 5.0 * x[0], 20.0 * x[0] - 0.1)
    });
    let mut cfg = ElasticConfig::<2>::new(dx, dt);
    cfg.threads = 2;
    cfg.solver.step.integrator = integrator;
    let mut sim = ElasticSimulation::new(inp, material(kind), cfg).unwrap();
    sim.run((t_end / dt).round() as u64).unwrap();
    let h = sim.history();
    let e0 = h[0].e_total;
    // The Newton tolerance (measured 9.9e-11 at most; 0 without constraints).
    for d in h {
        assert!(
            d.residual_max <= 1e-10,
            "{kind:?}: |J − 1| {:.2e}",
            d.residual_max
        );
    }
    h.iter().map(|d| (d.e_total - e0).abs()).fold(0.0, f64::max) / e0.abs()
}

/// The solids run on the same integrator as the fluid: the fourth-order composition and
/// Anderson-mixed Newton come with it (Störmer–Verlet for the compressible material,
/// RATTLE for the incompressible one).
#[test]
fn the_yoshida_composition_is_fourth_order_for_solids() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let t = 4e-3;
        let r = energy_error_with(kind, 4e-5, t, Integrator::Rattle);
        let y1 = energy_error_with(kind, 4e-5, t, Integrator::Yoshida4);
        let y2 = energy_error_with(kind, 2e-5, t, Integrator::Yoshida4);
        println!("{kind:?}: rattle {r:.3e}, yoshida4 {y1:.3e} and {y2:.3e} (dt/2)");
        // Measured: 2.8e-6 against 1.0e-4 (neo-Hookean, 0.027), 1.5e-7 against 2.5e-5
        // (incompressible, 0.0062); ratios at dt/2: 17.1 and 16.3.
        let share = if kind == MaterialKind::NeoHookean {
            0.08
        } else {
            0.02
        };
        assert!(
            y1 < share * r,
            "{kind:?}: yoshida4 {y1:.3e} against rattle {r:.3e}"
        );
        let ratio = y1 / y2;
        assert!(
            (10.0..24.0).contains(&ratio),
            "{kind:?}: yoshida4 energy errors {y1:.3e}, {y2:.3e}, ratio {ratio:.2}"
        );
    }
}
