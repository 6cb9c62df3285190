//! Quick driver: `cargo bench -p hpm-core --bench standing_wave -- DX DT T_END [SUPPORT]
//! [KERNEL]`.
use hpm_core::scenes::StandingWave;
use hpm_core::{Config, KernelKind, Simulation, Vector};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes `--bench` after the arguments; it is not one of them.
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let dx: f64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(0.04);
    let dt: f64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1e-3);
    let t_end: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(1.0);
    let support: f64 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(2.5);
    let kernel = KernelKind::parse(args.get(5).map(|s| s.as_str()).unwrap_or("wendland_c2"))?;
    let planar = args.get(6).map(|s| s == "planar").unwrap_or(true);
    let solver =
        hpm_core::LinearSolverKind::parse(args.get(7).map(|s| s.as_str()).unwrap_or("cholesky"))?;
    let scene = StandingWave {
        spacing: dx,
        wall_layers: support.ceil() as usize,
        ..Default::default()
    };
    let (mut input, domain) = scene.build::<2>()?;
    let mut walls = Vec::new();
    if planar {
        walls = scene.planar_bottom(&mut input);
    }
    let mut cfg = Config::<2>::new(dx, dt);
    cfg.physics.gravity = Vector::<2>::new(0.0, -9.81);
    cfg.physics.support = support;
    cfg.physics.kernel = kernel;
    cfg.solver.factor.linear_solver = solver;
    if let Ok(v) = std::env::var("HPM_REFACTOR_NEWTON") {
        cfg.solver.factor.refactor_newton = v.parse()?;
    }
    if let Ok(v) = std::env::var("HPM_SINGLE_SOLVES") {
        cfg.solver.factor.single_precision_solves = v == "1";
    }
    if let Ok(v) = std::env::var("HPM_SINGLE_FACTOR") {
        cfg.solver.factor.single_precision_factor = v == "1";
    }
    if let Ok(v) = std::env::var("HPM_SYMBOLIC_REUSE") {
        cfg.solver.factor.symbolic_reuse = v.parse()?;
    }
    if let Ok(v) = std::env::var("HPM_REFACTOR_CG") {
        cfg.solver.factor.refactor_cg = v.parse()?;
    }
    if let Ok(v) = std::env::var("HPM_INTEGRATOR") {
        cfg.solver.step.integrator = hpm_core::Integrator::parse(&v)?;
    }
    if let Ok(v) = std::env::var("HPM_ANDERSON") {
        cfg.solver.step.anderson = v.parse()?;
    }
    if let Ok(v) = std::env::var("HPM_ORDERING") {
        cfg.solver.factor.ordering = hpm_core::FactorOrdering::parse(&v)?;
    }
    if let Ok(v) = std::env::var("HPM_PROJ_TOL") {
        cfg.solver.factor.projection_tolerance = v.parse()?;
    }
    if let Ok(v) = std::env::var("HPM_THREADS") {
        cfg.threads = v.parse()?;
    }
    if let Ok(v) = std::env::var("HPM_SKIN") {
        cfg.skin = v.parse()?;
    }
    let t0 = std::time::Instant::now();
    let mut sim = Simulation::with_planar_walls(input, domain, cfg, walls)?;
    println!(
        "particles {} fluid {} matrix {:?}",
        sim.n_particles(),
        sim.n_fluid(),
        sim.matrix_stats()
    );
    if let Some((pieces, top)) = sim.factor_flops() {
        println!("factor flops: pieces {pieces:.3e} top {top:.3e}");
    }
    let steps = (t_end / dt).round() as u64;
    let e0 = sim.history()[0].e_total;
    let wave_energy = 1000.0 * 9.81 * 0.01 * 2.0 / 4.0;
    for s in 0..steps {
        sim.step_once()?;
        if std::env::var("HPM_TRACE").is_ok() {
            let d = sim.history().last().unwrap();
            println!(
                "step {} newton {} solver {} res {:.2e} rebuilt {} fact {}",
                d.step,
                d.newton_iterations,
                d.solver_iterations,
                d.residual_max,
                d.rebuilt,
                sim.factorizations()
            );
        }
        if (s + 1) % (steps / 20).max(1) == 0 {
            let d = sim.history().last().unwrap();
            println!(
                "t={:.3} dE/Ew={:+.3e} newton={} res={:.1e} px={:+.1e} rebuilt={}",
                d.time,
                (d.e_total - e0) / wave_energy,
                d.newton_iterations,
                d.residual_max,
                d.momentum[0],
                sim.rebuilds()
            );
        }
    }
    let h = &sim.history()[1..];
    let newton: u64 = h.iter().map(|d| d.newton_iterations as u64).sum();
    let solver: u64 = h.iter().map(|d| d.solver_iterations as u64).sum();
    println!(
        "wall {:.2}s factorizations {} (single fallbacks {}) analyses {} newton {} solver {} timers {:?}",
        t0.elapsed().as_secs_f64(),
        sim.factorizations(),
        sim.single_factor_fallbacks(),
        sim.symbolic_analyses(),
        newton,
        solver,
        sim.timers()
    );
    Ok(())
}
