//! The discrete fluid Lagrangian of the paper (§2(2)–(3)):
//! `L = Σ m_i|q̇_i|²/2 − U(q) − Σ λ_i g_i(q)`, `g_i = V_i (1 − ρ0_i/ρ_i)`,
//! `ρ_i = Σ_j m_j f(|q_i − q_j|)` (self term included).
//!
//! With `e_ij = (q_j − q_i)/r_ij` and `c_i = V_i ρ0_i / ρ_i²` the constraint gradients are
//! `∂g_i/∂q_k = c_i m_k f'(r_ik) e_ik` (k ≠ i) and `∂g_i/∂q_i = −c_i Σ_j m_j f'(r_ij) e_ij`,
//! so the constraint force on `k`, `−Σ_i λ_i ∂g_i/∂q_k = Σ_j f'(r_kj) e_kj (λ_k c_k m_j + λ_j c_j m_k)`,
//! is a sum of central pair forces (the paper's `ṗ_i`): linear and angular momentum are
//! conserved exactly by the constraint forces.
//!
//! Particles `0..n_mobile` are fluid (degrees of freedom, each carries one constraint);
//! the rest are fixed wall particles that only enter the densities.

use crate::domain::Domain;
use crate::geometry::neighbors::NeighborList;
use crate::kernel::Kernel;
use crate::math::Vector;
use rayon::prelude::*;

/// Per-slot and per-particle quantities at one configuration `q`.
#[derive(Clone, Debug, Default)]
pub struct Geometry<const D: usize> {
    /// `f(r)` per neighbour slot (zero beyond the support, e.g. for skin pairs).
    pub w: Vec<f64>,
    /// `f'(r)` per neighbour slot.
    pub dw: Vec<f64>,
    /// Unit vector `e_ij` per slot (zero for the self slot).
    pub e: Vec<Vector<D>>,
    /// Density `ρ_i`.
    pub rho: Vec<f64>,
    /// `c_i = V_i ρ0_i / ρ_i²`.
    pub c: Vec<f64>,
    /// `∂g_i/∂q_i`.
    pub g_self: Vec<Vector<D>>,
    /// Force of the core repulsion on each fluid particle (empty when it is off).
    pub core_force: Vec<Vector<D>>,
    /// Core-repulsion energy per fluid particle: half of each fluid pair's, all of each
    /// wall pair's (empty when it is off).
    pub core_energy: Vec<f64>,
    /// The positions of the mobile particles this geometry was computed at, exactly as
    /// given (possibly unwrapped), so that a checkpoint can reproduce it bit for bit.
    pub source: Vec<Vector<D>>,
}

/// A planar wall: `layers` lattice layers of wall particles of mass `mass` at spacing
/// `spacing`, smeared uniformly along the axes parallel to the wall. Its density field
/// depends only on the normal coordinate, so the tangential momentum is an exact symmetry
/// of the discrete Lagrangian (fixed wall particles on a lattice break it at the lattice
/// scale).
#[derive(Clone, Debug)]
pub struct PlanarWall {
    pub axis: usize,
    pub position: f64,
    /// −1: the wall lies at coordinates below `position`; +1: above.
    pub side: f64,
    pub layers: usize,
    pub spacing: f64,
    pub mass: f64,
}

/// 16-point Gauss–Legendre nodes and weights on [0, 1].
const GL_NODES: [(f64, f64); 8] = [
    (0.0950125098376374, 0.1894506104550685),
    (0.2816035507792589, 0.1826034150449236),
    (0.4580167776572274, 0.1691565193950025),
    (0.6178762444026438, 0.1495959888165767),
    (0.755404408355003, 0.1246289712555339),
    (0.8656312023878318, 0.0951585116824928),
    (0.9445750230732326, 0.0622535239386479),
    (0.9894009349916499, 0.0271524594117541),
];

impl PlanarWall {
    /// `(ρ_w, dρ_w/dx_axis)` at normal coordinate `y`: the kernel integrated over each
    /// layer plane, `F(η) = ∫ f(√(|s|² + η²)) ds`, by a fixed Gauss–Legendre rule that is
    /// differentiated exactly (so forces stay exact gradients of the discrete energy).
    pub fn density<const D: usize>(&self, kernel: &Kernel<D>, y: f64) -> (f64, f64) {
        let r_sup = kernel.radius();
        let areal = self.mass / self.spacing.powi(D as i32 - 1);
        let mut rho = 0.0;
        let mut drho = 0.0;
        for l in 0..self.layers {
            let yl = self.position + self.side * (l as f64 + 0.5) * self.spacing;
            let eta = y - yl;
            let ell2 = r_sup * r_sup - eta * eta;
            if ell2 <= 0.0 {
                continue;
            }
            let ell = ell2.sqrt();
            // Nodes of [0,1] mapped symmetrically: x = (1 ± t)/2 over the 16-point rule.
            let (mut s0, mut s1, mut t0, mut t1) = (0.0, 0.0, 0.0, 0.0);
            for &(t, w) in &GL_NODES {
                for x in [0.5 * (1.0 - t), 0.5 * (1.0 + t)] {
                    let w = 0.5 * w;
                    let s = ell * x;
                    let r = (s * s + eta * eta).sqrt();
                    let (f, df) = kernel.value_and_derivative(r);
                    let dr = if r > 0.0 {
                        eta * (1.0 - x * x) / r
                    } else {
                        0.0
                    };
                    if D == 2 {
                        s0 += w * f;
                        t0 += w * df * dr;
                    } else {
                        s1 += w * x * f;
                        t1 += w * x * df * dr;
                    }
                }
            }
            if D == 2 {
                // F = 2ℓ Σ w f,  F' = 2(ℓ' Σ w f + ℓ Σ w f' dr/dη), ℓ' = −η/ℓ.
                rho += areal * 2.0 * ell * s0;
                drho += areal * 2.0 * (-eta / ell * s0 + ell * t0);
            } else {
                // F = 2π ℓ² Σ w x f,  F' = 2π(−2η Σ w x f + ℓ² Σ w x f' dr/dη).
                let tau = 2.0 * std::f64::consts::PI;
                rho += areal * tau * ell2 * s1;
                drho += areal * tau * (-2.0 * eta * s1 + ell2 * t1);
            }
        }
        (rho, drho)
    }
}

/// A short-range repulsive pair potential, part of `U(q)`:
/// `φ(r) = P_c V̄ (1 − r/r_c)⁴` for `r < r_c` (zero beyond, C³ at `r_c`), with `V̄` the mean
/// volume of the pair (the fluid particle's own for a wall pair). It is inert while
/// particles keep their spacing (`r_c` below the nearest-neighbour distance) and stops the
/// pairing of particles that the density constraint alone does not resist: a smooth kernel
/// has `f'(0) = 0`, so the constraint force between two close particles vanishes with
/// their distance. Being a term of the Lagrangian, it keeps energy, momentum and angular
/// momentum.
///
/// With `smooth`, `φ(r) = P_c V̄ (1 − r²/r_c²)⁴` instead: a function of `r²`, so smooth at
/// `r = 0` with a bounded `φ'(r)/r` (the transverse stiffness), where the default profile
/// is a cone (`φ'(0) = −4 P_c/r_c`) whose transverse stiffness grows as `1/r`, which no
/// time step resolves when a pair passes through coincidence (`docs/method.md`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoreRepulsion {
    /// Radius `r_c`.
    pub radius: f64,
    /// Pressure scale `P_c`.
    pub pressure: f64,
    /// The profile `(1 − r²/r_c²)⁴` instead of `(1 − r/r_c)⁴`.
    pub smooth: bool,
}

impl CoreRepulsion {
    /// `(φ(r)/V̄, φ'(r)/V̄)`.
    #[inline]
    pub fn value_and_derivative(&self, r: f64) -> (f64, f64) {
        if r >= self.radius {
            return (0.0, 0.0);
        }
        if self.smooth {
            let x = r / self.radius;
            let s = 1.0 - x * x;
            let s3 = s * s * s;
            return (
                self.pressure * s3 * s,
                -8.0 * self.pressure * s3 * x / self.radius,
            );
        }
        let s = 1.0 - r / self.radius;
        let s3 = s * s * s;
        (
            self.pressure * s3 * s,
            -4.0 * self.pressure * s3 / self.radius,
        )
    }
}

/// The static description of the fluid: masses, volumes, reference densities.
#[derive(Clone, Debug)]
pub struct FluidModel<const D: usize> {
    pub kernel: Kernel<D>,
    pub domain: Domain<D>,
    /// Masses of all particles (fluid then wall).
    pub mass: Vec<f64>,
    /// Fluid particle count.
    pub n_mobile: usize,
    /// `V_i` (fluid particles).
    pub volume: Vec<f64>,
    /// `ρ0_i` (fluid particles).
    pub rho0: Vec<f64>,
    pub planar_walls: Vec<PlanarWall>,
    /// Short-range repulsion between particles (off: `None`).
    pub core: Option<CoreRepulsion>,
}

impl<const D: usize> FluidModel<D> {
    /// Core-repulsion force and energy of each fluid particle at `q` (see
    /// [`CoreRepulsion`]); the vectors are emptied when the repulsion is off.
    pub fn core_forces(
        &self,
        q: &[Vector<D>],
        nl: &NeighborList,
        force: &mut Vec<Vector<D>>,
        energy: &mut Vec<f64>,
    ) {
        let Some(core) = self.core else {
            force.clear();
            energy.clear();
            return;
        };
        let nm = self.n_mobile;
        force.resize(nm, Vector::<D>::zeros());
        energy.resize(nm, 0.0);
        let rc2 = core.radius * core.radius;
        force
            .par_iter_mut()
            .zip(energy.par_iter_mut())
            .enumerate()
            .for_each(|(i, (f, e))| {
                let qi = q[i];
                let mut acc = Vector::<D>::zeros();
                let mut en = 0.0;
                for &j in nl.of(i) {
                    let j = j as usize;
                    if j == i {
                        continue;
                    }
                    let d = self.domain.min_image(q[j] - qi);
                    let r2 = d.norm_squared();
                    if r2 >= rc2 {
                        continue;
                    }
                    let r = r2.sqrt();
                    let (phi, dphi) = core.value_and_derivative(r);
                    let (vbar, share) = if j < nm {
                        (0.5 * (self.volume[i] + self.volume[j]), 0.5)
                    } else {
                        (self.volume[i], 1.0)
                    };
                    en += share * vbar * phi;
                    // F_i = −∂φ/∂q_i = φ'(r) (q_j − q_i)/r.
                    if r > 0.0 {
                        acc += d * (vbar * dphi / r);
                    }
                }
                *f = acc;
                *e = en;
            });
    }

    /// Densities only, at configuration `q` (all particles), for the Newton iterations.
    pub fn density(&self, q: &[Vector<D>], nl: &NeighborList, rho: &mut [f64]) {
        let k = &self.kernel;
        rho.par_iter_mut().enumerate().for_each(|(i, rho_i)| {
            let qi = q[i];
            let mut acc = 0.0;
            for &j in nl.of(i) {
                let j = j as usize;
                let r2 = self.domain.min_image(q[j] - qi).norm_squared();
                // Skin pairs add exact zeros: skip their square root and kernel.
                if k.beyond_sq(r2) {
                    continue;
                }
                acc += self.mass[j] * k.value(r2.sqrt());
            }
            for w in &self.planar_walls {
                acc += w.density(k, qi[w.axis]).0;
            }
            *rho_i = acc;
        });
    }

    /// Full geometry at configuration `q`. `slot_owner[s]` is the particle whose list holds slot `s`.
    pub fn geometry(
        &self,
        q: &[Vector<D>],
        nl: &NeighborList,
        slot_owner: &[u32],
        geom: &mut Geometry<D>,
    ) {
        let np = nl.pairs();
        let nm = self.n_mobile;
        geom.w.resize(np, 0.0);
        geom.dw.resize(np, 0.0);
        geom.e.resize(np, Vector::<D>::zeros());
        geom.rho.resize(nm, 0.0);
        geom.c.resize(nm, 0.0);
        geom.g_self.resize(nm, Vector::<D>::zeros());
        geom.source.clear();
        geom.source.extend_from_slice(&q[..nm]);
        let k = &self.kernel;
        geom.w
            .par_iter_mut()
            .zip(geom.dw.par_iter_mut())
            .zip(geom.e.par_iter_mut())
            .enumerate()
            .for_each(|(s, ((w, dw), e))| {
                let i = slot_owner[s] as usize;
                let j = nl.index[s] as usize;
                if i == j {
                    let (w0, _) = k.value_and_derivative(0.0);
                    *w = w0;
                    *dw = 0.0;
                    *e = Vector::<D>::zeros();
                } else {
                    let d = self.domain.min_image(q[j] - q[i]);
                    let r = d.norm();
                    let (wv, dwv) = k.value_and_derivative(r);
                    *w = wv;
                    *dw = dwv;
                    *e = if r > 0.0 { d / r } else { Vector::<D>::zeros() };
                }
            });
        let (w, dw, e) = (&geom.w, &geom.dw, &geom.e);
        geom.rho
            .par_iter_mut()
            .zip(geom.c.par_iter_mut())
            .zip(geom.g_self.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((rho, c), gs))| {
                let mut acc = 0.0;
                let mut grad = Vector::<D>::zeros();
                for s in nl.range(i) {
                    let mj = self.mass[nl.index[s] as usize];
                    acc += mj * w[s];
                    grad += e[s] * (mj * dw[s]);
                }
                for wall in &self.planar_walls {
                    let (rw, drw) = wall.density(k, q[i][wall.axis]);
                    acc += rw;
                    // ∂ρ_i/∂q_i = −Σ m_j f' e_ij + ρ_w' ê, and g_self = −c · grad below.
                    grad[wall.axis] -= drw;
                }
                *rho = acc;
                *c = self.volume[i] * self.rho0[i] / (acc * acc);
                *gs = -grad * *c;
            });
        self.core_forces(q, nl, &mut geom.core_force, &mut geom.core_energy);
    }

    /// `out_k = (Gᵀ λ)_k = Σ_i λ_i ∂g_i/∂q_k` for fluid `k`; `active` masks the constraints.
    pub fn gradient_transpose(
        &self,
        nl: &NeighborList,
        geom: &Geometry<D>,
        lambda: &[f64],
        out: &mut [Vector<D>],
    ) {
        let nm = self.n_mobile;
        out.par_iter_mut().enumerate().for_each(|(k, o)| {
            let mk = self.mass[k];
            let mut acc = geom.g_self[k] * lambda[k];
            for s in nl.range(k) {
                let i = nl.index[s] as usize;
                // Skin pairs (f' = 0) add exact zeros.
                if i == k || i >= nm || geom.dw[s] == 0.0 {
                    continue;
                }
                // ∂g_i/∂q_k = c_i m_k f'(r) e_ik, e_ik = −e_ki (slot s holds e_ki).
                acc -= geom.e[s] * (lambda[i] * geom.c[i] * mk * geom.dw[s]);
            }
            *o = acc;
        });
    }

    /// `out_i = (G v)_i = Σ_k ∂g_i/∂q_k · v_k` (walls at rest): the rate of change of `g_i`.
    pub fn gradient_times(
        &self,
        nl: &NeighborList,
        geom: &Geometry<D>,
        velocity: &[Vector<D>],
        out: &mut [f64],
    ) {
        let nm = self.n_mobile;
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            // (G v)_i = ∂g_i/∂q_i · v_i + Σ_{k≠i} c_i m_k f'(r_ik) e_ik · v_k.
            let mut acc = 0.0;
            for s in nl.range(i) {
                let j = nl.index[s] as usize;
                if j != i && j < nm && geom.dw[s] != 0.0 {
                    acc += self.mass[j] * geom.dw[s] * geom.e[s].dot(&velocity[j]);
                }
            }
            *o = geom.g_self[i].dot(&velocity[i]) + geom.c[i] * acc;
        });
    }
}
