//! The hyperelastic particle solids' (`hpm_core::elastic`) forces and deformation
//! gradients: forces are the exact gradient of the energy (2D, 3D, contact and walls), F is
//! exact for affine motion, and a rotation exerts no force.

use hpm_core::system::elastic::{Mat, MaterialKind, Wall};
use hpm_core::{ElasticConfig, ElasticSimulation, Vector};
mod common;

use common::elastic::{block, input, material, noise, E, KINDS};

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
