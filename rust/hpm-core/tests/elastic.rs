//! Physics tests of the hyperelastic particle solids (`hpm_core::elastic`).

use hpm_core::system::elastic::{BodyInput, Mat, Material, MaterialKind, Wall};
use hpm_core::{ElasticConfig, ElasticSimulation};
use hpm_core::{HpmError, Integrator, Vector};

const RHO: f64 = 1000.0;
const E: f64 = 2.0e6;
const NU: f64 = 0.3975;
const KINDS: [MaterialKind; 3] = [
    MaterialKind::StVenantKirchhoff,
    MaterialKind::NeoHookean,
    MaterialKind::IncompressibleNeoHookean,
];

/// A lattice block of `n[a]` particles along axis `a`, spacing `dx`, lower corner `lo`.
fn block<const D: usize>(n: [usize; D], dx: f64, lo: Vector<D>) -> Vec<Vector<D>> {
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

fn input<const D: usize>(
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
fn noise(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn material(kind: MaterialKind) -> Material {
    Material::new(kind, RHO, E, NU).unwrap()
}

fn fd_check<const D: usize>(sim: &ElasticSimulation<D>, q: &[Vector<D>], what: &str) {
    let (_, grad) = sim.potential_at(q).unwrap();
    let scale = grad.iter().map(|g| g.amax()).fold(0.0, f64::max);
    assert!(scale > 0.0, "{what}: zero force");
    let eps = 1e-7 * sim.config().physics.spacing;
    let mut worst: f64 = 0.0;
    for k in (0..q.len()).step_by(3) {
        for a in 0..D {
            let mut qp = q.to_vec();
            qp[k][a] += eps;
            let mut qm = q.to_vec();
            qm[k][a] -= eps;
            let fd =
                (sim.potential_at(&qp).unwrap().0 - sim.potential_at(&qm).unwrap().0) / (2.0 * eps);
            worst = worst.max((fd - grad[k][a]).abs() / scale);
        }
    }
    // The central difference's own error at 1e-7 dx: measured 1.8e-9, 4.0e-9 and 9.3e-9
    // (2D: St Venant–Kirchhoff, neo-Hookean, incompressible), 4.0e-9, 1.1e-8 and 2.8e-8
    // (3D), 1.8e-9 (contact and wall).
    assert!(
        worst < 9e-8,
        "{what}: max |fd − grad|/max|grad| = {worst:.2e}"
    );
}

fn perturbed<const D: usize>(q: &[Vector<D>], dx: f64, amp: f64, seed: u64) -> Vec<Vector<D>> {
    let mut s = seed;
    // A smooth large deformation plus particle noise (exercises the hourglass term).
    q.iter()
        .map(|x| {
            let mut y = *x;
            y[0] += 0.15 * x[1] + 2.0 * x[0] * x[0];
            y[1] -= 0.1 * x[1];
            for a in 0..D {
                y[a] += amp * dx * noise(&mut s);
            }
            y
        })
        .collect()
}

#[test]
fn forces_are_the_exact_gradient_of_the_energy_2d() {
    let dx = 0.01;
    for kind in KINDS {
        let q0 = block::<2>([7, 5], dx, Vector::<2>::zeros());
        let mut cfg = ElasticConfig::<2>::new(dx, 1e-5);
        cfg.physics.gravity = Vector::<2>::new(0.3, -9.81);
        cfg.physics.hourglass = 0.5;
        let sim = ElasticSimulation::new(
            input(q0.clone(), dx, |_| Vector::<2>::zeros()),
            material(kind),
            cfg,
        )
        .unwrap();
        fd_check(&sim, &perturbed(&q0, dx, 0.05, 11), kind.name());
    }
}

#[test]
fn forces_are_the_exact_gradient_of_the_energy_3d() {
    let dx = 0.01;
    for kind in KINDS {
        let q0 = block::<3>([4, 4, 3], dx, Vector::<3>::zeros());
        let mut cfg = ElasticConfig::<3>::new(dx, 1e-5);
        cfg.physics.gravity = Vector::<3>::new(0.0, 0.0, -9.81);
        cfg.physics.hourglass = 0.5;
        let sim = ElasticSimulation::new(
            input(q0.clone(), dx, |_| Vector::<3>::zeros()),
            material(kind),
            cfg,
        )
        .unwrap();
        fd_check(&sim, &perturbed(&q0, dx, 0.05, 5), kind.name());
    }
}

#[test]
fn contact_and_wall_forces_are_exact_gradients() {
    let dx = 0.01;
    let mut q = block::<2>([4, 4], dx, Vector::<2>::zeros());
    let q1 = block::<2>([4, 4], dx, Vector::<2>::new(4.0 * dx, 0.0));
    let n0 = q.len();
    q.extend(q1);
    let mut inp = input(q.clone(), dx, |_| Vector::<2>::zeros());
    for b in inp.body.iter_mut().skip(n0) {
        *b = 1;
    }
    let mut cfg = ElasticConfig::<2>::new(dx, 1e-5);
    cfg.physics.walls = vec![Wall {
        normal: Vector::<2>::new(0.0, 2.0),
        offset: 0.0,
    }];
    let sim = ElasticSimulation::new(inp, material(MaterialKind::NeoHookean), cfg).unwrap();
    // Push the bodies into each other and into the wall.
    let mut s = 3;
    let qc: Vec<Vector<2>> = q
        .iter()
        .enumerate()
        .map(|(k, x)| {
            let shift = if k < n0 { 0.3 * dx } else { -0.3 * dx };
            Vector::<2>::new(x[0] + shift + 0.03 * dx * noise(&mut s), x[1] - 0.3 * dx)
        })
        .collect();
    let (u, _) = sim.potential_at(&qc).unwrap();
    let (u_free, _) = sim.potential_at(&q).unwrap();
    assert!(u > u_free, "contact must cost energy");
    fd_check(&sim, &qc, "contact + wall");
}

fn random_matrix<const D: usize>(seed: u64, amp: f64) -> Mat<D> {
    let mut s = seed;
    let mut a = Mat::<D>::identity();
    for v in a.iter_mut() {
        *v += amp * noise(&mut s);
    }
    a
}

fn affine_is_exact<const D: usize>(n: [usize; D]) {
    let dx = 0.02;
    let q0 = block::<D>(n, dx, Vector::<D>::zeros());
    let a = random_matrix::<D>(17, 0.3);
    let c = Vector::<D>::repeat(0.37);
    for kind in KINDS {
        let mut sim = ElasticSimulation::new(
            input(q0.clone(), dx, |_| Vector::<D>::zeros()),
            material(kind),
            ElasticConfig::new(dx, 1e-5),
        )
        .unwrap();
        let mut st = sim.state().clone();
        st.q = q0.iter().map(|x| a * x + c).collect();
        if kind == MaterialKind::IncompressibleNeoHookean {
            // load_state re-derives forces; J ≠ 1 is allowed there.
        }
        sim.load_state(st).unwrap();
        let worst = sim
            .deformation_gradients()
            .iter()
            .map(|f| (f - a).amax())
            .fold(0.0, f64::max);
        // Boundary particles included: the correction makes F exact for every particle.
        // Round-off: measured 2.8e-15 (2D) and 1.6e-15 (3D); the hourglass energy 3.0e-28 J
        // and 1.2e-29 J (round-off squared).
        assert!(worst < 1e-12, "D={D} {kind:?}: max |F − A| = {worst:.2e}");
        assert!(
            sim.energies().hourglass.abs() < 1e-25,
            "hourglass energy of an affine map"
        );
    }
}

#[test]
fn deformation_gradient_is_exact_for_affine_motion_2d_and_3d() {
    affine_is_exact::<2>([6, 4]);
    affine_is_exact::<3>([4, 3, 3]);
}

fn rotation_is_force_free<const D: usize>(n: [usize; D]) {
    let dx = 0.02;
    let q0 = block::<D>(n, dx, Vector::<D>::zeros());
    // A proper rotation (2D: 0.7 rad; 3D: a product of rotations about two axes).
    let rot = |a: usize, b: usize, t: f64| {
        let mut m = Mat::<D>::identity();
        m[(a, a)] = t.cos();
        m[(b, b)] = t.cos();
        m[(a, b)] = -t.sin();
        m[(b, a)] = t.sin();
        m
    };
    let r = if D == 2 {
        rot(0, 1, 0.7)
    } else {
        rot(0, 1, 0.7) * rot(1, 2, -1.1)
    };
    assert!((hpm_core::system::elastic::material::det(&r) - 1.0).abs() < 1e-12);
    for kind in KINDS {
        let mut cfg = ElasticConfig::<D>::new(dx, 1e-5);
        cfg.physics.hourglass = 1.0;
        let sim = ElasticSimulation::new(
            input(q0.clone(), dx, |_| Vector::<D>::zeros()),
            material(kind),
            cfg,
        )
        .unwrap();
        let qr: Vec<Vector<D>> = q0
            .iter()
            .map(|x| r * x + Vector::<D>::repeat(0.1))
            .collect();
        let (u, g) = sim.potential_at(&qr).unwrap();
        // Force scale: a 1 % stretch.
        let qs: Vec<Vector<D>> = q0.iter().map(|x| x * 1.01).collect();
        let (_, gs) = sim.potential_at(&qs).unwrap();
        let scale = gs.iter().map(|v| v.amax()).fold(0.0, f64::max);
        let worst = g.iter().map(|v| v.amax()).fold(0.0, f64::max);
        // Round-off: forces measured 2.8e-14 to 6.6e-14 of a 1 % stretch's; the energy 7e-30
        // (St Venant–Kirchhoff) and 2.8e-16 (2D) and 4.0e-17 (3D) of E dx^D (neo-Hookean).
        assert!(
            worst < 1e-11 * scale,
            "D={D} {kind:?}: |f| = {worst:.2e} vs {scale:.2e}"
        );
        assert!(
            u.abs() < 1e-13 * E * dx.powi(D as i32),
            "{kind:?} energy {u}"
        );
    }
}

#[test]
fn uniform_rotation_gives_zero_force_2d_and_3d() {
    rotation_is_force_free::<2>([6, 5]);
    rotation_is_force_free::<3>([4, 4, 3]);
}

/// A free square spinning at ω with a drift velocity and a breathing perturbation.
fn spinning<const D: usize>(kind: MaterialKind, n: usize, dt: f64) -> ElasticSimulation<D> {
    spinning_with(kind, n, dt, 2)
}

fn spinning_with<const D: usize>(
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

#[test]
fn free_body_conserves_linear_and_angular_momentum() {
    for kind in KINDS {
        let mut sim = spinning::<2>(kind, 8, 2e-5);
        sim.run(200).unwrap();
        let h = sim.history();
        let (a, b) = (&h[0], &h[h.len() - 1]);
        let l0 = a.angular_momentum[2];
        let rel = (b.angular_momentum[2] - l0).abs() / l0.abs();
        // Round-off: measured 2.1e-16 to 4.1e-16 of L, and 8.7e-17 to 6.1e-16 of |p|.
        assert!(rel < 1e-13, "{kind:?}: angular momentum drift {rel:.2e}");
        let p_scale = a.momentum[0].abs() + a.momentum[1].abs();
        for ax in 0..2 {
            let dp = (b.momentum[ax] - a.momentum[ax]).abs();
            assert!(
                dp < 1e-13 * p_scale,
                "{kind:?}: momentum[{ax}] drift {dp:.2e}"
            );
        }
        // The body did deform (the test is not trivially rigid): the strain energy reaches
        // 0.020 (St Venant–Kirchhoff, neo-Hookean) and 0.013 (incompressible) of the kinetic.
        assert!(h.iter().map(|d| d.e_strain).fold(0.0, f64::max) > 4e-3 * b.e_kinetic);
    }
    let mut sim = spinning::<3>(MaterialKind::NeoHookean, 4, 2e-5);
    sim.run(100).unwrap();
    let h = sim.history();
    let (a, b) = (&h[0], &h[h.len() - 1]);
    let rel = (b.angular_momentum[2] - a.angular_momentum[2]).abs() / a.angular_momentum[2].abs();
    // Round-off: measured 3.4e-16.
    assert!(rel < 1e-13, "3D angular momentum drift {rel:.2e}");
}

fn max_energy_error<const D: usize>(kind: MaterialKind, dt: f64, t_end: f64) -> f64 {
    let mut sim = spinning::<D>(kind, 6, dt);
    sim.run((t_end / dt).round() as u64).unwrap();
    let h = sim.history();
    let e0 = h[0].e_total;
    h.iter().map(|d| (d.e_total - e0).abs()).fold(0.0, f64::max)
}

#[test]
fn energy_error_is_second_order_in_dt() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let t = 4e-3;
        let e1 = max_energy_error::<2>(kind, 4e-5, t);
        let e2 = max_energy_error::<2>(kind, 2e-5, t);
        let ratio = e1 / e2;
        // Measured: 6.30e-5 / 1.56e-5 = 4.03 (neo-Hookean), 1.52e-5 / 3.78e-6 = 4.02
        // (incompressible).
        assert!(
            (3.2..4.8).contains(&ratio),
            "{kind:?}: energy errors {e1:.3e}, {e2:.3e}, ratio {ratio:.2}"
        );
    }
}

#[test]
fn incompressible_material_keeps_j_at_one_every_step() {
    let mut sim = spinning::<2>(MaterialKind::IncompressibleNeoHookean, 8, 2e-5);
    assert!(sim.has_constraints());
    let tol = sim.config().solver.step.tolerance;
    // The Newton tolerance: measured 7.8e-11 at most over the steps, |J − 1| 3.5e-12 at the
    // end.
    sim.run(150).unwrap();
    for d in sim.history() {
        assert!(
            d.residual_max <= tol,
            "step {}: |J − 1| = {:.2e}",
            d.step,
            d.residual_max
        );
    }
    let worst = sim
        .jacobians()
        .iter()
        .map(|j| (j - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst <= tol);
    // The compressible model under the same motion changes volume by far more.
    let mut c = spinning::<2>(MaterialKind::NeoHookean, 8, 2e-5);
    assert!(!c.has_constraints());
    assert_eq!(c.matrix_stats(), (0, 0, 0));
    c.run(150).unwrap();
    let dev = c
        .history()
        .iter()
        .map(|d| (d.min_jacobian - 1.0).abs())
        .fold(0.0, f64::max);
    // Measured: 1.8e-3.
    assert!(dev > 6e-4, "compressible |J−1| {dev:.2e}");
}

#[test]
fn resumed_run_is_bitwise_identical_and_thread_count_does_not_matter() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let mut a = spinning::<2>(kind, 6, 2e-5);
        a.run(30).unwrap();
        let saved = a.state().clone();
        a.run(30).unwrap();
        let mut b = spinning::<2>(kind, 6, 2e-5);
        b.load_state(saved).unwrap();
        b.run(30).unwrap();
        assert_eq!(a.state(), b.state(), "{kind:?} resume");
        let mut c = spinning_with::<2>(kind, 6, 2e-5, 2);
        let mut one = spinning_with::<2>(kind, 6, 2e-5, 1);
        one.run(60).unwrap();
        c.run(60).unwrap();
        assert_eq!(one.state().q, c.state().q, "{kind:?} threads");
    }
}

#[test]
fn failed_step_restores_the_last_good_state() {
    let dx = 0.01;
    let q0 = block::<2>([5, 5], dx, Vector::<2>::zeros());
    // A violent compression with a huge step inverts particles.
    let inp = input(q0, dx, |x| Vector::<2>::new(-2.0e4 * x[0], 0.0));
    let mut sim = ElasticSimulation::new(
        inp,
        material(MaterialKind::NeoHookean),
        ElasticConfig::new(dx, 1e-4),
    )
    .unwrap();
    let before = sim.state().clone();
    let err = sim.step_once().unwrap_err();
    assert!(matches!(err, HpmError::NonFinite { .. }), "{err}");
    assert_eq!(sim.state(), &before);
    assert_eq!(sim.history().len(), 1);
}

#[test]
fn rejects_bad_input() {
    let dx = 0.01;
    let q0 = block::<2>([3, 3], dx, Vector::<2>::zeros());
    let good = input(q0.clone(), dx, |_| Vector::<2>::zeros());
    let m = material(MaterialKind::NeoHookean);
    let cfg = ElasticConfig::<2>::new(dx, 1e-5);
    let bad = |inp: BodyInput<2>, cfg: ElasticConfig<2>| {
        matches!(
            ElasticSimulation::new(inp, m, cfg),
            Err(HpmError::InvalidInput(_))
        )
    };
    let mut i = good.clone();
    i.positions[2][0] = f64::NAN;
    assert!(bad(i, cfg.clone()));
    let mut i = good.clone();
    i.masses[0] = 0.0;
    assert!(bad(i, cfg.clone()));
    let mut i = good.clone();
    i.body.pop();
    assert!(bad(i, cfg.clone()));
    assert!(bad(BodyInput::default(), cfg.clone()));
    let mut c = cfg.clone();
    c.dt = 0.0;
    assert!(bad(good.clone(), c));
    let mut c = cfg.clone();
    c.physics.hourglass = -1.0;
    assert!(bad(good.clone(), c));
    // An isolated particle has no deformation gradient.
    let mut i = good.clone();
    i.positions[0] = Vector::<2>::new(5.0, 5.0);
    assert!(bad(i, cfg));
}

#[test]
fn clamped_particles_stay_and_prescribed_ones_move() {
    let dx = 0.01;
    let q0 = block::<2>([8, 3], dx, Vector::<2>::zeros());
    let mut inp = input(q0.clone(), dx, |x| {
        Vector::<2>::new(0.0, if x[0] < 0.02 { 0.0 } else { 0.5 })
    });
    for (k, x) in q0.iter().enumerate() {
        inp.prescribed[k] = x[0] < 0.02 || x[0] > 0.07;
        if x[0] > 0.07 {
            inp.velocities[k] = Vector::<2>::new(0.1, 0.0);
        }
    }
    let mut cfg = ElasticConfig::<2>::new(dx, 1e-5);
    cfg.physics.gravity = Vector::<2>::new(0.0, -9.81);
    let mut sim =
        ElasticSimulation::new(inp, material(MaterialKind::StVenantKirchhoff), cfg).unwrap();
    sim.run(100).unwrap();
    for (k, x) in q0.iter().enumerate() {
        let y = sim.positions()[k];
        if x[0] < 0.02 {
            assert_eq!(y, *x, "clamped particle {k} moved");
        } else if x[0] > 0.07 {
            // Round-off: measured 9.7e-17 m.
            assert!((y - (x + Vector::<2>::new(0.1 * sim.time(), 0.0))).amax() < 1e-15);
        }
    }
}

#[test]
fn reversing_the_momenta_retraces_the_trajectory() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let mut sim = spinning::<2>(kind, 6, 2e-5);
        let q0 = sim.positions().to_vec();
        sim.run(100).unwrap();
        let moved = sim
            .positions()
            .iter()
            .zip(&q0)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        sim.reverse_momenta();
        sim.run(100).unwrap();
        let back = sim
            .positions()
            .iter()
            .zip(&q0)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        // Verlet is reversible to rounding (measured 5.4e-15 of the distance moved); RATTLE
        // to the Newton tolerance (measured 3.5e-11).
        let bound = if sim.has_constraints() {
            1.1e-10
        } else {
            1e-12
        };
        assert!(
            back < bound * moved,
            "{kind:?}: moved {moved:.2e}, back {back:.2e}"
        );
    }
}

#[test]
fn exact_newton_fallback_converges_to_the_same_solution() {
    let run = |after: usize| {
        let dx = 0.01;
        let q0 = block::<2>([6, 6], dx, Vector::<2>::repeat(-0.03));
        let inp = input(q0, dx, |x| {
            Vector::<2>::new(-40.0 * x[1] + 8.0 * x[0], 40.0 * x[0])
        });
        let mut cfg = ElasticConfig::<2>::new(dx, 2e-4);
        cfg.solver.step.exact_newton_after = after;
        cfg.threads = 1;
        let mut sim =
            ElasticSimulation::new(inp, material(MaterialKind::IncompressibleNeoHookean), cfg)
                .unwrap();
        sim.run(20).unwrap();
        let h = sim.history();
        let iters: u32 = h.iter().map(|d| d.newton_iterations).sum();
        // The Newton tolerance (measured 9.0e-11 quasi-Newton, 3.9e-12 exact).
        assert!(h.iter().all(|d| d.residual_max <= 1e-10));
        (sim.positions().to_vec(), iters)
    };
    let (q_quasi, it_quasi) = run(1000);
    let (q_exact, it_exact) = run(0);
    eprintln!("newton iterations over 20 steps: quasi {it_quasi}, exact {it_exact}");
    let diff = q_quasi
        .iter()
        .zip(&q_exact)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    // Same constraint manifold point up to the Newton tolerance (1e-10 on J, some 1e-12 m
    // at dx = 0.01): measured 1.4e-12 m.
    assert!(diff < 4e-12, "positions differ by {diff:.2e}");
    assert!(
        it_exact < it_quasi,
        "exact {it_exact} vs quasi {it_quasi} iterations"
    );
}

fn energy_error_with(kind: MaterialKind, dt: f64, t_end: f64, integrator: Integrator) -> f64 {
    let dx = 0.01;
    let n = 6;
    let side = n as f64 * dx;
    let q0 = block::<2>([n; 2], dx, Vector::<2>::repeat(-0.5 * side));
    let inp = input(q0, dx, |x| {
        Vector::<2>::new(-20.0 * x[1] + 0.3 + 5.0 * x[0], 20.0 * x[0] - 0.1)
    });
    let mut cfg = ElasticConfig::<2>::new(dx, dt);
    cfg.threads = 2;
    cfg.solver.step.integrator = integrator;
    let mut sim = ElasticSimulation::new(inp, material(kind), cfg).unwrap();
    sim.run((t_end / dt).round() as u64).unwrap();
    let h = sim.history();
    let e0 = h[0].e_total;
    // The Newton tolerance (measured 9.9e-11 at most; 0 without constraints).
    for d in h {
        assert!(
            d.residual_max <= 1e-10,
            "{kind:?}: |J − 1| {:.2e}",
            d.residual_max
        );
    }
    h.iter().map(|d| (d.e_total - e0).abs()).fold(0.0, f64::max) / e0.abs()
}

/// The solids run on the same integrator as the fluid: the fourth-order composition and
/// Anderson-mixed Newton come with it (Störmer–Verlet for the compressible material,
/// RATTLE for the incompressible one).
#[test]
fn the_yoshida_composition_is_fourth_order_for_solids() {
    for kind in [
        MaterialKind::NeoHookean,
        MaterialKind::IncompressibleNeoHookean,
    ] {
        let t = 4e-3;
        let r = energy_error_with(kind, 4e-5, t, Integrator::Rattle);
        let y1 = energy_error_with(kind, 4e-5, t, Integrator::Yoshida4);
        let y2 = energy_error_with(kind, 2e-5, t, Integrator::Yoshida4);
        println!("{kind:?}: rattle {r:.3e}, yoshida4 {y1:.3e} and {y2:.3e} (dt/2)");
        // Measured: 2.8e-6 against 1.0e-4 (neo-Hookean, 0.027), 1.5e-7 against 2.5e-5
        // (incompressible, 0.0062); ratios at dt/2: 17.1 and 16.3.
        let share = if kind == MaterialKind::NeoHookean {
            0.08
        } else {
            0.02
        };
        assert!(
            y1 < share * r,
            "{kind:?}: yoshida4 {y1:.3e} against rattle {r:.3e}"
        );
        let ratio = y1 / y2;
        assert!(
            (10.0..24.0).contains(&ratio),
            "{kind:?}: yoshida4 energy errors {y1:.3e}, {y2:.3e}, ratio {ratio:.2}"
        );
    }
}
