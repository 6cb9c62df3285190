//! The constraint solver: `A x = b` with `A = P G M⁻¹ Gᵀ P + (I − P)` of a system, by a
//! kept (lagged) sparse Cholesky factor or by PCG, for RATTLE's Newton directions and its
//! momentum projection.
//!
//! The factor's life is a small state machine ([`FactorState`]): it is *due* (none, or
//! the last one is unusable), *fresh* (made at the configuration it is used at) or *aged*
//! `k` steps. The precision it is made in is the configured one, except for a stage being
//! redone after a Newton failure with a single-precision factor ([`Precision::Double`]
//! for that stage only).

use super::SymmetricMatrix;
use super::{Bicgstab, Cholesky, FactorOrdering, LinearSolverKind, Pcg, Stopping};
use crate::diagnostics::{timed, PhaseTimers};
use crate::error::{HpmError, Result};
use crate::geometry::ordering::{self, nested_dissection};
use crate::integrate::SolverOptions;
use crate::system::{At, ConstrainedSystem};
use crate::Vector;
use faer::Par;
use rayon::prelude::*;
use std::time::Instant;

/// The preconditioner of the constraint solves.
pub(crate) enum Precond {
    /// Cholesky factor of `A(q_ref)` at an earlier configuration.
    Cholesky {
        chol: Box<Cholesky>,
        matrix: SymmetricMatrix,
        age: u64,
        /// List epoch of the system when the pattern was analysed.
        analysed_at: u64,
    },
    /// `diag(A(q))`, recomputed for every solve.
    Jacobi { inv_diag: Vec<f64> },
    /// Nothing built yet.
    Empty,
}

/// Where the factor stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FactorState {
    /// A factor must be made before the next solve.
    Due,
    /// The factor in use is current (made at the configuration it serves, or aged within
    /// the refactorisation policy).
    Kept,
}

/// The precision of the next factorisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// As configured.
    Configured,
    /// Double precision for the stage being redone after a Newton failure.
    Double,
}

/// The configurations the Cholesky factor was analysed and factorised at.
#[derive(Clone, Default)]
pub(crate) struct FactorRecord<const D: usize> {
    pub pattern_positions: Vec<Vector<D>>,
    pub factor_positions: Vec<Vector<D>>,
    pub factor_active: Vec<bool>,
}

/// Counts of the factor's work (kept in checkpoints).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FactorCounts {
    pub factorizations: u64,
    /// Of those, the ones made in single precision, and the single-precision ones that
    /// met a non-positive pivot and were redone in double precision.
    pub single_factorizations: u64,
    pub single_factor_fallbacks: u64,
    /// Stages whose Newton iteration failed with a single-precision factor and were redone
    /// with one in double precision.
    pub double_factor_retries: u64,
    pub symbolic_analyses: u64,
}

/// The solver and its factor policy.
pub struct ConstraintSolver<const D: usize> {
    pub(crate) precond: Precond,
    pub(crate) record: FactorRecord<D>,
    pub state: FactorState,
    pub precision: Precision,
    pub counts: FactorCounts,
    pcg: Pcg,
    bicgstab: Bicgstab,
    op_vec: Vec<Vector<D>>,
    op_x: Vec<f64>,
}

impl<const D: usize> Default for ConstraintSolver<D> {
    fn default() -> Self {
        Self {
            precond: Precond::Empty,
            record: FactorRecord::default(),
            state: FactorState::Due,
            precision: Precision::Configured,
            counts: FactorCounts::default(),
            pcg: Pcg::default(),
            bicgstab: Bicgstab::default(),
            op_vec: Vec::new(),
            op_x: Vec::new(),
        }
    }
}

fn solver_error(step: u64) -> impl Fn(String) -> HpmError {
    move |reason| HpmError::LinearSolver { step, reason }
}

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

/// What a solve needs besides its vectors.
pub struct SolveContext<'a> {
    pub options: &'a SolverOptions,
    pub active: &'a [bool],
    pub all_active: bool,
    /// The step being made (for error messages).
    pub step: u64,
    pub timers: &'a mut PhaseTimers,
}

impl<'a> SolveContext<'a> {
    /// The context of a solve with the active set `active` during the step after `step`.
    pub fn new(
        options: &'a SolverOptions,
        active: &'a [bool],
        step: u64,
        timers: &'a mut PhaseTimers,
    ) -> Self {
        Self {
            options,
            active,
            all_active: active.iter().all(|&a| a),
            step,
            timers,
        }
    }
}

impl<const D: usize> ConstraintSolver<D> {
    /// Whether a Cholesky factor is in use.
    pub fn has_factor(&self) -> bool {
        matches!(self.precond, Precond::Cholesky { .. })
    }
    /// Whether the factor in use was made at an earlier step.
    pub fn factor_is_stale(&self) -> bool {
        matches!(self.precond, Precond::Cholesky { age, .. } if age > 0)
    }
    /// Whether the factor in use was made in single precision.
    pub fn factor_is_single(&self) -> bool {
        matches!(&self.precond, Precond::Cholesky { chol, .. } if chol.factored_in_single_precision())
    }
    /// Steps since the factor was made.
    pub fn factor_age(&self) -> Option<u64> {
        match self.precond {
            Precond::Cholesky { age, .. } => Some(age),
            _ => None,
        }
    }
    /// Ages the factor by one step.
    pub fn age_factor(&mut self) -> Option<u64> {
        match &mut self.precond {
            Precond::Cholesky { age, .. } => {
                *age += 1;
                Some(*age)
            }
            _ => None,
        }
    }
    pub fn mark_due(&mut self) {
        self.state = FactorState::Due;
    }
    pub fn is_due(&self) -> bool {
        self.state == FactorState::Due
    }

    /// (Re)builds the preconditioner at slot `at` when due; the Jacobi one is refreshed for
    /// every solve anyway.
    pub fn ensure<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        cx: &mut SolveContext<'_>,
    ) -> Result<()> {
        match cx.options.linear_solver {
            LinearSolverKind::Cg => {
                if !matches!(self.precond, Precond::Jacobi { .. }) {
                    self.precond = Precond::Jacobi {
                        inv_diag: Vec::new(),
                    };
                }
                self.state = FactorState::Kept;
                Ok(())
            }
            LinearSolverKind::Cholesky => {
                if self.state != FactorState::Due {
                    return Ok(());
                }
                // For `symbolic_reuse` list rebuilds, keep the symbolic analysis and the
                // pattern of the last one: pairs that entered the support since then are left
                // out of the preconditioner (their f' is near zero at the edge of the
                // support); the solves themselves always use the exact matrix-free operator.
                let epoch = sys.list_epoch();
                let max_age = cx.options.symbolic_reuse;
                let (reuse, kept_at) = match &self.precond {
                    Precond::Cholesky { analysed_at, .. }
                        if epoch.wrapping_sub(*analysed_at) <= max_age =>
                    {
                        (true, *analysed_at)
                    }
                    _ => (false, epoch),
                };
                let old = std::mem::replace(&mut self.precond, Precond::Empty);
                let (mut chol, mut matrix) = match old {
                    Precond::Cholesky { chol, matrix, .. } if reuse => (chol, matrix),
                    _ => self.analyse(sys, at, cx)?,
                };
                let mut result = self.factor(sys, at, &mut chol, &mut matrix, cx);
                if result.is_err() && reuse {
                    // The truncated pattern lost definiteness: analyse the exact one.
                    (chol, matrix) = self.analyse(sys, at, cx)?;
                    result = self.factor(sys, at, &mut chol, &mut matrix, cx);
                    result?;
                    self.finish(chol, matrix, epoch);
                    return Ok(());
                }
                result?;
                self.finish(chol, matrix, kept_at);
                Ok(())
            }
        }
    }

    fn finish(&mut self, chol: Box<Cholesky>, matrix: SymmetricMatrix, analysed_at: u64) {
        self.counts.factorizations += 1;
        self.precond = Precond::Cholesky {
            chol,
            matrix,
            age: 0,
            analysed_at,
        };
        self.state = FactorState::Kept;
    }

    /// Pattern of `A` at slot `at` and its symbolic analysis.
    pub(crate) fn analyse<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        cx: &mut SolveContext<'_>,
    ) -> Result<(Box<Cholesky>, SymmetricMatrix)> {
        self.record
            .pattern_positions
            .clone_from_slice_or_vec(sys.evaluated_at(at));
        let t0 = Instant::now();
        let matrix = sys.newton_pattern(at);
        let order = match cx.options.ordering {
            FactorOrdering::Amd => None,
            FactorOrdering::NestedDissection => Some(nested_dissection(
                matrix.n,
                &matrix.col_ptr,
                &matrix.row_idx,
                // The pattern's own positions (recorded in the checkpoint), so a restored
                // run orders the factor exactly as the original did.
                &sys.constraint_positions(at),
                ordering::DEFAULT_LEAF,
            )),
        };
        let mut chol = Cholesky::analyse(&matrix, Par::Seq, order.as_deref())
            .map_err(solver_error(cx.step + 1))?;
        chol.set_single_precision_solves(cx.options.single_precision_solves);
        cx.timers.symbolic_analysis += t0.elapsed().as_secs_f64();
        self.counts.symbolic_analyses += 1;
        Ok((Box::new(chol), matrix))
    }

    /// Assembles `A` at slot `at` on the stored pattern and factorises it.
    pub(crate) fn factor<S: ConstrainedSystem<D>>(
        &mut self,
        sys: &S,
        at: At,
        chol: &mut Cholesky,
        matrix: &mut SymmetricMatrix,
        cx: &mut SolveContext<'_>,
    ) -> Result<()> {
        self.record
            .factor_positions
            .clone_from_slice_or_vec(sys.evaluated_at(at));
        self.record.factor_active.clone_from_slice_or_vec(cx.active);
        timed(&mut cx.timers.assembly, || {
            sys.assemble_newton_matrix(at, cx.active, matrix)
        });
        let t0 = Instant::now();
        chol.set_single_precision_factor(
            cx.options.single_precision_factor && self.precision == Precision::Configured,
        );
        let fallbacks = chol.single_factor_fallbacks();
        let res = chol.factor(matrix);
        cx.timers.factorization += t0.elapsed().as_secs_f64();
        self.counts.single_factor_fallbacks += (chol.single_factor_fallbacks() - fallbacks) as u64;
        if res.is_ok() && chol.factored_in_single_precision() {
            self.counts.single_factorizations += 1;
        }
        res.map_err(solver_error(cx.step + 1))
    }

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
        let abs_tol = 0.01 * cx.options.tolerance * 2.0 * s_min / (dt * dt);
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

    /// (rows, stored entries of `A`, entries of the factor) of the last factorisation.
    pub fn matrix_stats(&self, n: usize) -> (usize, usize, usize) {
        match &self.precond {
            Precond::Cholesky { chol, matrix, .. } => (matrix.n, matrix.nnz(), chol.factor_nnz()),
            _ => (n, 0, 0),
        }
    }
    /// Estimated flops of one numeric factorisation in the tree's pieces and its top.
    pub fn factor_flops(&self) -> Option<(f64, f64)> {
        match &self.precond {
            Precond::Cholesky { chol, .. } => chol.factor_flops(),
            _ => None,
        }
    }
}

/// `clone_from` for a `Vec` from a slice, reusing its storage.
trait CloneFromSlice<T: Clone> {
    fn clone_from_slice_or_vec(&mut self, src: &[T]);
}

impl<T: Clone> CloneFromSlice<T> for Vec<T> {
    fn clone_from_slice_or_vec(&mut self, src: &[T]) {
        self.clear();
        self.extend_from_slice(src);
    }
}
