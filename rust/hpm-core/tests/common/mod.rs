//! Scenes shared by the integration tests.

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
