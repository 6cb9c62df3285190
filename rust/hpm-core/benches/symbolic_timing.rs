//! The symbolic analyses of the paper's case as the engine times them: `cargo bench -p
//! hpm-core --bench symbolic_timing -- [THREADS] [STEPS]` (the `wave` run of the
//! `trajectories` example:
//! dx 0.01, dt 1e-3, support 2.5, planar bottom wall, single-precision factor; defaults 2
//! threads, 100 steps). Prints the number of symbolic analyses, their mean wall time (the
//! phase timer `symbolic_analysis`: the pattern, the ordering and `Cholesky::analyse`), and
//! the factorisation and total time per step.
use hpm_core::scenes::StandingWave;
use hpm_core::{Config, Simulation, Vector};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes `--bench` after the arguments; it is not one of them.
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let threads: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(2);
    let steps: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(100);
    let scene = StandingWave {
        wall_layers: 3,
        ..Default::default()
    };
    let (mut input, domain) = scene.build::<2>()?;
    let walls = scene.planar_bottom(&mut input);
    let mut cfg = Config::<2>::new(scene.spacing, 1e-3);
    cfg.physics.gravity = Vector::<2>::new(0.0, -9.81);
    cfg.solver.factor.single_precision_factor = true;
    cfg.threads = threads;
    let mut sim = Simulation::with_planar_walls(input, domain, cfg, walls)?;
    sim.advance(steps)?;
    let t = sim.timers();
    let k = sim.symbolic_analyses();
    println!(
        "{steps} steps, {k} symbolic analyses: {:.1} ms each ({:.1} ms per step); \
         factorisation {:.1} ms per step, total {:.1} ms per step",
        1e3 * t.symbolic_analysis / k.max(1) as f64,
        1e3 * t.symbolic_analysis / steps as f64,
        1e3 * t.factorization / steps as f64,
        1e3 * t.total / steps as f64,
    );
    Ok(())
}
