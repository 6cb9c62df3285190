//! Bit-for-bit reproducibility: restored checkpoints (also across symbolic reuse), refused
//! checkpoints of another scene, and independence of the thread count.

use hpm_core::scenes::StandingWave;
mod common;

use common::dam_break;
use hpm_core::{Config, HpmError, Simulation};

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
