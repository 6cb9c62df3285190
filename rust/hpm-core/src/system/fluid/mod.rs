//! The fluid system: the discrete Lagrangian of [`model`] with its Verlet-skin neighbour
//! lists and its evaluations at the two configurations of a stage.

pub mod model;
pub mod newton;
pub mod physics;
pub mod pressure;

pub use model::*;
pub use newton::*;

use super::{At, ConstrainedSystem, StepCounts};
use crate::diagnostics::StepDiagnostics;
use crate::error::{invalid, Result};
use crate::geometry::neighbors::{CellScratch, NeighborList};
use crate::linalg::SymmetricMatrix;
use crate::math::Vector;
use crate::state::State;
use rayon::prelude::*;

/// The fluid Lagrangian with gravity, planar walls, fixed wall particles and the optional
/// core repulsion; one density constraint per fluid particle.
pub struct FluidSystem<const D: usize> {
    pub model: FluidModel<D>,
    pub gravity: Vector<D>,
    /// Verlet skin as a fraction of the support radius.
    pub skin: f64,
    unilateral: bool,
    nl: NeighborList,
    cell_scratch: CellScratch,
    slot_owner: Vec<u32>,
    q_at_build: Vec<Vector<D>>,
    geom: Geometry<D>,
    geom_new: Geometry<D>,
    rebuilds: u64,
    rho: Vec<f64>,
    v_min: f64,
}

impl<const D: usize> FluidSystem<D> {
    /// The system at positions `q` (all particles, walls after the fluid), with its first
    /// neighbour lists; refuses coincident particles (named by `order`, internal index →
    /// the caller's).
    pub fn new(
        model: FluidModel<D>,
        gravity: Vector<D>,
        skin: f64,
        unilateral: bool,
        spacing: f64,
        q: &[Vector<D>],
        order: &[usize],
    ) -> Result<Self> {
        let v_min = model.volume.iter().cloned().fold(f64::INFINITY, f64::min);
        let mut sys = Self {
            model,
            gravity,
            skin,
            unilateral,
            nl: NeighborList::default(),
            cell_scratch: CellScratch::default(),
            slot_owner: Vec::new(),
            q_at_build: Vec::new(),
            geom: Geometry::default(),
            geom_new: Geometry::default(),
            rebuilds: 0,
            rho: Vec::new(),
            v_min,
        };
        sys.rebuild_lists(q)?;
        // Coincident particles make ρ's gradient undefined: reject them.
        let tiny = 1e-6 * spacing;
        for i in 0..sys.model.n_mobile {
            for s in sys.nl.range(i) {
                let j = sys.nl.index[s] as usize;
                if j != i {
                    let r = sys.model.domain.min_image(q[j] - q[i]).norm();
                    if r < tiny {
                        return invalid(format!(
                            "particles {} and {} coincide (distance {r:e})",
                            order[i], order[j]
                        ));
                    }
                }
            }
        }
        Ok(sys)
    }

    /// Densities at `q` with the current lists.
    pub fn density(&self, q: &[Vector<D>], rho: &mut [f64]) {
        self.model.density(q, &self.nl, rho);
    }

    fn geom(&self, at: At) -> &Geometry<D> {
        match at {
            At::Current => &self.geom,
            At::New => &self.geom_new,
        }
    }

    /// The current configuration's evaluation.
    pub fn geometry(&self) -> &Geometry<D> {
        &self.geom
    }
    pub fn neighbor_list(&self) -> &NeighborList {
        &self.nl
    }
}

impl<const D: usize> ConstrainedSystem<D> for FluidSystem<D> {
    type Diagnostics = StepDiagnostics;

    fn n_mobile(&self) -> usize {
        self.model.n_mobile
    }
    fn n_constraints(&self) -> usize {
        self.model.n_mobile
    }
    fn masses(&self) -> &[f64] {
        &self.model.mass[..self.model.n_mobile]
    }
    fn unilateral(&self) -> bool {
        self.unilateral
    }
    fn min_constraint_scale(&self) -> f64 {
        self.v_min
    }
    fn constraint_name(&self) -> &'static str {
        "density"
    }

    fn evaluate(&mut self, at: At, q: &[Vector<D>]) -> Result<()> {
        let geom = match at {
            At::Current => &mut self.geom,
            At::New => &mut self.geom_new,
        };
        self.model.geometry(q, &self.nl, &self.slot_owner, geom);
        Ok(())
    }
    fn commit(&mut self) {
        std::mem::swap(&mut self.geom, &mut self.geom_new);
    }
    fn evaluated_at(&self, at: At) -> &[Vector<D>] {
        &self.geom(at).source
    }
    fn wrap(&self, q: Vector<D>) -> Vector<D> {
        self.model.domain.wrap(q)
    }

    /// `p + h/2 (m g + F_core,i)`, the core repulsion's force held by the evaluation.
    #[inline]
    fn half_kick(&self, at: At, i: usize, p: &Vector<D>, h: f64) -> Vector<D> {
        let p = p + self.gravity * (0.5 * h * self.model.mass[i]);
        match self.geom(at).core_force.get(i) {
            Some(c) => p + c * (0.5 * h),
            None => p,
        }
    }
    fn half_kick_velocity(&self, at: At, i: usize, h: f64) -> Vector<D> {
        let g = self.gravity * (0.5 * h);
        match self.geom(at).core_force.get(i) {
            Some(c) => g + c * (0.5 * h / self.model.mass[i]),
            None => g,
        }
    }

    fn constraint_values(&mut self, q: &[Vector<D>], g: &mut [f64], r: &mut [f64]) {
        let nm = self.model.n_mobile;
        self.rho.resize(nm, 0.0);
        self.model.density(q, &self.nl, &mut self.rho);
        let m = &self.model;
        for i in 0..nm {
            let ri = 1.0 - m.rho0[i] / self.rho[i];
            r[i] = ri;
            g[i] = m.volume[i] * ri;
        }
    }
    fn gradient_transpose(&self, at: At, y: &[f64], out: &mut [Vector<D>]) {
        self.model
            .gradient_transpose(&self.nl, self.geom(at), y, out);
    }
    fn gradient_times(&self, at: At, v: &[Vector<D>], out: &mut [f64]) {
        self.model.gradient_times(&self.nl, self.geom(at), v, out);
    }
    fn newton_pattern(&self, at: At) -> SymmetricMatrix {
        newton_pattern(&self.nl, self.geom(at), self.model.n_mobile)
    }
    fn assemble_newton_matrix(&self, at: At, active: &[bool], matrix: &mut SymmetricMatrix) {
        assemble_newton_matrix(&self.model, &self.nl, self.geom(at), active, matrix);
    }
    fn newton_diagonal(&self, at: At, active: &[bool], diag: &mut [f64]) {
        newton_diagonal(&self.model, &self.nl, self.geom(at), active, diag);
    }
    fn constraint_positions(&self, at: At) -> Vec<Vector<D>> {
        self.geom(at).source[..self.model.n_mobile].to_vec()
    }
    fn residual_stats(&self, active: &[bool]) -> (f64, f64, u32) {
        let m = &self.model;
        let rho = &self.geom.rho;
        let mut mx = 0.0f64;
        let mut ss = 0.0;
        let mut n = 0u32;
        for i in 0..m.n_mobile {
            if active[i] {
                let r = 1.0 - m.rho0[i] / rho[i];
                mx = mx.max(r.abs());
                ss += r * r;
                n += 1;
            }
        }
        (mx, if n > 0 { (ss / n as f64).sqrt() } else { 0.0 }, n)
    }

    fn list_margin(&self) -> f64 {
        0.5 * self.skin * self.model.kernel.radius()
    }
    fn list_displacement(&self, q: &[Vector<D>]) -> f64 {
        let dom = &self.model.domain;
        q[..self.model.n_mobile]
            .par_iter()
            .zip(self.q_at_build.par_iter())
            .map(|(a, b)| dom.min_image(a - b).norm())
            .reduce(|| 0.0, f64::max)
    }
    fn rebuild_lists(&mut self, q: &[Vector<D>]) -> Result<()> {
        let cutoff = self.model.kernel.radius() * (1.0 + self.skin);
        self.nl.rebuild(
            q,
            self.model.n_mobile,
            &self.model.domain,
            cutoff,
            &mut self.cell_scratch,
        )?;
        self.slot_owner.clear();
        for i in 0..self.nl.len() {
            let len = self.nl.range(i).len();
            self.slot_owner.extend(std::iter::repeat_n(i as u32, len));
        }
        self.q_at_build.clear();
        self.q_at_build.extend_from_slice(&q[..self.model.n_mobile]);
        self.rebuilds += 1;
        Ok(())
    }
    fn list_epoch(&self) -> u64 {
        self.rebuilds
    }
    fn set_list_epoch(&mut self, epoch: u64) {
        self.rebuilds = epoch;
    }
    fn list_positions(&self) -> &[Vector<D>] {
        &self.q_at_build
    }

    fn diagnose(
        &self,
        state: &State<D>,
        residual: (f64, f64, u32),
        counts: StepCounts,
    ) -> StepDiagnostics {
        let nm = self.model.n_mobile;
        let g = self.gravity;
        let mut ek = 0.0;
        let mut ep = 0.0;
        let mut mom = [0.0; 3];
        let mut ang = [0.0; 3];
        // Sequential sums in index order: independent of the thread count.
        for i in 0..nm {
            let m = self.model.mass[i];
            let p = &state.p[i];
            let q = &state.q[i];
            ek += p.norm_squared() / (2.0 * m);
            ep -= m * g.dot(q);
            accumulate_momenta(q, p, &mut mom, &mut ang);
        }
        for e in &self.geom.core_energy {
            ep += e;
        }
        let mut work = 0.0;
        for i in 0..nm {
            if state.active[i] {
                let r = 1.0 - self.model.rho0[i] / self.geom.rho[i];
                work += (state.pressure[i] * self.model.volume[i] * r).abs();
            }
        }
        if counts.deferred {
            // p holds p^{n−1/2} + h/2 F, not pⁿ: nothing measured from it.
            ek = f64::NAN;
            mom = [f64::NAN; 3];
            ang = [f64::NAN; 3];
        }
        StepDiagnostics {
            step: state.step,
            time: state.time,
            e_kinetic: ek,
            e_potential: ep,
            e_total: ek + ep,
            momentum: mom,
            angular_momentum: ang,
            residual_max: residual.0,
            residual_rms: residual.1,
            constraint_energy: work,
            newton_iterations: counts.newton,
            solver_iterations: counts.solver,
            active_set_sweeps: counts.sweeps,
            active_constraints: residual.2,
            rebuilt: counts.rebuilt,
        }
    }
}

/// Adds `p` to the linear momentum and `q × p` to the angular momentum (2D: z only).
pub fn accumulate_momenta<const D: usize>(
    q: &Vector<D>,
    p: &Vector<D>,
    mom: &mut [f64; 3],
    ang: &mut [f64; 3],
) {
    for a in 0..D {
        mom[a] += p[a];
    }
    if D == 2 {
        ang[2] += q[0] * p[1] - q[1] * p[0];
    } else {
        ang[0] += q[1] * p[2] - q[2] * p[1];
        ang[1] += q[2] * p[0] - q[0] * p[2];
        ang[2] += q[0] * p[1] - q[1] * p[0];
    }
}
