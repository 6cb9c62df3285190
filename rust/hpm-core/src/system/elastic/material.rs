//! Hyperelastic strain-energy densities `W(F)` and their first Piola–Kirchhoff stresses
//! `P = ∂W/∂F`, written once for 2D (plane strain: `F_zz = 1`, so `J = det F₂ₓ₂` and
//! `tr C₃ₓ₃ − 3 = tr C₂ₓ₂ − 2`) and 3D.
//!
//! Every `W` here is frame indifferent (`W(RF) = W(F)`), so `P Fᵀ` is symmetric and the
//! discrete elastic forces conserve angular momentum exactly.

use crate::error::{invalid, Result};

/// A `D × D` matrix.
pub type Mat<const D: usize> = nalgebra::SMatrix<f64, D, D>;

/// The constitutive models offered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaterialKind {
    /// `W = λ/2 (tr E)² + μ E:E`, `E = (FᵀF − I)/2`; `P = F S`, `S = λ tr E I + 2μ E`.
    StVenantKirchhoff,
    /// `W = μ/2 (tr C − d) − μ ln J + λ/2 (ln J)²`; `P = μ F + (λ ln J − μ) F⁻ᵀ`.
    NeoHookean,
    /// `W = μ/2 (tr C − d) − μ ln J` with the holonomic constraint `J − 1 = 0` on every
    /// free particle (RATTLE). The `−μ ln J` term vanishes on the constraint manifold and
    /// only makes the reference state stress free, so the multiplier is the pressure.
    IncompressibleNeoHookean,
}

impl MaterialKind {
    /// Parses the names used by the Python API and the command line.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "stvk" | "st_venant_kirchhoff" | "saint_venant_kirchhoff" | "st-venant-kirchhoff" => {
                Ok(Self::StVenantKirchhoff)
            }
            "neo_hookean" | "neo-hookean" | "neohookean" => Ok(Self::NeoHookean),
            "incompressible_neo_hookean" | "incompressible-neo-hookean" | "inh" => {
                Ok(Self::IncompressibleNeoHookean)
            }
            other => invalid(format!(
                "unknown material {other:?}; expected one of stvk, neo_hookean, \
                 incompressible_neo_hookean"
            )),
        }
    }

    /// The canonical name.
    pub fn name(self) -> &'static str {
        match self {
            Self::StVenantKirchhoff => "stvk",
            Self::NeoHookean => "neo_hookean",
            Self::IncompressibleNeoHookean => "incompressible_neo_hookean",
        }
    }
}

/// A material: model, density and the elastic constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub kind: MaterialKind,
    /// Reference density ρ₀ (kg/m³; volumes are `V = m/ρ₀`).
    pub density: f64,
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    /// Lamé's first parameter (unused by the incompressible model).
    pub lambda: f64,
    /// Shear modulus.
    pub mu: f64,
}

impl Material {
    /// Checks the constants: ρ₀ > 0, E > 0, −1 < ν < 1/2 (ν = 1/2 is accepted only for the
    /// incompressible model, where λ is not used).
    pub fn new(
        kind: MaterialKind,
        density: f64,
        youngs_modulus: f64,
        poisson: f64,
    ) -> Result<Self> {
        if !(density.is_finite() && density > 0.0) {
            return invalid(format!(
                "density must be positive and finite, got {density}"
            ));
        }
        if !(youngs_modulus.is_finite() && youngs_modulus > 0.0) {
            return invalid(format!(
                "Young's modulus must be positive and finite, got {youngs_modulus}"
            ));
        }
        let nu_max_ok = if kind == MaterialKind::IncompressibleNeoHookean {
            poisson <= 0.5
        } else {
            poisson < 0.5
        };
        if !(poisson.is_finite() && poisson > -1.0 && nu_max_ok) {
            return invalid(format!(
                "Poisson's ratio must lie in (-1, 0.5), got {poisson}"
            ));
        }
        let mu = youngs_modulus / (2.0 * (1.0 + poisson));
        let lambda = if poisson < 0.5 {
            youngs_modulus * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson))
        } else {
            f64::INFINITY
        };
        Ok(Self {
            kind,
            density,
            youngs_modulus,
            poisson_ratio: poisson,
            lambda,
            mu,
        })
    }

    /// Whether the model carries the constraint `J − 1 = 0`.
    pub fn incompressible(&self) -> bool {
        self.kind == MaterialKind::IncompressibleNeoHookean
    }

    /// Bulk modulus `K = E / (3 (1 − 2ν))` (infinite for ν = 1/2).
    pub fn bulk_modulus(&self) -> f64 {
        self.youngs_modulus / (3.0 * (1.0 - 2.0 * self.poisson_ratio))
    }

    /// The fastest elastic wave the explicit integrator must resolve: the P wave
    /// `√((λ + 2μ)/ρ₀)` for compressible models, the shear wave `√(μ/ρ₀)` for the
    /// incompressible one (pressure acts through the constraint).
    pub fn wave_speed(&self) -> f64 {
        if self.incompressible() {
            (self.mu / self.density).sqrt()
        } else {
            ((self.lambda + 2.0 * self.mu) / self.density).sqrt()
        }
    }

    /// `(W(F), P(F))`, or `None` where the model is undefined (`J ≤ 0` for the
    /// logarithmic models: an inverted particle).
    #[inline]
    pub fn energy_and_stress<const D: usize>(&self, f: &Mat<D>) -> Option<(f64, Mat<D>)> {
        let (lambda, mu) = (self.lambda, self.mu);
        let d = D as f64;
        match self.kind {
            MaterialKind::StVenantKirchhoff => {
                let e = (f.transpose() * f - Mat::<D>::identity()) * 0.5;
                let tr = e.trace();
                let s = e * (2.0 * mu) + Mat::<D>::identity() * (lambda * tr);
                let w = 0.5 * lambda * tr * tr + mu * e.component_mul(&e).sum();
                Some((w, f * s))
            }
            MaterialKind::NeoHookean | MaterialKind::IncompressibleNeoHookean => {
                let j = det(f);
                if !(j > 0.0 && j.is_finite()) {
                    return None;
                }
                let ln_j = j.ln();
                let f_inv_t = cofactor(f) / j;
                let tr_c = f.component_mul(f).sum();
                let vol = if self.kind == MaterialKind::NeoHookean {
                    lambda
                } else {
                    0.0
                };
                let w = 0.5 * mu * (tr_c - d) - mu * ln_j + 0.5 * vol * ln_j * ln_j;
                Some((w, f * mu + f_inv_t * (vol * ln_j - mu)))
            }
        }
    }
}

/// `det F` for `D = 2, 3`.
#[inline]
pub fn det<const D: usize>(m: &Mat<D>) -> f64 {
    match D {
        1 => m[(0, 0)],
        2 => m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)],
        3 => {
            m[(0, 0)] * (m[(1, 1)] * m[(2, 2)] - m[(1, 2)] * m[(2, 1)])
                - m[(0, 1)] * (m[(1, 0)] * m[(2, 2)] - m[(1, 2)] * m[(2, 0)])
                + m[(0, 2)] * (m[(1, 0)] * m[(2, 1)] - m[(1, 1)] * m[(2, 0)])
        }
        _ => f64::NAN,
    }
}

/// The cofactor matrix `cof F = ∂(det F)/∂F = det F · F⁻ᵀ` for `D = 2, 3`.
#[inline]
pub fn cofactor<const D: usize>(m: &Mat<D>) -> Mat<D> {
    let mut c = Mat::<D>::zeros();
    match D {
        1 => c[(0, 0)] = 1.0,
        2 => {
            c[(0, 0)] = m[(1, 1)];
            c[(0, 1)] = -m[(1, 0)];
            c[(1, 0)] = -m[(0, 1)];
            c[(1, 1)] = m[(0, 0)];
        }
        3 => {
            for i in 0..3 {
                let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
                for j in 0..3 {
                    let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
                    c[(i, j)] = m[(i1, j1)] * m[(i2, j2)] - m[(i1, j2)] * m[(i2, j1)];
                }
            }
        }
        _ => c.fill(f64::NAN),
    }
    c
}

/// `F⁻¹`, or `None` when singular or non-finite.
#[inline]
pub fn inverse<const D: usize>(m: &Mat<D>) -> Option<Mat<D>> {
    let j = det(m);
    if j == 0.0 || !j.is_finite() {
        return None;
    }
    Some(cofactor(m).transpose() / j)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample<const D: usize>() -> Mat<D> {
        let mut f = Mat::<D>::identity();
        let mut s = 0.13;
        for i in 0..D {
            for j in 0..D {
                s = (s * 7.31 + 0.17) % 1.0;
                f[(i, j)] += 0.3 * (s - 0.5);
            }
        }
        f
    }

    fn stress_matches_fd<const D: usize>(kind: MaterialKind) {
        let m = Material::new(kind, 1000.0, 2.0e6, 0.3975).unwrap();
        let f = sample::<D>();
        let (_, p) = m.energy_and_stress(&f).unwrap();
        let h = 1e-6;
        for a in 0..D {
            for b in 0..D {
                let mut fp = f;
                fp[(a, b)] += h;
                let mut fm = f;
                fm[(a, b)] -= h;
                let fd = (m.energy_and_stress(&fp).unwrap().0
                    - m.energy_and_stress(&fm).unwrap().0)
                    / (2.0 * h);
                assert!(
                    (fd - p[(a, b)]).abs() < 1e-6 * m.mu,
                    "{kind:?} D={D} P[{a}{b}] = {} vs fd {fd}",
                    p[(a, b)]
                );
            }
        }
        // Frame indifference: P Fᵀ symmetric; reference state stress free.
        let pft = p * f.transpose();
        assert!((pft - pft.transpose()).abs().max() < 1e-9 * m.mu);
        let (w0, p0) = m.energy_and_stress(&Mat::<D>::identity()).unwrap();
        assert!(w0.abs() < 1e-9 && p0.abs().max() < 1e-9 * m.mu, "{kind:?}");
    }

    #[test]
    fn stress_is_the_derivative_of_the_energy_2d_and_3d() {
        for kind in [
            MaterialKind::StVenantKirchhoff,
            MaterialKind::NeoHookean,
            MaterialKind::IncompressibleNeoHookean,
        ] {
            stress_matches_fd::<2>(kind);
            stress_matches_fd::<3>(kind);
        }
    }

    #[test]
    fn linearises_to_hooke() {
        // Small strain ε: P ≈ λ tr ε I + 2μ ε for both compressible models.
        for kind in [MaterialKind::StVenantKirchhoff, MaterialKind::NeoHookean] {
            let m = Material::new(kind, 1.0, 1.0, 0.25).unwrap();
            let mut eps = Mat::<3>::zeros();
            eps[(0, 0)] = 1e-7;
            eps[(1, 2)] = 2e-7;
            eps[(2, 1)] = 2e-7;
            let (_, p) = m.energy_and_stress(&(Mat::<3>::identity() + eps)).unwrap();
            let hooke = eps * (2.0 * m.mu) + Mat::<3>::identity() * (m.lambda * eps.trace());
            assert!((p - hooke).abs().max() < 1e-12, "{kind:?}");
        }
    }

    #[test]
    fn determinant_cofactor_inverse() {
        let f = sample::<3>();
        let inv = inverse(&f).unwrap();
        assert!((f * inv - Mat::<3>::identity()).abs().max() < 1e-14);
        let f2 = sample::<2>();
        assert!(
            (f2 * inverse(&f2).unwrap() - Mat::<2>::identity())
                .abs()
                .max()
                < 1e-14
        );
        assert!((det(&f) - f.determinant()).abs() < 1e-14);
    }

    #[test]
    fn rejects_bad_constants_and_names() {
        let k = MaterialKind::NeoHookean;
        assert!(Material::new(k, 0.0, 1.0, 0.3).is_err());
        assert!(Material::new(k, 1.0, -1.0, 0.3).is_err());
        assert!(Material::new(k, 1.0, 1.0, 0.5).is_err());
        assert!(Material::new(k, 1.0, 1.0, -1.0).is_err());
        assert!(Material::new(k, 1.0, f64::NAN, 0.3).is_err());
        assert!(Material::new(MaterialKind::IncompressibleNeoHookean, 1.0, 1.0, 0.5).is_ok());
        assert!(MaterialKind::parse("rubber").is_err());
        assert_eq!(MaterialKind::parse("stvk").unwrap().name(), "stvk");
        // An inverted particle has no neo-Hookean energy.
        let m = Material::new(k, 1.0, 1.0, 0.3).unwrap();
        let mut f = Mat::<2>::identity();
        f[(0, 0)] = -1.0;
        assert!(m.energy_and_stress(&f).is_none());
    }
}
