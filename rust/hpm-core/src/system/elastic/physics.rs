//! The bodies as given (positions, masses, which body, which are prescribed) and the
//! physics of their Lagrangian besides the material.

use crate::error::{invalid, Result};
use crate::kernel::KernelKind;
use crate::math::Vector;

/// A planar wall: particles are pushed back into `normal · x ≥ offset`.
#[derive(Clone, Debug, PartialEq)]
pub struct Wall<const D: usize> {
    pub normal: Vector<D>,
    pub offset: f64,
}

/// The elastic bodies' physics besides their material: what changes the Lagrangian
/// (the run's step, solver and threads are the front's, `front::elastic::ElasticConfig`).
#[derive(Clone, Debug)]
pub struct ElasticPhysics<const D: usize> {
    /// Reference particle spacing (sets the kernel radius and the contact distance).
    pub spacing: f64,
    /// Kernel support radius in units of `spacing`.
    pub support: f64,
    pub kernel: KernelKind,
    /// Dimensionless hourglass stiffness κ (0: off); the energy is
    /// `κ μ/2 Σ_i Σ_j V_i V_j f_ij |x_ij − F_i X_ij|²/|X_ij|²`.
    pub hourglass: f64,
    pub gravity: Vector<D>,
    /// Stiffness `K_c` (Pa) of the contact and wall potentials; `None`: Young's modulus.
    pub contact_stiffness: Option<f64>,
    /// Contact distance between particles of different bodies, in units of `spacing`
    /// (walls act within half of it).
    pub contact_distance: f64,
    pub walls: Vec<Wall<D>>,
}

impl<const D: usize> ElasticPhysics<D> {
    /// Defaults for a spacing.
    pub fn new(spacing: f64) -> Self {
        Self {
            spacing,
            support: 2.5,
            kernel: KernelKind::WendlandC2,
            hourglass: 0.1,
            gravity: Vector::<D>::zeros(),
            contact_stiffness: None,
            contact_distance: 1.0,
            walls: Vec::new(),
        }
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return invalid(format!(
                "spacing must be positive and finite, got {}",
                self.spacing
            ));
        }
        if !(self.support.is_finite() && (1.0..=20.0).contains(&self.support)) {
            return invalid(format!(
                "support must lie in [1, 20] spacings, got {}",
                self.support
            ));
        }
        if !(self.hourglass.is_finite() && self.hourglass >= 0.0) {
            return invalid(format!(
                "hourglass stiffness must be non-negative, got {}",
                self.hourglass
            ));
        }
        if self.gravity.iter().any(|g| !g.is_finite()) {
            return invalid("gravity must be finite");
        }
        if let Some(k) = self.contact_stiffness {
            if !(k.is_finite() && k >= 0.0) {
                return invalid(format!("contact stiffness must be non-negative, got {k}"));
            }
        }
        if !(self.contact_distance.is_finite() && self.contact_distance > 0.0) {
            return invalid(format!(
                "contact distance must be positive, got {}",
                self.contact_distance
            ));
        }
        for (w, wall) in self.walls.iter().enumerate() {
            let n = wall.normal.norm();
            if !(n.is_finite() && n > 0.0 && wall.offset.is_finite()) {
                return invalid(format!(
                    "wall {w} needs a finite non-zero normal and offset"
                ));
            }
        }
        Ok(())
    }
}

/// The particles of one or more bodies. Reference configuration = initial positions.
#[derive(Clone, Debug, Default)]
pub struct BodyInput<const D: usize> {
    pub positions: Vec<Vector<D>>,
    pub velocities: Vec<Vector<D>>,
    pub masses: Vec<f64>,
    /// Body id per particle (particles interact elastically only within their body and
    /// through contact between bodies).
    pub body: Vec<u32>,
    /// Particles whose motion is prescribed: they move with their initial velocity
    /// forever (zero: clamped).
    pub prescribed: Vec<bool>,
}
