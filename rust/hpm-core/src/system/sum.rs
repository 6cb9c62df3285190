//! The sum of two systems: the particles of both, the constraints of both, one Newton
//! matrix (block diagonal while the two do not interact). A coupled scene is a sum, not a
//! third simulation.
//!
//! Positions are laid out as `[mobile of A, mobile of B, fixed of A, fixed of B]`, momenta
//! as `[A, B]`, constraint rows as `[A, B]`.

use super::{At, ConstrainedSystem, StepCounts};
use crate::error::Result;
use crate::linalg::SymmetricMatrix;
use crate::math::Vector;
use crate::state::State;

/// `A + B`.
pub struct Sum<A, B, const D: usize> {
    pub a: A,
    pub b: B,
    /// Fixed particles of each (positions after the mobile ones).
    fixed: (usize, usize),
    masses: Vec<f64>,
    /// Each part's own positions, gathered for its evaluations.
    qa: Vec<Vector<D>>,
    qb: Vec<Vector<D>>,
    /// Mobile positions of both, per slot and at the last list build.
    evaluated: [Vec<Vector<D>>; 2],
    listed: Vec<Vector<D>>,
}

fn slot_index(at: At) -> usize {
    match at {
        At::Current => 0,
        At::New => 1,
    }
}

impl<A: ConstrainedSystem<D>, B: ConstrainedSystem<D>, const D: usize> Sum<A, B, D> {
    /// The sum of `a` and `b`, whose positions hold `fixed_a` and `fixed_b` fixed particles,
    /// with the lists of both built at the joined positions `q` (see
    /// [`Self::join_positions`]).
    pub fn new(a: A, b: B, fixed_a: usize, fixed_b: usize, q: &[Vector<D>]) -> Result<Self> {
        let mut masses = a.masses().to_vec();
        masses.extend_from_slice(b.masses());
        let mut sum = Self {
            a,
            b,
            fixed: (fixed_a, fixed_b),
            masses,
            qa: Vec::new(),
            qb: Vec::new(),
            evaluated: [Vec::new(), Vec::new()],
            listed: Vec::new(),
        };
        sum.rebuild_lists(q)?;
        Ok(sum)
    }

    /// Positions `[mobile A, mobile B, fixed A, fixed B]` from each part's own.
    pub fn join_positions(a: &A, b: &B, qa: &[Vector<D>], qb: &[Vector<D>]) -> Vec<Vector<D>> {
        let (na, nb) = (a.n_mobile(), b.n_mobile());
        let mut q = Vec::with_capacity(qa.len() + qb.len());
        q.extend_from_slice(&qa[..na]);
        q.extend_from_slice(&qb[..nb]);
        q.extend_from_slice(&qa[na..]);
        q.extend_from_slice(&qb[nb..]);
        q
    }

    /// Splits the sum's positions into each part's own (into the gather buffers).
    fn split(&mut self, q: &[Vector<D>]) {
        let (na, nb) = (self.a.n_mobile(), self.b.n_mobile());
        let (fa, fb) = self.fixed;
        self.qa.clear();
        self.qa.extend_from_slice(&q[..na]);
        self.qa.extend_from_slice(&q[na + nb..na + nb + fa]);
        self.qb.clear();
        self.qb.extend_from_slice(&q[na..na + nb]);
        self.qb
            .extend_from_slice(&q[na + nb + fa..na + nb + fa + fb]);
    }

    fn sub_state(&self, s: &State<D>, first: bool) -> State<D> {
        let (na, nb) = (self.a.n_mobile(), self.b.n_mobile());
        let (ca, _) = (self.a.n_constraints(), self.b.n_constraints());
        let (p, c) = if first {
            (0..na, 0..ca)
        } else {
            (na..na + nb, ca..s.active.len())
        };
        State {
            q: s.q[p.clone()].to_vec(),
            p: s.p[p].to_vec(),
            lambda_half: s.lambda_half[c.clone()].to_vec(),
            lambda_half_prev: s.lambda_half_prev[c.clone()].to_vec(),
            pressure: s.pressure[c.clone()].to_vec(),
            pressure_prev: s.pressure_prev[c.clone()].to_vec(),
            active: s.active[c].to_vec(),
            step: s.step,
            time: s.time,
        }
    }
}

/// A block-diagonal pattern or matrix from two lower triangles.
fn block_diagonal(a: &SymmetricMatrix, b: &SymmetricMatrix) -> SymmetricMatrix {
    let mut m = a.clone();
    let (n, nnz) = (a.n, a.nnz());
    for c in 0..b.n {
        for k in b.col_ptr[c]..b.col_ptr[c + 1] {
            m.row_idx.push(b.row_idx[k] + n);
            m.values.push(b.values[k]);
        }
        m.col_ptr.push(nnz + b.col_ptr[c + 1]);
    }
    m.diag.extend(b.diag.iter().map(|d| d + nnz));
    m.n = n + b.n;
    m
}

impl<A: ConstrainedSystem<D>, B: ConstrainedSystem<D>, const D: usize> ConstrainedSystem<D>
    for Sum<A, B, D>
{
    type Diagnostics = (A::Diagnostics, B::Diagnostics);

    fn n_mobile(&self) -> usize {
        self.a.n_mobile() + self.b.n_mobile()
    }
    fn n_constraints(&self) -> usize {
        self.a.n_constraints() + self.b.n_constraints()
    }
    fn masses(&self) -> &[f64] {
        &self.masses
    }
    fn unilateral(&self) -> bool {
        self.a.unilateral() || self.b.unilateral()
    }
    fn min_constraint_scale(&self) -> f64 {
        let scale = |n: usize, s: f64| if n > 0 { s } else { f64::INFINITY };
        let s = scale(self.a.n_constraints(), self.a.min_constraint_scale())
            .min(scale(self.b.n_constraints(), self.b.min_constraint_scale()));
        if s.is_finite() {
            s
        } else {
            1.0
        }
    }
    fn constraint_name(&self) -> &'static str {
        "constraint"
    }

    fn evaluate(&mut self, at: At, q: &[Vector<D>]) -> Result<()> {
        self.split(q);
        let (qa, qb) = (std::mem::take(&mut self.qa), std::mem::take(&mut self.qb));
        let r = self
            .a
            .evaluate(at, &qa)
            .and_then(|_| self.b.evaluate(at, &qb));
        let e = &mut self.evaluated[slot_index(at)];
        e.clear();
        e.extend_from_slice(&q[..self.a.n_mobile() + self.b.n_mobile()]);
        (self.qa, self.qb) = (qa, qb);
        r
    }
    fn commit(&mut self) {
        self.a.commit();
        self.b.commit();
        self.evaluated.swap(0, 1);
    }
    fn evaluated_at(&self, at: At) -> &[Vector<D>] {
        &self.evaluated[slot_index(at)]
    }
    fn wrap(&self, q: Vector<D>) -> Vector<D> {
        // Each part wraps its own particles; only a periodic part changes anything, and
        // the sum is built of parts in the same box.
        self.b.wrap(self.a.wrap(q))
    }

    fn half_kick(&self, at: At, i: usize, p: &Vector<D>, h: f64) -> Vector<D> {
        let na = self.a.n_mobile();
        if i < na {
            self.a.half_kick(at, i, p, h)
        } else {
            self.b.half_kick(at, i - na, p, h)
        }
    }
    fn half_kick_velocity(&self, at: At, i: usize, h: f64) -> Vector<D> {
        let na = self.a.n_mobile();
        if i < na {
            self.a.half_kick_velocity(at, i, h)
        } else {
            self.b.half_kick_velocity(at, i - na, h)
        }
    }

    fn constraint_values(&mut self, q: &[Vector<D>], g: &mut [f64], r: &mut [f64]) {
        self.split(q);
        let ca = self.a.n_constraints();
        let (ga, gb) = g.split_at_mut(ca);
        let (ra, rb) = r.split_at_mut(ca);
        let (qa, qb) = (std::mem::take(&mut self.qa), std::mem::take(&mut self.qb));
        self.a.constraint_values(&qa, ga, ra);
        self.b.constraint_values(&qb, gb, rb);
        (self.qa, self.qb) = (qa, qb);
    }
    fn gradient_transpose(&self, at: At, y: &[f64], out: &mut [Vector<D>]) {
        let (ca, na) = (self.a.n_constraints(), self.a.n_mobile());
        let (oa, ob) = out.split_at_mut(na);
        self.a.gradient_transpose(at, &y[..ca], oa);
        self.b.gradient_transpose(at, &y[ca..], ob);
    }
    fn gradient_times(&self, at: At, v: &[Vector<D>], out: &mut [f64]) {
        let (ca, na) = (self.a.n_constraints(), self.a.n_mobile());
        let (oa, ob) = out.split_at_mut(ca);
        self.a.gradient_times(at, &v[..na], oa);
        self.b.gradient_times(at, &v[na..], ob);
    }
    fn newton_pattern(&self, at: At) -> SymmetricMatrix {
        block_diagonal(&self.a.newton_pattern(at), &self.b.newton_pattern(at))
    }
    fn assemble_newton_matrix(&self, at: At, active: &[bool], matrix: &mut SymmetricMatrix) {
        let ca = self.a.n_constraints();
        let mut ma = self.a.newton_pattern(at);
        let mut mb = self.b.newton_pattern(at);
        self.a.assemble_newton_matrix(at, &active[..ca], &mut ma);
        self.b.assemble_newton_matrix(at, &active[ca..], &mut mb);
        matrix
            .values
            .copy_from_slice(&block_diagonal(&ma, &mb).values);
    }
    fn newton_diagonal(&self, at: At, active: &[bool], diag: &mut [f64]) {
        let ca = self.a.n_constraints();
        let (da, db) = diag.split_at_mut(ca);
        self.a.newton_diagonal(at, &active[..ca], da);
        self.b.newton_diagonal(at, &active[ca..], db);
    }
    fn constraint_positions(&self, at: At) -> Vec<Vector<D>> {
        let mut p = self.a.constraint_positions(at);
        p.extend(self.b.constraint_positions(at));
        p
    }
    fn residual_stats(&self, active: &[bool]) -> (f64, f64, u32) {
        let ca = self.a.n_constraints();
        let (ma, ra, na) = self.a.residual_stats(&active[..ca]);
        let (mb, rb, nb) = self.b.residual_stats(&active[ca..]);
        let n = na + nb;
        let rms = if n > 0 {
            ((ra * ra * na as f64 + rb * rb * nb as f64) / n as f64).sqrt()
        } else {
            0.0
        };
        (ma.max(mb), rms, n)
    }

    fn list_margin(&self) -> f64 {
        self.a.list_margin().min(self.b.list_margin())
    }
    /// The larger of the parts' displacements, each scaled to the smaller margin.
    fn list_displacement(&self, q: &[Vector<D>]) -> f64 {
        let na = self.a.n_mobile();
        let m = self.list_margin();
        let scaled = |d: f64, own: f64| if own.is_finite() { d * (m / own) } else { 0.0 };
        scaled(self.a.list_displacement(&q[..na]), self.a.list_margin()).max(scaled(
            self.b.list_displacement(&q[na..]),
            self.b.list_margin(),
        ))
    }
    fn rebuild_lists(&mut self, q: &[Vector<D>]) -> Result<()> {
        self.split(q);
        let (qa, qb) = (std::mem::take(&mut self.qa), std::mem::take(&mut self.qb));
        let r = self
            .a
            .rebuild_lists(&qa)
            .and_then(|_| self.b.rebuild_lists(&qb));
        (self.qa, self.qb) = (qa, qb);
        self.listed.clear();
        self.listed.extend_from_slice(&q[..self.n_mobile()]);
        r
    }
    fn list_epoch(&self) -> u64 {
        self.a.list_epoch() + self.b.list_epoch()
    }
    fn set_list_epoch(&mut self, epoch: u64) {
        // The parts rebuild together: the second part keeps its own count.
        let b = self.b.list_epoch();
        self.a.set_list_epoch(epoch.saturating_sub(b));
    }
    fn list_positions(&self) -> &[Vector<D>] {
        &self.listed
    }

    fn diagnose(
        &self,
        state: &State<D>,
        residual: (f64, f64, u32),
        counts: StepCounts,
    ) -> Self::Diagnostics {
        let ca = self.a.n_constraints();
        let sa = self.sub_state(state, true);
        let sb = self.sub_state(state, false);
        let ra = self.a.residual_stats(&state.active[..ca]);
        let rb = self.b.residual_stats(&state.active[ca..]);
        let _ = residual;
        (
            self.a.diagnose(&sa, ra, counts),
            self.b.diagnose(&sb, rb, counts),
        )
    }
}
