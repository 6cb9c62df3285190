//! Fill-reducing orderings for the sparse Cholesky factor of the Newton matrix.
//!
//! The Newton matrix `A = G M⁻¹ Gᵀ` couples particles up to twice the support radius
//! apart, so its graph is a geometric graph. Geometric nested dissection uses that: split
//! the particles at the median of their widest coordinate, take as separator the particles
//! of one half that are coupled to the other half (a band two supports wide), order both
//! halves recursively and the separator last. The graph (not the coordinates) decides the
//! separator, so periodic seams need no special case: pairs across a seam are in the graph.
//! On the paper's standing wave this gives a factor about half the size of AMD's (see
//! `docs/method.md`), which halves the cost of every triangular solve.

use crate::Vector;

/// Below this many vertices a part is not dissected further (its vertices keep the order
/// of the particle arrays, which are sorted by cell).
pub const DEFAULT_LEAF: usize = 64;

/// Nested-dissection order of the symmetric pattern given by its lower triangle in CSC
/// form (`col_ptr`, `row_idx`; each column may contain its diagonal), with `points[i]`
/// the coordinates of vertex `i`. Returns `order` with `order[k]` the vertex eliminated
/// k-th (faer's forward permutation).
pub fn nested_dissection<const D: usize>(
    n: usize,
    col_ptr: &[usize],
    row_idx: &[usize],
    points: &[Vector<D>],
    leaf: usize,
) -> Vec<usize> {
    assert_eq!(col_ptr.len(), n + 1);
    assert!(points.len() >= n);
    // Full symmetric adjacency (no diagonal), CSR.
    let mut degree = vec![0usize; n + 1];
    for c in 0..n {
        for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
            if r != c {
                degree[r] += 1;
                degree[c] += 1;
            }
        }
    }
    let mut xadj = vec![0usize; n + 1];
    for i in 0..n {
        xadj[i + 1] = xadj[i] + degree[i];
    }
    let mut fill = xadj.clone();
    let mut adj = vec![0u32; xadj[n]];
    for c in 0..n {
        for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
            if r != c {
                adj[fill[r]] = c as u32;
                fill[r] += 1;
                adj[fill[c]] = r as u32;
                fill[c] += 1;
            }
        }
    }
    let mut nd = Dissection {
        xadj,
        adj,
        points,
        side: vec![0u8; n],
        order: Vec::with_capacity(n),
        leaf: leaf.max(1),
    };
    let all: Vec<u32> = (0..n as u32).collect();
    nd.dissect(all);
    debug_assert_eq!(nd.order.len(), n);
    nd.order
}

struct Dissection<'a, const D: usize> {
    xadj: Vec<usize>,
    adj: Vec<u32>,
    points: &'a [Vector<D>],
    /// Scratch marks: 1 for the lower half, 2 for the upper half, 0 otherwise.
    side: Vec<u8>,
    order: Vec<usize>,
    leaf: usize,
}

impl<const D: usize> Dissection<'_, D> {
    fn dissect(&mut self, mut nodes: Vec<u32>) {
        if nodes.len() <= self.leaf {
            nodes.sort_unstable();
            self.order.extend(nodes.iter().map(|&v| v as usize));
            return;
        }
        // Widest axis of this part.
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for &v in &nodes {
            let p = &self.points[v as usize];
            for a in 0..D {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let axis = (0..D)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        let mid = nodes.len() / 2;
        let points = self.points;
        nodes.select_nth_unstable_by(mid, |&u, &v| {
            points[u as usize][axis]
                .total_cmp(&points[v as usize][axis])
                .then(u.cmp(&v))
        });
        let (lower, upper) = nodes.split_at(mid);
        for &v in lower {
            self.side[v as usize] = 1;
        }
        for &v in upper {
            self.side[v as usize] = 2;
        }
        // Separator: the vertices of the upper half coupled to the lower half.
        let mut rest = Vec::with_capacity(upper.len());
        let mut separator = Vec::new();
        for &v in upper {
            let v_us = v as usize;
            let touches = self.adj[self.xadj[v_us]..self.xadj[v_us + 1]]
                .iter()
                .any(|&u| self.side[u as usize] == 1);
            if touches {
                separator.push(v);
            } else {
                rest.push(v);
            }
        }
        let lower = lower.to_vec();
        for &v in &nodes {
            self.side[v as usize] = 0;
        }
        drop(nodes);
        if rest.is_empty() {
            // No separation possible (a dense clique): order the part as it stands.
            let mut all = lower;
            all.extend_from_slice(&separator);
            all.sort_unstable();
            self.order.extend(all.iter().map(|&v| v as usize));
            return;
        }
        self.dissect(lower);
        self.dissect(rest);
        separator.sort_unstable();
        self.order.extend(separator.iter().map(|&v| v as usize));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 5-point Laplacian pattern on an `m × m` grid (lower triangle with diagonal).
    fn grid(m: usize) -> (Vec<usize>, Vec<usize>, Vec<Vector<2>>) {
        let n = m * m;
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        let mut pts = Vec::new();
        for j in 0..m {
            for i in 0..m {
                let c = j * m + i;
                row_idx.push(c);
                if i + 1 < m {
                    row_idx.push(c + 1);
                }
                if j + 1 < m {
                    row_idx.push(c + m);
                }
                col_ptr.push(row_idx.len());
                pts.push(Vector::<2>::new(i as f64, j as f64));
            }
        }
        assert_eq!(col_ptr.len(), n + 1);
        (col_ptr, row_idx, pts)
    }

    #[test]
    fn nested_dissection_is_a_permutation_with_separators_last() {
        let m = 40;
        let (cp, ri, pts) = grid(m);
        let order = nested_dissection(m * m, &cp, &ri, &pts, 16);
        let mut seen = vec![false; m * m];
        for &v in &order {
            assert!(!seen[v], "vertex {v} ordered twice");
            seen[v] = true;
        }
        assert!(seen.iter().all(|&s| s));
        // The top separator is one grid line (a row or a column) of m vertices, last.
        let top: Vec<usize> = order[m * m - m..].to_vec();
        let line = |a: usize| top.iter().all(|&v| pts[v][a] == pts[top[0]][a]);
        assert!(line(0) || line(1), "top separator is a grid line");
    }

    /// Pattern of all pairs within `reach` on an `m × m` grid: the shape of the Newton
    /// matrix, whose entries couple particles up to two supports apart.
    fn wide_grid(m: usize, reach: f64) -> (Vec<usize>, Vec<usize>, Vec<Vector<2>>) {
        let pts: Vec<Vector<2>> = (0..m * m)
            .map(|c| Vector::<2>::new((c % m) as f64, (c / m) as f64))
            .collect();
        let w = reach.floor() as usize;
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        for c in 0..m * m {
            let (ci, cj) = (c % m, c / m);
            for j in cj..(cj + w + 1).min(m) {
                for i in ci.saturating_sub(w)..(ci + w + 1).min(m) {
                    let r = j * m + i;
                    if r >= c && (pts[r] - pts[c]).norm() <= reach {
                        row_idx.push(r);
                    }
                }
            }
            col_ptr.push(row_idx.len());
        }
        (col_ptr, row_idx, pts)
    }

    fn laplacian_like(col_ptr: &[usize], row_idx: &[usize]) -> crate::linalg::SymmetricMatrix {
        let n = col_ptr.len() - 1;
        // Diagonally dominant: the diagonal is one more than the row's off-diagonal count.
        let mut degree = vec![1.0; n];
        for c in 0..n {
            for &r in &row_idx[col_ptr[c] + 1..col_ptr[c + 1]] {
                degree[r] += 1.0;
                degree[c] += 1.0;
            }
        }
        let mut values = vec![-1.0; row_idx.len()];
        for c in 0..n {
            values[col_ptr[c]] = degree[c];
        }
        crate::linalg::SymmetricMatrix {
            n,
            col_ptr: col_ptr.to_vec(),
            row_idx: row_idx.to_vec(),
            values,
            diag: col_ptr[..n].to_vec(),
        }
    }

    #[test]
    fn nested_dissection_beats_amd_and_the_band_on_a_wide_stencil() {
        use crate::linalg::Cholesky;
        use faer::Par;
        let m = 120;
        let n = m * m;
        let (col_ptr, row_idx, pts) = wide_grid(m, 5.0);
        let a = laplacian_like(&col_ptr, &row_idx);
        let natural: Vec<usize> = (0..n).collect();
        let nd = nested_dissection(n, &col_ptr, &row_idx, &pts, DEFAULT_LEAF);
        let banded = Cholesky::analyse(&a, Par::Seq, Some(&natural)).unwrap();
        let amd = Cholesky::analyse(&a, Par::Seq, None).unwrap();
        let mut dissected = Cholesky::analyse(&a, Par::Seq, Some(&nd)).unwrap();
        eprintln!(
            "factor nnz: nd {} amd {} banded {}",
            dissected.factor_nnz(),
            amd.factor_nnz(),
            banded.factor_nnz()
        );
        assert!(dissected.factor_nnz() < amd.factor_nnz());
        assert!(dissected.factor_nnz() < banded.factor_nnz());
        // And it factors and solves.
        dissected.factor(&a).unwrap();
        let ones = vec![1.0; n];
        let mut x = vec![0.0; n];
        a.mul(&ones, &mut x);
        dissected.solve_in_place(&mut x);
        assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-10));
    }
}
