//! Built-in scenes (particle set-ups), shared by the Rust tests and the Python front.

use crate::domain::Domain;
use crate::error::{invalid, Result};
use crate::front::fluid::{Kind, ParticleInput};
use crate::math::Vector;
use crate::system::elastic::BodyInput;

/// A disc of fluid of `radius_cells` lattice cells in free space, spinning and drifting
/// (a rigid rotation plus a translation: divergence free); 1000 kg/m³.
pub fn spinning_drop(radius_cells: i32, dx: f64) -> ParticleInput<2> {
    let mut positions = Vec::new();
    let mut velocities = Vec::new();
    for i in -radius_cells..=radius_cells {
        for j in -radius_cells..=radius_cells {
            let q = Vector::<2>::new(i as f64 * dx, j as f64 * dx);
            if q.norm() <= radius_cells as f64 * dx {
                positions.push(q);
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

/// A 6 × 6 lattice square of an elastic body at x = 1 m, spinning about its centre
/// (20 rad/s); 1000 kg/m³.
pub fn spinning_square(dx: f64) -> BodyInput<2> {
    let mut positions = Vec::new();
    for j in 0..6 {
        for i in 0..6 {
            positions.push(Vector::<2>::new(1.0 + i as f64 * dx, j as f64 * dx));
        }
    }
    let n = positions.len();
    BodyInput {
        velocities: positions
            .iter()
            .map(|x| Vector::<2>::new(-20.0 * (x[1] - 0.025), 20.0 * (x[0] - 1.025)))
            .collect(),
        masses: vec![1000.0 * dx * dx; n],
        body: vec![0; n],
        prescribed: vec![false; n],
        positions,
    }
}

/// The paper's standing wave (§3(1)): depth `h`, wavelength `λ` = box width, periodic in x
/// (and z in 3D), bottom wall at `y = −h`, initial surface `η0(x) = A cos(k(x + λ/2))`,
/// particles on a square lattice whose centres lie under the initial surface, at rest.
#[derive(Clone, Debug)]
pub struct StandingWave {
    pub spacing: f64,
    pub amplitude: f64,
    pub depth: f64,
    pub wavelength: f64,
    pub density: f64,
    /// Wall layers below the fluid (should fill the kernel support).
    pub wall_layers: usize,
    /// Lattice layers across the periodic z extent (3D only).
    pub slab_layers: usize,
}

impl Default for StandingWave {
    fn default() -> Self {
        Self {
            spacing: 0.01,
            amplitude: 0.1,
            depth: 1.0,
            wavelength: 2.0,
            density: 1000.0,
            wall_layers: 3,
            slab_layers: 8,
        }
    }
}

impl StandingWave {
    /// Replaces the bottom wall particles of `input` (built by [`Self::build`]) by a
    /// planar wall, keeping the fluid in its order; returns the planar walls for
    /// `Simulation::with_planar_walls`.
    pub fn planar_bottom<const D: usize>(
        &self,
        input: &mut ParticleInput<D>,
    ) -> Vec<(usize, f64, i32, usize)> {
        let keep: Vec<usize> = (0..input.kinds.len())
            .filter(|&i| input.kinds[i] == Kind::Fluid)
            .collect();
        input.positions = keep.iter().map(|&i| input.positions[i]).collect();
        input.velocities = keep.iter().map(|&i| input.velocities[i]).collect();
        input.masses = keep.iter().map(|&i| input.masses[i]).collect();
        input.kinds = vec![Kind::Fluid; keep.len()];
        vec![(1, -self.depth, -1, self.wall_layers)]
    }

    /// Initial surface elevation.
    pub fn eta0(&self, x: f64) -> f64 {
        let k = 2.0 * std::f64::consts::PI / self.wavelength;
        self.amplitude * (k * (x + 0.5 * self.wavelength)).cos()
    }

    /// Particles and box in `D` dimensions (2 or 3).
    pub fn build<const D: usize>(&self) -> Result<(ParticleInput<D>, Domain<D>)> {
        let dx = self.spacing;
        for (name, v) in [
            ("spacing", dx),
            ("depth", self.depth),
            ("wavelength", self.wavelength),
            ("density", self.density),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return invalid(format!("standing wave: {name} must be positive, got {v}"));
            }
        }
        if !self.amplitude.is_finite() || self.amplitude.abs() >= self.depth {
            return invalid(format!(
                "standing wave: amplitude must be finite and smaller than the depth, got {}",
                self.amplitude
            ));
        }
        if !(2..=3).contains(&D) {
            return invalid("standing wave is built in 2 or 3 dimensions");
        }
        let nx_f = self.wavelength / dx;
        let nx = nx_f.round() as usize;
        if (nx_f - nx as f64).abs() > 1e-6 || nx < 4 {
            return invalid(format!(
                "standing wave: the wavelength {} must be a whole number (≥ 4) of spacings {dx}",
                self.wavelength
            ));
        }
        let nz = if D == 3 { self.slab_layers.max(1) } else { 1 };
        let ny_max = ((self.depth + self.amplitude.abs()) / dx).ceil() as usize + 1;
        if nx.saturating_mul(ny_max).saturating_mul(nz) > 50_000_000 {
            return invalid("standing wave: more than 5e7 particles requested");
        }
        let mass = self.density * dx.powi(D as i32);
        let half = 0.5 * self.wavelength;
        let mut positions = Vec::new();
        let mut kinds = Vec::new();
        for kz in 0..nz {
            let z = (kz as f64 + 0.5) * dx;
            for ix in 0..nx {
                let x = -half + (ix as f64 + 0.5) * dx;
                let eta = self.eta0(x);
                let mut push = |y: f64, kind: Kind| {
                    let mut q = Vector::<D>::zeros();
                    q[0] = x;
                    q[1] = y;
                    if D == 3 {
                        q[2] = z;
                    }
                    positions.push(q);
                    kinds.push(kind);
                };
                let mut j = 0;
                loop {
                    let y = -self.depth + (j as f64 + 0.5) * dx;
                    if y > eta {
                        break;
                    }
                    push(y, Kind::Fluid);
                    j += 1;
                }
                for l in 0..self.wall_layers {
                    push(-self.depth - (l as f64 + 0.5) * dx, Kind::Wall);
                }
            }
        }
        let n = positions.len();
        let mut lo = Vector::<D>::zeros();
        let mut hi = Vector::<D>::zeros();
        let mut periodic = [false; D];
        lo[0] = -half;
        hi[0] = half;
        periodic[0] = true;
        lo[1] = -self.depth - (self.wall_layers as f64 + 1.0) * dx;
        hi[1] = self.depth;
        if D == 3 {
            lo[2] = 0.0;
            hi[2] = nz as f64 * dx;
            periodic[2] = true;
        }
        let domain = Domain::new(lo, hi, periodic)?;
        Ok((
            ParticleInput {
                positions,
                velocities: vec![Vector::<D>::zeros(); n],
                masses: vec![mass; n],
                kinds,
                volumes: None,
            },
            domain,
        ))
    }
}
