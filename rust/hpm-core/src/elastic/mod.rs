//! Hyperelastic Hamiltonian particle solids (Suzuki & Koshizuka 2008, the elastic
//! Lagrangian): total-Lagrangian particles whose deformation gradients come from their
//! reference neighbours, with
//!
//! ```text
//! L = Σ m_i |q̇_i|²/2 − Σ V_i W(F_i) − E_hg(q) − U_ext(q) [− Σ λ_i (J_i − 1)]
//! ```
//!
//! Compressible materials are integrated by Störmer–Verlet; the incompressible one by
//! RATTLE with Newton iterations on `J_i − 1 = 0` at `q^{n+1}` (faer sparse Cholesky of
//! `G M⁻¹ Gᵀ`, pattern analysed once because the reference neighbours never change) and
//! a linear projection that makes the momenta tangent. A scene without constraints builds
//! no solver structure at all.
//!
//! Every force is the exact gradient of the discrete potential (strain energy, hourglass
//! energy, gravity, the repulsive contact and wall potentials), so linear and angular
//! momentum of a free body are conserved to rounding and the energy error stays bounded.
//! See `docs/solids.md`.

pub mod body;
pub mod material;

pub use body::Reference;
pub use material::{Mat, Material, MaterialKind};

use crate::diagnostics::{timed, PhaseTimers};
use crate::domain::Domain;
use crate::error::{invalid, HpmError, Result};
use crate::kernel::{Kernel, KernelKind};
use crate::neighbors::{CellScratch, NeighborList};
use crate::solver::{Bicgstab, Cholesky, Stopping, SymmetricMatrix};
use crate::Vector;
use faer::Par;
use rayon::prelude::*;
use std::time::Instant;

/// A planar wall: particles are pushed back into `normal · x ≥ offset`.
#[derive(Clone, Debug, PartialEq)]
pub struct Wall<const D: usize> {
    pub normal: Vector<D>,
    pub offset: f64,
}

/// Settings of an elastic simulation.
#[derive(Clone, Debug)]
pub struct ElasticConfig<const D: usize> {
    pub dt: f64,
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
    /// Newton tolerance on `max_i |J_i − 1|` (incompressible material).
    pub tolerance: f64,
    pub max_newton: usize,
    /// Quasi-Newton iterations (with the factor of `A(qⁿ)`) before switching to exact
    /// Newton steps (BiCGSTAB on `G(q_k) M⁻¹ G(qⁿ)ᵀ`, preconditioned by that factor).
    pub exact_newton_after: usize,
    /// Worker threads (0: all cores). Results do not depend on it.
    pub threads: usize,
}

impl<const D: usize> ElasticConfig<D> {
    /// Defaults for a spacing and a time step.
    pub fn new(spacing: f64, dt: f64) -> Self {
        Self {
            dt,
            spacing,
            support: 2.5,
            kernel: KernelKind::WendlandC2,
            hourglass: 0.1,
            gravity: Vector::<D>::zeros(),
            contact_stiffness: None,
            contact_distance: 1.0,
            walls: Vec::new(),
            tolerance: 1e-10,
            max_newton: 50,
            exact_newton_after: 8,
            threads: 0,
        }
    }

    fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return invalid(format!("dt must be positive and finite, got {}", self.dt));
        }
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
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return invalid(format!(
                "tolerance must be positive, got {}",
                self.tolerance
            ));
        }
        if self.max_newton == 0 {
            return invalid("max_newton must be at least 1");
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

/// The dynamic state: everything a bitwise restart needs.
#[derive(Clone, Debug, PartialEq)]
pub struct ElasticState<const D: usize> {
    pub q: Vec<Vector<D>>,
    /// Momenta `m v`. A prescribed particle keeps its initial momentum and drifts with
    /// `p/m` (so reversing the momenta reverses the prescribed motion too).
    pub p: Vec<Vector<D>>,
    /// Multipliers of `J_i − 1 = 0` from the last position stage (one per free particle;
    /// empty without constraints). They seed the next Newton iteration.
    pub lambda: Vec<f64>,
    pub step: u64,
    pub time: f64,
}

/// Energies of the potential part at one configuration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energies {
    pub strain: f64,
    pub hourglass: f64,
    pub gravity: f64,
    pub contact: f64,
}

/// What one step measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ElasticDiagnostics {
    pub step: u64,
    pub time: f64,
    pub e_kinetic: f64,
    /// `Σ V_i W(F_i)`.
    pub e_strain: f64,
    pub e_hourglass: f64,
    /// Gravity, contact and wall potentials.
    pub e_potential: f64,
    pub e_total: f64,
    pub momentum: [f64; 3],
    /// About the origin (2D: z component only).
    pub angular_momentum: [f64; 3],
    /// `max_i |J_i − 1|` over constrained particles (0 without constraints).
    pub residual_max: f64,
    pub newton_iterations: u32,
    /// Particle pairs of different bodies within the contact distance.
    pub contact_pairs: u32,
    /// `min_i J_i` over all particles.
    pub min_jacobian: f64,
}

/// Immutable model data.
struct Model<const D: usize> {
    material: Material,
    reference: Reference<D>,
    mass: Vec<f64>,
    volume: Vec<f64>,
    free: Vec<bool>,
    body: Vec<u32>,
    gravity: Vector<D>,
    /// `κ μ`.
    hourglass_modulus: f64,
    contact_stiffness: f64,
    contact_radius: f64,
    wall_radius: f64,
    walls: Vec<Wall<D>>,
    multibody: bool,
}

/// Per-particle results of one evaluation.
#[derive(Clone, Copy, Debug)]
struct ParticleWork<const D: usize> {
    f: Mat<D>,
    /// `cof F` (the gradient of `J` with respect to `F`).
    cof: Mat<D>,
    /// `V_i P_i − H_i`: contracts with `b_ik` to give `∂E/∂x_k`.
    stress: Mat<D>,
    w_strain: f64,
    w_hourglass: f64,
    w_external: f64,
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
struct Work<const D: usize> {
    part: Vec<ParticleWork<D>>,
    /// `κμ h_ij (x_ij − F_i X_ij)` per slot.
    ce: Vec<Vector<D>>,
    /// `∂U/∂q_k` (total potential).
    grad: Vec<Vector<D>>,
    contact: NeighborList,
    /// Buffers of the contact cell lists, reused across evaluations.
    cells: CellScratch,
    contact_pairs: u32,
    energies: Energies,
    /// Per particle: external potential and contact pairs counted from it.
    ext: Vec<(f64, u32)>,
}

/// Constrained particle of each row, and row of each particle (`u32::MAX`: none).
struct RowMap {
    rows: Vec<u32>,
    row_of: Vec<u32>,
}

/// The incompressibility constraint machinery (built only for incompressible materials).
struct Constraint<const D: usize> {
    map: RowMap,
    matrix: SymmetricMatrix,
    entry_col: Vec<u32>,
    chol: Cholesky,
    /// Cofactors at the configuration the factor was built at.
    cof_factored: Vec<Mat<D>>,
    rhs: Vec<f64>,
    y: Vec<f64>,
    gt: Vec<Vector<D>>,
    /// Velocity scratch of the projection.
    v: Vec<Vector<D>>,
    /// Cofactors at the current Newton iterate (exact-Newton fallback).
    cof_k: Vec<Mat<D>>,
    bicgstab: Bicgstab,
    /// Scratch of the exact-Newton operator.
    op_gt: Vec<Vector<D>>,
    op_v: Vec<Vector<D>>,
    delta: Vec<f64>,
    residual: f64,
    iterations: u32,
}

impl<const D: usize> Model<D> {
    /// Energies and `∂U/∂q` at `q` into `work`.
    fn evaluate(&self, q: &[Vector<D>], work: &mut Work<D>) -> Result<()> {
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
    fn apply_gt(&self, c: &RowMap, cof: &[Mat<D>], y: &[f64], out: &mut [Vector<D>]) {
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
    fn apply_g(&self, c: &RowMap, cof: &[Mat<D>], v: &[Vector<D>], out: &mut [f64]) {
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
    fn assemble(&self, c: &mut Constraint<D>, cof: &[Mat<D>]) {
        let r = &self.reference;
        let nl = &r.nl;
        let rows = &c.map.rows;
        let entry_col = &c.entry_col;
        let row_idx = &c.matrix.row_idx;
        c.matrix
            .values
            .par_iter_mut()
            .enumerate()
            .for_each(|(e, v)| {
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
    fn constraint_values(&self, c: &RowMap, q: &[Vector<D>], out: &mut [f64]) -> f64 {
        let r = &self.reference;
        out.par_iter_mut().enumerate().for_each(|(row, o)| {
            let i = c.rows[row] as usize;
            *o = material::det(&r.deformation_gradient(q, i)) - 1.0;
        });
        out.iter().fold(0.0f64, |m, x| m.max(x.abs()))
    }
}

impl<const D: usize> Constraint<D> {
    /// Rows for the free particles and the lower-triangle pattern of `G M⁻¹ Gᵀ`.
    fn build(model: &Model<D>) -> Result<Self> {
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
        let chol = Cholesky::analyse(&matrix, Par::Seq, None)
            .map_err(|reason| HpmError::LinearSolver { step: 0, reason })?;
        Ok(Self {
            map: RowMap { rows, row_of },
            matrix,
            entry_col,
            chol,
            cof_factored: vec![Mat::<D>::identity(); n],
            rhs: vec![0.0; nr],
            y: vec![0.0; nr],
            gt: vec![Vector::<D>::zeros(); n],
            v: vec![Vector::<D>::zeros(); n],
            cof_k: vec![Mat::<D>::identity(); n],
            bicgstab: Bicgstab::default(),
            op_gt: vec![Vector::<D>::zeros(); n],
            op_v: vec![Vector::<D>::zeros(); n],
            delta: vec![0.0; nr],
            residual: 0.0,
            iterations: 0,
        })
    }
}

/// A set of hyperelastic bodies advanced by Störmer–Verlet (compressible) or RATTLE
/// (incompressible).
pub struct ElasticSimulation<const D: usize> {
    config: ElasticConfig<D>,
    model: Model<D>,
    kernel: Kernel<D>,
    state: ElasticState<D>,
    backup: ElasticState<D>,
    work: Work<D>,
    constraint: Option<Constraint<D>>,
    pool: std::sync::Arc<rayon::ThreadPool>,
    history: Vec<ElasticDiagnostics>,
    timers: PhaseTimers,
    factorizations: u64,
}

impl<const D: usize> ElasticSimulation<D> {
    /// Builds the bodies, their reference neighbours and (incompressible material only)
    /// the constraint solver; records the step-0 diagnostics.
    pub fn new(input: BodyInput<D>, material: Material, config: ElasticConfig<D>) -> Result<Self> {
        config.validate()?;
        let n = input.positions.len();
        if n == 0 {
            return invalid("an elastic simulation needs at least one particle");
        }
        if input.velocities.len() != n
            || input.masses.len() != n
            || input.body.len() != n
            || input.prescribed.len() != n
        {
            return invalid(format!(
                "positions ({n}), velocities ({}), masses ({}), body ({}) and prescribed ({}) \
                 must have the same length",
                input.velocities.len(),
                input.masses.len(),
                input.body.len(),
                input.prescribed.len()
            ));
        }
        for i in 0..n {
            if input.positions[i].iter().any(|x| !x.is_finite()) {
                return invalid(format!("positions[{i}] is not finite"));
            }
            if input.velocities[i].iter().any(|x| !x.is_finite()) {
                return invalid(format!("velocities[{i}] is not finite"));
            }
            let m = input.masses[i];
            if !(m.is_finite() && m > 0.0) {
                return invalid(format!("masses[{i}] must be positive and finite, got {m}"));
            }
        }
        let pool = crate::simulation::thread_pool(config.threads)?;
        let pool = std::sync::Arc::new(pool);
        let kernel = Kernel::<D>::new(config.kernel, config.support * config.spacing)?;
        let volume: Vec<f64> = input.masses.iter().map(|m| m / material.density).collect();
        let reference =
            pool.install(|| Reference::build(&input.positions, &volume, &input.body, &kernel))?;
        let multibody = input.body.iter().any(|&b| b != input.body[0]);
        let walls = config
            .walls
            .iter()
            .map(|w| {
                let norm = w.normal.norm();
                Wall {
                    normal: w.normal / norm,
                    offset: w.offset / norm,
                }
            })
            .collect();
        let free: Vec<bool> = input.prescribed.iter().map(|p| !p).collect();
        let model = Model {
            material,
            reference,
            mass: input.masses.clone(),
            volume,
            free,
            body: input.body.clone(),
            gravity: config.gravity,
            hourglass_modulus: config.hourglass * material.mu,
            contact_stiffness: config.contact_stiffness.unwrap_or(material.youngs_modulus),
            contact_radius: config.contact_distance * config.spacing,
            wall_radius: 0.5 * config.contact_distance * config.spacing,
            walls,
            multibody,
        };
        let m = model.reference.nl.pairs();
        let work = Work {
            part: vec![ParticleWork::default(); n],
            ce: vec![Vector::<D>::zeros(); m],
            grad: vec![Vector::<D>::zeros(); n],
            contact: NeighborList::default(),
            cells: CellScratch::default(),
            contact_pairs: 0,
            energies: Energies::default(),
            ext: vec![(0.0, 0); n],
        };
        let p: Vec<Vector<D>> = input
            .velocities
            .iter()
            .zip(&input.masses)
            .map(|(v, m)| v * *m)
            .collect();
        let constraint = if material.incompressible() {
            Some(pool.install(|| Constraint::build(&model))?)
        } else {
            None
        };
        let lambda = vec![0.0; constraint.as_ref().map_or(0, |c| c.map.rows.len())];
        let state = ElasticState {
            q: input.positions,
            p,
            lambda,
            step: 0,
            time: 0.0,
        };
        let mut sim = Self {
            backup: state.clone(),
            state,
            config,
            model,
            kernel,
            work,
            constraint,
            pool,
            history: Vec::new(),
            timers: PhaseTimers::default(),
            factorizations: 0,
        };
        sim.refresh()?;
        // Initial momenta are made tangent to the constraints (no-op without them).
        if sim.constraint.is_some() {
            let pool = sim.pool.clone();
            pool.install(|| sim.project_momenta());
        }
        sim.record();
        Ok(sim)
    }

    /// Recomputes everything derived from the state (forces, energies, the factor).
    fn refresh(&mut self) -> Result<()> {
        let Self {
            model,
            work,
            state,
            constraint,
            pool,
            factorizations,
            ..
        } = self;
        pool.install(|| -> Result<()> {
            model.evaluate(&state.q, work)?;
            if let Some(c) = constraint.as_mut() {
                for (cf, w) in c.cof_factored.iter_mut().zip(&work.part) {
                    *cf = w.cof;
                }
                let cof = std::mem::take(&mut c.cof_factored);
                model.assemble(c, &cof);
                c.cof_factored = cof;
                c.chol
                    .factor(&c.matrix)
                    .map_err(|reason| HpmError::LinearSolver {
                        step: state.step,
                        reason,
                    })?;
                *factorizations += 1;
                let mut rhs = std::mem::take(&mut c.rhs);
                c.residual = model.constraint_values(&c.map, &state.q, &mut rhs);
                c.rhs = rhs;
            }
            Ok(())
        })
    }

    /// `p ← p − Gᵀ μ` with `A μ = G M⁻¹ p` at the factored configuration (free particles).
    fn project_momenta(&mut self) {
        let Some(c) = self.constraint.as_mut() else {
            return;
        };
        let model = &self.model;
        let mut v = std::mem::take(&mut c.v);
        for ((v, p), m) in v.iter_mut().zip(&self.state.p).zip(&model.mass) {
            *v = p / *m;
        }
        let mut rhs = std::mem::take(&mut c.rhs);
        model.apply_g(&c.map, &c.cof_factored, &v, &mut rhs);
        c.chol.solve_in_place(&mut rhs);
        let mut gt = std::mem::take(&mut c.gt);
        model.apply_gt(&c.map, &c.cof_factored, &rhs, &mut gt);
        for k in 0..self.state.p.len() {
            if model.free[k] {
                self.state.p[k] -= gt[k];
            }
        }
        c.gt = gt;
        c.rhs = rhs;
        c.v = v;
    }

    /// One step; on failure the state is restored and the error returned.
    pub fn step_once(&mut self) -> Result<()> {
        let t0 = Instant::now();
        self.backup.clone_from(&self.state);
        let pool = self.pool.clone();
        let r = pool.install(|| self.advance());
        match r {
            Ok(()) => {
                let td = Instant::now();
                self.record();
                self.timers.diagnostics += td.elapsed().as_secs_f64();
                self.timers.total += t0.elapsed().as_secs_f64();
                Ok(())
            }
            Err(mut e) => {
                let step = self.state.step;
                self.state.clone_from(&self.backup);
                // The stored state was good: re-deriving it cannot fail differently.
                let _ = self.refresh();
                match &mut e {
                    HpmError::NonFinite { step: s, .. }
                    | HpmError::NewtonNotConverged { step: s, .. }
                    | HpmError::LinearSolver { step: s, .. } => *s = step,
                    _ => {}
                }
                Err(e)
            }
        }
    }

    /// The integrator proper (runs inside the pool).
    fn advance(&mut self) -> Result<()> {
        let h = self.config.dt;
        let n = self.state.q.len();
        let step = self.state.step;
        let model = &self.model;
        // Kick and drift.
        timed(&mut self.timers.kicks, || {
            let (q, p) = (&mut self.state.q, &mut self.state.p);
            let grad = &self.work.grad;
            q.par_iter_mut()
                .zip(p.par_iter_mut())
                .enumerate()
                .for_each(|(k, (qk, pk))| {
                    if model.free[k] {
                        *pk -= grad[k] * (0.5 * h);
                        *qk += *pk * (h / model.mass[k]);
                    } else {
                        *qk += *pk * (h / model.mass[k]);
                    }
                });
        });
        // Position stage of RATTLE: Newton on J_i(q) − 1 = 0 along M⁻¹ Gₙᵀ.
        if let Some(c) = self.constraint.as_mut() {
            let t = Instant::now();
            let half_h2 = 0.5 * h * h;
            for (y, l) in c.y.iter_mut().zip(&self.state.lambda) {
                *y = half_h2 * l;
            }
            let mut y = std::mem::take(&mut c.y);
            let mut rhs = std::mem::take(&mut c.rhs);
            let mut gt = std::mem::take(&mut c.gt);
            let cof = std::mem::take(&mut c.cof_factored);
            let q = &mut self.state.q;
            model.apply_gt(&c.map, &cof, &y, &mut gt);
            for k in 0..n {
                if model.free[k] {
                    q[k] -= gt[k] / model.mass[k];
                }
            }
            let mut converged = false;
            let mut iterations = 0u32;
            let mut residual = f64::INFINITY;
            for _ in 0..self.config.max_newton {
                residual = model.constraint_values(&c.map, q, &mut rhs);
                if !residual.is_finite() {
                    break;
                }
                if residual <= self.config.tolerance {
                    converged = true;
                    break;
                }
                iterations += 1;
                if iterations as usize > self.config.exact_newton_after {
                    // Exact Newton: (G(q_k) M⁻¹ Gₙᵀ) δ = c(q_k) by BiCGSTAB, preconditioned
                    // by the kept factor of Aₙ = G(qⁿ) M⁻¹ G(qⁿ)ᵀ.
                    let t_solve = Instant::now();
                    let Constraint {
                        map,
                        chol,
                        bicgstab,
                        cof_k,
                        op_gt,
                        op_v,
                        delta,
                        ..
                    } = &mut *c;
                    {
                        let r = &model.reference;
                        let map_ref = &*map;
                        cof_k.par_iter_mut().enumerate().for_each(|(i, cf)| {
                            if map_ref.row_of[i] != u32::MAX {
                                *cf = material::cofactor(&r.deformation_gradient(q, i));
                            }
                        });
                    }
                    delta.copy_from_slice(&rhs);
                    chol.solve_in_place(delta);
                    let cof_k = &*cof_k;
                    let apply = |x: &[f64], out: &mut [f64]| {
                        model.apply_gt(map, &cof, x, op_gt);
                        for ((v, g), m) in op_v.iter_mut().zip(op_gt.iter()).zip(&model.mass) {
                            *v = g / *m;
                        }
                        model.apply_g(map, cof_k, op_v, out);
                    };
                    let precond = |r: &[f64], z: &mut [f64]| {
                        z.copy_from_slice(r);
                        chol.solve_in_place(z);
                    };
                    let stop = Stopping {
                        relative: 1e-3,
                        max_abs: 0.1 * self.config.tolerance,
                        max_iterations: 100,
                    };
                    bicgstab
                        .solve(apply, precond, &rhs, delta, stop)
                        .map_err(|reason| HpmError::LinearSolver { step, reason })?;
                    rhs.copy_from_slice(delta);
                    self.timers.solves += t_solve.elapsed().as_secs_f64();
                } else {
                    c.chol.solve_in_place(&mut rhs);
                }
                for (yi, d) in y.iter_mut().zip(&rhs) {
                    *yi += d;
                }
                model.apply_gt(&c.map, &cof, &rhs, &mut gt);
                for k in 0..n {
                    if model.free[k] {
                        q[k] -= gt[k] / model.mass[k];
                    }
                }
            }
            if !converged && residual.is_finite() {
                residual = model.constraint_values(&c.map, q, &mut rhs);
                converged = residual <= self.config.tolerance;
            }
            c.iterations = iterations;
            c.residual = residual;
            if converged {
                // p_{n+1/2} = p* − Gₙᵀ y / h;  λ = 2 y / h².
                model.apply_gt(&c.map, &cof, &y, &mut gt);
                for k in 0..n {
                    if model.free[k] {
                        self.state.p[k] -= gt[k] / h;
                    }
                }
                for (l, yi) in self.state.lambda.iter_mut().zip(&y) {
                    *l = yi / half_h2;
                }
            }
            c.y = y;
            c.rhs = rhs;
            c.gt = gt;
            c.cof_factored = cof;
            self.timers.newton_density += t.elapsed().as_secs_f64();
            if !converged {
                if !residual.is_finite() {
                    return Err(HpmError::NonFinite {
                        step,
                        what: "constraint residual during Newton".into(),
                    });
                }
                return Err(HpmError::NewtonNotConverged {
                    step,
                    residual,
                    iterations: iterations as usize,
                    tolerance: self.config.tolerance,
                });
            }
        }
        // Forces at q^{n+1}.
        timed(&mut self.timers.geometry, || {
            model.evaluate(&self.state.q, &mut self.work)
        })?;
        timed(&mut self.timers.kicks, || {
            let grad = &self.work.grad;
            self.state.p.par_iter_mut().enumerate().for_each(|(k, pk)| {
                if model.free[k] {
                    *pk -= grad[k] * (0.5 * h);
                }
            });
        });
        // Velocity stage: factor A(q^{n+1}) (kept for the next position stage) and project.
        if let Some(c) = self.constraint.as_mut() {
            for (cf, w) in c.cof_factored.iter_mut().zip(&self.work.part) {
                *cf = w.cof;
            }
            let cof = std::mem::take(&mut c.cof_factored);
            timed(&mut self.timers.assembly, || model.assemble(c, &cof));
            c.cof_factored = cof;
            let t = Instant::now();
            c.chol
                .factor(&c.matrix)
                .map_err(|reason| HpmError::LinearSolver { step, reason })?;
            self.timers.factorization += t.elapsed().as_secs_f64();
            self.factorizations += 1;
            let t = Instant::now();
            self.project_momenta();
            self.timers.solves += t.elapsed().as_secs_f64();
        }
        for k in 0..n {
            if !(self.state.q[k].iter().all(|x| x.is_finite())
                && self.state.p[k].iter().all(|x| x.is_finite()))
            {
                return Err(HpmError::NonFinite {
                    step,
                    what: format!("particle {k} position or momentum"),
                });
            }
        }
        self.state.step += 1;
        self.state.time = self.state.step as f64 * h;
        Ok(())
    }

    /// Advance `n` steps.
    pub fn run(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step_once()?;
        }
        Ok(())
    }

    fn record(&mut self) {
        let d = self.measure();
        self.history.push(d);
    }

    /// Diagnostics of the current state.
    pub fn measure(&self) -> ElasticDiagnostics {
        let s = &self.state;
        let mut ek = 0.0;
        let mut mom = [0.0; 3];
        let mut ang = [0.0; 3];
        for k in 0..s.q.len() {
            let m = self.model.mass[k];
            let p = s.p[k];
            ek += 0.5 * p.norm_squared() / m;
            for a in 0..D {
                mom[a] += p[a];
            }
            let q = s.q[k];
            if D == 2 {
                ang[2] += q[0] * p[1] - q[1] * p[0];
            } else {
                ang[0] += q[1] * p[2] - q[2] * p[1];
                ang[1] += q[2] * p[0] - q[0] * p[2];
                ang[2] += q[0] * p[1] - q[1] * p[0];
            }
        }
        let e = self.work.energies;
        let min_j = self
            .work
            .part
            .iter()
            .map(|w| material::det(&w.f))
            .fold(f64::INFINITY, f64::min);
        let (residual, iters) = self
            .constraint
            .as_ref()
            .map_or((0.0, 0), |c| (c.residual, c.iterations));
        ElasticDiagnostics {
            step: s.step,
            time: s.time,
            e_kinetic: ek,
            e_strain: e.strain,
            e_hourglass: e.hourglass,
            e_potential: e.gravity + e.contact,
            e_total: ek + e.strain + e.hourglass + e.gravity + e.contact,
            momentum: mom,
            angular_momentum: ang,
            residual_max: residual,
            newton_iterations: iters,
            contact_pairs: self.work.contact_pairs,
            min_jacobian: min_j,
        }
    }

    /// The dynamic state (a copy).
    pub fn state(&self) -> &ElasticState<D> {
        &self.state
    }

    /// Restores a state saved by [`Self::state`]; continuing is bitwise identical to an
    /// uninterrupted run.
    pub fn load_state(&mut self, state: ElasticState<D>) -> Result<()> {
        let n = self.state.q.len();
        if state.q.len() != n || state.p.len() != n || state.lambda.len() != self.state.lambda.len()
        {
            return invalid(format!(
                "state has {} positions, {} momenta and {} multipliers; this simulation has \
                 {n}, {n} and {}",
                state.q.len(),
                state.p.len(),
                state.lambda.len(),
                self.state.lambda.len()
            ));
        }
        if state
            .q
            .iter()
            .chain(&state.p)
            .any(|v| v.iter().any(|x| !x.is_finite()))
            || state.lambda.iter().any(|x| !x.is_finite())
            || !state.time.is_finite()
        {
            return invalid("state contains non-finite values");
        }
        let old = std::mem::replace(&mut self.state, state);
        if let Err(e) = self.refresh() {
            self.state = old;
            let _ = self.refresh();
            return Err(match e {
                HpmError::InvalidInput(m) => HpmError::InvalidInput(m),
                other => HpmError::InvalidInput(format!("cannot load state: {other}")),
            });
        }
        Ok(())
    }

    /// Total potential `U(q)` (strain + hourglass + gravity + contact) and its gradient at
    /// arbitrary positions (for tests and analysis; the state is not changed).
    pub fn potential_at(&self, q: &[Vector<D>]) -> Result<(f64, Vec<Vector<D>>)> {
        if q.len() != self.state.q.len() {
            return invalid("potential_at: wrong number of positions");
        }
        let mut work = Work {
            part: vec![ParticleWork::default(); q.len()],
            ce: vec![Vector::<D>::zeros(); self.model.reference.nl.pairs()],
            grad: vec![Vector::<D>::zeros(); q.len()],
            contact: NeighborList::default(),
            cells: CellScratch::default(),
            contact_pairs: 0,
            energies: Energies::default(),
            ext: vec![(0.0, 0); q.len()],
        };
        self.pool.install(|| self.model.evaluate(q, &mut work))?;
        let e = work.energies;
        Ok((e.strain + e.hourglass + e.gravity + e.contact, work.grad))
    }

    /// Deformation gradients at the current positions.
    pub fn deformation_gradients(&self) -> Vec<Mat<D>> {
        self.work.part.iter().map(|w| w.f).collect()
    }

    /// `J_i = det F_i`.
    pub fn jacobians(&self) -> Vec<f64> {
        self.work.part.iter().map(|w| material::det(&w.f)).collect()
    }

    /// Energies at the current positions.
    pub fn energies(&self) -> Energies {
        self.work.energies
    }

    pub fn positions(&self) -> &[Vector<D>] {
        &self.state.q
    }
    /// Velocities `p/m` (prescribed particles: their prescribed velocity).
    pub fn velocities(&self) -> Vec<Vector<D>> {
        self.state
            .p
            .iter()
            .zip(&self.model.mass)
            .map(|(p, m)| p / *m)
            .collect()
    }

    /// Negates every momentum (prescribed velocities included): stepping
    /// on retraces the trajectory (Störmer–Verlet and RATTLE are time reversible).
    pub fn reverse_momenta(&mut self) {
        for p in &mut self.state.p {
            *p = -*p;
        }
    }
    pub fn masses(&self) -> &[f64] {
        &self.model.mass
    }
    pub fn volumes(&self) -> &[f64] {
        &self.model.volume
    }
    pub fn bodies(&self) -> &[u32] {
        &self.model.body
    }
    pub fn prescribed(&self) -> Vec<bool> {
        self.model.free.iter().map(|f| !f).collect()
    }
    /// Multipliers of the last position stage (pressure-like; empty without constraints).
    pub fn multipliers(&self) -> &[f64] {
        &self.state.lambda
    }
    pub fn time(&self) -> f64 {
        self.state.time
    }
    pub fn step_count(&self) -> u64 {
        self.state.step
    }
    pub fn n_particles(&self) -> usize {
        self.state.q.len()
    }
    pub fn config(&self) -> &ElasticConfig<D> {
        &self.config
    }
    pub fn material(&self) -> &Material {
        &self.model.material
    }
    pub fn kernel(&self) -> &Kernel<D> {
        &self.kernel
    }
    pub fn history(&self) -> &[ElasticDiagnostics] {
        &self.history
    }
    pub fn clear_history(&mut self) {
        self.history.clear();
    }
    pub fn timers(&self) -> &PhaseTimers {
        &self.timers
    }
    /// Whether a constraint solver exists (incompressible material only).
    pub fn has_constraints(&self) -> bool {
        self.constraint.is_some()
    }
    /// `(rows, nnz)` of the constraint matrix, `(0, 0)` without constraints.
    pub fn matrix_stats(&self) -> (usize, usize, usize) {
        self.constraint.as_ref().map_or((0, 0, 0), |c| {
            (c.matrix.n, c.matrix.nnz(), c.chol.factor_nnz())
        })
    }
    pub fn factorizations(&self) -> u64 {
        self.factorizations
    }
    /// Reference neighbour pairs (self included).
    pub fn reference_pairs(&self) -> usize {
        self.model.reference.nl.pairs()
    }
}
