//! Krylov solvers on matrix-free operators, with deterministic reductions.

use rayon::prelude::*;

/// Preconditioned conjugate gradients with reusable scratch. The operator and the
/// preconditioner are closures (`y = A x`, `z = P⁻¹ r`), so the matrix need not be
/// assembled: RATTLE applies `G M⁻¹ Gᵀ` matrix-free.
#[derive(Default)]
pub struct Pcg {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    ap: Vec<f64>,
}

/// Deterministic parallel dot product: fixed chunks, partial sums added in order.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    const CHUNK: usize = 4096;
    let partial: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(u, v)| u * v).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// When PCG stops: `|b − A x|₂ ≤ relative |b|₂` or `max_i |b − A x|_i ≤ max_abs`.
#[derive(Clone, Copy, Debug)]
pub struct Stopping {
    pub relative: f64,
    pub max_abs: f64,
    pub max_iterations: usize,
}

impl Pcg {
    /// Solves `A x = b` until `|b − A x|₂ ≤ tol |b|₂` or `max_i |b − A x|_i ≤ abs_tol_max`,
    /// `x` holding the initial guess. Returns the iterations.
    pub fn solve(
        &mut self,
        mut apply: impl FnMut(&[f64], &mut [f64]),
        mut precond: impl FnMut(&[f64], &mut [f64]),
        b: &[f64],
        x: &mut [f64],
        stop: Stopping,
    ) -> Result<usize, String> {
        let Stopping {
            relative: tol,
            max_abs: abs_tol_max,
            max_iterations,
        } = stop;
        let n = b.len();
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.ap] {
            v.resize(n, 0.0);
        }
        let bnorm = dot(b, b).sqrt();
        if bnorm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return Ok(0);
        }
        let target = tol * bnorm;
        apply(x, &mut self.ap);
        self.r
            .par_iter_mut()
            .zip(b.par_iter().zip(self.ap.par_iter()))
            .for_each(|(r, (b, ax))| *r = b - ax);
        let max_abs = |r: &[f64]| r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if dot(&self.r, &self.r).sqrt() <= target || max_abs(&self.r) <= abs_tol_max {
            return Ok(0);
        }
        precond(&self.r, &mut self.z);
        self.p.copy_from_slice(&self.z);
        let mut rz = dot(&self.r, &self.z);
        for it in 1..=max_iterations {
            apply(&self.p, &mut self.ap);
            let pap = dot(&self.p, &self.ap);
            if !(pap > 0.0 && rz.is_finite()) {
                return Err(format!("CG breakdown at iteration {it}: pᵀAp = {pap:e}"));
            }
            let alpha = rz / pap;
            x.par_iter_mut()
                .zip(self.p.par_iter())
                .for_each(|(x, p)| *x += alpha * p);
            self.r
                .par_iter_mut()
                .zip(self.ap.par_iter())
                .for_each(|(r, ap)| *r -= alpha * ap);
            let rnorm = dot(&self.r, &self.r).sqrt();
            if !rnorm.is_finite() {
                return Err(format!(
                    "CG produced a non-finite residual at iteration {it}"
                ));
            }
            if rnorm <= target || max_abs(&self.r) <= abs_tol_max {
                return Ok(it);
            }
            precond(&self.r, &mut self.z);
            let rz_new = dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            self.p
                .par_iter_mut()
                .zip(self.z.par_iter())
                .for_each(|(p, z)| *p = z + beta * *p);
        }
        Err(format!(
            "CG did not reach relative residual {tol:.1e} in {max_iterations} iterations \
             (reached {:.2e})",
            dot(&self.r, &self.r).sqrt() / bnorm
        ))
    }
}

/// Preconditioned BiCGSTAB (right preconditioning) for the nonsymmetric exact Newton
/// Jacobian `G(q_k) M⁻¹ G(qⁿ)ᵀ`; reusable scratch, deterministic reductions.
#[derive(Default)]
pub struct Bicgstab {
    r: Vec<f64>,
    r_hat: Vec<f64>,
    p: Vec<f64>,
    v: Vec<f64>,
    s: Vec<f64>,
    t: Vec<f64>,
    p_hat: Vec<f64>,
    s_hat: Vec<f64>,
}

impl Bicgstab {
    /// Solves `A x = b` from the guess in `x`; stops as [`Pcg::solve`] does.
    pub fn solve(
        &mut self,
        mut apply: impl FnMut(&[f64], &mut [f64]),
        mut precond: impl FnMut(&[f64], &mut [f64]),
        b: &[f64],
        x: &mut [f64],
        stop: Stopping,
    ) -> Result<usize, String> {
        let n = b.len();
        for v in [
            &mut self.r,
            &mut self.r_hat,
            &mut self.p,
            &mut self.v,
            &mut self.s,
            &mut self.t,
            &mut self.p_hat,
            &mut self.s_hat,
        ] {
            v.resize(n, 0.0);
        }
        let bnorm = dot(b, b).sqrt();
        if bnorm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return Ok(0);
        }
        let target = stop.relative * bnorm;
        apply(x, &mut self.t);
        for i in 0..n {
            self.r[i] = b[i] - self.t[i];
        }
        self.r_hat.copy_from_slice(&self.r);
        self.p.iter_mut().for_each(|v| *v = 0.0);
        self.v.iter_mut().for_each(|v| *v = 0.0);
        let (mut rho, mut alpha, mut omega) = (1.0f64, 1.0f64, 1.0f64);
        for it in 1..=stop.max_iterations {
            let rho_new = dot(&self.r_hat, &self.r);
            if rho_new == 0.0 || !rho_new.is_finite() || omega == 0.0 {
                return Err(format!("BiCGSTAB breakdown at iteration {it}"));
            }
            let beta = (rho_new / rho) * (alpha / omega);
            rho = rho_new;
            for i in 0..n {
                self.p[i] = self.r[i] + beta * (self.p[i] - omega * self.v[i]);
            }
            precond(&self.p, &mut self.p_hat);
            apply(&self.p_hat, &mut self.v);
            let rv = dot(&self.r_hat, &self.v);
            if rv == 0.0 || !rv.is_finite() {
                return Err(format!("BiCGSTAB breakdown at iteration {it}"));
            }
            alpha = rho / rv;
            for i in 0..n {
                self.s[i] = self.r[i] - alpha * self.v[i];
            }
            if dot(&self.s, &self.s).sqrt() <= target {
                for i in 0..n {
                    x[i] += alpha * self.p_hat[i];
                }
                return Ok(it);
            }
            precond(&self.s, &mut self.s_hat);
            apply(&self.s_hat, &mut self.t);
            let tt = dot(&self.t, &self.t);
            omega = if tt > 0.0 {
                dot(&self.t, &self.s) / tt
            } else {
                0.0
            };
            for i in 0..n {
                x[i] += alpha * self.p_hat[i] + omega * self.s_hat[i];
                self.r[i] = self.s[i] - omega * self.t[i];
            }
            let rn = dot(&self.r, &self.r).sqrt();
            if !rn.is_finite() {
                return Err(format!(
                    "BiCGSTAB produced a non-finite residual at iteration {it}"
                ));
            }
            if rn <= target {
                return Ok(it);
            }
        }
        Err(format!(
            "BiCGSTAB did not reach relative residual {:.1e} in {} iterations",
            stop.relative, stop.max_iterations
        ))
    }
}
