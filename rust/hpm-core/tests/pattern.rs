//! The Newton matrix's pattern against a straightforward construction: per column, the set
//! of rows reached through a common fluid neighbour, over the whole neighbour lists.

use hpm_core::geometry::neighbors::NeighborList;
use hpm_core::scenes::StandingWave;
use hpm_core::system::fluid::{newton_pattern, FluidModel, Geometry};
use hpm_core::{Kernel, KernelKind, Kind, Vector};
use std::collections::BTreeSet;

/// Column `i`: every `j ≥ i` (mobile) with a mobile `k` such that `k = i` or the pair
/// `(i, k)` is inside the support, and `j = k` or `(k, j)` is inside the support.
fn reference(nl: &NeighborList, geom: &Geometry<2>, nm: usize) -> (Vec<usize>, Vec<usize>) {
    let (mut col_ptr, mut row_idx) = (vec![0], Vec::new());
    for i in 0..nm {
        let mut rows = BTreeSet::new();
        for si in nl.range(i) {
            let k = nl.index[si] as usize;
            if k >= nm || (k != i && geom.w[si] == 0.0) {
                continue;
            }
            for sk in nl.range(k) {
                let j = nl.index[sk] as usize;
                if j >= i && j < nm && (j == k || geom.w[sk] > 0.0) {
                    rows.insert(j);
                }
            }
        }
        row_idx.extend(rows);
        col_ptr.push(row_idx.len());
    }
    (col_ptr, row_idx)
}

#[test]
fn newton_pattern_matches_the_reference_on_any_thread_count() {
    for (dx, support, jitter, skin) in [(0.05, 2.5, 0.13, 1.15), (0.04, 3.0, 0.3, 1.4)] {
        let scene = StandingWave {
            spacing: dx,
            wall_layers: 3,
            ..Default::default()
        };
        let (input, domain) = scene.build::<2>().unwrap();
        // The fluid first (jittered), then the walls.
        let mut q: Vec<Vector<2>> = Vec::new();
        for (i, (p, k)) in input.positions.iter().zip(&input.kinds).enumerate() {
            if *k == Kind::Fluid {
                let mut p = *p;
                p[0] += jitter * dx * ((i as f64) * 1.7).sin();
                p[1] += jitter * dx * ((i as f64) * 2.3).cos();
                q.push(domain.wrap(p));
            }
        }
        let nm = q.len();
        q.extend(
            (input.positions.iter().zip(&input.kinds))
                .filter(|(_, k)| **k == Kind::Wall)
                .map(|(p, _)| *p),
        );
        assert!(q.len() > nm, "walls present");
        let kernel = Kernel::<2>::new(KernelKind::WendlandC2, support * dx).unwrap();
        let model = FluidModel {
            kernel,
            domain,
            mass: vec![1000.0 * dx * dx; q.len()],
            n_mobile: nm,
            volume: vec![dx * dx; nm],
            rho0: vec![1000.0; nm],
            planar_walls: vec![],
            core: None,
        };
        let nl = NeighborList::build(&q, nm, &model.domain, kernel.radius() * skin).unwrap();
        let owner: Vec<u32> = (0..nm)
            .flat_map(|i| std::iter::repeat_n(i as u32, nl.range(i).len()))
            .collect();
        let mut geom = Geometry::<2>::default();
        model.geometry(&q, &nl, &owner, &mut geom);
        assert!(geom.w.contains(&0.0), "skin pairs present");
        let (col_ptr, row_idx) = reference(&nl, &geom, nm);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let a = pool.install(|| newton_pattern(&nl, &geom, nm));
            assert_eq!(a.n, nm);
            assert_eq!(a.col_ptr, col_ptr);
            assert_eq!(a.row_idx, row_idx);
            assert_eq!(a.diag, col_ptr[..nm]);
            assert_eq!(a.values, vec![0.0; row_idx.len()]);
        }
    }
}
