//! # hpm-core
//!
//! The Hamiltonian particle method of Suzuki & Koshizuka for incompressible free-surface
//! fluids and nonlinear elastic solids. A *system* (a discrete Lagrangian: potential,
//! constraints and their Jacobian, [`system`]) is advanced by one *integrator*
//! (Störmer–Verlet, RATTLE with Newton–Raphson, their compositions, [`integrate`]) that
//! asks the *constraint solver* ([`constraint`], on the sparse linear algebra of
//! [`linalg`]) for `G M⁻¹ Gᵀ x = b`; a *front* ([`front`]) builds a system from the
//! user's input. One code path for 2D and 3D (const generic `D`). See
//! `docs/architecture.md`.
//!
//! The floors, lowest first (a module imports only from its own floor or below, and no
//! file imports in a circle; `tests/layers.rs` checks both):
//! [`math`], [`error`] · [`diagnostics`], [`state`], [`domain`], [`kernel`] ·
//! [`geometry`] · [`linalg`] · [`system`] · [`constraint`] · [`integrate`] · [`front`] ·
//! [`scenes`]. This root only re-exports.

// Index loops over several parallel particle arrays read best as they are.
#![allow(clippy::needless_range_loop)]

pub mod constraint;
pub mod diagnostics;
pub mod domain;
pub mod error;
pub mod front;
pub mod geometry;
pub mod integrate;
pub mod kernel;
pub mod linalg;
pub mod math;
pub mod scenes;
pub mod state;
pub mod system;

pub use constraint::FactorOptions;
pub use diagnostics::{PhaseTimers, StepDiagnostics};
pub use domain::Domain;
pub use error::{HpmError, Result};
pub use front::elastic::{ElasticConfig, ElasticSimulation};
pub use front::fluid::{Config, Kind, ParticleInput, Simulation};
pub use integrate::checkpoint::{Checkpoint, FactorCheckpoint};
pub use integrate::engine::Engine;
pub use integrate::options::{Integrator, SolverOptions, StepOptions};
pub use kernel::{Kernel, KernelKind};
pub use linalg::{FactorOrdering, LinearSolverKind};
pub use math::Vector;
pub use state::State;
pub use system::fluid::physics::{FluidPhysics, FreeSurface};
