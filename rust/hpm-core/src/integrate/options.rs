//! The integrator's options ([`StepOptions`]) beside the constraint solver's
//! ([`FactorOptions`]), together [`SolverOptions`]: one set of defaults for every system,
//! the command line and the Python constructors.

use crate::constraint::{FactorOptions, SolveContext};
use crate::diagnostics::PhaseTimers;
use crate::error::{invalid, Result};
use crate::state::State;

/// Time integrators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// RATTLE, or Störmer–Verlet without constraints (2nd order, symplectic, reversible).
    Rattle,
    /// Yoshida's triple jump of RATTLE: stages `w1 h, w0 h, w1 h` (4th order).
    Yoshida4,
}

impl Integrator {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "rattle" | "verlet" => Ok(Self::Rattle),
            "yoshida4" | "rattle4" => Ok(Self::Yoshida4),
            other => invalid(format!(
                "unknown integrator {other:?}; expected \"rattle\" or \"yoshida4\""
            )),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Rattle => "rattle",
            Self::Yoshida4 => "yoshida4",
        }
    }
    /// The stages' weights.
    pub fn weights(self) -> &'static [f64] {
        match self {
            Self::Rattle => &[1.0],
            Self::Yoshida4 => &YOSHIDA4,
        }
    }
}

/// Yoshida (1990): `w1 = 1/(2 − 2^{1/3})`, `w0 = 1 − 2 w1`.
pub const YOSHIDA4: [f64; 3] = [
    1.351_207_191_959_657_8,
    -1.702_414_383_919_315_5,
    1.351_207_191_959_657_8,
];

/// What the integrator needs: the scheme, the Newton iteration and the projection's form.
#[derive(Clone, Debug, PartialEq)]
pub struct StepOptions {
    pub integrator: Integrator,
    /// Newton tolerance on the dimensionless residual `max_i |r_i|` (`|g_i|/V_i` for the
    /// fluid, `|J_i − 1|` for an incompressible solid).
    pub tolerance: f64,
    pub max_newton: usize,
    /// Anderson-acceleration window of the Newton iteration (0: plain quasi-Newton).
    pub anderson: usize,
    /// Newton iterations after which the exact (nonsymmetric) Jacobian is used.
    pub exact_newton_after: usize,
    /// Skip the momentum projection on the steps of an `advance(n)` before its last (the
    /// SHAKE form: the same positions, fewer solves); not where the projection may change
    /// a unilateral active set. Off by default: the skipped steps' energies and momenta
    /// are not measured (`benches/README.md` says why it stays off).
    pub defer_projection: bool,
}

impl Default for StepOptions {
    fn default() -> Self {
        Self {
            integrator: Integrator::Rattle,
            tolerance: 1e-10,
            max_newton: 50,
            anderson: 4,
            exact_newton_after: 10,
            defer_projection: false,
        }
    }
}

impl StepOptions {
    pub fn validate(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return invalid(format!(
                "Newton tolerance must lie in (0, 1), got {}",
                self.tolerance
            ));
        }
        if self.max_newton == 0 || self.max_newton > 10_000 {
            return invalid(format!(
                "max_newton must lie in 1..=10000, got {}",
                self.max_newton
            ));
        }
        Ok(())
    }
}

/// How the position constraints and the momentum projection are solved: the integrator's
/// part and the constraint solver's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SolverOptions {
    pub step: StepOptions,
    pub factor: FactorOptions,
}

impl SolverOptions {
    pub fn validate(&self) -> Result<()> {
        self.step.validate()?;
        self.factor.validate()
    }

    /// The constraint solver's context for a solve with the active set of `state`, in the
    /// step after `state.step`.
    pub(crate) fn solve_context<'a, const D: usize>(
        &'a self,
        state: &'a State<D>,
        timers: &'a mut PhaseTimers,
    ) -> SolveContext<'a> {
        SolveContext::new(
            &self.factor,
            self.step.tolerance,
            &state.active,
            state.step,
            timers,
        )
    }
}
