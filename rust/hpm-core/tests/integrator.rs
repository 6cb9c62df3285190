//! The integrator proven alone, on a system with no fluid or solid in it: a chain of
//! point masses hanging from a fixed pivot under gravity, each link a holonomic length
//! constraint `g_k = (|q_k − q_{k−1}|² − L²)/2 = 0` (a double, triple … pendulum).
//! RATTLE is second order and Yoshida-4 fourth order, the energy stays bounded, the
//! scheme is reversible and a failed step leaves the state as it was.

use hpm_core::integrate::engine::thread_pool;
use hpm_core::linalg::SymmetricMatrix;
use hpm_core::system::{At, ConstrainedSystem, StepCounts};
use hpm_core::{Engine, HpmError, Integrator, Result, SolverOptions, State, Vector};
use std::sync::Arc;

type V = Vector<2>;

const L: f64 = 0.5;
const GRAVITY: f64 = -9.81;

/// The links' vectors `d_k = q_k − q_{k−1}` at one configuration.
#[derive(Clone, Default)]
struct Slot {
    q: Vec<V>,
    d: Vec<V>,
}

struct Chain {
    mass: Vec<f64>,
    pivot: V,
    current: Slot,
    new: Slot,
}

/// What a step of the chain reports.
#[derive(Clone, Debug)]
struct ChainDiagnostics {
    energy: f64,
    residual: f64,
    /// `max_k |G v|_k`: the velocities' drift off the constraint manifold.
    tangency: f64,
}

impl Chain {
    fn slot(&self, at: At) -> &Slot {
        match at {
            At::Current => &self.current,
            At::New => &self.new,
        }
    }
    fn links(&self, q: &[V]) -> Vec<V> {
        let n = self.mass.len();
        (0..n)
            .map(|k| q[k] - if k == 0 { self.pivot } else { q[k - 1] })
            .collect()
    }
    fn energy(&self, state: &State<2>) -> f64 {
        (0..self.mass.len())
            .map(|i| {
                state.p[i].norm_squared() / (2.0 * self.mass[i])
                    - self.mass[i] * GRAVITY * state.q[i][1]
            })
            .sum()
    }
}

impl ConstrainedSystem<2> for Chain {
    type Diagnostics = ChainDiagnostics;

    fn n_mobile(&self) -> usize {
        self.mass.len()
    }
    fn n_constraints(&self) -> usize {
        self.mass.len()
    }
    fn masses(&self) -> &[f64] {
        &self.mass
    }
    fn min_constraint_scale(&self) -> f64 {
        L * L
    }
    fn constraint_name(&self) -> &'static str {
        "link length"
    }
    fn evaluate(&mut self, at: At, q: &[V]) -> Result<()> {
        let d = self.links(q);
        let slot = match at {
            At::Current => &mut self.current,
            At::New => &mut self.new,
        };
        slot.q = q[..d.len()].to_vec();
        slot.d = d;
        Ok(())
    }
    fn commit(&mut self) {
        std::mem::swap(&mut self.current, &mut self.new);
    }
    fn evaluated_at(&self, at: At) -> &[V] {
        &self.slot(at).q
    }
    fn half_kick(&self, _at: At, i: usize, p: &V, h: f64) -> V {
        p + V::new(0.0, self.mass[i] * GRAVITY) * (0.5 * h)
    }
    fn constraint_values(&mut self, q: &[V], g: &mut [f64], r: &mut [f64]) {
        for (k, d) in self.links(q).iter().enumerate() {
            g[k] = 0.5 * (d.norm_squared() - L * L);
            r[k] = g[k] / (L * L);
        }
    }
    fn gradient_transpose(&self, at: At, y: &[f64], out: &mut [V]) {
        let d = &self.slot(at).d;
        for i in 0..d.len() {
            out[i] = d[i] * y[i];
            if i + 1 < d.len() {
                out[i] -= d[i + 1] * y[i + 1];
            }
        }
    }
    fn gradient_times(&self, at: At, v: &[V], out: &mut [f64]) {
        let d = &self.slot(at).d;
        for k in 0..d.len() {
            let below = if k == 0 { V::zeros() } else { v[k - 1] };
            out[k] = d[k].dot(&(v[k] - below));
        }
    }
    fn newton_pattern(&self, _at: At) -> SymmetricMatrix {
        let n = self.mass.len();
        let mut m = SymmetricMatrix {
            n,
            ..Default::default()
        };
        m.col_ptr.push(0);
        for k in 0..n {
            m.diag.push(m.row_idx.len());
            m.row_idx.push(k);
            if k + 1 < n {
                m.row_idx.push(k + 1);
            }
            m.col_ptr.push(m.row_idx.len());
        }
        m.values = vec![0.0; m.row_idx.len()];
        m
    }
    fn assemble_newton_matrix(&self, at: At, active: &[bool], m: &mut SymmetricMatrix) {
        let d = &self.slot(at).d;
        let mut diag = vec![0.0; d.len()];
        self.newton_diagonal(at, active, &mut diag);
        for k in 0..d.len() {
            let s = m.col_ptr[k];
            m.values[s] = diag[k];
            if k + 1 < d.len() {
                // ∂g_{k+1}/∂q_k = −d_{k+1}, ∂g_k/∂q_k = d_k.
                let both = active[k] && active[k + 1];
                m.values[s + 1] = if both {
                    -d[k + 1].dot(&d[k]) / self.mass[k]
                } else {
                    0.0
                };
            }
        }
    }
    fn newton_diagonal(&self, at: At, active: &[bool], diag: &mut [f64]) {
        let d = &self.slot(at).d;
        for k in 0..d.len() {
            let inv = 1.0 / self.mass[k] + if k > 0 { 1.0 / self.mass[k - 1] } else { 0.0 };
            diag[k] = if active[k] {
                d[k].norm_squared() * inv
            } else {
                1.0
            };
        }
    }
    fn constraint_positions(&self, at: At) -> Vec<V> {
        self.slot(at).q.clone()
    }
    fn residual_stats(&self, _active: &[bool]) -> (f64, f64, u32) {
        let d = &self.current.d;
        let r: Vec<f64> = d
            .iter()
            .map(|d| 0.5 * (d.norm_squared() - L * L) / (L * L))
            .collect();
        let max = r.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let rms = (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt();
        (max, rms, r.len() as u32)
    }
    fn diagnose(
        &self,
        state: &State<2>,
        residual: (f64, f64, u32),
        _counts: StepCounts,
    ) -> ChainDiagnostics {
        let v: Vec<V> = (0..self.mass.len())
            .map(|i| state.p[i] / self.mass[i])
            .collect();
        let mut gv = vec![0.0; v.len()];
        self.gradient_times(At::Current, &v, &mut gv);
        ChainDiagnostics {
            energy: self.energy(state),
            residual: residual.0,
            tangency: gv.iter().fold(0.0f64, |a, x| a.max(x.abs())),
        }
    }
}

/// A chain of `n` links held out horizontally from the pivot, at rest.
fn chain(n: usize, integrator: Integrator, dt: f64) -> Engine<Chain, 2> {
    let mass: Vec<f64> = (0..n).map(|k| 1.0 + 0.5 * k as f64).collect();
    let pivot = V::zeros();
    let mut q: Vec<V> = (0..n).map(|k| V::new((k + 1) as f64 * L, 0.0)).collect();
    q.push(pivot); // the fixed pivot, after the mobile particles
    let mut options = SolverOptions::default();
    options.step.integrator = integrator;
    options.step.tolerance = 1e-14;
    let system = Chain {
        mass,
        pivot,
        current: Slot::default(),
        new: Slot::default(),
    };
    let pool = Arc::new(thread_pool(1).unwrap());
    let p = vec![V::zeros(); n];
    Engine::build(system, q, p, vec![true; n], options, dt, pool).unwrap()
}

/// The mobile positions after time `t` with step `dt`.
fn positions_at(integrator: Integrator, dt: f64, t: f64) -> Vec<V> {
    let mut sim = chain(2, integrator, dt);
    sim.advance((t / dt).round() as u64).unwrap();
    sim.state().q[..2].to_vec()
}

fn distance(a: &[V], b: &[V]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max)
}

/// Global errors at `t` for steps `dt`, `dt/2`, `dt/4` against a far finer run.
fn errors(integrator: Integrator, dt: f64) -> [f64; 3] {
    let t = 0.4;
    let truth = positions_at(Integrator::Yoshida4, dt / 64.0, t);
    [1.0, 2.0, 4.0].map(|k| distance(&positions_at(integrator, dt / k, t), &truth))
}

#[test]
fn rattle_is_second_order() {
    let e = errors(Integrator::Rattle, 4e-3);
    let (r1, r2) = (e[0] / e[1], e[1] / e[2]);
    // Measured: errors 3.0e-5, 7.5e-6, 1.9e-6 m; ratios 4.00006 and 4.00001.
    assert!(
        (3.9..4.1).contains(&r1) && (3.9..4.1).contains(&r2),
        "{e:?}"
    );
}

#[test]
fn yoshida4_is_fourth_order() {
    let e = errors(Integrator::Yoshida4, 8e-3);
    let (r1, r2) = (e[0] / e[1], e[1] / e[2]);
    // Measured: errors 4.4e-7, 2.8e-8, 1.7e-9 m; ratios 16.05 and 16.01.
    assert!(
        (15.0..17.0).contains(&r1) && (15.0..17.0).contains(&r2),
        "{e:?}"
    );
}

#[test]
fn the_energy_stays_bounded_and_the_constraints_hold() {
    let dt = 2e-3;
    let mut sim = chain(3, Integrator::Rattle, dt);
    sim.advance(20_000).unwrap();
    let h = sim.history();
    let e0 = h[0].energy;
    // The chain's energy scale: its potential drop from the horizontal to hanging.
    let scale = 9.81 * (1.0 * 1.0 + 1.5 * 2.0 + 2.0 * 3.0) * L;
    let dev = |s: &[ChainDiagnostics]| {
        s.iter().map(|d| (d.energy - e0).abs()).fold(0.0, f64::max) / scale
    };
    let (first, last) = (dev(&h[..2000]), dev(&h[h.len() - 2000..]));
    // Measured: 3.4e-4 over the first 4 s and 7.0e-4 over the last 4 of 40 s of this
    // chaotic triple pendulum: bounded (an error that drifts linearly would be ten times
    // the first window's by then).
    assert!(first < 1e-3 && last < 2e-3, "{first:.2e} {last:.2e}");
    assert!(last < 4.0 * first, "drift: {first:.2e} then {last:.2e}");
    for d in h {
        // The residual within the Newton tolerance 1e-14 (its criterion; measured at most
        // 1.0e-14); the velocities tangent (measured at most 8.9e-16 m²/s).
        assert!(d.residual <= 1e-14, "residual {:.2e}", d.residual);
        assert!(d.tangency < 3e-15, "G v = {:.2e}", d.tangency);
    }
}

#[test]
fn the_scheme_is_reversible() {
    for integrator in [Integrator::Rattle, Integrator::Yoshida4] {
        let mut sim = chain(2, integrator, 2e-3);
        sim.advance(100).unwrap();
        let q0 = sim.state().q.clone();
        sim.advance(200).unwrap();
        sim.reverse_momenta();
        sim.advance(200).unwrap();
        let back = distance(&sim.state().q, &q0);
        // Measured: 2.4e-15 m (rattle), 1.4e-16 m (yoshida4) from the start after 200
        // steps each way.
        assert!(back < 1e-14, "{integrator:?}: {back:.2e} m");
    }
}

#[test]
fn a_failed_step_leaves_the_last_good_state() {
    for integrator in [Integrator::Rattle, Integrator::Yoshida4] {
        let mut sim = chain(3, integrator, 2e-3);
        sim.advance(50).unwrap();
        let before = sim.state().clone();
        let steps = sim.history().len();
        // A step so long that Newton cannot meet the constraints in one iteration.
        let (system, state, mut options, _, pool) = sim.into_parts();
        options.step.max_newton = 1;
        let q = state.q.clone();
        let mut sim = Engine::build(
            system,
            q,
            state.p.clone(),
            state.active.clone(),
            options,
            0.2,
            pool,
        )
        .unwrap();
        let start = sim.state().clone();
        let err = sim.advance(1).unwrap_err();
        assert!(
            matches!(err, HpmError::NewtonNotConverged { step: 0, .. }),
            "{err:?}"
        );
        assert_eq!(sim.state(), &start, "{integrator:?}");
        assert_eq!(sim.history().len(), 1);
        assert_eq!(before.q, start.q);
        assert_eq!(steps, 51);
    }
}
