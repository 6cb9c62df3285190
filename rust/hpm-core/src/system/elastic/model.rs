//! The elastic model: reference neighbours, deformation gradients, strain and hourglass
//! energies, contact and wall potentials, and the volume constraints `J_i − 1 = 0` with the
//! products `Gᵀy`, `Gv` and the values of `G M⁻¹ Gᵀ`.

use super::body::Reference;
use super::material::{self, Mat, Material};
use super::physics::Wall;
use crate::domain::Domain;
use crate::error::{invalid, HpmError, Result};
use crate::geometry::neighbors::{CellScratch, NeighborList};
use crate::linalg::SymmetricMatrix;
use crate::math::Vector;
use rayon::prelude::*;

/// Energies of the potential part at one configuration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energies {
    pub strain: f64,
    pub hourglass: f64,
    pub gravity: f64,
    pub contact: f64,
}

/// Immutable model data.
pub(crate) struct Model<const D: usize> {
    pub(crate) material: Material,
    pub(crate) reference: Reference<D>,
    pub(crate) mass: Vec<f64>,
    pub(crate) volume: Vec<f64>,
    pub(crate) free: Vec<bool>,
    pub(crate) body: Vec<u32>,
    pub(crate) gravity: Vector<D>,
    /// `κ μ`.
    pub(crate) hourglass_modulus: f64,
    pub(crate) contact_stiffness: f64,
    pub(crate) contact_radius: f64,
    pub(crate) wall_radius: f64,
    pub(crate) walls: Vec<Wall<D>>,
    pub(crate) multibody: bool,
}

/// Per-particle results of one evaluation.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ParticleWork<const D: usize> {
    pub(crate) f: Mat<D>,
    /// `cof F` (the gradient of `J` with respect to `F`).
    pub(crate) cof: Mat<D>,
    /// `V_i P_i − H_i`: contracts with `b_ik` to give `∂E/∂x_k`.
    pub(crate) stress: Mat<D>,
    pub(crate) w_strain: f64,
    pub(crate) w_hourglass: f64,
    pub(crate) w_external: f64,
}

impl<const D: usize> Default for ParticleWork<D> {
    fn default() -> Self {
        Self {
            f: Mat::<D>::identity(),
            cof: Mat::<D>::identity(),
            stress: Mat::<D>::zeros(),
            w_strain: 0.0,
            w_hourglass: 0.0,
            w_external: 0.0,
        }
    }
}

/// Scratch of one potential evaluation.
#[derive(Default)]
pub(crate) struct Work<const D: usize> {
    pub(crate) part: Vec<ParticleWork<D>>,
    /// `κμ h_ij (x_ij − F_i X_ij)` per slot.
    pub(crate) ce: Vec<Vector<D>>,
    /// `∂U/∂q_k` (total potential).
    pub(crate) grad: Vec<Vector<D>>,
    pub(crate) contact: NeighborList,
    /// Buffers of the contact cell lists, reused across evaluations.
    pub(crate) cells: CellScratch,
    pub(crate) contact_pairs: u32,
    pub(crate) energies: Energies,
    /// Per particle: external potential and contact pairs counted from it.
    pub(crate) ext: Vec<(f64, u32)>,
}

/// Constrained particle of each row, and row of each particle (`u32::MAX`: none).
pub(crate) struct RowMap {
    pub(crate) rows: Vec<u32>,
    pub(crate) row_of: Vec<u32>,
}

/// The rows of the volume constraints and the (fixed) pattern of `G M⁻¹ Gᵀ`: the
/// reference neighbours never change.
pub(crate) struct Pattern {
    pub map: RowMap,
    pub matrix: SymmetricMatrix,
    /// Column of each stored entry.
    pub entry_col: Vec<u32>,
}

impl<const D: usize> Model<D> {
    /// Energies and `∂U/∂q` at `q` into `work`.
    pub(crate) fn evaluate(&self, q: &[Vector<D>], work: &mut Work<D>) -> Result<()> {
        let r = &self.reference;
        let nl = &r.nl;
        let n = q.len();
        // 1. Deformation gradients.
        work.part.par_iter_mut().enumerate().for_each(|(i, w)| {
            w.f = r.deformation_gradient(q, i);
            w.cof = material::cofactor(&w.f);
        });
        // 2. Hourglass residuals per slot.
        let km = self.hourglass_modulus;
        let part = &work.part;
        if km > 0.0 {
            work.ce.par_iter_mut().enumerate().for_each(|(s, ce)| {
                let i = r.owner[s] as usize;
                let k = nl.index[s] as usize;
                *ce = if i == k {
                    Vector::<D>::zeros()
                } else {
                    (q[k] - q[i] - part[i].f * r.xref[s]) * (km * r.hg[s])
                };
            });
        }
        // 3. Stresses and energies.
        let ce = &work.ce;
        let bad = work
            .part
            .par_iter_mut()
            .enumerate()
            .filter_map(|(i, w)| {
                let (energy, p) = match self.material.energy_and_stress(&w.f) {
                    Some(x) => x,
                    None => return Some(i),
                };
                let mut h = Mat::<D>::zeros();
                let mut e_hg = 0.0;
                if km > 0.0 {
                    for s in nl.range(i) {
                        if r.hg[s] > 0.0 {
                            h += ce[s] * r.xref[s].transpose();
                            e_hg += 0.5 * ce[s].norm_squared() / (km * r.hg[s]);
                        }
                    }
                }
                w.stress = p * self.volume[i] - h;
                w.w_strain = self.volume[i] * energy;
                w.w_hourglass = e_hg;
                if !(w.w_strain.is_finite() && w.stress.iter().all(|x| x.is_finite())) {
                    return Some(i);
                }
                None
            })
            .min();
        if let Some(i) = bad {
            let j = material::det(&work.part[i].f);
            return Err(HpmError::NonFinite {
                step: 0,
                what: format!("particle {i} inverted or degenerate (J = {j:.3e})"),
            });
        }
        // 4. Contact lists between different bodies.
        work.contact_pairs = 0;
        if self.multibody && self.contact_stiffness > 0.0 {
            let (contact, cells) = (&mut work.contact, &mut work.cells);
            contact.rebuild(q, n, &Domain::<D>::open(), self.contact_radius, cells)?;
        }
        // 5. Gradients (gather over each particle's reference neighbours).
        let part = &work.part;
        let contact = &work.contact;
        let multibody = self.multibody && self.contact_stiffness > 0.0;
        let (kc, rc, rw) = (
            self.contact_stiffness,
            self.contact_radius,
            self.wall_radius,
        );
        let pairs: u32 = {
            let grad = &mut work.grad;
            grad.par_iter_mut()
                .zip(work.ext.par_iter_mut())
                .enumerate()
                .for_each(|(k, (g, ext))| {
                    let mut acc = Vector::<D>::zeros();
                    for s in nl.range(k) {
                        let i = nl.index[s] as usize;
                        let t = r.transpose[s] as usize;
                        acc += part[i].stress * r.b[t];
                        if km > 0.0 {
                            acc += ce[t] - ce[s];
                        }
                    }
                    let mut u = -self.mass[k] * self.gravity.dot(&q[k]);
                    acc -= self.gravity * self.mass[k];
                    let vk = self.volume[k];
                    for wall in &self.walls {
                        let delta = wall.normal.dot(&q[k]) - wall.offset;
                        if delta < rw {
                            let x = 1.0 - delta / rw;
                            u += kc * vk * x * x * x;
                            acc -= wall.normal * (3.0 * kc * vk * x * x / rw);
                        }
                    }
                    let mut np = 0u32;
                    if multibody {
                        for &j in contact.of(k) {
                            let j = j as usize;
                            if self.body[j] == self.body[k] {
                                continue;
                            }
                            let d = q[k] - q[j];
                            let dist = d.norm();
                            if dist >= rc || dist == 0.0 {
                                continue;
                            }
                            np += 1;
                            let vbar = 0.5 * (vk + self.volume[j]);
                            let x = 1.0 - dist / rc;
                            // Each pair is visited from both ends: half the energy each.
                            u += 0.5 * kc * vbar * x * x * x;
                            acc -= d * (3.0 * kc * vbar * x * x / (rc * dist));
                        }
                    }
                    *g = acc;
                    *ext = (u, np);
                });
            let mut total = 0u32;
            for (w, &(u, np)) in work.part.iter_mut().zip(&work.ext) {
                w.w_external = u;
                total += np;
            }
            total / 2
        };
        work.contact_pairs = pairs;
        // 6. Energies, summed in a fixed order.
        let mut e = Energies::default();
        let mut e_ext = 0.0;
        for w in &work.part {
            e.strain += w.w_strain;
            e.hourglass += w.w_hourglass;
            e_ext += w.w_external;
        }
        // Split external into gravity and contact for reporting.
        let mut e_grav = 0.0;
        for k in 0..n {
            e_grav -= self.mass[k] * self.gravity.dot(&q[k]);
        }
        e.gravity = e_grav;
        e.contact = e_ext - e_grav;
        work.energies = e;
        Ok(())
    }

    /// `out_k = Σ_i y_row(i) cof_i b_ik` (`Gᵀ y`) for free `k`, zero for prescribed `k`.
    pub(crate) fn apply_gt(&self, c: &RowMap, cof: &[Mat<D>], y: &[f64], out: &mut [Vector<D>]) {
        let r = &self.reference;
        out.par_iter_mut().enumerate().for_each(|(k, o)| {
            let mut acc = Vector::<D>::zeros();
            if self.free[k] {
                for s in r.nl.range(k) {
                    let i = r.nl.index[s] as usize;
                    let row = c.row_of[i];
                    if row != u32::MAX {
                        acc += cof[i] * r.b[r.transpose[s] as usize] * y[row as usize];
                    }
                }
            }
            *o = acc;
        });
    }

    /// `out_r = Σ_k (cof_i b_ik) · v_k` over free `k` (`G v`).
    pub(crate) fn apply_g(&self, c: &RowMap, cof: &[Mat<D>], v: &[Vector<D>], out: &mut [f64]) {
        let r = &self.reference;
        out.par_iter_mut().enumerate().for_each(|(row, o)| {
            let i = c.rows[row] as usize;
            let mut acc = 0.0;
            for s in r.nl.range(i) {
                let k = r.nl.index[s] as usize;
                if self.free[k] {
                    acc += (cof[i] * r.b[s]).dot(&v[k]);
                }
            }
            *o = acc;
        });
    }

    /// Values of `A = G M⁻¹ Gᵀ` at cofactors `cof`.
    pub(crate) fn assemble(&self, pat: &Pattern, cof: &[Mat<D>], matrix: &mut SymmetricMatrix) {
        let r = &self.reference;
        let nl = &r.nl;
        let rows = &pat.map.rows;
        let entry_col = &pat.entry_col;
        let row_idx = &pat.matrix.row_idx;
        matrix.values.par_iter_mut().enumerate().for_each(|(e, v)| {
            let i = rows[entry_col[e] as usize] as usize;
            let j = rows[row_idx[e]] as usize;
            let (ri, rj) = (nl.range(i), nl.range(j));
            let (mut si, mut sj) = (ri.start, rj.start);
            let mut acc = 0.0;
            while si < ri.end && sj < rj.end {
                let ki = nl.index[si];
                let kj = nl.index[sj];
                if ki < kj {
                    si += 1;
                } else if kj < ki {
                    sj += 1;
                } else {
                    let k = ki as usize;
                    if self.free[k] {
                        let gi = cof[i] * r.b[si];
                        let gj = cof[j] * r.b[sj];
                        acc += gi.dot(&gj) / self.mass[k];
                    }
                    si += 1;
                    sj += 1;
                }
            }
            *v = acc;
        });
    }

    /// `max_i |J_i − 1|` over rows at `q`, and `J_i − 1` into `out`.
    pub(crate) fn constraint_values(&self, c: &RowMap, q: &[Vector<D>], out: &mut [f64]) -> f64 {
        let r = &self.reference;
        out.par_iter_mut().enumerate().for_each(|(row, o)| {
            let i = c.rows[row] as usize;
            *o = material::det(&r.deformation_gradient(q, i)) - 1.0;
        });
        out.iter().fold(0.0f64, |m, x| m.max(x.abs()))
    }
}

impl Pattern {
    /// Rows for the free particles and the lower-triangle pattern of `G M⁻¹ Gᵀ`.
    pub(crate) fn build<const D: usize>(model: &Model<D>) -> Result<Self> {
        let n = model.mass.len();
        let nl = &model.reference.nl;
        let mut rows = Vec::new();
        let mut row_of = vec![u32::MAX; n];
        for i in 0..n {
            if model.free[i] {
                row_of[i] = rows.len() as u32;
                rows.push(i as u32);
            }
        }
        let nr = rows.len();
        // Column c (particle i): rows r ≥ c of particles sharing a free neighbour with i.
        let cols: Vec<Vec<usize>> = (0..nr)
            .into_par_iter()
            .map(|c| {
                let i = rows[c] as usize;
                let mut out = Vec::new();
                for &k in nl.of(i) {
                    if !model.free[k as usize] {
                        continue;
                    }
                    for &j in nl.of(k as usize) {
                        let rj = row_of[j as usize];
                        if rj != u32::MAX && rj as usize >= c {
                            out.push(rj as usize);
                        }
                    }
                }
                out.sort_unstable();
                out.dedup();
                out
            })
            .collect();
        let mut col_ptr = Vec::with_capacity(nr + 1);
        let mut row_idx = Vec::new();
        let mut entry_col = Vec::new();
        let mut diag = Vec::with_capacity(nr);
        col_ptr.push(0);
        for (c, col) in cols.into_iter().enumerate() {
            if col.first() != Some(&c) {
                return invalid(format!(
                    "constrained particle {} has no free neighbour",
                    rows[c]
                ));
            }
            diag.push(row_idx.len());
            for r in col {
                row_idx.push(r);
                entry_col.push(c as u32);
            }
            col_ptr.push(row_idx.len());
        }
        let nnz = row_idx.len();
        let matrix = SymmetricMatrix {
            n: nr,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            diag,
        };
        Ok(Self {
            map: RowMap { rows, row_of },
            matrix,
            entry_col,
        })
    }
}
