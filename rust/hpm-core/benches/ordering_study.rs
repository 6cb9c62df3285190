//! Fill-reducing orderings of an exported Newton matrix compared: `cargo bench -p hpm-core
//! --bench ordering_study -- FILE [REPS]`. FILE holds `n, nnz, dim` (u64), the full
//! symmetric CSR `indptr, indices` (u64) and `data` (f64), then the positions (f64, n × dim),
//! as written by `benches/speed/newton_matrix.py`. Prints, per ordering, the factor's entries,
//! its flops and the single-precision factorisation time (best and median of REPS) on the
//! threads of rayon's global pool.
use faer::Par;
use hpm_core::geometry::ordering::nested_dissection;
use hpm_core::linalg::{Cholesky, SymmetricMatrix};
use hpm_core::Vector;
use std::io::Read;

fn read_u64(b: &[u8], at: &mut usize, n: usize) -> Vec<u64> {
    let v = b[*at..*at + 8 * n]
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    *at += 8 * n;
    v
}
fn read_f64(b: &[u8], at: &mut usize, n: usize) -> Vec<f64> {
    read_u64(b, at, n).into_iter().map(f64::from_bits).collect()
}

/// Variant knobs of the geometric nested dissection.
#[derive(Clone, Copy, Debug)]
struct Knobs {
    leaf: usize,
    leaf_amd: bool,
    smaller_side: bool,
    cuts: &'static [f64],
    both_axes: bool,
}

/// Score, the two parts and the separator of a candidate cut.
type Split = (f64, Vec<u32>, Vec<u32>, Vec<u32>);

struct Nd<'a> {
    xadj: Vec<usize>,
    adj: Vec<u32>,
    pts: &'a [[f64; 2]],
    side: Vec<u8>,
    local: Vec<u32>,
    order: Vec<usize>,
    k: Knobs,
    depth: usize,
    log: Vec<(usize, usize, usize, usize)>,
}

impl Nd<'_> {
    fn leaf(&mut self, mut nodes: Vec<u32>) {
        nodes.sort_unstable();
        if !self.k.leaf_amd || nodes.len() < 4 {
            self.order.extend(nodes.iter().map(|&v| v as usize));
            return;
        }
        // AMD on the induced subgraph (full symmetric pattern, CSC).
        for (i, &v) in nodes.iter().enumerate() {
            self.local[v as usize] = i as u32;
        }
        let m = nodes.len();
        let mut cp = vec![0usize; m + 1];
        let mut ri = Vec::new();
        for (i, &v) in nodes.iter().enumerate() {
            ri.push(i);
            for &u in &self.adj[self.xadj[v as usize]..self.xadj[v as usize + 1]] {
                let l = self.local[u as usize];
                if l != u32::MAX {
                    ri.push(l as usize);
                }
            }
            ri[cp[i]..].sort_unstable();
            cp[i + 1] = ri.len();
        }
        let mut perm = vec![0usize; m];
        let mut inv = vec![0usize; m];
        let sym = faer::sparse::SymbolicSparseColMatRef::new_checked(m, m, &cp, None, &ri);
        let req = faer::sparse::linalg::amd::order_scratch::<usize>(m, ri.len());
        let mut mem = faer::dyn_stack::MemBuffer::new(req);
        faer::sparse::linalg::amd::order(
            &mut perm,
            &mut inv,
            sym,
            Default::default(),
            faer::dyn_stack::MemStack::new(&mut mem),
        )
        .unwrap();
        for &v in &nodes {
            self.local[v as usize] = u32::MAX;
        }
        self.order.extend(perm.iter().map(|&p| nodes[p] as usize));
    }

    /// One-sided separator of `nodes` split at rank `mid` along `axis`: (lower, rest, sep)
    /// taking the separator from the upper side, or the lower when `from_lower`.
    fn split(
        &mut self,
        nodes: &mut [u32],
        axis: usize,
        mid: usize,
        from_lower: bool,
    ) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
        let pts = self.pts;
        nodes.select_nth_unstable_by(mid, |&u, &v| {
            pts[u as usize][axis]
                .total_cmp(&pts[v as usize][axis])
                .then(u.cmp(&v))
        });
        let (lo, hi) = nodes.split_at(mid);
        let (keep, cut) = if from_lower { (hi, lo) } else { (lo, hi) };
        for &v in keep {
            self.side[v as usize] = 1;
        }
        let mut rest = Vec::new();
        let mut sep = Vec::new();
        for &v in cut {
            let t = self.adj[self.xadj[v as usize]..self.xadj[v as usize + 1]]
                .iter()
                .any(|&u| self.side[u as usize] == 1);
            if t {
                sep.push(v)
            } else {
                rest.push(v)
            }
        }
        for &v in keep {
            self.side[v as usize] = 0;
        }
        (keep.to_vec(), rest, sep)
    }

    fn dissect(&mut self, mut nodes: Vec<u32>) {
        if nodes.len() <= self.k.leaf {
            self.leaf(nodes);
            return;
        }
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for &v in &nodes {
            for a in 0..2 {
                lo[a] = lo[a].min(self.pts[v as usize][a]);
                hi[a] = hi[a].max(self.pts[v as usize][a]);
            }
        }
        let widest = if hi[0] - lo[0] >= hi[1] - lo[1] { 0 } else { 1 };
        let axes: Vec<usize> = if self.k.both_axes {
            vec![0, 1]
        } else {
            vec![widest]
        };
        let sides: &[bool] = if self.k.smaller_side {
            &[false, true]
        } else {
            &[false]
        };
        let n = nodes.len();
        let mut best: Option<Split> = None;
        for &axis in &axes {
            for &f in self.k.cuts {
                for &from_lower in sides {
                    let mid = ((n as f64) * f) as usize;
                    let (a, b, s) = self.split(&mut nodes, axis, mid, from_lower);
                    if b.is_empty() || a.is_empty() {
                        continue;
                    }
                    // Separator size weighed by imbalance (METIS-like: small and balanced).
                    let score = s.len() as f64
                        * (a.len().max(b.len()) as f64 / a.len().min(b.len()) as f64).sqrt();
                    if best.as_ref().is_none_or(|x| score < x.0) {
                        best = Some((score, a, b, s));
                    }
                }
            }
        }
        match best {
            None => self.leaf(nodes),
            Some((_, a, b, mut s)) => {
                self.log
                    .push((self.depth, n, s.len(), a.len().min(b.len())));
                drop(nodes);
                self.depth += 1;
                self.dissect(a);
                self.dissect(b);
                self.depth -= 1;
                s.sort_unstable();
                self.order.extend(s.iter().map(|&v| v as usize));
            }
        }
    }
}

fn nd_variant(a: &SymmetricMatrix, pts: &[[f64; 2]], k: Knobs) -> Vec<usize> {
    let n = a.n;
    let mut deg = vec![0usize; n];
    for c in 0..n {
        for &r in &a.row_idx[a.col_ptr[c]..a.col_ptr[c + 1]] {
            if r != c {
                deg[r] += 1;
                deg[c] += 1;
            }
        }
    }
    let mut xadj = vec![0usize; n + 1];
    for i in 0..n {
        xadj[i + 1] = xadj[i] + deg[i];
    }
    let mut fill = xadj.clone();
    let mut adj = vec![0u32; xadj[n]];
    for c in 0..n {
        for &r in &a.row_idx[a.col_ptr[c]..a.col_ptr[c + 1]] {
            if r != c {
                adj[fill[r]] = c as u32;
                fill[r] += 1;
                adj[fill[c]] = r as u32;
                fill[c] += 1;
            }
        }
    }
    let mut nd = Nd {
        xadj,
        adj,
        pts,
        side: vec![0; n],
        local: vec![u32::MAX; n],
        order: Vec::with_capacity(n),
        k,
        depth: 0,
        log: Vec::new(),
    };
    nd.dissect((0..n as u32).collect());
    assert_eq!(nd.order.len(), n);
    if std::env::var("LOG").is_ok() {
        for l in nd.log.iter().filter(|l| l.0 < 4) {
            println!(
                "  depth {} part {} separator {} smaller child {}",
                l.0, l.1, l.2, l.3
            );
        }
    }
    nd.order
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes `--bench` after the arguments; it is not one of them.
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let mut bytes = Vec::new();
    std::fs::File::open(&args[1])?.read_to_end(&mut bytes)?;
    let reps: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(5);
    let mut at = 0;
    let head = read_u64(&bytes, &mut at, 3);
    let (n, nnz, dim) = (head[0] as usize, head[1] as usize, head[2] as usize);
    assert_eq!(dim, 2);
    let indptr = read_u64(&bytes, &mut at, n + 1);
    let indices = read_u64(&bytes, &mut at, nnz);
    let data = read_f64(&bytes, &mut at, nnz);
    let flat = read_f64(&bytes, &mut at, n * dim);
    let pts: Vec<[f64; 2]> = flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    let vpts: Vec<Vector<2>> = pts.iter().map(|p| Vector::<2>::new(p[0], p[1])).collect();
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
                a.values.push(data[k]);
            }
        }
        a.col_ptr.push(a.row_idx.len());
    }
    let half: &[f64] = &[0.5];
    let five: &[f64] = &[0.4, 0.45, 0.5, 0.55, 0.6];
    let mut variants: Vec<(String, Vec<usize>)> = vec![(
        "hpm_rs nested_dissection (leaf 64)".into(),
        nested_dissection(n, &a.col_ptr, &a.row_idx, &vpts, 64),
    )];
    for _ in 0..3 {
        let t0 = std::time::Instant::now();
        let o = nested_dissection(n, &a.col_ptr, &a.row_idx, &vpts, 64);
        let t1 = std::time::Instant::now();
        let c = Cholesky::analyse(&a, Par::Seq, Some(&o))?;
        let t2 = std::time::Instant::now();
        println!(
            "analysis: nested dissection {:.1} ms, Cholesky::analyse {:.1} ms ({} stored)",
            (t1 - t0).as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3,
            c.factor_nnz()
        );
    }
    let amd = Cholesky::analyse(&a, Par::Seq, None)?;
    println!("AMD: factor entries {}", amd.factor_nnz());
    for k in [
        Knobs {
            leaf: 64,
            leaf_amd: false,
            smaller_side: false,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 32,
            leaf_amd: false,
            smaller_side: false,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 128,
            leaf_amd: false,
            smaller_side: false,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 256,
            leaf_amd: false,
            smaller_side: false,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 128,
            leaf_amd: true,
            smaller_side: false,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 256,
            leaf_amd: true,
            smaller_side: false,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 512,
            leaf_amd: true,
            smaller_side: false,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 64,
            leaf_amd: false,
            smaller_side: true,
            cuts: half,
            both_axes: false,
        },
        Knobs {
            leaf: 64,
            leaf_amd: false,
            smaller_side: false,
            cuts: five,
            both_axes: true,
        },
        Knobs {
            leaf: 64,
            leaf_amd: false,
            smaller_side: true,
            cuts: five,
            both_axes: true,
        },
        Knobs {
            leaf: 256,
            leaf_amd: true,
            smaller_side: true,
            cuts: five,
            both_axes: true,
        },
    ] {
        variants.push((format!("{k:?}"), nd_variant(&a, &pts, k)));
    }
    let mut chols = Vec::new();
    for (name, order) in &variants {
        println!("{name}: exact nnz(L) {}", exact_nnz(&a, order));
        let mut c = Cholesky::analyse(&a, Par::Seq, Some(order))?;
        let fl = c.factor_flops().unwrap_or((0.0, 0.0));
        c.set_single_precision_factor(true);
        println!(
            "{name}: factor entries {} flops {:.3e} (pieces {:.3e}, top {:.3e})",
            c.factor_nnz(),
            fl.0 + fl.1,
            fl.0,
            fl.1
        );
        chols.push(c);
    }
    if reps == 0 {
        return Ok(());
    }
    let mut times = vec![Vec::new(); chols.len()];
    for _ in 0..reps {
        for (c, t) in chols.iter_mut().zip(&mut times) {
            let t0 = std::time::Instant::now();
            c.factor(&a)?;
            t.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    for ((name, _), t) in variants.iter().zip(&mut times) {
        t.sort_by(f64::total_cmp);
        println!(
            "{name}: factor ms best {:.1} median {:.1}",
            t[0],
            t[t.len() / 2]
        );
    }
    Ok(())
}

/// Entries of `L` without supernode relaxation (faer's simplicial symbolic analysis).
fn exact_nnz(a: &SymmetricMatrix, fwd: &[usize]) -> usize {
    use faer::sparse::linalg::cholesky::*;
    use faer::sparse::linalg::SupernodalThreshold;
    let mut inv = vec![0usize; a.n];
    for (k, &v) in fwd.iter().enumerate() {
        inv[v] = k;
    }
    let sym =
        faer::sparse::SymbolicSparseColMatRef::new_checked(a.n, a.n, &a.col_ptr, None, &a.row_idx);
    let s = factorize_symbolic_cholesky(
        sym,
        faer::Side::Lower,
        SymmetricOrdering::Custom(faer::perm::PermRef::new_checked(fwd, &inv, a.n)),
        CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
            ..Default::default()
        },
    )
    .unwrap();
    s.len_val()
}
