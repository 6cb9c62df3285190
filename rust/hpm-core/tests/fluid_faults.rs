//! Failure semantics: a failed Newton step names the step and keeps the last good state, a
//! composition is rolled back, bad input is rejected with named errors, and random hostile
//! input gives errors, never panics.

use hpm_core::scenes::StandingWave;
mod common;

use common::spinning_drop;
use hpm_core::{Config, Domain, HpmError, Kind, ParticleInput, Simulation, Vector};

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
