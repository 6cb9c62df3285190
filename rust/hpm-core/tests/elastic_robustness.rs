//! The hyperelastic particle solids (`hpm_core::elastic`) as a program: a resumed run is
//! bitwise identical and independent of the thread count, a failed step restores the last
//! good state, and bad input is rejected.

use hpm_core::system::elastic::{BodyInput, MaterialKind};
use hpm_core::{ElasticConfig, ElasticSimulation, HpmError, Vector};
mod common;

use common::elastic::{block, input, material, spinning, spinning_with};

#[test]
fn resumed_run_is_bitwise_identical_and_thread_count_does_not_matter() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let mut a = spinning::<2>(kind, 6, 2e-5);
        a.run(30).unwrap();
        let saved = a.state().clone();
        a.run(30).unwrap();
        let mut b = spinning::<2>(kind, 6, 2e-5);
        b.load_state(saved).unwrap();
        b.run(30).unwrap();
        assert_eq!(a.state(), b.state(), "{kind:?} resume");
        let mut c = spinning_with::<2>(kind, 6, 2e-5, 2);
        let mut one = spinning_with::<2>(kind, 6, 2e-5, 1);
        one.run(60).unwrap();
        c.run(60).unwrap();
        assert_eq!(one.state().q, c.state().q, "{kind:?} threads");
    }
}

#[test]
fn failed_step_restores_the_last_good_state() {
    let dx = 0.01;
    let q0 = block::<2>([5, 5], dx, Vector::<2>::zeros());
    // A violent compression with a huge step inverts particles.
    let inp = input(q0, dx, |x| Vector::<2>::new(-2.0e4 * x[0], 0.0));
    let mut sim = ElasticSimulation::new(
        inp,
        material(MaterialKind::NeoHookean),
        ElasticConfig::new(dx, 1e-4),
    )
    .unwrap();
    let before = sim.state().clone();
    let err = sim.step_once().unwrap_err();
    assert!(matches!(err, HpmError::NonFinite { .. }), "{err}");
    assert_eq!(sim.state(), &before);
    assert_eq!(sim.history().len(), 1);
}

#[test]
fn rejects_bad_input() {
    let dx = 0.01;
    let q0 = block::<2>([3, 3], dx, Vector::<2>::zeros());
    let good = input(q0.clone(), dx, |_| Vector::<2>::zeros());
    let m = material(MaterialKind::NeoHookean);
    let cfg = ElasticConfig::<2>::new(dx, 1e-5);
    let bad = |inp: BodyInput<2>, cfg: ElasticConfig<2>| {
        matches!(
            ElasticSimulation::new(inp, m, cfg),
            Err(HpmError::InvalidInput(_))
        )
    };
    let mut i = good.clone();
    i.positions[2][0] = f64::NAN;
    assert!(bad(i, cfg.clone()));
    let mut i = good.clone();
    i.masses[0] = 0.0;
    assert!(bad(i, cfg.clone()));
    let mut i = good.clone();
    i.body.pop();
    assert!(bad(i, cfg.clone()));
    assert!(bad(BodyInput::default(), cfg.clone()));
    let mut c = cfg.clone();
    c.dt = 0.0;
    assert!(bad(good.clone(), c));
    let mut c = cfg.clone();
    c.physics.hourglass = -1.0;
    assert!(bad(good.clone(), c));
    // An isolated particle has no deformation gradient.
    let mut i = good.clone();
    i.positions[0] = Vector::<2>::new(5.0, 5.0);
    assert!(bad(i, cfg));
}
