//! Smooth, compactly supported approximations `f` of the Dirac δ (paper §2(2), `f_δ`).
//!
//! The constraint Jacobian `∂g_i/∂q_j` contains `f'`, and the Newton matrix of RATTLE
//! contains products of it, so the kernels must be at least C² with `f'(0) = 0`
//! (the MPS weight `r_e/r − 1` is singular at `r = 0` and is not offered).
//! Every kernel is normalised so that `∫ f dV = 1` in the dimension it is built for.

use crate::error::HpmError;
use std::f64::consts::PI;

/// The kernel families offered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelKind {
    /// Wendland C2: `(1 − q)⁴ (1 + 4q)`, `q = r/R`.
    WendlandC2,
    /// Wendland C4: `(1 − q)⁶ (1 + 6q + 35q²/3)`.
    WendlandC4,
    /// Quintic B-spline (Morris 1996) with `h = R/3`: C⁴.
    QuinticSpline,
}

impl KernelKind {
    /// Parses the names used by the Python API and the command line.
    pub fn parse(name: &str) -> Result<Self, HpmError> {
        match name {
            "wendland_c2" | "wendland-c2" | "wendlandc2" => Ok(Self::WendlandC2),
            "wendland_c4" | "wendland-c4" | "wendlandc4" => Ok(Self::WendlandC4),
            "quintic" | "quintic_spline" | "quintic-spline" => Ok(Self::QuinticSpline),
            other => Err(HpmError::InvalidInput(format!(
                "unknown kernel {other:?}; expected one of wendland_c2, wendland_c4, quintic"
            ))),
        }
    }

    /// The canonical name.
    pub fn name(self) -> &'static str {
        match self {
            Self::WendlandC2 => "wendland_c2",
            Self::WendlandC4 => "wendland_c4",
            Self::QuinticSpline => "quintic",
        }
    }
}

/// A kernel of a given family and support radius `R` (the kernel vanishes for `r ≥ R`)
/// in `D` dimensions.
#[derive(Clone, Copy, Debug)]
pub struct Kernel<const D: usize> {
    kind: KernelKind,
    radius: f64,
    inv_radius: f64,
    /// Normalisation constant including the `R^{-D}` factor.
    norm: f64,
    /// `R²(1 + 1e-12)`: a squared distance above it is outside the support even after
    /// the rounding of `√r² / R` (see [`Kernel::beyond_sq`]).
    beyond_sq: f64,
}

impl<const D: usize> Kernel<D> {
    /// A kernel with support radius `radius` (absolute length).
    pub fn new(kind: KernelKind, radius: f64) -> Result<Self, HpmError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(HpmError::InvalidInput(format!(
                "kernel support radius must be positive and finite, got {radius}"
            )));
        }
        if D != 2 && D != 3 {
            return Err(HpmError::InvalidInput(format!(
                "kernels are defined in 2 and 3 dimensions, not {D}"
            )));
        }
        let sigma = match (kind, D) {
            (KernelKind::WendlandC2, 2) => 7.0 / PI,
            (KernelKind::WendlandC2, _) => 21.0 / (2.0 * PI),
            (KernelKind::WendlandC4, 2) => 9.0 / PI,
            (KernelKind::WendlandC4, _) => 495.0 / (32.0 * PI),
            // Morris' constants are for h = R/3; convert to R^{-D}.
            (KernelKind::QuinticSpline, 2) => 7.0 / (478.0 * PI) * 9.0,
            (KernelKind::QuinticSpline, _) => 1.0 / (120.0 * PI) * 27.0,
        };
        Ok(Self {
            kind,
            radius,
            inv_radius: 1.0 / radius,
            norm: sigma * radius.powi(-(D as i32)),
            beyond_sq: radius * radius * (1.0 + 1e-12),
        })
    }

    /// The family.
    pub fn kind(&self) -> KernelKind {
        self.kind
    }

    /// Support radius `R`.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Whether a pair at squared distance `r2` is certainly outside the support, so that
    /// [`Kernel::value_and_derivative`] of its distance is `(0, 0)`: a test that needs no
    /// square root, for skipping the skin pairs of the neighbour lists. Exact: with
    /// `r2 > R²(1 + 1e-12)`, the computed `√r2 · (1/R)` exceeds 1 by far more than its
    /// rounding error.
    #[inline]
    pub fn beyond_sq(&self, r2: f64) -> bool {
        r2 > self.beyond_sq
    }

    /// `f(r)`.
    #[inline]
    pub fn value(&self, r: f64) -> f64 {
        self.value_and_derivative(r).0
    }

    /// `f'(r) = df/dr`.
    #[inline]
    pub fn derivative(&self, r: f64) -> f64 {
        self.value_and_derivative(r).1
    }

    /// `(f(r), f'(r))`, both zero outside the support.
    #[inline]
    pub fn value_and_derivative(&self, r: f64) -> (f64, f64) {
        let q = r * self.inv_radius;
        if q >= 1.0 {
            return (0.0, 0.0);
        }
        let (w, dw_dq) = match self.kind {
            KernelKind::WendlandC2 => {
                let a = 1.0 - q;
                let a3 = a * a * a;
                (a3 * a * (1.0 + 4.0 * q), -20.0 * q * a3)
            }
            KernelKind::WendlandC4 => {
                let a = 1.0 - q;
                let a2 = a * a;
                let a5 = a2 * a2 * a;
                let poly = 1.0 + 6.0 * q + 35.0 / 3.0 * q * q;
                // d/dq[(1-q)^6 poly] = -(56/3) q (1 + 5q) (1-q)^5
                (a5 * a * poly, -56.0 / 3.0 * q * (1.0 + 5.0 * q) * a5)
            }
            KernelKind::QuinticSpline => {
                // s = 3q in [0, 3): (3-s)^5 - 6(2-s)^5 + 15(1-s)^5
                let s = 3.0 * q;
                let mut w = 0.0;
                let mut dw = 0.0;
                for (a, c) in [(3.0, 1.0), (2.0, -6.0), (1.0, 15.0)] {
                    let t: f64 = a - s;
                    if t > 0.0 {
                        let t2 = t * t;
                        let t4 = t2 * t2;
                        w += c * t4 * t;
                        dw -= 5.0 * c * t4;
                    }
                }
                (w, 3.0 * dw)
            }
        };
        (self.norm * w, self.norm * dw_dq * self.inv_radius)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KINDS: [KernelKind; 3] = [
        KernelKind::WendlandC2,
        KernelKind::WendlandC4,
        KernelKind::QuinticSpline,
    ];

    fn radial_integral<const D: usize>(k: &Kernel<D>) -> f64 {
        let n = 20_000;
        let h = k.radius() / n as f64;
        let shell = if D == 2 { 2.0 * PI } else { 4.0 * PI };
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * h;
                k.value(r) * shell * r.powi(D as i32 - 1) * h
            })
            .sum()
    }

    #[test]
    fn kernels_are_normalised_in_2d_and_3d() {
        for kind in KINDS {
            for radius in [0.3, 1.0, 2.5] {
                let k2 = Kernel::<2>::new(kind, radius).unwrap();
                let k3 = Kernel::<3>::new(kind, radius).unwrap();
                assert!((radial_integral(&k2) - 1.0).abs() < 1e-7, "{kind:?} 2D");
                assert!((radial_integral(&k3) - 1.0).abs() < 1e-7, "{kind:?} 3D");
            }
        }
    }

    #[test]
    fn derivative_matches_finite_difference_and_vanishes_at_ends() {
        for kind in KINDS {
            let k = Kernel::<2>::new(kind, 1.3).unwrap();
            assert_eq!(k.derivative(0.0), 0.0);
            assert_eq!(k.value_and_derivative(1.3), (0.0, 0.0));
            for i in 1..130 {
                let r = i as f64 * 0.01;
                let eps = 1e-6;
                let fd = (k.value(r + eps) - k.value(r - eps)) / (2.0 * eps);
                let scale = k.value(0.0);
                assert!(
                    (fd - k.derivative(r)).abs() < 1e-6 * scale,
                    "{kind:?} r={r}"
                );
                assert!(k.derivative(r) <= 0.0, "{kind:?} must decrease");
            }
        }
    }

    #[test]
    fn second_derivative_is_continuous_at_the_support_edge() {
        // C²: f'' → 0 at r = R (needed for a smooth Newton Jacobian).
        for kind in KINDS {
            let k = Kernel::<3>::new(kind, 1.0).unwrap();
            let eps = 1e-4;
            let f2 = (k.derivative(1.0 - eps) - k.derivative(1.0 - 2.0 * eps)) / eps;
            assert!(f2.abs() < 1e-2, "{kind:?}: f''(R-) = {f2}");
        }
    }

    #[test]
    fn rejects_bad_radius_and_names() {
        assert!(Kernel::<2>::new(KernelKind::WendlandC2, 0.0).is_err());
        assert!(Kernel::<2>::new(KernelKind::WendlandC2, f64::NAN).is_err());
        assert!(KernelKind::parse("mps").is_err());
        assert_eq!(KernelKind::parse("quintic").unwrap().name(), "quintic");
    }
}
