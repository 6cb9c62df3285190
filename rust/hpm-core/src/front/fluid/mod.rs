//! The fluid simulation: a [`FluidSystem`] under the [`Engine`], built from particles in
//! the user's order, with the scene's parameters in one [`Config`].
//!
//! Particles are reordered internally (fluid first, then walls; stable within each kind);
//! [`Simulation::order`] maps internal to user indices. The front keeps the parameters
//! and that order; the system keeps neither.

use crate::domain::Domain;
use crate::error::{invalid, Result};
use crate::geometry::neighbors::NeighborList;
use crate::integrate::checkpoint::{fnv1a, Checkpoint, CHECKPOINT_FORMAT};
use crate::integrate::engine::{thread_pool, Engine};
use crate::kernel::Kernel;
use crate::linalg::SymmetricMatrix;
use crate::math::Vector;
use crate::system::fluid::physics::FreeSurface;
use crate::system::fluid::{
    assemble_newton_matrix, newton_pattern, CoreRepulsion, FluidModel, FluidSystem, PlanarWall,
};
use crate::system::ConstrainedSystem;
use rayon::prelude::*;
use std::ops::{Deref, DerefMut};
use std::sync::Arc;

pub mod config;
pub use config::Config;

/// Particle kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Fluid,
    Wall,
}

/// Initial particle data, in the user's order.
#[derive(Clone, Debug)]
pub struct ParticleInput<const D: usize> {
    pub positions: Vec<Vector<D>>,
    pub velocities: Vec<Vector<D>>,
    pub masses: Vec<f64>,
    pub kinds: Vec<Kind>,
    /// Particle volumes `V_i` (default `spacing^D`).
    pub volumes: Option<Vec<f64>>,
}

/// A fluid simulation: the engine of a [`FluidSystem`] (every engine method applies, by
/// `Deref`), with the scene's parameters and the user's particle order.
pub struct Simulation<const D: usize> {
    engine: Engine<FluidSystem<D>, D>,
    config: Config<D>,
    /// Internal index → user index.
    order: Vec<usize>,
}

impl<const D: usize> Deref for Simulation<D> {
    type Target = Engine<FluidSystem<D>, D>;
    fn deref(&self) -> &Self::Target {
        &self.engine
    }
}

impl<const D: usize> DerefMut for Simulation<D> {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.engine
    }
}

fn check_finite<const D: usize>(v: &[Vector<D>], what: &str, order: &[usize]) -> Result<()> {
    for (i, x) in v.iter().enumerate() {
        if !x.iter().all(|c| c.is_finite()) {
            return invalid(format!("{what} of particle {} are not finite", order[i]));
        }
    }
    Ok(())
}

impl<const D: usize> Simulation<D> {
    /// Builds a simulation, validating every input.
    pub fn new(input: ParticleInput<D>, domain: Domain<D>, config: Config<D>) -> Result<Self> {
        Self::with_planar_walls(input, domain, config, Vec::new())
    }

    /// As [`Simulation::new`], with planar walls `(axis, position, side, layers)`; their
    /// particles weigh the mean fluid mass and sit at the configured spacing.
    pub fn with_planar_walls(
        input: ParticleInput<D>,
        domain: Domain<D>,
        config: Config<D>,
        walls: Vec<(usize, f64, i32, usize)>,
    ) -> Result<Self> {
        config.validate()?;
        let n = input.positions.len();
        if input.velocities.len() != n || input.masses.len() != n || input.kinds.len() != n {
            return invalid(format!(
                "particle arrays disagree in length: {} positions, {} velocities, {} masses, {} kinds",
                n,
                input.velocities.len(),
                input.masses.len(),
                input.kinds.len()
            ));
        }
        if let Some(v) = &input.volumes {
            if v.len() != n {
                return invalid(format!("{} volumes for {} particles", v.len(), n));
            }
        }
        // Fluid first, then walls; stable within each kind.
        let mut order: Vec<usize> = (0..n).filter(|&i| input.kinds[i] == Kind::Fluid).collect();
        let n_mobile = order.len();
        if n_mobile == 0 {
            return invalid("the scene has no fluid particles");
        }
        order.extend((0..n).filter(|&i| input.kinds[i] == Kind::Wall));
        let mut q: Vec<Vector<D>> = order.iter().map(|&i| input.positions[i]).collect();
        let vel: Vec<Vector<D>> = order[..n_mobile]
            .iter()
            .map(|&i| input.velocities[i])
            .collect();
        let mass: Vec<f64> = order.iter().map(|&i| input.masses[i]).collect();
        check_finite(&q, "positions", &order)?;
        check_finite(&vel, "velocities", &order)?;
        for (i, &m) in mass.iter().enumerate() {
            if !(m.is_finite() && m > 0.0) {
                return invalid(format!(
                    "mass of particle {} must be positive and finite, got {m}",
                    order[i]
                ));
            }
        }
        let default_volume = config.physics.spacing.powi(D as i32);
        let volume: Vec<f64> = match &input.volumes {
            Some(v) => order[..n_mobile].iter().map(|&i| v[i]).collect(),
            None => vec![default_volume; n_mobile],
        };
        for (i, &v) in volume.iter().enumerate() {
            if !(v.is_finite() && v > 0.0) {
                return invalid(format!(
                    "volume of particle {} must be positive and finite, got {v}",
                    order[i]
                ));
            }
        }
        for (i, x) in q.iter().enumerate() {
            if !domain.contains_periodic(x) {
                return invalid(format!(
                    "particle {} at {:?} lies outside the periodic box [{:?}, {:?})",
                    order[i],
                    x.as_slice(),
                    domain.lo.as_slice(),
                    domain.hi.as_slice()
                ));
            }
        }
        for a in 0..D {
            if domain.periodic[a] && config.physics.gravity[a] != 0.0 {
                return invalid(format!(
                    "gravity has a component along periodic axis {a}: the potential energy would \
                     not be single-valued"
                ));
            }
        }
        let mean_mass = mass[..n_mobile].iter().sum::<f64>() / n_mobile as f64;
        let mut planar_walls = Vec::new();
        for (axis, position, side, layers) in walls {
            if axis >= D {
                return invalid(format!(
                    "planar wall axis {axis} out of range for {D} dimensions"
                ));
            }
            if domain.periodic[axis] {
                return invalid(format!("planar wall normal to periodic axis {axis}"));
            }
            if !position.is_finite() || (side != 1 && side != -1) || layers == 0 || layers > 64 {
                return invalid(format!(
                    "planar wall needs a finite position, side ±1 and 1..=64 layers, got \
                     ({axis}, {position}, {side}, {layers})"
                ));
            }
            // The wall's first layer of (smeared) particles lies half a spacing inside its
            // plane. A fluid particle may sink a little past the plane (its density field is
            // smooth there, and a relaxed or running fluid does so), but one at or beyond the
            // first layer is inside the wall.
            let first_layer = position + side as f64 * 0.5 * config.physics.spacing;
            for (i, x) in q[..n_mobile].iter().enumerate() {
                if (x[axis] - first_layer) * side as f64 >= 0.0 {
                    return invalid(format!(
                        "fluid particle {} at {:?} lies inside the planar wall at x[{axis}] = \
                         {position} (at or beyond its first layer, x[{axis}] = {first_layer})",
                        order[i],
                        x.as_slice()
                    ));
                }
            }
            planar_walls.push(PlanarWall {
                axis,
                position,
                side: side as f64,
                layers,
                spacing: config.physics.spacing,
                mass: mean_mass,
            });
        }
        for x in q.iter_mut() {
            *x = domain.wrap(*x);
        }
        let kernel = Kernel::<D>::new(
            config.physics.kernel,
            config.physics.support * config.physics.spacing,
        )?;
        let pool = Arc::new(thread_pool(config.threads)?);
        let p: Vec<Vector<D>> = vel.iter().zip(&mass).map(|(v, m)| v * *m).collect();
        let model = FluidModel {
            kernel,
            domain,
            mass,
            n_mobile,
            volume,
            rho0: vec![0.0; n_mobile],
            planar_walls,
            core: (config.physics.core_radius > 0.0 && config.physics.core_pressure > 0.0)
                .then_some(CoreRepulsion {
                    radius: config.physics.core_radius * config.physics.spacing,
                    pressure: config.physics.core_pressure,
                    smooth: config.physics.core_smooth,
                }),
        };
        let (system, active) = pool.install(|| Self::fluid_system(model, &config, &q, &order))?;
        let options = config.solver.clone();
        let engine = Engine::build(system, q, p, active, options, config.dt, pool)?;
        Ok(Self {
            engine,
            config,
            order,
        })
    }

    /// The engine, e.g. to put the system into a [`crate::system::sum::Sum`] with another.
    pub fn into_engine(self) -> Engine<FluidSystem<D>, D> {
        self.engine
    }
    pub fn engine(&self) -> &Engine<FluidSystem<D>, D> {
        &self.engine
    }
    pub fn engine_mut(&mut self) -> &mut Engine<FluidSystem<D>, D> {
        &mut self.engine
    }

    /// The system at `q` with its reference densities and initial active set.
    fn fluid_system(
        model: FluidModel<D>,
        config: &Config<D>,
        q: &[Vector<D>],
        order: &[usize],
    ) -> Result<(FluidSystem<D>, Vec<bool>)> {
        let unilateral = config.physics.free_surface.is_unilateral();
        let mut sys = FluidSystem::new(
            model,
            config.physics.gravity,
            config.skin,
            unilateral,
            config.physics.spacing,
            q,
            order,
        )?;
        let nm = sys.model.n_mobile;
        sys.model.rho0 = vec![1.0; nm];
        let mut rho = vec![0.0; nm];
        sys.density(q, &mut rho);
        let mut active = vec![true; nm];
        match config.physics.free_surface {
            // Each particle keeps its own initial density (as an equality or a bound).
            FreeSurface::Reference | FreeSurface::ReferenceUnilateral => {
                sys.model.rho0.copy_from_slice(&rho)
            }
            FreeSurface::Unilateral => {
                let rest = config
                    .physics
                    .rest_density
                    .unwrap_or_else(|| rho.iter().cloned().fold(0.0, f64::max));
                for (i, &r) in rho.iter().enumerate() {
                    if r > rest * (1.0 + 1e-9) {
                        return invalid(format!(
                            "particle {} starts compressed: density {r} above the rest density {rest}",
                            order[i]
                        ));
                    }
                }
                sys.model.rho0 = vec![rest; nm];
                for (a, &r) in active.iter_mut().zip(&rho) {
                    *a = r >= rest * (1.0 - config.solver.step.tolerance);
                }
            }
        }
        Ok((sys, active))
    }

    // ---- checkpoints -----------------------------------------------------------------

    /// A hash of everything fixed at construction (parameters except the thread count,
    /// masses, volumes, rest densities, walls, box): restoring a checkpoint into a
    /// simulation with another fingerprint is refused.
    pub fn fingerprint(&self) -> u64 {
        let c = &self.config;
        let m = &self.system.model;
        // Everything but the thread count, with the checkpoint format: a checkpoint of
        // another format is refused before its fingerprint is compared.
        let text = format!(
            "hpm-fluid|{CHECKPOINT_FORMAT}|{D}|{}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}|{:?}",
            m.n_mobile,
            c.dt,
            c.physics,
            c.solver,
            c.skin,
            m.domain,
            m.planar_walls,
            m.mass,
            m.volume,
            m.rho0,
            &self.state.q[m.n_mobile..],
            m.kernel.radius()
        );
        fnv1a(&text)
    }

    /// The dynamic state, including how the neighbour lists and the lagged
    /// preconditioner were built, so that [`Simulation::restore`] continues bit for bit.
    pub fn checkpoint(&self) -> Checkpoint<D> {
        self.checkpoint_with(self.fingerprint(), self.system.model.rho0.clone())
    }

    /// Puts the simulation in the state of `c`, taken from a simulation built from the same
    /// scene and parameters (any thread count). On error the simulation is unchanged
    /// unless the error is a failed factorisation, after which it holds `c`'s state with a
    /// fresh preconditioner due.
    pub fn restore(&mut self, c: &Checkpoint<D>) -> Result<()> {
        if c.format != CHECKPOINT_FORMAT {
            return invalid(format!(
                "the checkpoint has format {} and this build reads format {CHECKPOINT_FORMAT} \
                 (checkpoints of another format are not readable: rerun them)",
                c.format
            ));
        }
        if c.fingerprint != self.fingerprint() {
            return invalid(
                "the checkpoint belongs to another scene or other parameters (fingerprint \
                 mismatch)",
            );
        }
        let nm = self.system.model.n_mobile;
        if c.rest_density.len() != nm || !c.rest_density.iter().all(|x| x.is_finite()) {
            return invalid(format!(
                "the checkpoint is inconsistent: its arrays must hold {nm} finite entries each"
            ));
        }
        self.check_checkpoint(c)?;
        self.system.model.rho0.copy_from_slice(&c.rest_density);
        self.restore_checkpoint(c)
    }

    // ---- accessors -------------------------------------------------------------------

    pub fn config(&self) -> &Config<D> {
        &self.config
    }
    pub fn n_particles(&self) -> usize {
        self.state.q.len()
    }
    pub fn n_fluid(&self) -> usize {
        self.system.model.n_mobile
    }
    pub fn kernel(&self) -> &Kernel<D> {
        &self.system.model.kernel
    }
    pub fn domain(&self) -> &Domain<D> {
        &self.system.model.domain
    }
    /// The Newton matrix `A = G M⁻¹ Gᵀ` at the current configuration (`G = ∂g/∂q`, the
    /// RATTLE steps solve with `Δt²/2 A`), assembled exactly as the factor's is, with
    /// every pair inside the support: its lower triangle by columns, fluid particles in
    /// internal order ([`Self::order`]). An inactive constraint (unilateral modes) has an
    /// identity row and column. For inspection and validation; stepping never calls it.
    pub fn newton_matrix(&self) -> SymmetricMatrix {
        let sys = &self.system;
        let (nl, geom) = (sys.neighbor_list(), sys.geometry());
        let mut a = newton_pattern(nl, geom, sys.model.n_mobile);
        assemble_newton_matrix(&sys.model, nl, geom, &self.state.active, &mut a);
        a
    }
    /// Internal index → user index.
    pub fn order(&self) -> &[usize] {
        &self.order
    }
    /// Positions in internal order (fluid first).
    pub fn positions_internal(&self) -> &[Vector<D>] {
        &self.state.q
    }
    /// Fluid momenta in internal order.
    pub fn momenta_internal(&self) -> &[Vector<D>] {
        &self.state.p
    }
    pub fn masses_internal(&self) -> &[f64] {
        &self.system.model.mass
    }
    /// Pressure `λ^{n}` of the fluid particles, internal order.
    pub fn pressure_internal(&self) -> &[f64] {
        &self.state.pressure
    }
    /// The kernel-smoothed pressure `p̃_i` of the fluid particles, internal order: the
    /// Shepard-normalised average of [`Self::pressure_internal`] over the fluid neighbours
    /// within the support at the current positions, for viewing: the dynamics uses the raw
    /// multipliers, whose force-free checkerboard component it damps (see
    /// [`crate::system::fluid::pressure`]). Independent of the thread count.
    pub fn pressure_smoothed_internal(&self) -> Result<Vec<f64>> {
        let mut out = vec![0.0; self.system.model.n_mobile];
        let (sys, q, lambda) = (&self.system, &self.state.q, &self.state.pressure);
        self.pool
            .install(|| sys.smoothed_pressure(q, lambda, &mut out))?;
        Ok(out)
    }
    /// Density `ρ_i` of the fluid particles, internal order.
    pub fn density_internal(&self) -> &[f64] {
        &self.system.geometry().rho
    }
    /// Reference density `ρ0_i`, internal order.
    pub fn rest_density_internal(&self) -> &[f64] {
        &self.system.model.rho0
    }
    /// Constraint activity, internal order.
    pub fn active_internal(&self) -> &[bool] {
        &self.state.active
    }

    /// Values of a user-ordered per-particle quantity: `fluid` for fluid particles,
    /// `wall` for walls.
    pub fn gather_user<T: Copy>(&self, fluid: &[T], wall: T) -> Vec<T> {
        let mut out = vec![wall; self.state.q.len()];
        for (k, &u) in self.order.iter().enumerate() {
            if k < self.system.model.n_mobile {
                out[u] = fluid[k];
            }
        }
        out
    }

    /// Positions in the user's order.
    pub fn positions(&self) -> Vec<Vector<D>> {
        let mut out = vec![Vector::<D>::zeros(); self.state.q.len()];
        for (k, &u) in self.order.iter().enumerate() {
            out[u] = self.state.q[k];
        }
        out
    }

    /// Velocities in the user's order (walls zero).
    pub fn velocities(&self) -> Vec<Vector<D>> {
        let mass = self.system.masses();
        let v: Vec<Vector<D>> = (0..self.system.model.n_mobile)
            .map(|i| self.state.p[i] / mass[i])
            .collect();
        self.gather_user(&v, Vector::<D>::zeros())
    }

    /// Kernel-smoothed volume fraction `Σ_j V_j f(|x − q_j|)` at arbitrary points
    /// (fluid particles only), used to locate the free surface. Points outside the
    /// periodic box are wrapped into it.
    pub fn colour(&self, points: &[Vector<D>]) -> Result<Vec<f64>> {
        if let Some(i) = points.iter().position(|x| !x.iter().all(|c| c.is_finite())) {
            return invalid(format!("colour: point {i} is not finite"));
        }
        let m_ = &self.system.model;
        let k = m_.kernel;
        let nm = m_.n_mobile;
        let m = points.len();
        let dom = &m_.domain;
        // One cell-list pass with the points as query particles and the fluid behind them.
        let mut all: Vec<Vector<D>> = points.iter().map(|x| dom.wrap(*x)).collect();
        all.extend_from_slice(&self.state.q[..nm]);
        let vol = &m_.volume;
        self.pool.install(|| {
            let nl = NeighborList::build(&all, m, dom, k.radius())?;
            Ok((0..m)
                .into_par_iter()
                .map(|i| {
                    nl.of(i)
                        .iter()
                        .filter(|&&j| j as usize >= m)
                        .map(|&j| {
                            let j = j as usize;
                            let r = dom.min_image(all[j] - all[i]).norm();
                            vol[j - m] * k.value(r)
                        })
                        .sum()
                })
                .collect())
        })
    }
}
