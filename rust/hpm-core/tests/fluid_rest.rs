//! The fluid at rest: the still tank's pressure balances gravity, and relaxation makes the
//! rest state quieter.

use hpm_core::scenes::StandingWave;
mod common;

use common::standing_wave_sim;

#[test]
fn still_tank_stays_at_rest_with_pressure_balancing_gravity() {
    // The still tank is an exact equilibrium: the constraint forces Gᵀλ balance gravity
    // particle by particle, so nothing moves over these 50 steps. (It is an unstable one:
    // round-off grows at about 100/s; see `relaxation_turns_the_unstable_lattice_…`.) (Pointwise λ carries a row-alternating
    // component on the initial square lattice, a near-null mode of Gᵀ that exerts no
    // force; see the README. The mean over each pair of adjacent rows is hydrostatic in
    // the interior.)
    for planar in [true, false] {
        let scene = StandingWave {
            spacing: 0.05,
            amplitude: 0.0,
            depth: 0.5,
            wavelength: 0.5,
            wall_layers: 3,
            ..Default::default()
        };
        let mut sim = standing_wave_sim::<2>(&scene, 2e-3, planar);
        sim.advance(50).unwrap();
        let vmax = sim
            .momenta_internal()
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max);
        // Round-off grown by the instability: measured 2.9e-13 m/s (planar wall) and
        // 8.0e-12 m/s (wall particles).
        let bound = if planar { 3e-11 } else { 1e-9 };
        assert!(vmax < bound, "still tank moves: {vmax} (planar={planar})");
        let h = sim.history();
        // The Newton tolerance (measured 2.6e-14 and 7.5e-14: the tank hardly moves).
        assert!(h.iter().all(|d| d.residual_max <= 1e-10));
        // Pair-of-rows means in the interior against ρ g depth (measured: 0.040, 0.034 and
        // 0.024 ρ g h from the bottom up, with either wall).
        let q = sim.positions_internal();
        let p = sim.pressure_internal();
        let dx = scene.spacing;
        let rows = (scene.depth / dx).round() as usize;
        let mut row_mean = vec![0.0; rows];
        let mut row_n = vec![0.0; rows];
        for i in 0..sim.n_fluid() {
            let r = ((q[i][1] + scene.depth) / dx).floor() as usize;
            row_mean[r] += p[i];
            row_n[r] += 1.0;
        }
        let rho_g_h = 1000.0 * 9.81 * scene.depth;
        for r in (0..rows - 4).step_by(2) {
            let mean = 0.5 * (row_mean[r] / row_n[r] + row_mean[r + 1] / row_n[r + 1]);
            let depth = scene.depth - (r as f64 + 1.0) * dx;
            let exact = 1000.0 * 9.81 * depth;
            assert!(
                (mean - exact).abs() < 0.06 * rho_g_h,
                "rows {r},{}: {mean} vs {exact} (planar={planar})",
                r + 1
            );
        }
    }
}

#[test]
fn relaxation_makes_the_rest_state_an_order_of_magnitude_quieter() {
    // Under hydrostatic pressure the square lattice is an unstable equilibrium of the
    // discrete Lagrangian (the constraint forces' geometric stiffness Σ λ_i ∇²g_i is
    // negative for some particle-scale shear modes): round-off grows into tens of joules.
    // Kinetic damping settles the particles into a much quieter state; it is not a strictly
    // stable one either (its residual motion still grows, about threefold over 1.5 s here).
    let scene = StandingWave {
        spacing: 0.1,
        amplitude: 0.0,
        wall_layers: 3,
        ..Default::default()
    };
    let mut square = standing_wave_sim::<2>(&scene, 4e-3, true);
    let mut relaxed = standing_wave_sim::<2>(&scene, 4e-3, true);
    let resets = relaxed.relax(500).unwrap();
    assert!(resets > 10, "{resets} resets");
    relaxed.zero_momenta();
    assert_eq!(relaxed.kinetic_energy(), 0.0);
    // Kinetic energy averaged over the first and the last 50 of 375 steps, and its maximum.
    let mut ke = Vec::new();
    for sim in [&mut square, &mut relaxed] {
        sim.clear_history();
        sim.advance(375).unwrap();
        let h = sim.history();
        let mean = |d: &[hpm_core::StepDiagnostics]| {
            d.iter().map(|d| d.e_kinetic).sum::<f64>() / d.len() as f64
        };
        let max = h.iter().map(|d| d.e_kinetic).fold(0.0, f64::max);
        ke.push((mean(&h[..50]), mean(&h[h.len() - 50..]), max));
        assert!(h.iter().all(|d| d.residual_max <= 1e-10));
    }
    let (sq, rx) = (ke[0], ke[1]);
    // Measured: the square lattice 3.4e-15 J over the first 50 steps (round-off), 57.5 J
    // over the last (63.6 J at most); the relaxed one 0.22 J, 1.85 J and 1.95 J, which is
    // 0.034 and 0.032 of the square lattice's late mean.
    assert!(sq.0 < 1e-12 && sq.1 > 10.0, "square lattice {sq:?}");
    assert!(
        rx.2 < 0.15 * sq.1 && rx.1 < 0.1 * sq.1,
        "relaxed {rx:?} square {sq:?}"
    );
}
