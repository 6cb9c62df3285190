//! The active set of unilateral constraints (`g_i ≤ 0`, `λ_i ≥ 0`): one loop rule for the
//! position stage's Newton iteration and the momentum projection alike.
//!
//! A sweep solves with the current set, then releases the constraints whose multiplier
//! would pull (`λ_i < 0`) and, in the position stage, activates the violated ones. From
//! sweep [`RELEASE_SWEEPS`] on nothing is released, so the set only grows and the sweeps
//! end (a release and a re-activation can otherwise cycle; a constraint kept then holds a
//! small tension for this step); a step still changing its set after [`MAX_SWEEPS`]
//! fails with [`HpmError::ActiveSetNotSettled`].

use crate::error::{HpmError, Result};

/// Active-set sweeps of a step after which no constraint is released any more (a step of
/// the dam break takes 6–21 at supports 2.5–4 dx; one that cycled took 100).
pub(crate) const RELEASE_SWEEPS: u32 = 25;

/// Active-set sweeps after which the step fails.
pub(crate) const MAX_SWEEPS: u32 = 100;

/// The sweeps of one solve's active-set loop.
pub(crate) struct Sweeps {
    /// Sweeps begun so far.
    pub count: u32,
    /// Which solve, for the error ("position stage", "momentum projection").
    stage: &'static str,
}

impl Sweeps {
    pub fn new(stage: &'static str) -> Self {
        Self { count: 0, stage }
    }

    /// Begins a sweep.
    pub fn begin(&mut self) {
        self.count += 1;
    }

    /// After a sweep of the constraints `active` with multipliers `multiplier` (and, for
    /// the position stage, the residuals `violated` above `tolerance`): updates the set.
    /// `Ok(true)` when it changed and another sweep is due, `Ok(false)` when it settled.
    pub fn update(
        &self,
        active: &mut [bool],
        multiplier: &mut [f64],
        violated: Option<(&[f64], f64)>,
        step: u64,
        iterations: u32,
    ) -> Result<bool> {
        let release = self.count < RELEASE_SWEEPS;
        let mut changed = false;
        for i in 0..active.len() {
            if release && active[i] && multiplier[i] < 0.0 {
                active[i] = false;
                multiplier[i] = 0.0;
                changed = true;
            } else if let Some((r, tol)) = violated {
                if !active[i] && r[i] > tol {
                    active[i] = true;
                    changed = true;
                }
            }
        }
        if changed && self.count >= MAX_SWEEPS {
            return Err(HpmError::ActiveSetNotSettled {
                step,
                stage: self.stage,
                sweeps: self.count,
                iterations: iterations as usize,
            });
        }
        Ok(changed)
    }
}

/// Zeroes the entries of `b` whose constraint is inactive.
pub(crate) fn mask(active: &[bool], b: &mut [f64]) {
    if !active.iter().all(|&a| a) {
        for (x, &a) in b.iter_mut().zip(active) {
            if !a {
                *x = 0.0;
            }
        }
    }
}
