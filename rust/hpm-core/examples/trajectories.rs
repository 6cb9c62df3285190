//! Trajectories and step rates of three reference runs, for checking that a change to the
//! core keeps the physics (same trajectories to round-off) and the speed:
//!
//! `cargo run --release --example trajectories -- OUT_DIR [THREADS] [WAVE_STEPS]`
//!
//! - `wave`: the paper's case (dx 0.01, dt 1e-3, support 2.5, planar bottom wall, the
//!   scenes' single-precision factor), `WAVE_STEPS` steps (default 200);
//! - `plate`: a compressible neo-Hookean cantilever (L 0.2 m, H 0.02 m, dx 2 mm, clamped
//!   over x < 0) in its first bending mode, 1 s;
//! - `block`: an incompressible neo-Hookean block set stretching (a divergence-free
//!   velocity), 400 steps;
//! - `coupled`: a sum of systems in one engine (a spinning fluid drop and a spinning
//!   incompressible rubber square, one Newton matrix), 400 steps.
//!
//! Each run writes `NAME.bin` (positions then momenta as little-endian f64) and prints
//! its steps per second; `compare` mode prints the largest differences between two folders:
//! `cargo run --release --example trajectories -- compare DIR_A DIR_B`.
use hpm_core::scenes::StandingWave;
use hpm_core::system::elastic::{BodyInput, Material, MaterialKind};
use hpm_core::{Config, Simulation, Vector};
use hpm_core::{ElasticConfig, ElasticSimulation};
use std::io::Write;
use std::time::Instant;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn write(dir: &str, name: &str, spacing: f64, q: &[Vector<2>], p: &[Vector<2>]) -> Res<()> {
    let mut f = std::fs::File::create(format!("{dir}/{name}.bin"))?;
    f.write_all(&spacing.to_le_bytes())?;
    f.write_all(&(q.len() as u64).to_le_bytes())?;
    for v in q.iter().chain(p) {
        for c in v.iter() {
            f.write_all(&c.to_le_bytes())?;
        }
    }
    Ok(())
}

fn wave(dir: &str, threads: usize, steps: u64) -> Res<()> {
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
    let t0 = Instant::now();
    sim.advance(steps)?;
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "wave: {steps} steps in {secs:.2} s ({:.1} ms/step), {} factorisations",
        1e3 * secs / steps as f64,
        sim.factorizations()
    );
    let p: Vec<Vector<2>> = sim.velocities();
    write(dir, "wave", scene.spacing, &sim.positions(), &p)
}

fn lattice(lo: (f64, f64), hi: (f64, f64), dx: f64) -> Vec<Vector<2>> {
    let nx = ((hi.0 - lo.0) / dx).round() as usize;
    let ny = ((hi.1 - lo.1) / dx).round() as usize;
    let mut out = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            out.push(Vector::<2>::new(
                lo.0 + (i as f64 + 0.5) * dx,
                lo.1 + (j as f64 + 0.5) * dx,
            ));
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn elastic(
    dir: &str,
    name: &str,
    threads: usize,
    input: BodyInput<2>,
    material: Material,
    dx: f64,
    dt: f64,
    steps: u64,
) -> Res<()> {
    let mut cfg = ElasticConfig::<2>::new(dx, dt);
    cfg.threads = threads;
    if let Ok(name) = std::env::var("INTEGRATOR") {
        cfg.solver.step.integrator = hpm_core::Integrator::parse(&name)?;
    }
    let mut sim = ElasticSimulation::new(input, material, cfg)?;
    let t0 = Instant::now();
    sim.run(steps)?;
    let secs = t0.elapsed().as_secs_f64();
    let e = sim.history();
    let (e0, e1) = (e[0].e_total, e[e.len() - 1].e_total);
    let worst = e.iter().map(|d| (d.e_total - e0).abs()).fold(0.0, f64::max);
    let residual = e.iter().map(|d| d.residual_max).fold(0.0, f64::max);
    println!(
        "{name}: {steps} steps in {secs:.2} s ({:.0} steps/s), energy {e0:.9e} -> {e1:.9e}, \
         max |E − E0|/E0 {:.2e}, max residual {residual:.2e}",
        steps as f64 / secs,
        worst / e0.abs()
    );
    write(dir, name, dx, sim.positions(), &sim.velocities())
}

fn plate(dir: &str, threads: usize) -> Res<()> {
    let dx = 0.002;
    let q = lattice((-0.05, -0.01), (0.2, 0.01), dx);
    let material = Material::new(MaterialKind::NeoHookean, 1000.0, 2.0e6, 0.3975)?;
    let k = 0.6 * std::f64::consts::PI / 0.2;
    let v: Vec<Vector<2>> = q
        .iter()
        .map(|x| {
            Vector::<2>::new(
                0.0,
                if x[0] > 0.0 {
                    2.0 * (k * x[0]).sin()
                } else {
                    0.0
                },
            )
        })
        .collect();
    let n = q.len();
    let input = BodyInput {
        prescribed: q.iter().map(|x| x[0] < 0.0).collect(),
        masses: vec![1000.0 * dx * dx; n],
        body: vec![0; n],
        velocities: v,
        positions: q,
    };
    let dt = 1e-5;
    let steps = std::env::var("PLATE_STEPS").map_or(Ok(100_000), |s| s.parse())?;
    elastic(dir, "plate", threads, input, material, dx, dt, steps)
}

fn block(dir: &str, threads: usize) -> Res<()> {
    let dx = 0.01;
    let q0 = lattice((0.0, 0.0), (0.2, 0.2), dx);
    let material = Material::new(MaterialKind::IncompressibleNeoHookean, 1000.0, 1.0e5, 0.5)?;
    // Released with a volume-preserving stretching velocity (x out, y in, about the centre).
    let v: Vec<Vector<2>> = q0
        .iter()
        .map(|x| Vector::<2>::new(0.5 * (x[0] - 0.1), -0.5 * (x[1] - 0.1)))
        .collect();
    let n = q0.len();
    let input = BodyInput {
        prescribed: vec![false; n],
        masses: vec![1000.0 * dx * dx; n],
        body: vec![0; n],
        velocities: v,
        positions: q0,
    };
    let dt = 2e-4;
    elastic(dir, "block", threads, input, material, dx, dt, 400)
}

fn coupled(dir: &str, threads: usize) -> Res<()> {
    use hpm_core::system::sum::Sum;
    use hpm_core::system::ConstrainedSystem;
    let dt = 2e-5;
    let mut cfg = Config::<2>::new(0.01, dt);
    cfg.threads = threads;
    let fluid = Simulation::new(
        hpm_core::scenes::spinning_drop(5, 0.01),
        hpm_core::Domain::open(),
        cfg,
    )?;
    let mut ecfg = ElasticConfig::<2>::new(0.01, dt);
    ecfg.threads = threads;
    let material = Material::new(MaterialKind::IncompressibleNeoHookean, 1000.0, 2.0e6, 0.5)?;
    let solid = ElasticSimulation::new(hpm_core::scenes::spinning_square(0.01), material, ecfg)?;
    let (fs, f_state, options, _, pool) = fluid.into_engine().into_parts();
    let (es, e_state, ..) = solid.into_engine().into_parts();
    let q = Sum::join_positions(&fs, &es, &f_state.q, &e_state.q);
    let fixed = f_state.q.len() - fs.n_mobile();
    let p = [f_state.p, e_state.p].concat();
    let active = [f_state.active, e_state.active].concat();
    let sum = Sum::new(fs, es, fixed, 0, &q)?;
    let mut sim = hpm_core::Engine::build(sum, q, p, active, options, dt, pool)?;
    let t0 = Instant::now();
    sim.advance(400)?;
    let secs = t0.elapsed().as_secs_f64();
    println!("coupled: 400 steps in {secs:.2} s");
    let s = sim.state();
    let np = s.p.len();
    write(dir, "coupled", 0.01, &s.q[..np], &s.p)
}

fn read(path: &str) -> Res<(f64, Vec<f64>)> {
    let b = std::fs::read(path)?;
    let f = |i: usize| f64::from_le_bytes(b[8 * i..8 * i + 8].try_into().unwrap());
    let n = b.len() / 8;
    Ok((f(0), (2..n).map(f).collect()))
}

fn compare(a: &str, b: &str) -> Res<()> {
    for name in ["wave", "plate", "block", "coupled"] {
        let (Ok((dx, x)), Ok((_, y))) = (
            read(&format!("{a}/{name}.bin")),
            read(&format!("{b}/{name}.bin")),
        ) else {
            println!("{name}: missing");
            continue;
        };
        let half = x.len() / 2;
        let dq = (0..half).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max);
        let dp = (half..x.len())
            .map(|i| (x[i] - y[i]).abs())
            .fold(0.0, f64::max);
        let vmax = (half..x.len()).map(|i| x[i].abs()).fold(0.0, f64::max);
        println!(
            "{name}: max |Δq| = {:.3e} dx, max |Δv| = {:.3e} of max |v|, bitwise {}",
            dq / dx,
            dp / vmax,
            x == y
        );
    }
    Ok(())
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("compare") {
        return compare(&args[2], &args[3]);
    }
    let dir = args
        .get(1)
        .ok_or("usage: trajectories OUT_DIR [THREADS] [WAVE_STEPS]")?;
    let threads: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(2);
    let steps: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(200);
    let only = std::env::var("ONLY").unwrap_or_default();
    std::fs::create_dir_all(dir)?;
    if only.is_empty() || only.contains("block") {
        block(dir, threads)?;
    }
    if only.is_empty() || only.contains("plate") {
        plate(dir, threads)?;
    }
    if only.is_empty() || only.contains("wave") {
        wave(dir, threads, steps)?;
    }
    if only.is_empty() || only.contains("coupled") {
        coupled(dir, threads)?;
    }
    Ok(())
}
