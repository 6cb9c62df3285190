//! # hpm-core
//!
//! The Hamiltonian particle method of Suzuki & Koshizuka for incompressible free-surface
//! fluids and nonlinear elastic solids. A *system* (a discrete Lagrangian: potential,
//! constraints and their Jacobian, [`system`]) is advanced by one *integrator*
//! (Störmer–Verlet, RATTLE with Newton–Raphson, their compositions, [`integrate`]) that
//! asks a *linear solver* ([`linalg`]) for `G M⁻¹ Gᵀ x = b`. One code path for 2D and 3D
//! (const generic `D`). See `docs/architecture.md`.

// Index loops over several parallel particle arrays read best as they are.
#![allow(clippy::needless_range_loop)]

pub mod diagnostics;
pub mod domain;
pub mod error;
pub mod geometry;
pub mod integrate;
pub mod kernel;
pub mod linalg;
pub mod scenes;
pub mod simulation;
pub mod state;
pub mod system;

pub use geometry::{neighbors, ordering};
pub use linalg as solver;
pub use system::{elastic, fluid};

/// A point or vector in `D` dimensions.
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;

pub use diagnostics::{PhaseTimers, StepDiagnostics};
pub use domain::Domain;
pub use error::{HpmError, Result};
pub use integrate::{Integrator, SolverOptions};
pub use kernel::{Kernel, KernelKind};
pub use simulation::{
    Checkpoint, Config, FactorCheckpoint, FreeSurface, Kind, ParticleInput, Simulation,
};
pub use solver::{FactorOrdering, LinearSolverKind};
pub use state::State;
