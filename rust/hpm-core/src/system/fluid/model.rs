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
use crate::linalg::SymmetricMatrix;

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

/// The sparsity pattern of `G M⁻¹ Gᵀ` (lower triangle by columns), built from the
/// neighbour lists: entry `(j, i)`, `j ≥ i`, exists when `i` and `j` share a fluid neighbour.
/// Only pairs inside the kernel support at the configuration of `geom` count (skin pairs
/// of the neighbour lists are left out).
pub fn newton_pattern<const D: usize>(
    nl: &NeighborList,
    geom: &Geometry<D>,
    n_mobile: usize,
) -> SymmetricMatrix {
    // A few runs of columns in parallel, each into one array of rows: a row is marked when
    // first reached through a common neighbour, so only a column's distinct rows are kept.
    let parts: Vec<(Vec<usize>, Vec<usize>, Vec<usize>)> = (0..n_mobile)
        .into_par_iter()
        .with_min_len(n_mobile.div_ceil(4 * rayon::current_num_threads()).max(1))
        .fold(
            || (vec![usize::MAX; n_mobile], Vec::new(), Vec::new()),
            |(mut mark, mut rows, mut lens), i| {
                let from = rows.len();
                for si in nl.range(i) {
                    let k = nl.index[si] as usize;
                    if k >= n_mobile || (k != i && geom.w[si] == 0.0) {
                        continue;
                    }
                    // The lists are sorted by index: start at the first j ≥ i.
                    for sk in nl.from_slot(si, k) {
                        let j = nl.index[sk] as usize;
                        if j >= n_mobile {
                            break;
                        }
                        if mark[j] != i && (j == k || geom.w[sk] > 0.0) {
                            mark[j] = i;
                            rows.push(j);
                        }
                    }
                }
                rows[from..].sort_unstable();
                debug_assert_eq!(rows.get(from), Some(&i));
                lens.push(rows.len() - from);
                (mark, rows, lens)
            },
        )
        .collect();
    let mut col_ptr = vec![0];
    for &len in parts.iter().flat_map(|p| &p.2) {
        col_ptr.push(col_ptr[col_ptr.len() - 1] + len);
    }
    let row_idx = parts.iter().map(|p| &p.1[..]).collect::<Vec<_>>().concat();
    SymmetricMatrix {
        n: n_mobile,
        diag: col_ptr[..n_mobile].to_vec(),
        values: vec![0.0; row_idx.len()],
        col_ptr,
        row_idx,
    }
}

/// Fills the values of `A = G M⁻¹ Gᵀ` (constraints masked by `active`: an inactive
/// constraint gets an identity row and column, so the pattern never changes).
///
/// Column `i` at a time (columns in parallel): `A_ji = Σ_k (∂g_i/∂q_k)·(∂g_j/∂q_k)/m_k`
/// over the fluid neighbours `k` of `i` (ascending) and their neighbours `j ≥ i` in the
/// pattern (found from the first `j ≥ i` of `k`'s sorted list), accumulated through a
/// row-to-slot map. Each entry receives its terms in ascending `k`, so the values are those
/// of the entry-by-entry merge of the two lists ([`assemble_newton_matrix_by_merge`]) bit
/// for bit, for about an eighth of the work.
pub fn assemble_newton_matrix<const D: usize>(
    model: &FluidModel<D>,
    nl: &NeighborList,
    geom: &Geometry<D>,
    active: &[bool],
    a: &mut SymmetricMatrix,
) {
    let nm = model.n_mobile;
    let n = a.n;
    let col_ptr = &a.col_ptr;
    let row_idx = &a.row_idx;
    // Split the values into one slice per column.
    let mut columns: Vec<(usize, &mut [f64])> = Vec::with_capacity(n);
    let mut rest: &mut [f64] = &mut a.values;
    for c in 0..n {
        let (head, tail) = rest.split_at_mut(col_ptr[c + 1] - col_ptr[c]);
        columns.push((c, head));
        rest = tail;
    }
    columns.par_iter_mut().for_each_init(
        || vec![u32::MAX; n],
        |slot_of, (i, values)| {
            let i = *i;
            let rows = &row_idx[col_ptr[i]..col_ptr[i + 1]];
            values.iter_mut().for_each(|v| *v = 0.0);
            if !active[i] {
                for (v, &j) in values.iter_mut().zip(rows) {
                    *v = if j == i { 1.0 } else { 0.0 };
                }
                return;
            }
            for (s, &j) in rows.iter().enumerate() {
                slot_of[j] = s as u32;
            }
            for si in nl.range(i) {
                let k = nl.index[si] as usize;
                // Skin pairs (outside the support) contribute exact zeros: skip them.
                if k >= nm || (k != i && geom.dw[si] == 0.0) {
                    continue;
                }
                let mk = model.mass[k];
                let gik = if k == i {
                    geom.g_self[i]
                } else {
                    geom.e[si] * (geom.c[i] * mk * geom.dw[si])
                };
                // The lists are sorted by index (walls last): start at the first j ≥ i and
                // stop at the first wall.
                for sk in nl.from_slot(si, k) {
                    let j = nl.index[sk] as usize;
                    if j >= nm {
                        break;
                    }
                    // (A skin pair, outside the support, has f' = 0 and adds an exact zero:
                    // testing for it costs more than the product.)
                    let s = slot_of[j];
                    if s == u32::MAX {
                        continue;
                    }
                    // (∂g_j/∂q_k)/m_k = c_j f'(r_jk) e_jk from k's slot of the pair, whose
                    // unit vector is e_kj = −e_jk exactly.
                    values[s as usize] += if j == k {
                        gik.dot(&geom.g_self[j]) / mk
                    } else {
                        -gik.dot(&geom.e[sk]) * (geom.c[j] * geom.dw[sk])
                    };
                }
            }
            for (v, &j) in values.iter_mut().zip(rows) {
                slot_of[j] = u32::MAX;
                if !active[j] {
                    *v = 0.0;
                }
            }
        },
    );
}

/// The entry-by-entry form of [`assemble_newton_matrix`]: each `A_ji` by a merge walk of
/// the two neighbour lists. Kept as the reference the fast form is tested against.
pub fn assemble_newton_matrix_by_merge<const D: usize>(
    model: &FluidModel<D>,
    nl: &NeighborList,
    geom: &Geometry<D>,
    active: &[bool],
    entry_col: &[u32],
    a: &mut SymmetricMatrix,
) {
    let nm = model.n_mobile;
    let row_idx = &a.row_idx;
    a.values.par_iter_mut().enumerate().for_each(|(s, v)| {
        let i = entry_col[s] as usize;
        let j = row_idx[s];
        if !active[i] || !active[j] {
            *v = if i == j { 1.0 } else { 0.0 };
            return;
        }
        // A_ij = Σ_k (∂g_i/∂q_k)·(∂g_j/∂q_k)/m_k over fluid k in both lists (merge walk).
        let (ri, rj) = (nl.range(i), nl.range(j));
        let (mut si, mut sj) = (ri.start, rj.start);
        let mut acc = 0.0;
        while si < ri.end && sj < rj.end {
            let ki = nl.index[si] as usize;
            let kj = nl.index[sj] as usize;
            if ki < kj {
                si += 1;
            } else if kj < ki {
                sj += 1;
            } else {
                let k = ki;
                if k < nm {
                    let mk = model.mass[k];
                    let gik = if k == i {
                        geom.g_self[i]
                    } else {
                        geom.e[si] * (geom.c[i] * mk * geom.dw[si])
                    };
                    acc += if k == j {
                        gik.dot(&geom.g_self[j]) / mk
                    } else {
                        gik.dot(&geom.e[sj]) * (geom.c[j] * geom.dw[sj])
                    };
                }
                si += 1;
                sj += 1;
            }
        }
        *v = acc;
    });
}

/// `diag(A)_i = Σ_k |∂g_i/∂q_k|²/m_k` (inactive constraints: 1), for Jacobi preconditioning.
pub fn newton_diagonal<const D: usize>(
    model: &FluidModel<D>,
    nl: &NeighborList,
    geom: &Geometry<D>,
    active: &[bool],
    out: &mut [f64],
) {
    let nm = model.n_mobile;
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        if !active[i] {
            *o = 1.0;
            return;
        }
        let mut acc = geom.g_self[i].norm_squared() / model.mass[i];
        for s in nl.range(i) {
            let k = nl.index[s] as usize;
            if k != i && k < nm {
                let g = geom.c[i] * model.mass[k] * geom.dw[s];
                acc += g * g / model.mass[k];
            }
        }
        *o = acc;
    });
}
