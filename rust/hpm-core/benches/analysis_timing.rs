//! Times the symbolic analysis of an exported Newton matrix: `cargo bench -p hpm-core --bench
//! analysis_timing -- FILE [REPS]`, FILE as written by `benches/speed/newton_matrix.py` (see
//! `ordering_study.rs`). Prints the best and the median of REPS calls of the geometric
//! nested dissection, of `Cholesky::analyse` on its order and, inside it, of faer's symbolic
//! factorisation and `TreeSolve::new` (the rest is the scatter map and the buffers), on the
//! threads of rayon's global pool, with a hash of the order, which must not change when
//! only the speed does.
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::SymbolicSparseColMatRef;
use faer::{Par, Side};
use hpm_core::geometry::ordering::{nested_dissection, DEFAULT_LEAF};
use hpm_core::linalg::treesolve::TreeSolve;
use hpm_core::linalg::{Cholesky, SymmetricMatrix};
use hpm_core::Vector;
use std::io::Read;
use std::time::Instant;

fn read_u64(b: &[u8], at: &mut usize, n: usize) -> Result<Vec<u64>, String> {
    let bytes = b.get(*at..*at + 8 * n).ok_or("file too short")?;
    *at += 8 * n;
    Ok(bytes
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect())
}

/// Best and median, in ms.
fn stats(mut t: Vec<f64>) -> String {
    t.sort_by(f64::total_cmp);
    format!(
        "best {:6.2} ms  median {:6.2} ms",
        t[0] * 1e3,
        t[t.len() / 2] * 1e3
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes `--bench` after the arguments; it is not one of them.
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let file = args.get(1).ok_or("usage: analysis_timing FILE [REPS]")?;
    let reps: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(15);
    let mut bytes = Vec::new();
    std::fs::File::open(file)?.read_to_end(&mut bytes)?;
    let mut at = 0;
    let head = read_u64(&bytes, &mut at, 3)?;
    let (n, nnz, dim) = (head[0] as usize, head[1] as usize, head[2] as usize);
    if dim != 2 {
        return Err("only 2-D matrices".into());
    }
    let indptr = read_u64(&bytes, &mut at, n + 1)?;
    let indices = read_u64(&bytes, &mut at, nnz)?;
    let data = read_u64(&bytes, &mut at, nnz)?;
    let flat = read_u64(&bytes, &mut at, n * dim)?;
    let pts: Vec<Vector<2>> = flat
        .chunks_exact(2)
        .map(|c| Vector::<2>::new(f64::from_bits(c[0]), f64::from_bits(c[1])))
        .collect();
    // Lower triangle in CSC = the upper part of each CSR row.
    let mut a = SymmetricMatrix {
        n,
        ..Default::default()
    };
    a.col_ptr.push(0);
    for c in 0..n {
        a.diag.push(a.row_idx.len());
        for k in indptr[c] as usize..indptr[c + 1] as usize {
            let r = indices[k] as usize;
            if r >= c {
                a.row_idx.push(r);
                a.values.push(f64::from_bits(data[k]));
            }
        }
        a.col_ptr.push(a.row_idx.len());
    }
    println!("n {n}, lower-triangle entries {}", a.nnz());
    let (mut t_nd, mut t_an, mut t_sym, mut t_tree) = (vec![], vec![], vec![], vec![]);
    let mut hash = 0u64;
    let mut factor_nnz = 0;
    for _ in 0..reps {
        let t0 = Instant::now();
        let order = nested_dissection(n, &a.col_ptr, &a.row_idx, &pts, DEFAULT_LEAF);
        let t1 = Instant::now();
        let c = Cholesky::analyse(&a, Par::Seq, Some(&order))?;
        let t2 = Instant::now();
        t_nd.push((t1 - t0).as_secs_f64());
        t_an.push((t2 - t1).as_secs_f64());
        factor_nnz = c.factor_nnz();
        drop(c);
        hash = order
            .iter()
            .fold(0u64, |h, &v| h.wrapping_mul(31).wrapping_add(v as u64));
        // The parts of the analysis that are not hpm_rs's own.
        let mut inv = vec![0; n];
        for (k, &v) in order.iter().enumerate() {
            inv[v] = k;
        }
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &a.col_ptr, None, &a.row_idx);
        let t3 = Instant::now();
        let s = factorize_symbolic_cholesky(
            sym,
            Side::Lower,
            SymmetricOrdering::Custom(PermRef::new_checked(&order, &inv, n)),
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| format!("{e:?}"))?;
        let t4 = Instant::now();
        if let SymbolicCholeskyRaw::Supernodal(sn) = s.raw() {
            let t = TreeSolve::new(sn);
            let t5 = Instant::now();
            drop(t);
            t_tree.push((t5 - t4).as_secs_f64());
        }
        t_sym.push((t4 - t3).as_secs_f64());
    }
    println!("order hash {hash:x}, factor entries {factor_nnz}, {reps} repetitions");
    println!("nested_dissection        {}", stats(t_nd));
    println!("Cholesky::analyse        {}", stats(t_an));
    println!("  faer symbolic          {}", stats(t_sym));
    if !t_tree.is_empty() {
        println!("  TreeSolve::new         {}", stats(t_tree));
    }
    Ok(())
}
