//! Scenes shared by the integration tests.

// Each test file uses some of them.
#![allow(dead_code)]

pub mod elastic;

use hpm_core::scenes::StandingWave;
use hpm_core::{Config, Domain, Kind, ParticleInput, Simulation, Vector};

#[allow(unused_imports)]
pub use hpm_core::scenes::spinning_drop;

/// Replaces the standing wave's bottom wall particles by a planar wall (the fluid kept in
/// its order); returns the planar walls for `Simulation::with_planar_walls`.
pub fn planar_bottom<const D: usize>(
    input: &mut ParticleInput<D>,
    scene: &StandingWave,
) -> Vec<(usize, f64, i32, usize)> {
    scene.planar_bottom(input)
}

/// The standing-wave tank (gravity, two threads), with a planar bottom wall or wall particles.
pub fn standing_wave_sim<const D: usize>(
    scene: &StandingWave,
    dt: f64,
    planar: bool,
) -> Simulation<D> {
    let (mut input, domain) = scene.build::<D>().unwrap();
    let walls = if planar {
        planar_bottom(&mut input, scene)
    } else {
        Vec::new()
    };
    let mut cfg = Config::<D>::new(scene.spacing, dt);
    cfg.physics.gravity[1] = -9.81;
    cfg.threads = 2;
    Simulation::with_planar_walls(input, domain, cfg, walls).unwrap()
}

/// A small dam break in a box of wall particles: the unilateral free surface.
pub fn dam_break(dx: f64) -> (ParticleInput<2>, Domain<2>) {
    let (a, tank) = (0.3, 1.2);
    let layers = 3;
    let mut positions = Vec::new();
    let mut kinds = Vec::new();
    let nx = (a / dx).round() as i32;
    let ny = (2.0 * a / dx).round() as i32;
    for i in 0..nx {
        for j in 0..ny {
            positions.push(Vector::<2>::new(
                (i as f64 + 0.5) * dx,
                (j as f64 + 0.5) * dx,
            ));
            kinds.push(Kind::Fluid);
        }
    }
    let nt = (tank / dx).round() as i32;
    for i in -layers..nt + layers {
        for j in -layers..ny + 4 {
            let inside_x = (0..nt).contains(&i);
            if j < 0 || !inside_x {
                positions.push(Vector::<2>::new(
                    (i as f64 + 0.5) * dx,
                    (j as f64 + 0.5) * dx,
                ));
                kinds.push(Kind::Wall);
            }
        }
    }
    let n = positions.len();
    (
        ParticleInput {
            positions,
            velocities: vec![Vector::<2>::zeros(); n],
            masses: vec![1000.0 * dx * dx; n],
            kinds,
            volumes: None,
        },
        Domain::open(),
    )
}
