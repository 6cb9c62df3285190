//! Bodies and materials shared by the elastic integration tests.

use hpm_core::system::elastic::{BodyInput, Material, MaterialKind};
use hpm_core::{ElasticConfig, ElasticSimulation, Vector};

pub const RHO: f64 = 1000.0;
pub const E: f64 = 2.0e6;
pub const NU: f64 = 0.3975;
pub const KINDS: [MaterialKind; 3] = [
    MaterialKind::StVenantKirchhoff,
    MaterialKind::NeoHookean,
    MaterialKind::IncompressibleNeoHookean,
];

/// A lattice block of `n[a]` particles along axis `a`, spacing `dx`, lower corner `lo`.
pub fn block<const D: usize>(n: [usize; D], dx: f64, lo: Vector<D>) -> Vec<Vector<D>> {
    let total: usize = n.iter().product();
    (0..total)
        .map(|mut k| {
            let mut x = lo;
            for a in 0..D {
                x[a] += (k % n[a]) as f64 * dx + 0.5 * dx;
                k /= n[a];
            }
            x
        })
        .collect()
}

pub fn input<const D: usize>(
    q: Vec<Vector<D>>,
    dx: f64,
    v: impl Fn(&Vector<D>) -> Vector<D>,
) -> BodyInput<D> {
    let n = q.len();
    BodyInput {
        velocities: q.iter().map(&v).collect(),
        masses: vec![RHO * dx.powi(D as i32); n],
        body: vec![0; n],
        prescribed: vec![false; n],
        positions: q,
    }
}

/// Deterministic pseudo-random numbers in [-1, 1).
pub fn noise(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

pub fn material(kind: MaterialKind) -> Material {
    Material::new(kind, RHO, E, NU).unwrap()
}

/// A free square spinning at ω with a drift velocity and a breathing perturbation.
pub fn spinning<const D: usize>(kind: MaterialKind, n: usize, dt: f64) -> ElasticSimulation<D> {
    spinning_with(kind, n, dt, 2)
}

pub fn spinning_with<const D: usize>(
    kind: MaterialKind,
    n: usize,
    dt: f64,
    threads: usize,
) -> ElasticSimulation<D> {
    let dx = 0.01;
    let side = n as f64 * dx;
    let q0 = block::<D>([n; D], dx, Vector::<D>::repeat(-0.5 * side));
    let omega = 20.0;
    let inp = input(q0, dx, |x| {
        let mut v = Vector::<D>::zeros();
        v[0] = -omega * x[1] + 0.3 + 5.0 * x[0];
        v[1] = omega * x[0] - 0.1;
        v
    });
    let mut cfg = ElasticConfig::<D>::new(dx, dt);
    cfg.threads = threads;
    ElasticSimulation::new(inp, material(kind), cfg).unwrap()
}
