//! The free surface: the colour function, and the unilateral modes (densities below rest,
//! pressures non-negative, particles released from the surface).

use hpm_core::scenes::StandingWave;
mod common;

use common::{dam_break, standing_wave_sim};
use hpm_core::{Config, Kind, Simulation, Vector};

#[test]
fn colour_is_one_inside_and_zero_outside_the_fluid() {
    let scene = StandingWave {
        spacing: 0.05,
        amplitude: 0.0,
        depth: 0.5,
        wavelength: 0.5,
        ..Default::default()
    };
    let sim = standing_wave_sim::<2>(&scene, 2e-3, true);
    let pts = [
        Vector::<2>::new(0.0, -0.25),
        Vector::<2>::new(0.24, -0.3),
        Vector::<2>::new(0.26, -0.3), // wraps around the periodic seam
        Vector::<2>::new(0.1, 0.2),
        Vector::<2>::new(0.0, 0.0),
    ];
    let c = sim.colour(&pts).unwrap();
    for &v in &c[..3] {
        assert!((v - 1.0).abs() < 0.02, "interior colour {v}");
    }
    assert_eq!(c[3], 0.0);
    assert!((c[4] - 0.5).abs() < 0.05, "surface colour {}", c[4]);
    assert!(sim.colour(&[Vector::<2>::new(f64::NAN, 0.0)]).is_err());
}

#[test]
fn unilateral_dam_break_keeps_densities_below_rest_and_pressures_non_negative() {
    let dx = 0.05;
    let (input, domain) = dam_break(dx);
    let mut cfg = Config::<2>::new(dx, 2e-3);
    cfg.physics.gravity[1] = -9.81;
    cfg.physics.free_surface = hpm_core::FreeSurface::Unilateral;
    cfg.threads = 2;
    let mut sim = Simulation::new(input, domain, cfg).unwrap();
    let rest = sim.rest_density_internal()[0];
    sim.advance(150).unwrap();
    let rho = sim.density_internal();
    let lam = sim.pressure_internal();
    // The Newton tolerance on 1 − ρ0/ρ (1e-10), doubled for rounding: measured ρ/ρ0 − 1
    // 1.1e-11 at most, and 1.5e-11 at most where λ > 0.
    assert!(
        rho.iter().all(|r| *r <= rest * (1.0 + 2e-10)),
        "compressed particle"
    );
    assert!(lam.iter().all(|l| *l >= 0.0), "negative pressure");
    for (i, (&r, &l)) in rho.iter().zip(lam).enumerate() {
        // Complementarity: pressure only where the density is at rest.
        if l > 0.0 {
            assert!(
                (r / rest - 1.0).abs() < 2e-10,
                "particle {i}: λ={l} but ρ/ρ0={}",
                r / rest
            );
        }
    }
    let q = sim.positions_internal();
    let ymin = q[..sim.n_fluid()]
        .iter()
        .map(|x| x[1])
        .fold(f64::INFINITY, f64::min);
    let xmin = q[..sim.n_fluid()]
        .iter()
        .map(|x| x[0])
        .fold(f64::INFINITY, f64::min);
    // The first layer of wall particles sits half a spacing outside the tank face. With
    // ρ ≤ ρ0 a particle may sink below the face until its density is restored (about a
    // quarter spacing here), but it must not pass the wall particles.
    assert!(
        ymin > -0.5 * dx && xmin > -0.5 * dx,
        "crossed a wall: xmin {xmin}, ymin {ymin}"
    );
    // The column has collapsed: the front moved right of the initial width.
    let front = q[..sim.n_fluid()].iter().map(|x| x[0]).fold(0.0, f64::max);
    assert!(front > 0.4, "front at {front}");
    // The Newton tolerance (measured 9.8e-11).
    let h = sim.history();
    assert!(h.iter().all(|d| d.residual_max <= 1e-10));
}

#[test]
fn reference_unilateral_mode_releases_a_particle_thrown_off_the_surface() {
    // A tank at rest; one surface particle is thrown upwards. With the reference densities
    // as bounds (ρ_i ≤ ρ0_i, λ_i ≥ 0) the particle leaves the surface as a free body
    // instead of dragging the fluid or making Newton's problem infeasible.
    let scene = StandingWave {
        spacing: 0.1,
        amplitude: 0.0,
        depth: 0.6,
        ..Default::default()
    };
    let (mut input, domain) = scene.build::<2>().unwrap();
    let top = (0..input.positions.len())
        .filter(|&i| input.kinds[i] == Kind::Fluid)
        .max_by(|&a, &b| input.positions[a][1].total_cmp(&input.positions[b][1]))
        .unwrap();
    input.velocities[top] = Vector::<2>::new(0.0, 3.0);
    let y0 = input.positions[top][1];
    let mut cfg = Config::<2>::new(0.1, 2e-3);
    cfg.physics.gravity[1] = -9.81;
    cfg.physics.free_surface = hpm_core::FreeSurface::ReferenceUnilateral;
    cfg.threads = 2;
    let mut sim = Simulation::new(input, domain, cfg).unwrap();
    // Every particle starts on its constraint: the initial densities are the bounds.
    assert!(sim.active_internal().iter().all(|&a| a));
    let rho0 = sim.rest_density_internal().to_vec();
    let k = sim.order().iter().position(|&i| i == top).unwrap();
    sim.advance(100).unwrap();
    let rho = sim.density_internal();
    let lam = sim.pressure_internal();
    // The Newton tolerance on 1 − ρ0/ρ (1e-10), doubled for rounding: measured 7.3e-11.
    for i in 0..sim.n_fluid() {
        assert!(rho[i] <= rho0[i] * (1.0 + 2e-10), "particle {i} compressed");
        assert!(lam[i] >= 0.0, "particle {i} pulls: λ = {}", lam[i]);
    }
    assert!(
        !sim.active_internal()[k],
        "the thrown particle is still bound"
    );
    // It flies off: the initial projection onto the constraint manifold shares its upward
    // momentum with its neighbours (all constraints are active at t = 0), and what it keeps
    // carries it well above the surface.
    let y = sim.positions_internal()[k][1];
    println!("rose {:.3} m", y - y0);
    assert!(y - y0 > 1.5 * scene.spacing, "rose only {:.3} m", y - y0);
    // The Newton tolerance (measured 9.5e-11).
    assert!(sim.history().iter().all(|d| d.residual_max <= 1e-10));
}
