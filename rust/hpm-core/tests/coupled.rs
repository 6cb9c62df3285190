//! A sum of systems under the one integrator: a spinning fluid drop and a spinning
//! incompressible rubber square in one engine (one state, one Newton matrix).

mod common;

use common::spinning_drop;
use hpm_core::system::elastic::ElasticSystem;
use hpm_core::system::elastic::{Material, MaterialKind};
use hpm_core::system::fluid::FluidSystem;
use hpm_core::system::sum::Sum;
use hpm_core::system::ConstrainedSystem;
use hpm_core::Engine;
use hpm_core::{Config, Domain, Integrator, Simulation};
use hpm_core::{ElasticConfig, ElasticSimulation};

type Coupled = Engine<Sum<FluidSystem<2>, ElasticSystem<2>, 2>, 2>;

const DT: f64 = 2e-5;

fn coupled(threads: usize, integrator: Integrator) -> Coupled {
    let mut cfg = Config::<2>::new(0.01, DT);
    cfg.threads = threads;
    cfg.solver.step.integrator = integrator;
    let fluid = Simulation::new(spinning_drop(5, 0.01), Domain::open(), cfg).unwrap();
    let mut ecfg = ElasticConfig::<2>::new(0.01, DT);
    ecfg.threads = threads;
    let material =
        Material::new(MaterialKind::IncompressibleNeoHookean, 1000.0, 2.0e6, 0.5).unwrap();
    let solid =
        ElasticSimulation::new(hpm_core::scenes::spinning_square(0.01), material, ecfg).unwrap();
    let (fs, f_state, options, _, pool) = fluid.into_engine().into_parts();
    let (es, e_state, ..) = solid.into_engine().into_parts();
    let q = Sum::join_positions(&fs, &es, &f_state.q, &e_state.q);
    let fixed = f_state.q.len() - fs.n_mobile();
    let p = [f_state.p, e_state.p].concat();
    let active = [f_state.active, e_state.active].concat();
    let sum = Sum::new(fs, es, fixed, 0, &q).unwrap();
    Engine::build(sum, q, p, active, options, DT, pool).unwrap()
}

#[test]
fn a_sum_of_a_fluid_and_a_solid_keeps_both_constraints_energy_and_momenta() {
    let mut sim = coupled(2, Integrator::Rattle);
    sim.advance(100).unwrap();
    let h = sim.history();
    let ((f0, e0), (f1, e1)) = (&h[0], h.last().unwrap());
    let total = |f: &hpm_core::StepDiagnostics,
                 e: &hpm_core::system::elastic::ElasticDiagnostics| {
        f.e_total + e.e_total
    };
    let de = (total(f1, e1) - total(f0, e0)).abs() / (f0.e_kinetic + e0.e_kinetic);
    // Measured: 1.35e-9 of the kinetic energy over 100 steps.
    assert!(de < 4e-9, "energy error {de:.2e}");
    // The Newton tolerance (measured 2.2e-14 for the fluid, 1.0e-10 for the solid).
    for (f, e) in h {
        assert!(
            f.residual_max <= 1e-10,
            "fluid residual {:.2e}",
            f.residual_max
        );
        assert!(
            e.residual_max <= 1e-10,
            "solid |J − 1| {:.2e}",
            e.residual_max
        );
    }
    // The two do not interact: each keeps its own angular momentum (round-off: measured
    // 3.3e-16 for the drop, 7.1e-15 for the square).
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs();
    assert!(rel(f0.angular_momentum[2], f1.angular_momentum[2]) < 1e-13);
    assert!(rel(e0.angular_momentum[2], e1.angular_momentum[2]) < 1e-12);
    // One Newton matrix holds both blocks.
    let (rows, _, _) = sim.matrix_stats();
    assert_eq!(rows, sim.system().a.n_constraints() + 36);
}

#[test]
fn a_coupled_run_does_not_depend_on_the_thread_count_and_resumes_bit_for_bit() {
    for integrator in [Integrator::Rattle, Integrator::Yoshida4] {
        let mut one = coupled(1, integrator);
        let mut two = coupled(2, integrator);
        // The same calls on both (where a call ends, the deferred projection is made).
        one.advance(20).unwrap();
        one.advance(20).unwrap();
        two.advance(20).unwrap();
        let saved = two.checkpoint_with(0, Vec::new());
        two.advance(20).unwrap();
        assert_eq!(one.state(), two.state(), "{integrator:?}: threads");
        let mut resumed = coupled(2, integrator);
        resumed.check_checkpoint(&saved).unwrap();
        resumed.restore_checkpoint(&saved).unwrap();
        resumed.advance(20).unwrap();
        assert_eq!(resumed.state(), two.state(), "{integrator:?}: resume");
    }
}
