//! The reference discretisation of a set of elastic bodies (total Lagrangian): neighbour
//! lists within each body, found once in the reference configuration and never searched
//! again, and the corrected kernel-gradient weights that define the deformation gradient.
//!
//! With `X_ij = X_j − X_i`, `g_ij = f'(|X_ij|) X_ij/|X_ij|` and the correction matrix
//! `B_i = Σ_j V_j X_ij ⊗ g_ij`, the weights are `a_ij = V_j B_i⁻ᵀ g_ij` and
//!
//! ```text
//! F_i = Σ_{j∈N(i)} (x_j − x_i) ⊗ a_ij = Σ_{k∈N(i)} x_k ⊗ b_ik,   b_ik = a_ik (k ≠ i),  b_ii = −Σ_j a_ij,
//! ```
//!
//! so `F_i = A` exactly whenever `x = A X + c`, at the boundary too (`Σ_j a_ij ⊗ X_ij = I`
//! by construction of `B_i`).

use super::material::{inverse, Mat};
use crate::domain::Domain;
use crate::error::{invalid, HpmError, Result};
use crate::geometry::neighbors::NeighborList;
use crate::kernel::Kernel;
use crate::math::Vector;
use rayon::prelude::*;

/// Reference neighbour data, one entry per slot of the CSR lists (self slot included).
#[derive(Clone, Debug)]
pub struct Reference<const D: usize> {
    /// Neighbours within the same body in the reference configuration (self included,
    /// sorted); symmetric: `k ∈ N(i) ⇔ i ∈ N(k)`.
    pub nl: NeighborList,
    /// `b_ik` (self slot: `−Σ_j a_ij`).
    pub b: Vec<Vector<D>>,
    /// `X_k − X_i`.
    pub xref: Vec<Vector<D>>,
    /// Hourglass weight `V_i V_k f(|X_ik|) / |X_ik|²` (0 on the self slot).
    pub hg: Vec<f64>,
    /// Slot of the pair `(k, i)` in `k`'s list, for the slot `(i, k)`.
    pub transpose: Vec<u32>,
    /// Owner `i` of each slot.
    pub owner: Vec<u32>,
}

impl<const D: usize> Reference<D> {
    /// Builds the reference data; `x` are the reference positions.
    pub fn build(
        x: &[Vector<D>],
        volume: &[f64],
        body: &[u32],
        kernel: &Kernel<D>,
    ) -> Result<Self> {
        let n = x.len();
        let all = NeighborList::build(x, n, &Domain::<D>::open(), kernel.radius())?;
        // Keep neighbours of the same body only.
        let mut start = Vec::with_capacity(n + 1);
        let mut index = Vec::with_capacity(all.pairs());
        start.push(0);
        for i in 0..n {
            index.extend(
                all.of(i)
                    .iter()
                    .copied()
                    .filter(|&j| body[j as usize] == body[i]),
            );
            start.push(index.len());
        }
        let mut nl = NeighborList {
            start,
            index,
            first_from: Vec::new(),
            cutoff: kernel.radius(),
        };
        nl.index_first_from()?;
        let m = nl.pairs();
        let mut owner = vec![0u32; m];
        for i in 0..n {
            for s in nl.range(i) {
                owner[s] = i as u32;
            }
        }
        let xref: Vec<Vector<D>> = (0..m)
            .into_par_iter()
            .map(|s| x[nl.index[s] as usize] - x[owner[s] as usize])
            .collect();
        // Correction matrices and weights, per particle.
        let per: Vec<std::result::Result<Vec<Vector<D>>, usize>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let mut bm = Mat::<D>::zeros();
                let mut g = Vec::with_capacity(nl.range(i).len());
                for s in nl.range(i) {
                    let k = nl.index[s] as usize;
                    let d = xref[s];
                    let r = d.norm();
                    let gv = if k == i || r == 0.0 {
                        Vector::<D>::zeros()
                    } else {
                        d * (kernel.derivative(r) / r)
                    };
                    bm += d * gv.transpose() * volume[k];
                    g.push(gv * volume[k]);
                }
                // B ≈ −I for a full neighbourhood; a near-singular B means too few
                // (or collinear) neighbours.
                if super::material::det(&bm).abs() < 1e-6 {
                    return Err(i);
                }
                let binv_t = inverse(&bm).ok_or(i)?.transpose();
                let mut sum = Vector::<D>::zeros();
                let mut out = Vec::with_capacity(g.len());
                for gv in &g {
                    let a = binv_t * gv;
                    sum += a;
                    out.push(a);
                }
                for (slot, s) in nl.range(i).enumerate() {
                    if nl.index[s] as usize == i {
                        out[slot] = -sum;
                    }
                }
                Ok(out)
            })
            .collect();
        let mut b = Vec::with_capacity(m);
        for (i, r) in per.into_iter().enumerate() {
            match r {
                Ok(v) => b.extend(v),
                Err(_) => {
                    return invalid(format!(
                        "particle {i} has too few reference neighbours within its body \
                         ({} within the support radius {}) to define a deformation gradient; \
                         check the spacing and the support",
                        nl.range(i).len().saturating_sub(1),
                        kernel.radius()
                    ))
                }
            }
        }
        let hg: Vec<f64> = (0..m)
            .into_par_iter()
            .map(|s| {
                let (i, k) = (owner[s] as usize, nl.index[s] as usize);
                let r2 = xref[s].norm_squared();
                if i == k || r2 == 0.0 {
                    0.0
                } else {
                    volume[i] * volume[k] * kernel.value(r2.sqrt()) / r2
                }
            })
            .collect();
        let transpose: Vec<Option<u32>> = (0..m)
            .into_par_iter()
            .map(|s| {
                let (i, k) = (owner[s], nl.index[s] as usize);
                let r = nl.range(k);
                nl.index[r.clone()]
                    .binary_search(&i)
                    .ok()
                    .map(|p| (r.start + p) as u32)
            })
            .collect();
        let transpose: Vec<u32> = transpose
            .into_iter()
            .collect::<Option<Vec<u32>>>()
            .ok_or_else(|| {
                HpmError::InvalidInput(
                    "reference neighbour lists are not symmetric (coincident particles?)".into(),
                )
            })?;
        Ok(Self {
            nl,
            b,
            xref,
            hg,
            transpose,
            owner,
        })
    }

    /// `F_i` at positions `q`.
    #[inline]
    pub fn deformation_gradient(&self, q: &[Vector<D>], i: usize) -> Mat<D> {
        let qi = q[i];
        let mut f = Mat::<D>::zeros();
        for s in self.nl.range(i) {
            let k = self.nl.index[s] as usize;
            if k != i {
                f += (q[k] - qi) * self.b[s].transpose();
            }
        }
        f
    }
}
