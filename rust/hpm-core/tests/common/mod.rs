//! Scenes shared by the integration tests.

// Each test file uses some of them.
#![allow(dead_code)]

use hpm_core::scenes::StandingWave;
use hpm_core::{Kind, ParticleInput, Vector};

/// A disc of fluid (lattice) in free space, spinning and drifting.
pub fn spinning_drop(radius_cells: i32, dx: f64) -> ParticleInput<2> {
    let mut positions = Vec::new();
    let mut velocities = Vec::new();
    for i in -radius_cells..=radius_cells {
        for j in -radius_cells..=radius_cells {
            let q = Vector::<2>::new(i as f64 * dx, j as f64 * dx);
            if q.norm() <= radius_cells as f64 * dx {
                positions.push(q);
                // rigid rotation + translation: divergence free.
                velocities.push(Vector::<2>::new(0.3 - 2.0 * q[1], 0.1 + 2.0 * q[0]));
            }
        }
    }
    let n = positions.len();
    ParticleInput {
        positions,
        velocities,
        masses: vec![1000.0 * dx * dx; n],
        kinds: vec![Kind::Fluid; n],
        volumes: None,
    }
}

/// Replaces the standing wave's bottom wall particles by a planar wall (the fluid kept in
/// its order); returns the planar walls for `Simulation::with_planar_walls`.
pub fn planar_bottom<const D: usize>(
    input: &mut ParticleInput<D>,
    scene: &StandingWave,
) -> Vec<(usize, f64, i32, usize)> {
    let keep: Vec<usize> = (0..input.kinds.len())
        .filter(|&i| input.kinds[i] == Kind::Fluid)
        .collect();
    input.positions = keep.iter().map(|&i| input.positions[i]).collect();
    input.velocities = keep.iter().map(|&i| input.velocities[i]).collect();
    input.masses = keep.iter().map(|&i| input.masses[i]).collect();
    input.kinds = vec![Kind::Fluid; keep.len()];
    vec![(1, -scene.depth, -1, scene.wall_layers)]
}
