//! Anderson acceleration of a fixed-point iteration.

use super::dot;

/// Anderson acceleration (type II, window `m`) of a fixed-point iteration
/// `x ← x + f(x)`: the quasi-Newton iteration for the multipliers converges linearly, and
/// mixing the last few corrections removes most of the slow components. Buffers are kept
/// between steps (no allocation once warm); reductions are deterministic.
#[derive(Default)]
pub struct Anderson {
    m: usize,
    dx: Vec<Vec<f64>>,
    df: Vec<Vec<f64>>,
    x_prev: Vec<f64>,
    f_prev: Vec<f64>,
    len: usize,
    head: usize,
    have_prev: bool,
}

impl Anderson {
    pub fn new(m: usize) -> Self {
        Self {
            m,
            ..Default::default()
        }
    }

    /// Forgets the history (new system, or the iteration stalled).
    pub fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
        self.have_prev = false;
    }

    /// Replaces `x` by the accelerated next iterate, given the correction `f` at `x`.
    pub fn step(&mut self, x: &mut [f64], f: &[f64]) {
        let n = x.len();
        if self.m == 0 {
            x.iter_mut().zip(f).for_each(|(x, f)| *x += f);
            return;
        }
        if self.dx.len() != self.m || self.x_prev.len() != n {
            self.dx = vec![vec![0.0; n]; self.m];
            self.df = vec![vec![0.0; n]; self.m];
            self.x_prev = vec![0.0; n];
            self.f_prev = vec![0.0; n];
            self.reset();
        }
        if self.have_prev {
            let h = self.head;
            for i in 0..n {
                self.dx[h][i] = x[i] - self.x_prev[i];
                self.df[h][i] = f[i] - self.f_prev[i];
            }
            self.head = (h + 1) % self.m;
            self.len = (self.len + 1).min(self.m);
        }
        self.x_prev.copy_from_slice(x);
        self.f_prev.copy_from_slice(f);
        self.have_prev = true;
        let k = self.len;
        if k == 0 {
            x.iter_mut().zip(f).for_each(|(x, f)| *x += f);
            return;
        }
        // Normal equations of min |f − ΔF γ|, slightly regularised, solved by Gaussian
        // elimination (k ≤ m is tiny).
        let mut g = vec![0.0; k * k];
        let mut rhs = vec![0.0; k];
        for a in 0..k {
            rhs[a] = dot(&self.df[a], f);
            for b in 0..=a {
                let v = dot(&self.df[a], &self.df[b]);
                g[a * k + b] = v;
                g[b * k + a] = v;
            }
        }
        let trace: f64 = (0..k).map(|a| g[a * k + a]).sum();
        for a in 0..k {
            g[a * k + a] += 1e-12 * trace + f64::MIN_POSITIVE;
        }
        let gamma = match solve_small(&mut g, &mut rhs, k) {
            Some(()) => rhs,
            None => {
                self.reset();
                x.iter_mut().zip(f).for_each(|(x, f)| *x += f);
                return;
            }
        };
        for i in 0..n {
            let mut corr = 0.0;
            for a in 0..k {
                corr += gamma[a] * (self.dx[a][i] + self.df[a][i]);
            }
            x[i] += f[i] - corr;
        }
    }
}

/// Solves the dense `k × k` system in place (partial pivoting); `None` if singular.
fn solve_small(a: &mut [f64], b: &mut [f64], k: usize) -> Option<()> {
    for c in 0..k {
        let p = (c..k).max_by(|&i, &j| a[i * k + c].abs().total_cmp(&a[j * k + c].abs()))?;
        if a[p * k + c] == 0.0 || !a[p * k + c].is_finite() {
            return None;
        }
        if p != c {
            for j in 0..k {
                a.swap(c * k + j, p * k + j);
            }
            b.swap(c, p);
        }
        for r in c + 1..k {
            let f = a[r * k + c] / a[c * k + c];
            for j in c..k {
                a[r * k + j] -= f * a[c * k + j];
            }
            b[r] -= f * b[c];
        }
    }
    for c in (0..k).rev() {
        let mut v = b[c];
        for j in c + 1..k {
            v -= a[c * k + j] * b[j];
        }
        b[c] = v / a[c * k + c];
    }
    b.iter().all(|v| v.is_finite()).then_some(())
}
