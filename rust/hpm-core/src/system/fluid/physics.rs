//! The fluid's physics: what changes its discrete Lagrangian (the run's step, solver and
//! threads are the front's, [`crate::front::fluid::Config`]).

use crate::error::{invalid, Result};
use crate::kernel::KernelKind;
use crate::math::Vector;

/// How the free surface is treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FreeSurface {
    /// `ρ0_i = ρ_i(q⁰)`: every particle keeps its own initial density (smooth manifold).
    Reference,
    /// `ρ_i ≤ ρ0`, `λ_i ≥ 0`, complementarity; for flows whose topology changes.
    Unilateral,
    /// `ρ_i ≤ ρ0_i = ρ_i(q⁰)`, `λ_i ≥ 0`, complementarity: the reference densities of
    /// [`FreeSurface::Reference`] (every particle starts on its constraint, so the motion is
    /// the reference mode's while the fluid stays together), with the unilateral mode's
    /// release of a particle whose multiplier would pull, e.g. a drop leaving a crest.
    ReferenceUnilateral,
}

impl FreeSurface {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "reference" => Ok(Self::Reference),
            "unilateral" => Ok(Self::Unilateral),
            "reference-unilateral" => Ok(Self::ReferenceUnilateral),
            other => invalid(format!(
                "unknown free-surface mode {other:?}; expected \"reference\", \"unilateral\" \
                 or \"reference-unilateral\""
            )),
        }
    }
    /// Whether constraints are inequalities with an active set.
    pub fn is_unilateral(self) -> bool {
        matches!(self, Self::Unilateral | Self::ReferenceUnilateral)
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Unilateral => "unilateral",
            Self::ReferenceUnilateral => "reference-unilateral",
        }
    }
}

/// The fluid's physics: what changes the discrete Lagrangian.
#[derive(Clone, Debug, PartialEq)]
pub struct FluidPhysics<const D: usize> {
    /// Gravitational acceleration.
    pub gravity: Vector<D>,
    /// Initial particle spacing (sets the kernel radius and the default volumes).
    pub spacing: f64,
    pub kernel: KernelKind,
    /// Kernel support radius in units of `spacing`.
    pub support: f64,
    pub free_surface: FreeSurface,
    /// Rest density for the unilateral mode (default: the largest initial fluid density).
    pub rest_density: Option<f64>,
    /// Radius of the core repulsion in units of `spacing` (0: off), see
    /// [`crate::system::fluid::CoreRepulsion`].
    pub core_radius: f64,
    /// Pressure scale of the core repulsion (Pa in SI units; 0: off).
    pub core_pressure: f64,
    /// The core's smooth profile `(1 − r²/r_c²)⁴` instead of `(1 − r/r_c)⁴`.
    pub core_smooth: bool,
}

impl<const D: usize> FluidPhysics<D> {
    /// Defaults for a spacing: no gravity, Wendland C2 over 2.5 spacings, reference
    /// densities, no core repulsion.
    pub fn new(spacing: f64) -> Self {
        Self {
            gravity: Vector::<D>::zeros(),
            spacing,
            kernel: KernelKind::WendlandC2,
            support: 2.5,
            free_surface: FreeSurface::Reference,
            rest_density: None,
            core_radius: 0.0,
            core_pressure: 0.0,
            core_smooth: false,
        }
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return invalid(format!(
                "spacing must be positive and finite, got {}",
                self.spacing
            ));
        }
        if !(self.support.is_finite() && self.support >= 1.0) {
            return invalid(format!(
                "kernel support radius must be at least one particle spacing, got {} spacings",
                self.support
            ));
        }
        if self.support > 20.0 {
            return invalid(format!(
                "kernel support of {} spacings is absurdly large",
                self.support
            ));
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return invalid("gravity must be finite");
        }
        if !(self.core_radius.is_finite() && (0.0..1.0).contains(&self.core_radius)) {
            return invalid(format!(
                "core radius must lie in [0, 1) particle spacings, got {}",
                self.core_radius
            ));
        }
        if !(self.core_pressure.is_finite() && self.core_pressure >= 0.0) {
            return invalid(format!(
                "core pressure must be finite and non-negative, got {}",
                self.core_pressure
            ));
        }
        if let Some(r) = self.rest_density {
            if !(r.is_finite() && r > 0.0) {
                return invalid(format!("rest density must be positive, got {r}"));
            }
        }
        Ok(())
    }
}
