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

pub use body::Reference;
pub use material::{Mat, Material, MaterialKind};

use crate::diagnostics::PhaseTimers;
use crate::error::{invalid, Result};
use crate::geometry::neighbors::{CellScratch, NeighborList};
use crate::integrate::{thread_pool, Engine, SolverOptions};
use crate::kernel::{Kernel, KernelKind};
use crate::linalg::SymmetricMatrix;
use crate::state::State;
use crate::system::fluid::accumulate_momenta;
use crate::system::{At, ConstrainedSystem, StepCounts};
use crate::Vector;
use model::{Model, ParticleWork, Pattern, Work};
use std::sync::Arc;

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
    /// The integrator and the constraint solver (incompressible material); the Newton
    /// tolerance applies to `max_i |J_i − 1|`.
    pub solver: SolverOptions,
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
            solver: SolverOptions::default(),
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
        self.solver.validate()?;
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

/// The dynamic state of an elastic simulation (the engine's [`State`]): a prescribed
/// particle keeps its initial momentum and drifts with `p/m`.
pub type ElasticState<const D: usize> = State<D>;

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
    config: ElasticConfig<D>,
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
    fn slot(&self, at: At) -> &Slot<D> {
        match at {
            At::Current => &self.current,
            At::New => &self.new,
        }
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

/// A set of hyperelastic bodies advanced by Störmer–Verlet (compressible) or RATTLE
/// (incompressible), or their fourth-order composition.
pub type ElasticSimulation<const D: usize> = Engine<ElasticSystem<D>, D>;

impl<const D: usize> Engine<ElasticSystem<D>, D> {
    /// Builds the bodies, their reference neighbours and (incompressible material only)
    /// the constraint rows; records the step-0 diagnostics.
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
        let pool = Arc::new(thread_pool(config.threads)?);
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
        let pairs = model.reference.nl.pairs();
        let p: Vec<Vector<D>> = input
            .velocities
            .iter()
            .zip(&input.masses)
            .map(|(v, m)| v * *m)
            .collect();
        let pattern = if material.incompressible() {
            Some(pool.install(|| Pattern::build(&model))?)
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
            config: config.clone(),
        };
        let options = config.solver.clone();
        Engine::build(
            system,
            input.positions,
            p,
            vec![true; nc],
            options,
            config.dt,
            pool,
        )
    }

    /// Total potential `U(q)` (strain + hourglass + gravity + contact) and its gradient at
    /// arbitrary positions (for tests and analysis; the state is not changed).
    pub fn potential_at(&self, q: &[Vector<D>]) -> Result<(f64, Vec<Vector<D>>)> {
        let m = &self.system.model;
        if q.len() != m.mass.len() {
            return invalid("potential_at: wrong number of positions");
        }
        let mut work = new_work(q.len(), m.reference.nl.pairs());
        self.pool.install(|| m.evaluate(q, &mut work))?;
        let e = work.energies;
        Ok((e.strain + e.hourglass + e.gravity + e.contact, work.grad))
    }

    /// Diagnostics of the current state (the last entry of the history).
    pub fn measure(&self) -> ElasticDiagnostics {
        let sys = &self.system;
        let residual = sys.residual_stats(&self.state.active);
        let newton = self.history.last().map_or(0, |d| d.newton_iterations);
        sys.diagnose(
            &self.state,
            residual,
            StepCounts {
                newton,
                ..Default::default()
            },
        )
    }
    /// Deformation gradients at the current positions.
    pub fn deformation_gradients(&self) -> Vec<Mat<D>> {
        self.system.current.work.part.iter().map(|w| w.f).collect()
    }
    /// `J_i = det F_i`.
    pub fn jacobians(&self) -> Vec<f64> {
        self.system
            .current
            .work
            .part
            .iter()
            .map(|w| material::det(&w.f))
            .collect()
    }
    /// Energies at the current positions.
    pub fn energies(&self) -> Energies {
        self.system.current.work.energies
    }
    pub fn positions(&self) -> &[Vector<D>] {
        &self.state.q
    }
    /// Velocities `p/m` (prescribed particles: their prescribed velocity).
    pub fn velocities(&self) -> Vec<Vector<D>> {
        self.state
            .p
            .iter()
            .zip(&self.system.model.mass)
            .map(|(p, m)| p / *m)
            .collect()
    }
    /// Advance `n` steps.
    pub fn run(&mut self, n: u64) -> Result<()> {
        self.advance(n)
    }
    pub fn masses(&self) -> &[f64] {
        &self.system.model.mass
    }
    pub fn volumes(&self) -> &[f64] {
        &self.system.model.volume
    }
    pub fn bodies(&self) -> &[u32] {
        &self.system.model.body
    }
    pub fn prescribed(&self) -> Vec<bool> {
        self.system.model.free.iter().map(|f| !f).collect()
    }
    pub fn n_particles(&self) -> usize {
        self.state.q.len()
    }
    pub fn config(&self) -> &ElasticConfig<D> {
        &self.system.config
    }
    pub fn material(&self) -> &Material {
        &self.system.model.material
    }
    pub fn kernel(&self) -> &Kernel<D> {
        &self.system.kernel
    }
    /// Whether a constraint solver exists (incompressible material only).
    pub fn has_constraints(&self) -> bool {
        self.system.pattern.is_some()
    }
    /// Reference neighbour pairs (self included).
    pub fn reference_pairs(&self) -> usize {
        self.system.model.reference.nl.pairs()
    }
    /// Per-phase timers.
    pub fn phase_timers(&self) -> &PhaseTimers {
        self.timers()
    }
}
