//! The Newton tolerance and the energy it costs: `constraint_energy = Σ|λ_i g_i|` is
//! bounded by `τ Σ|λ_i| V_i`, grows with the tolerance, and the energy offset a looser
//! tolerance leaves is of its size, not a drift.

use hpm_core::scenes::StandingWave;
use hpm_core::{Config, Simulation};
mod common;

fn wave(tolerance: f64, steps: u64) -> (Vec<f64>, Vec<f64>, f64) {
    let scene = StandingWave {
        spacing: 0.05,
        wall_layers: 3,
        ..Default::default()
    };
    let (mut input, domain) = scene.build::<2>().unwrap();
    let walls = common::planar_bottom(&mut input, &scene);
    let mut cfg = Config::<2>::new(scene.spacing, 2e-3);
    cfg.physics.gravity[1] = -9.81;
    cfg.solver.step.tolerance = tolerance;
    cfg.threads = 2;
    let mut sim = Simulation::with_planar_walls(input, domain, cfg, walls).unwrap();
    let volume = scene.spacing * scene.spacing;
    let mut bound_ratio = 0.0f64;
    for _ in 0..steps {
        sim.advance(1).unwrap();
        let d = sim.history().last().unwrap();
        let bound: f64 = sim
            .pressure_internal()
            .iter()
            .map(|l| l.abs() * volume)
            .sum::<f64>()
            * d.residual_max;
        assert!(
            d.residual_max <= tolerance,
            "residual {} > {tolerance}",
            d.residual_max
        );
        assert!(
            d.constraint_energy <= bound * (1.0 + 1e-12),
            "Σ|λg| {} above its bound {bound}",
            d.constraint_energy
        );
        bound_ratio = bound_ratio.max(d.constraint_energy / (tolerance * bound / d.residual_max));
    }
    let h = sim.history();
    let e: Vec<f64> = h.iter().map(|d| d.e_total).collect();
    let w: Vec<f64> = h.iter().map(|d| d.constraint_energy).collect();
    (e, w, bound_ratio)
}

#[test]
fn a_looser_newton_tolerance_costs_energy_of_the_size_of_its_constraint_energy() {
    let steps = 400;
    let (e_tight, w_tight, _) = wave(1e-10, steps);
    let (e_loose, w_loose, ratio) = wave(1e-7, steps);
    let mean = |v: &[f64]| v[1..].iter().sum::<f64>() / (v.len() - 1) as f64;
    // Measured: mean Σ|λg| 2.3e-8 J/m at 1e-10 and 3.5e-5 J/m at 1e-7 (1,560 times).
    assert!(
        mean(&w_loose) > 100.0 * mean(&w_tight),
        "{} vs {}",
        mean(&w_loose),
        mean(&w_tight)
    );
    // Σ|λg| against its bound τ Σ|λ|V (measured: at most 0.32 of it).
    assert!(ratio < 0.6, "{ratio}");
    // The energy difference between the two runs stays of the size of the loose run's
    // largest Σ|λg| (4.5e-4 J/m, 9e-6 of the wave energy) over 400 steps: an offset.
    let w_max = w_loose.iter().cloned().fold(0.0, f64::max);
    let diff = e_tight
        .iter()
        .zip(&e_loose)
        .map(|(a, b)| ((a - e_tight[0]) - (b - e_loose[0])).abs())
        .fold(0.0, f64::max);
    // Measured: the largest difference is 1.2 times Σ|λg|'s largest.
    assert!(
        diff < 3.0 * w_max,
        "energy difference {diff} against Σ|λg| {w_max}"
    );
}
