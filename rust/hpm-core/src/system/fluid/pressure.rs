//! The pressure as users see it: the kernel-smoothed multipliers.
//!
//! The multipliers `λ_i` (Pa) are what the dynamics uses, and they are exact, but the
//! Newton matrix `G M⁻¹ Gᵀ` cannot see the part of `λ` in (or near) the null space of
//! `Gᵀ`: on a lattice, a field alternating between neighbours (a checkerboard, or
//! alternate rows) exerts almost no force, so the solve leaves it as it finds it and the
//! raw field looks speckled. The Shepard-normalised kernel average
//!
//! `p̃_i = Σ_j V_j λ_j f(|q_i − q_j|) / Σ_j V_j f(|q_i − q_j|)`
//!
//! over the fluid particles `j` within the support (`i` included), with the run's kernel
//! and the current positions, damps that mode (a linear field passes unchanged through a
//! symmetric neighbourhood) and is the field to look at. It is post-processing only:
//! nothing of the dynamics reads it.
//!
//! Walls: wall particles and planar walls carry no multiplier, so they do not enter the
//! average (wall particles get no value, as in the raw field). The normalisation by the
//! weights actually present means a particle at the free surface or beside a wall is not
//! depressed by its missing neighbours: its value is a weighted mean of the fluid
//! multipliers around it (within their range, so non-negative when they all are, as in
//! the unilateral mode). Inactive constraints (unilateral mode) enter with their `λ = 0`.

use super::{FluidModel, FluidSystem};
use crate::error::Result;
use crate::geometry::neighbors::NeighborList;
use crate::math::Vector;
use crate::system::ConstrainedSystem;
use rayon::prelude::*;

impl<const D: usize> FluidModel<D> {
    /// `out_i = p̃_i` for the fluid particles at `q` (see the module), with lists `nl`
    /// that hold every pair of `q` within the support. Each particle's sums run over its
    /// sorted list in order, so the result does not depend on the thread count, and a list
    /// with more (skin) pairs gives the same bits: pairs beyond the support are skipped.
    pub fn smoothed_pressure(
        &self,
        q: &[Vector<D>],
        nl: &NeighborList,
        lambda: &[f64],
        out: &mut [f64],
    ) {
        let k = &self.kernel;
        let nm = self.n_mobile;
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let qi = q[i];
            let mut num = 0.0;
            let mut den = 0.0;
            for &j in nl.of(i) {
                let j = j as usize;
                // The lists are sorted with the walls last.
                if j >= nm {
                    break;
                }
                let r2 = self.domain.min_image(q[j] - qi).norm_squared();
                if k.beyond_sq(r2) {
                    continue;
                }
                let vw = self.volume[j] * k.value(r2.sqrt());
                num += vw * lambda[j];
                den += vw;
            }
            // The self term has f(0) > 0, so `den` is positive.
            *o = num / den;
        });
    }
}

impl<const D: usize> FluidSystem<D> {
    /// [`FluidModel::smoothed_pressure`] of `lambda` at `q` (all particles) into `out`
    /// (fluid particles): with the system's lists when they still hold every pair of `q`
    /// (no fluid particle moved more than the list margin since they were built, as after
    /// every step), otherwise with lists built for `q` (the same values).
    pub fn smoothed_pressure(
        &self,
        q: &[Vector<D>],
        lambda: &[f64],
        out: &mut [f64],
    ) -> Result<()> {
        let m = &self.model;
        if self.list_displacement(q) <= self.list_margin() {
            m.smoothed_pressure(q, &self.nl, lambda, out);
        } else {
            let nl = NeighborList::build(q, m.n_mobile, &m.domain, m.kernel.radius())?;
            m.smoothed_pressure(q, &nl, lambda, out);
        }
        Ok(())
    }
}
