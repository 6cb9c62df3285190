//! The pressure as users see it: the kernel-smoothed multipliers beside the raw ones
//! (`hpm_core::system::fluid::pressure`).

mod common;

use hpm_core::scenes::StandingWave;
use hpm_core::system::ConstrainedSystem;
use hpm_core::{Config, Kind, Simulation, Vector};

const RHO: f64 = 1000.0;
const G: f64 = 9.81;

/// The standing-wave tank (periodic in x), with a planar bottom wall or wall particles;
/// its fluid lattice jittered by up to ±`jitter`/2 spacings (a fixed pseudo-random
/// sequence).
fn tank(scene: &StandingWave, dt: f64, planar: bool, threads: usize, jitter: f64) -> Simulation<2> {
    let (mut input, domain) = scene.build::<2>().expect("scene");
    let mut seed = 12345u64;
    for (x, k) in input.positions.iter_mut().zip(&input.kinds) {
        if *k == Kind::Fluid {
            for a in 0..2 {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                x[a] += jitter * scene.spacing * u;
            }
        }
    }
    let walls = if planar {
        common::planar_bottom(&mut input, scene)
    } else {
        Vec::new()
    };
    let mut cfg = Config::<2>::new(scene.spacing, dt);
    cfg.physics.gravity[1] = -G;
    cfg.threads = threads;
    Simulation::with_planar_walls(input, domain, cfg, walls).expect("simulation")
}

/// The fluid neighbours of each fluid particle within the support (itself excluded), by
/// brute force over the minimum images.
fn neighbours(sim: &Simulation<2>) -> Vec<Vec<usize>> {
    let q = sim.positions_internal();
    let (nm, r) = (sim.n_fluid(), sim.kernel().radius());
    (0..nm)
        .map(|i| {
            (0..nm)
                .filter(|&j| j != i && sim.domain().min_image(q[j] - q[i]).norm() < r)
                .collect()
        })
        .collect()
}

/// RMS over `which` of `x_i − mean_j x_j` over the neighbours `j` of `i`: the
/// particle-to-particle (checkerboard) part of `x`; a linear field has none in a symmetric
/// neighbourhood.
fn checkerboard(x: &[f64], nb: &[Vec<usize>], which: &[usize]) -> f64 {
    let ss: f64 = which
        .iter()
        .map(|&i| {
            let mean = nb[i].iter().map(|&j| x[j]).sum::<f64>() / nb[i].len() as f64;
            (x[i] - mean).powi(2)
        })
        .sum();
    (ss / which.len() as f64).sqrt()
}

#[test]
fn smoothed_pressure_is_hydrostatic_and_free_of_the_checkerboard() {
    // A still tank 15 rows deep and 10 columns wide (periodic in x), with a planar bottom
    // wall and with wall particles, relaxed and then stepped 20 times at rest.
    let scene = StandingWave {
        spacing: 0.05,
        amplitude: 0.0,
        depth: 0.75,
        wavelength: 0.5,
        wall_layers: 3,
        ..Default::default()
    };
    for planar in [true, false] {
        // The square lattice under hydrostatic pressure is an unstable equilibrium
        // (`docs/method.md`): jittered by ±0.025 spacings, relaxed by kinetic damping and
        // brought to rest, a representative one.
        let mut sim = tank(&scene, 2e-3, planar, 2, 0.05);
        sim.relax(300).expect("relaxation");
        sim.zero_momenta();
        sim.advance(20).expect("steps");
        let q = sim.positions_internal();
        let lam = sim.pressure_internal().to_vec();
        let smooth = sim.pressure_smoothed_internal().expect("smoothed");
        assert_eq!(smooth.len(), sim.n_fluid());
        assert!(smooth.iter().all(|p| p.is_finite()));
        // The interior: a support radius away from the surface (y = 0, half a spacing
        // above the top row) and from the bottom (y = −depth).
        let r = sim.kernel().radius();
        let interior: Vec<usize> = (0..sim.n_fluid())
            .filter(|&i| q[i][1] < -r && q[i][1] > -scene.depth + r)
            .collect();
        let rho_g_h = RHO * G * scene.depth;
        let err = |p: &[f64]| {
            interior
                .iter()
                .map(|&i| (p[i] + RHO * G * q[i][1]).abs())
                .fold(0.0, f64::max)
                / rho_g_h
        };
        let (err_raw, err_smooth) = (err(&lam), err(&smooth));
        let nb = neighbours(&sim);
        let (cb_raw, cb_smooth) = (
            checkerboard(&lam, &nb, &interior),
            checkerboard(&smooth, &nb, &interior),
        );
        println!(
            "planar={planar}: {} interior particles; max |p − ρg depth|/ρgh: smoothed \
             {err_smooth:.3e}, raw {err_raw:.3e}; checkerboard RMS: raw {cb_raw:.1} Pa, \
             smoothed {cb_smooth:.1} Pa, ratio {:.3}",
            interior.len(),
            cb_smooth / cb_raw
        );
        // Measured: smoothed 0.073 (planar wall) and 0.075 (wall particles) of ρgh at
        // most; raw λ 0.31 and 0.39.
        assert!(
            err_smooth < 0.22,
            "smoothed pressure off hydrostatic by {err_smooth} ρgh"
        );
        assert!(
            err_raw > 3.0 * err_smooth,
            "raw {err_raw}, smoothed {err_smooth}"
        );
        // Measured: raw 698 and 766 Pa, smoothed 119 and 133 Pa, ratios 0.170 and 0.174
        // (one Shepard pass of the Wendland C2 kernel at 2.5 spacings passes 0.197 of the
        // perfect lattice's row-alternating mode).
        assert!(
            cb_smooth < 0.25 * cb_raw,
            "checkerboard: raw {cb_raw}, smoothed {cb_smooth}"
        );
    }
}

#[test]
fn smoothed_pressure_does_not_depend_on_the_thread_count_or_on_stale_lists() {
    // A moving standing wave with wall particles.
    let scene = StandingWave {
        spacing: 0.1,
        ..Default::default()
    };
    let run = |threads: usize| {
        let mut sim = tank(&scene, 4e-3, false, threads, 0.0);
        sim.advance(40).expect("steps");
        let p = sim.pressure_smoothed_internal().expect("smoothed");
        (sim, p)
    };
    let (sim, a) = run(1);
    let (_, b) = run(2);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&a),
        bits(&b),
        "smoothed pressure differs between 1 and 2 threads"
    );
    // Positions the lists no longer cover (each fluid particle moved by up to ±0.8
    // spacings, past the list margin): the result equals the average over every fluid
    // particle in index order, bit for bit.
    let sys = sim.system();
    let nm = sim.n_fluid();
    let mut q = sim.positions_internal().to_vec();
    for (i, x) in q[..nm].iter_mut().enumerate() {
        let t = i as f64;
        *x = sim
            .domain()
            .wrap(*x + Vector::<2>::new((1.3 * t).sin(), (0.7 * t).cos()) * (0.8 * scene.spacing));
    }
    assert!(sys.list_displacement(&q) > sys.list_margin());
    let lam = sim.pressure_internal();
    let mut got = vec![0.0; nm];
    sys.smoothed_pressure(&q, lam, &mut got).expect("smoothed");
    let (k, dom, vol) = (sim.kernel(), sim.domain(), &sys.model.volume);
    let want: Vec<f64> = (0..nm)
        .map(|i| {
            let (mut num, mut den) = (0.0, 0.0);
            for j in 0..nm {
                let r2 = dom.min_image(q[j] - q[i]).norm_squared();
                if !k.beyond_sq(r2) {
                    let vw = vol[j] * k.value(r2.sqrt());
                    num += vw * lam[j];
                    den += vw;
                }
            }
            num / den
        })
        .collect();
    assert_eq!(bits(&got), bits(&want), "stale lists");
}

#[test]
fn smoothed_pressure_runs_on_the_same_code_path_in_3d() {
    // A still slab, periodic in x and z, over wall particles.
    let scene = StandingWave {
        spacing: 0.1,
        amplitude: 0.0,
        depth: 0.8,
        wavelength: 0.7,
        slab_layers: 7,
        ..Default::default()
    };
    let (input, domain) = scene.build::<3>().expect("scene");
    let mut cfg = Config::<3>::new(scene.spacing, 4e-3);
    cfg.physics.gravity[1] = -G;
    cfg.threads = 2;
    let mut sim = Simulation::new(input, domain, cfg).expect("simulation");
    sim.advance(5).expect("steps");
    let q = sim.positions_internal();
    let smooth = sim.pressure_smoothed_internal().expect("smoothed");
    // A constant multiplier field is reproduced to round-off (the Shepard normalisation).
    let sys = sim.system();
    let mut flat = vec![0.0; sim.n_fluid()];
    sys.smoothed_pressure(q, &vec![1234.5; sim.n_fluid()], &mut flat)
        .expect("smoothed");
    let dev = flat.iter().map(|p| (p - 1234.5).abs()).fold(0.0, f64::max);
    // Measured: 2.7e-12 Pa.
    assert!(dev < 1e-9, "constant field moved by {dev} Pa");
    // On the unrelaxed lattice the raw multipliers carry the row-alternating mode at
    // full strength (the 2D test's relaxed tank carries less).
    let lam = sim.pressure_internal();
    let rho_g_h = RHO * G * scene.depth;
    let r = sim.kernel().radius();
    let err = |p: &[f64]| {
        (0..sim.n_fluid())
            .filter(|&i| q[i][1] < -r && q[i][1] > -scene.depth + r)
            .map(|i| (p[i] + RHO * G * q[i][1]).abs() / rho_g_h)
            .fold(0.0, f64::max)
    };
    let (err_raw, err_smooth) = (err(lam), err(&smooth));
    println!("3D: max |p − ρg depth|/ρgh: smoothed {err_smooth:.3e}, raw {err_raw:.3e}");
    // Measured: smoothed 0.263, raw 1.21 (ratio 0.22).
    assert!(
        err_smooth < 0.5 * err_raw,
        "smoothed {err_smooth}, raw {err_raw}"
    );
}
