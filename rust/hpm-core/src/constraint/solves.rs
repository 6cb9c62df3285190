//! The solves: PCG on the matrix-free operator (preconditioned by the kept factor or the
//! diagonal), the momentum projection's stopping rule, and the Newton directions.

use super::factor::{solver_error, Precond};
use super::{ConstraintSolver, SolveContext};
use crate::error::Result;
use crate::linalg::{Cholesky, Stopping};
use crate::math::Vector;
use crate::system::{At, ConstrainedSystem};
use rayon::prelude::*;
use std::time::Instant;

/// `out = A x`, `A = P G_left M⁻¹ Gᵀ P + (I − P)`, `G` of slot `right` and `G_left` of
/// slot `left` (the same for the symmetric matrix; the Newton iterate's for the exact
/// Jacobian).
#[allow(clippy::too_many_arguments)]
fn apply_constraint_matrix<S: ConstrainedSystem<D>, const D: usize>(
    sys: &S,
    right: At,
    left: At,
    active: &[bool],
    all_active: bool,
    x: &[f64],
    out: &mut [f64],
    tmp: &mut Vec<Vector<D>>,
    xm: &mut Vec<f64>,
) {
    tmp.resize(sys.n_mobile(), Vector::<D>::zeros());
    let xs: &[f64] = if all_active {
        x
    } else {
        xm.resize(x.len(), 0.0);
        for i in 0..x.len() {
            xm[i] = if active[i] { x[i] } else { 0.0 };
        }
        xm
    };
    sys.gradient_transpose(right, xs, tmp);
    tmp.par_iter_mut()
        .zip(sys.masses().par_iter())
        .for_each(|(t, m)| *t /= *m);
    sys.gradient_times(left, tmp, out);
    if !all_active {
        for i in 0..x.len() {
            if !active[i] {
                out[i] = x[i];
            }
        }
    }
}

/// `z = L⁻ᵀ L⁻¹ r` with the kept factor; inactive constraints pass through.
fn apply_factor(chol: &mut Cholesky, active: &[bool], all_active: bool, r: &[f64], z: &mut [f64]) {
    z.copy_from_slice(r);
    chol.solve_in_place(z);
    if !all_active {
        for i in 0..z.len() {
            if !active[i] {
                z[i] = r[i];
            }
        }
    }
}

impl<const D: usize> ConstraintSolver<D> {
    /// Solves `A(q) x = b` by PCG at slot `at` (`x` holds the initial guess). Returns the
    /// iterations.
    #[allow(clippy::too_many_arguments)]
    pub fn pcg_solve<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        abs_tol_max: f64,
        cx: &mut SolveContext<'_>,
    ) -> Result<u32> {
        let t0 = Instant::now();
        let (active, all_active) = (cx.active, cx.all_active);
        if let Precond::Jacobi { inv_diag } = &mut self.precond {
            inv_diag.resize(b.len(), 0.0);
            sys.newton_diagonal(at, active, inv_diag);
            for d in inv_diag.iter_mut() {
                *d = if *d > 0.0 { 1.0 / *d } else { 1.0 };
            }
        }
        let (op_vec, op_x) = (&mut self.op_vec, &mut self.op_x);
        let precond = &mut self.precond;
        let result = self.pcg.solve(
            |v, out| apply_constraint_matrix(sys, at, at, active, all_active, v, out, op_vec, op_x),
            |r, z| match precond {
                Precond::Cholesky { chol, .. } => apply_factor(chol, active, all_active, r, z),
                Precond::Jacobi { inv_diag } => {
                    z.iter_mut()
                        .zip(r)
                        .zip(inv_diag.iter())
                        .for_each(|((z, r), d)| *z = r * d);
                }
                Precond::Empty => z.copy_from_slice(r),
            },
            b,
            x,
            Stopping {
                relative: tol,
                max_abs: abs_tol_max,
                max_iterations: cx.options.cg_max_iterations,
            },
        );
        cx.timers.solves += t0.elapsed().as_secs_f64();
        result
            .map(|it| it as u32)
            .map_err(solver_error(cx.step + 1))
    }

    /// The projection is solved to the relative tolerance, or until the residual `r`
    /// leaves a constraint drift `Δt · (Δt/2) |r_i| / s_i` (from `G v^{n+1} = Δt/2 r`)
    /// below 1 % of the Newton tolerance over a step, whichever comes first.
    #[allow(clippy::too_many_arguments)]
    pub fn projection_solve<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        stage_dt: f64,
        b: &[f64],
        x: &mut [f64],
        cx: &mut SolveContext<'_>,
    ) -> Result<u32> {
        let tol = cx.options.projection_tolerance;
        let dt = stage_dt.abs();
        let s_min = sys.min_constraint_scale();
        let abs_tol = 0.01 * cx.newton_tolerance * 2.0 * s_min / (dt * dt);
        self.pcg_solve(sys, at, b, x, tol, abs_tol, cx)
    }

    /// An exact Newton direction: `G(q_k) M⁻¹ G(qⁿ)ᵀ δ = g` by BiCGSTAB to a relative
    /// 1e-3, preconditioned by the kept factor; `G(q_k)` is the system's slot
    /// [`At::New`], evaluated at the iterate by the caller.
    pub fn exact_newton_direction<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        rhs: &[f64],
        delta: &mut [f64],
        cx: &mut SolveContext<'_>,
    ) -> Result<u32> {
        let t0 = Instant::now();
        let (active, all_active) = (cx.active, cx.all_active);
        let (op_vec, op_x) = (&mut self.op_vec, &mut self.op_x);
        delta.iter_mut().for_each(|d| *d = 0.0);
        let result = match &mut self.precond {
            Precond::Cholesky { chol, .. } => self.bicgstab.solve(
                |v, out| {
                    apply_constraint_matrix(
                        sys,
                        At::Current,
                        At::New,
                        active,
                        all_active,
                        v,
                        out,
                        op_vec,
                        op_x,
                    )
                },
                |r, z| apply_factor(chol, active, all_active, r, z),
                rhs,
                delta,
                Stopping {
                    relative: 1e-3,
                    max_abs: 0.0,
                    max_iterations: 100,
                },
            ),
            _ => Err("exact Newton needs the Cholesky preconditioner".into()),
        };
        cx.timers.solves += t0.elapsed().as_secs_f64();
        result
            .map(|it| 2 * it as u32)
            .map_err(solver_error(cx.step + 1))
    }

    /// A quasi-Newton direction `δ ≈ A(qⁿ)⁻¹ rhs`: one solve with the factor, or PCG
    /// without one.
    pub fn newton_direction<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        rhs: &[f64],
        delta: &mut [f64],
        cx: &mut SolveContext<'_>,
    ) -> Result<u32> {
        if let Precond::Cholesky { chol, .. } = &mut self.precond {
            let t0 = Instant::now();
            delta.copy_from_slice(rhs);
            chol.solve_in_place(delta);
            cx.timers.solves += t0.elapsed().as_secs_f64();
            Ok(1)
        } else {
            delta.iter_mut().for_each(|d| *d = 0.0);
            let tol = cx.options.newton_cg_tolerance;
            self.pcg_solve(sys, At::Current, rhs, delta, tol, 0.0, cx)
        }
    }
}
