//! RATTLE's position stage: Newton–Raphson for `λ^{n+1/2}` on
//! `g(q* − h²/2 M⁻¹ G(qⁿ)ᵀ λ) = 0`, Anderson-mixed quasi-Newton steps with the factor of
//! `A(qⁿ)` first, exact Newton steps once that is slow, and (unilateral systems) the
//! active-set sweeps around it.

use super::engine::Workspace;
use crate::diagnostics::{timed, PhaseTimers};
use crate::error::{HpmError, Result};
use crate::integrate::SolverOptions;
use crate::linalg::constraint::{ConstraintSolver, SolveContext};
use crate::linalg::{Anderson, LinearSolverKind};
use crate::state::State;
use crate::system::{At, ConstrainedSystem};
use rayon::prelude::*;

/// Iterations of one position stage.
pub(crate) struct NewtonCounts {
    pub newton: u32,
    pub solver: u32,
    pub sweeps: u32,
}

/// Active-set sweeps of a step after which no constraint is released any more (a step of
/// the dam break takes 6–21 at supports 2.5–4 dx; one that cycled took 100).
const RELEASE_SWEEPS: u32 = 25;

/// Active-set sweeps after which the step fails.
const MAX_SWEEPS: u32 = 100;

fn mask(active: &[bool], all_active: bool, b: &mut [f64]) {
    if !all_active {
        for (x, &a) in b.iter_mut().zip(active) {
            if !a {
                *x = 0.0;
            }
        }
    }
}

/// Newton–Raphson for `λ` (warm start in `lambda`). Leaves `w.q_new` and
/// `w.force = G(qⁿ)ᵀ λ`; may change the active set of `state`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve<S: ConstrainedSystem<D>, const D: usize>(
    sys: &mut S,
    state: &mut State<D>,
    solver: &mut ConstraintSolver<D>,
    anderson: &mut Anderson,
    w: &mut Workspace<D>,
    lambda: &mut [f64],
    options: &SolverOptions,
    h: f64,
    timers: &mut PhaseTimers,
) -> Result<NewtonCounts> {
    let nm = sys.n_mobile();
    let nc = sys.n_constraints();
    let tol = options.tolerance;
    let unilateral = sys.unilateral();
    let step = state.step;
    let mut total_it = 0u32;
    let mut solver_it = 0u32;
    let mut sweeps = 0u32;
    for (l, &a) in lambda.iter_mut().zip(&state.active) {
        if !a || (unilateral && *l < 0.0) {
            *l = 0.0;
        }
    }
    let mut all_active = state.all_active();
    loop {
        sweeps += 1;
        let mut it = 0usize;
        let mut best = f64::INFINITY;
        let mut last_res = f64::INFINITY;
        anderson.reset();
        loop {
            // q = q* − h²/2 M⁻¹ Gᵀ λ and its constraint values.
            timed(&mut timers.kicks, || {
                sys.gradient_transpose(At::Current, lambda, &mut w.force);
                let mass = sys.masses();
                let (q_star, force) = (&w.q_star, &w.force);
                w.q_new[..nm]
                    .par_iter_mut()
                    .enumerate()
                    .for_each(|(i, qn)| {
                        *qn = q_star[i] - force[i] * (0.5 * h * h / mass[i]);
                    });
            });
            timed(&mut timers.newton_density, || {
                sys.constraint_values(&w.q_new, &mut w.g, &mut w.r)
            });
            let active = &state.active;
            let mut res = 0.0f64;
            let mut finite = true;
            for i in 0..nc {
                let r = w.r[i];
                finite &= r.is_finite();
                w.rhs[i] = if active[i] { w.g[i] } else { 0.0 };
                if active[i] {
                    res = res.max(r.abs());
                }
            }
            if !finite {
                return Err(HpmError::NonFinite {
                    step: step + 1,
                    what: format!("{} during Newton iteration {it}", sys.constraint_name()),
                });
            }
            if res <= tol {
                break;
            }
            best = best.min(res);
            if it >= options.max_newton || (it > 5 && res > 1e3 * best) {
                return Err(HpmError::NewtonNotConverged {
                    step,
                    residual: res,
                    iterations: total_it as usize + it,
                    tolerance: tol,
                });
            }
            // Quasi-Newton with Anderson mixing first; exact Newton once it is slow.
            let exact = it >= options.exact_newton_after;
            let mut cx = SolveContext::new(options, &state.active, step, timers);
            let mut used_exact = false;
            if exact && solver.has_factor() {
                // G at the iterate, into the system's new slot (overwritten later).
                sys.evaluate(At::New, &w.q_new)?;
                if let Ok(n) = solver.exact_newton_direction(&*sys, &w.rhs, &mut w.delta, &mut cx) {
                    solver_it += n;
                    used_exact = true;
                }
            }
            if !used_exact {
                solver_it += solver.newton_direction(&*sys, &w.rhs, &mut w.delta, &mut cx)?;
            }
            mask(&state.active, all_active, &mut w.delta);
            let scale = 2.0 / (h * h);
            if res > last_res || exact {
                anderson.reset();
            }
            last_res = res;
            for d in w.delta.iter_mut() {
                *d *= scale;
            }
            if exact {
                for (l, d) in lambda.iter_mut().zip(&w.delta) {
                    *l += d;
                }
            } else {
                anderson.step(lambda, &w.delta);
            }
            it += 1;
        }
        total_it += it as u32;
        if !unilateral {
            return Ok(NewtonCounts {
                newton: total_it,
                solver: solver_it,
                sweeps,
            });
        }
        // Active-set update: release pulling constraints, add violated ones. From sweep
        // RELEASE_SWEEPS on nothing is released, so the set only grows and the sweeps end
        // (a release and a re-activation can otherwise cycle; a constraint kept then holds
        // a small tension for this step).
        let release = sweeps < RELEASE_SWEEPS;
        let mut changed = false;
        for i in 0..nc {
            let r = w.r[i];
            if release && state.active[i] && lambda[i] < 0.0 {
                state.active[i] = false;
                lambda[i] = 0.0;
                changed = true;
            } else if !state.active[i] && r > tol {
                state.active[i] = true;
                changed = true;
            }
        }
        all_active = state.all_active();
        if !changed {
            return Ok(NewtonCounts {
                newton: total_it,
                solver: solver_it,
                sweeps,
            });
        }
        if sweeps >= MAX_SWEEPS {
            return Err(HpmError::ActiveSetNotSettled {
                step,
                sweeps,
                iterations: total_it as usize,
            });
        }
        // The Newton matrix must carry the new active set.
        if options.linear_solver == LinearSolverKind::Cholesky {
            solver.mark_due();
            let mut cx = SolveContext::new(options, &state.active, step, timers);
            solver.ensure(&*sys, At::Current, &mut cx)?;
        }
    }
}
