//! Conservation and the integrators on the fluid: momentum and angular momentum of a free
//! drop, bounded energy without drift (2D and 3D), RATTLE's and the composition's order,
//! reversibility.

use hpm_core::scenes::StandingWave;
mod common;

use common::{spinning_drop, standing_wave_sim};
use hpm_core::{Config, Domain, KernelKind, Simulation, Vector};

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
