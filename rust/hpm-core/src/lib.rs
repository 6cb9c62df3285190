//! # hpm-core
//!
//! The Hamiltonian particle method of Suzuki & Koshizuka for incompressible free-surface
//! fluids: a discrete Lagrangian with holonomic density constraints, integrated by RATTLE
//! with Newton–Raphson on sparse faer factorisations. One code path for 2D and 3D
//! (const generic `D`).

// Index loops over several parallel particle arrays read best as they are.
#![allow(clippy::needless_range_loop)]

pub mod diagnostics;
pub mod domain;
pub mod elastic;
pub mod error;
pub mod fluid;
pub mod kernel;
pub mod neighbors;
pub mod ordering;
pub mod scenes;
pub mod simulation;
pub mod solver;
pub mod treesolve;

/// A point or vector in `D` dimensions.
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;

pub use diagnostics::{PhaseTimers, StepDiagnostics};
pub use domain::Domain;
pub use error::{HpmError, Result};
pub use kernel::{Kernel, KernelKind};
pub use simulation::{
    Checkpoint, Config, FactorCheckpoint, FreeSurface, Integrator, Kind, ParticleInput, Simulation,
};
pub use solver::{FactorOrdering, LinearSolverKind};
