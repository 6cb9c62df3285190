//! Times `assemble_newton_matrix` alone on one thread: `cargo bench -p hpm-core --bench
//! assembly_timing -- [DX] [SUPPORT] [REPS]` (a standing-wave lattice jittered by 0.13 dx,
//! skin 0.15). Prints the best and the median of REPS calls and a hash of the values, which
//! must not change when only the speed of the assembly does; and the same for
//! `newton_pattern` on the threads of rayon's global pool (a hash of the pattern).
use hpm_core::geometry::neighbors::NeighborList;
use hpm_core::scenes::StandingWave;
use hpm_core::system::fluid::{assemble_newton_matrix, newton_pattern, FluidModel, Geometry};
use hpm_core::{Kernel, KernelKind, Kind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes `--bench` after the arguments; it is not one of them.
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let dx: f64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(0.02);
    let support: f64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(4.0);
    let reps: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let scene = StandingWave {
        spacing: dx,
        wall_layers: support.ceil() as usize,
        ..Default::default()
    };
    let (input, domain) = scene.build::<2>()?;
    let mut q: Vec<_> = Vec::new();
    for (i, (p, k)) in input.positions.iter().zip(&input.kinds).enumerate() {
        if *k == Kind::Fluid {
            let mut p = *p;
            p[0] += 0.13 * dx * ((i as f64) * 1.7).sin();
            p[1] += 0.13 * dx * ((i as f64) * 2.3).cos();
            q.push(domain.wrap(p));
        }
    }
    let n = q.len();
    let kernel = Kernel::<2>::new(KernelKind::WendlandC2, support * dx)?;
    let model = FluidModel {
        kernel,
        domain,
        mass: vec![1000.0 * dx * dx; n],
        n_mobile: n,
        volume: vec![dx * dx; n],
        rho0: vec![1000.0; n],
        planar_walls: vec![],
        core: None,
    };
    let nl = NeighborList::build(&q, n, &model.domain, kernel.radius() * 1.15)?;
    let owner: Vec<u32> = (0..n)
        .flat_map(|i| std::iter::repeat_n(i as u32, nl.range(i).len()))
        .collect();
    let mut geom = Geometry::<2>::default();
    model.geometry(&q, &nl, &owner, &mut geom);
    let mut pattern_times = Vec::new();
    let mut a = newton_pattern(&nl, &geom, n);
    for _ in 0..reps {
        let t0 = std::time::Instant::now();
        a = newton_pattern(&nl, &geom, n);
        pattern_times.push(t0.elapsed().as_secs_f64());
    }
    pattern_times.sort_by(f64::total_cmp);
    let ph = a
        .col_ptr
        .iter()
        .chain(&a.row_idx)
        .chain(&a.diag)
        .fold(0u64, |h, &v| h.wrapping_mul(31).wrapping_add(v as u64));
    println!(
        "newton_pattern: n {n} nnz {} min {:.2} ms median {:.2} ms hash {ph:x}",
        a.row_idx.len(),
        pattern_times[0] * 1e3,
        pattern_times[reps / 2] * 1e3
    );
    let active = vec![true; n];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut times = Vec::new();
    pool.install(|| {
        for _ in 0..reps {
            let t0 = std::time::Instant::now();
            assemble_newton_matrix(&model, &nl, &geom, &active, &mut a);
            times.push(t0.elapsed().as_secs_f64());
        }
    });
    times.sort_by(f64::total_cmp);
    let h = a
        .values
        .iter()
        .fold(0u64, |h, v| h.wrapping_mul(31).wrapping_add(v.to_bits()));
    println!(
        "n {n} nnz {} min {:.4} s median {:.4} s hash {h:x}",
        a.values.len(),
        times[0],
        times[reps / 2]
    );
    Ok(())
}
