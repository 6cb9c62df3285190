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
mod model;
pub mod physics;

pub use body::Reference;
pub use material::{Mat, Material, MaterialKind};
pub use model::Energies;
pub use physics::{BodyInput, ElasticPhysics, Wall};

use crate::error::{invalid, Result};
use crate::geometry::neighbors::{CellScratch, NeighborList};
use crate::kernel::Kernel;
use crate::linalg::SymmetricMatrix;
use crate::math::Vector;
use crate::state::State;
use crate::system::fluid::accumulate_momenta;
use crate::system::{At, ConstrainedSystem, StepCounts};
use model::{Model, ParticleWork, Pattern, Work};

/// The dynamic state of an elastic simulation (the engine's [`State`]): a prescribed
/// particle keeps its initial momentum and drifts with `p/m`.
pub type ElasticState<const D: usize> = State<D>;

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

/// One evaluated configuration.
#[derive(Default)]
struct Slot<const D: usize> {
    work: Work<D>,
    /// Cofactors of the constrained particles' deformation gradients (empty without
    /// constraints).
    cof: Vec<Mat<D>>,
    /// The positions it was evaluated at.
    source: Vec<Vector<D>>,
}

/// Hyperelastic bodies: strain, hourglass, gravity, contact and wall potentials, and (for
/// an incompressible material) one constraint `J_i − 1 = 0` per free particle.
pub struct ElasticSystem<const D: usize> {
    model: Model<D>,
    kernel: Kernel<D>,
    pattern: Option<Pattern>,
    current: Slot<D>,
    new: Slot<D>,
    free_mass: Vec<f64>,
}

fn new_work<const D: usize>(n: usize, pairs: usize) -> Work<D> {
    Work {
        part: vec![ParticleWork::default(); n],
        ce: vec![Vector::<D>::zeros(); pairs],
        grad: vec![Vector::<D>::zeros(); n],
        contact: NeighborList::default(),
        cells: CellScratch::default(),
        contact_pairs: 0,
        energies: Energies::default(),
        ext: vec![(0.0, 0); n],
    }
}

impl<const D: usize> ElasticSystem<D> {
    /// The bodies of `input` (checked by the caller: sizes, finite, positive masses) of
    /// `material` with `physics`, their reference neighbours and (incompressible material
    /// only) the constraint rows. Returns the system and its number of constraints.
    pub fn new(
        input: &BodyInput<D>,
        material: Material,
        physics: &ElasticPhysics<D>,
    ) -> Result<(Self, usize)> {
        let n = input.positions.len();
        let kernel = Kernel::<D>::new(physics.kernel, physics.support * physics.spacing)?;
        let volume: Vec<f64> = input.masses.iter().map(|m| m / material.density).collect();
        let reference = Reference::build(&input.positions, &volume, &input.body, &kernel)?;
        let multibody = input.body.iter().any(|&b| b != input.body[0]);
        let walls = physics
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
            gravity: physics.gravity,
            hourglass_modulus: physics.hourglass * material.mu,
            contact_stiffness: physics.contact_stiffness.unwrap_or(material.youngs_modulus),
            contact_radius: physics.contact_distance * physics.spacing,
            wall_radius: 0.5 * physics.contact_distance * physics.spacing,
            walls,
            multibody,
        };
        let pairs = model.reference.nl.pairs();
        let pattern = if material.incompressible() {
            Some(Pattern::build(&model)?)
        } else {
            None
        };
        let nc = pattern.as_ref().map_or(0, |p| p.map.rows.len());
        let slot = || Slot {
            work: new_work(n, pairs),
            cof: Vec::new(),
            source: Vec::new(),
        };
        let system = ElasticSystem {
            free_mass: input.masses.clone(),
            model,
            kernel,
            pattern,
            current: slot(),
            new: slot(),
        };
        Ok((system, nc))
    }

    fn slot(&self, at: At) -> &Slot<D> {
        match at {
            At::Current => &self.current,
            At::New => &self.new,
        }
    }

    /// Total potential `U(q)` (strain + hourglass + gravity + contact) and its gradient at
    /// arbitrary positions (for tests and analysis; nothing is changed).
    pub fn potential_at(&self, q: &[Vector<D>]) -> Result<(f64, Vec<Vector<D>>)> {
        let m = &self.model;
        if q.len() != m.mass.len() {
            return invalid("potential_at: wrong number of positions");
        }
        let mut work = new_work(q.len(), m.reference.nl.pairs());
        m.evaluate(q, &mut work)?;
        let e = work.energies;
        Ok((e.strain + e.hourglass + e.gravity + e.contact, work.grad))
    }
    /// Deformation gradients at the current positions.
    pub fn deformation_gradients(&self) -> Vec<Mat<D>> {
        self.current.work.part.iter().map(|w| w.f).collect()
    }
    /// `J_i = det F_i` at the current positions.
    pub fn jacobians(&self) -> Vec<f64> {
        let part = &self.current.work.part;
        part.iter().map(|w| material::det(&w.f)).collect()
    }
    /// Energies at the current positions.
    pub fn energies(&self) -> Energies {
        self.current.work.energies
    }
    pub fn particle_masses(&self) -> &[f64] {
        &self.model.mass
    }
    pub fn volumes(&self) -> &[f64] {
        &self.model.volume
    }
    pub fn bodies(&self) -> &[u32] {
        &self.model.body
    }
    /// Whether each particle moves freely (not prescribed).
    pub fn free(&self) -> &[bool] {
        &self.model.free
    }
    pub fn material(&self) -> &Material {
        &self.model.material
    }
    pub fn kernel(&self) -> &Kernel<D> {
        &self.kernel
    }
    /// Whether the system has constraints (incompressible material only).
    pub fn has_constraints(&self) -> bool {
        self.pattern.is_some()
    }
    /// Reference neighbour pairs (self included).
    pub fn reference_pairs(&self) -> usize {
        self.model.reference.nl.pairs()
    }
}

impl<const D: usize> ConstrainedSystem<D> for ElasticSystem<D> {
    type Diagnostics = ElasticDiagnostics;

    fn n_mobile(&self) -> usize {
        self.model.mass.len()
    }
    fn n_constraints(&self) -> usize {
        self.pattern.as_ref().map_or(0, |p| p.map.rows.len())
    }
    fn masses(&self) -> &[f64] {
        &self.free_mass
    }
    fn constraint_name(&self) -> &'static str {
        "volume constraint"
    }

    fn evaluate(&mut self, at: At, q: &[Vector<D>]) -> Result<()> {
        let slot = match at {
            At::Current => &mut self.current,
            At::New => &mut self.new,
        };
        self.model.evaluate(q, &mut slot.work)?;
        if let Some(p) = &self.pattern {
            slot.cof.resize(q.len(), Mat::<D>::identity());
            for &i in &p.map.rows {
                let i = i as usize;
                slot.cof[i] = slot.work.part[i].cof;
            }
        }
        slot.source.clear();
        slot.source.extend_from_slice(q);
        Ok(())
    }
    fn commit(&mut self) {
        std::mem::swap(&mut self.current, &mut self.new);
    }
    fn evaluated_at(&self, at: At) -> &[Vector<D>] {
        &self.slot(at).source
    }

    /// `p − h/2 ∂U/∂q_i` for a free particle; a prescribed one keeps its momentum.
    #[inline]
    fn half_kick(&self, at: At, i: usize, p: &Vector<D>, h: f64) -> Vector<D> {
        if self.model.free[i] {
            p - self.slot(at).work.grad[i] * (0.5 * h)
        } else {
            *p
        }
    }

    fn constraint_values(&mut self, q: &[Vector<D>], g: &mut [f64], r: &mut [f64]) {
        if let Some(p) = &self.pattern {
            self.model.constraint_values(&p.map, q, g);
            r.copy_from_slice(g);
        }
    }
    fn gradient_transpose(&self, at: At, y: &[f64], out: &mut [Vector<D>]) {
        match &self.pattern {
            Some(p) => self.model.apply_gt(&p.map, &self.slot(at).cof, y, out),
            None => out.iter_mut().for_each(|o| *o = Vector::<D>::zeros()),
        }
    }
    fn gradient_times(&self, at: At, v: &[Vector<D>], out: &mut [f64]) {
        if let Some(p) = &self.pattern {
            self.model.apply_g(&p.map, &self.slot(at).cof, v, out);
        }
    }
    fn newton_pattern(&self, _at: At) -> SymmetricMatrix {
        match &self.pattern {
            Some(p) => p.matrix.clone(),
            None => SymmetricMatrix {
                n: 0,
                col_ptr: vec![0],
                row_idx: Vec::new(),
                values: Vec::new(),
                diag: Vec::new(),
            },
        }
    }
    fn assemble_newton_matrix(&self, at: At, _active: &[bool], matrix: &mut SymmetricMatrix) {
        if let Some(p) = &self.pattern {
            self.model.assemble(p, &self.slot(at).cof, matrix);
        }
    }
    fn newton_diagonal(&self, at: At, _active: &[bool], diag: &mut [f64]) {
        let Some(p) = &self.pattern else { return };
        let mut m = p.matrix.clone();
        self.model.assemble(p, &self.slot(at).cof, &mut m);
        for (d, &k) in diag.iter_mut().zip(&m.diag) {
            *d = m.values[k];
        }
    }
    fn constraint_positions(&self, at: At) -> Vec<Vector<D>> {
        let src = &self.slot(at).source;
        self.pattern.as_ref().map_or(Vec::new(), |p| {
            p.map.rows.iter().map(|&i| src[i as usize]).collect()
        })
    }
    fn residual_stats(&self, _active: &[bool]) -> (f64, f64, u32) {
        let Some(p) = &self.pattern else {
            return (0.0, 0.0, 0);
        };
        let part = &self.current.work.part;
        let (mut mx, mut ss) = (0.0f64, 0.0);
        for &i in &p.map.rows {
            let r = material::det(&part[i as usize].f) - 1.0;
            mx = mx.max(r.abs());
            ss += r * r;
        }
        let n = p.map.rows.len();
        (mx, (ss / n.max(1) as f64).sqrt(), n as u32)
    }

    fn diagnose(
        &self,
        state: &State<D>,
        residual: (f64, f64, u32),
        counts: StepCounts,
    ) -> ElasticDiagnostics {
        let mut ek = 0.0;
        let mut mom = [0.0; 3];
        let mut ang = [0.0; 3];
        for k in 0..state.p.len() {
            let m = self.model.mass[k];
            let p = state.p[k];
            ek += 0.5 * p.norm_squared() / m;
            accumulate_momenta(&state.q[k], &p, &mut mom, &mut ang);
        }
        if counts.deferred {
            // p holds p^{n−1/2} + h/2 F, not pⁿ: nothing measured from it.
            ek = f64::NAN;
            mom = [f64::NAN; 3];
            ang = [f64::NAN; 3];
        }
        let work = &self.current.work;
        let e = work.energies;
        let min_j = work
            .part
            .iter()
            .map(|w| material::det(&w.f))
            .fold(f64::INFINITY, f64::min);
        ElasticDiagnostics {
            step: state.step,
            time: state.time,
            e_kinetic: ek,
            e_strain: e.strain,
            e_hourglass: e.hourglass,
            e_potential: e.gravity + e.contact,
            e_total: ek + e.strain + e.hourglass + e.gravity + e.contact,
            momentum: mom,
            angular_momentum: ang,
            residual_max: residual.0,
            newton_iterations: counts.newton,
            contact_pairs: work.contact_pairs,
            min_jacobian: min_j,
        }
    }
}
