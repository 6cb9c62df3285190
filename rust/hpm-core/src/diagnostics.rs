//! Per-step diagnostics and per-phase timers (the same counters serve users and profiling).

use std::time::Instant;

/// What one step measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepDiagnostics {
    pub step: u64,
    pub time: f64,
    pub e_kinetic: f64,
    pub e_potential: f64,
    pub e_total: f64,
    /// Linear momentum (unused components zero).
    pub momentum: [f64; 3],
    /// Angular momentum about the origin (2D: only the z component, index 2).
    pub angular_momentum: [f64; 3],
    /// `max_i |g_i|/V_i` after the step.
    pub residual_max: f64,
    /// RMS of `g_i/V_i` after the step.
    pub residual_rms: f64,
    /// `Σ_i |λ_i g_i|` over the active constraints after the step (J per unit length in
    /// 2D, J in 3D), `λ` the pressure: the first-order energy the constraints' residuals
    /// leave in the state, a bound on the energy offset of stopping Newton at the
    /// tolerance rather than at zero.
    pub constraint_energy: f64,
    pub newton_iterations: u32,
    /// Linear-solver iterations (CG iterations, or triangular solve pairs for Cholesky).
    pub solver_iterations: u32,
    /// Active-set sweeps (unilateral free surface; 1 otherwise).
    pub active_set_sweeps: u32,
    /// Constraints active at the end of the step.
    pub active_constraints: u32,
    /// Whether the neighbour lists were rebuilt before this step.
    pub rebuilt: bool,
}

/// Accumulated wall time per phase, in seconds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhaseTimers {
    pub neighbor_search: f64,
    pub symbolic_analysis: f64,
    pub geometry: f64,
    pub assembly: f64,
    pub factorization: f64,
    pub solves: f64,
    pub newton_density: f64,
    pub kicks: f64,
    pub diagnostics: f64,
    pub total: f64,
}

impl PhaseTimers {
    /// `(name, seconds)` pairs in a fixed order.
    pub fn entries(&self) -> [(&'static str, f64); 10] {
        [
            ("neighbor_search", self.neighbor_search),
            ("symbolic_analysis", self.symbolic_analysis),
            ("geometry", self.geometry),
            ("assembly", self.assembly),
            ("factorization", self.factorization),
            ("solves", self.solves),
            ("newton_density", self.newton_density),
            ("kicks", self.kicks),
            ("diagnostics", self.diagnostics),
            ("total", self.total),
        ]
    }
}

/// Times a closure into a timer slot.
#[inline]
pub(crate) fn timed<T>(slot: &mut f64, f: impl FnOnce() -> T) -> T {
    let t0 = Instant::now();
    let out = f();
    *slot += t0.elapsed().as_secs_f64();
    out
}
