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

use crate::math::Vector;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Below this many vertices a part is not dissected further (its vertices keep the order
/// of the particle arrays, which are sorted by cell).
pub const DEFAULT_LEAF: usize = 64;

/// Nested-dissection order of the symmetric pattern given by its lower triangle in CSC
/// form (`col_ptr`, `row_idx`; each column may contain its diagonal), with `points[i]`
/// the coordinates of vertex `i`. Returns `order` with `order[k]` the vertex eliminated
/// k-th (faer's forward permutation). Large parts are split on several threads; the order
/// is the same for any number of them.
pub fn nested_dissection<const D: usize>(
    n: usize,
    col_ptr: &[usize],
    row_idx: &[usize],
    points: &[Vector<D>],
    leaf: usize,
) -> Vec<usize> {
    assert_eq!(col_ptr.len(), n + 1);
    assert!(points.len() >= n);
    // (Vertices are numbered in `u32`, and each split takes three labels.)
    assert!(n <= (u32::MAX / 3) as usize, "too many vertices to dissect");
    let nd = Dissection {
        col_ptr,
        row_idx,
        points,
        side: (0..n).map(|_| AtomicU32::new(0)).collect(),
        labels: AtomicU32::new(1),
        leaf: leaf.max(1),
    };
    let mut order: Vec<u32> = (0..n as u32).collect();
    nd.dissect(&mut order);
    order.into_iter().map(|v| v as usize).collect()
}

/// Parts at least this large split their two halves between threads.
const PARALLEL_PART: usize = 2048;

struct Dissection<'a, const D: usize> {
    col_ptr: &'a [usize],
    row_idx: &'a [usize],
    points: &'a [Vector<D>],
    /// Marks of the vertices: the label of the lower half, of the upper half or of the
    /// separator of the part being split. Every split takes three fresh labels from
    /// `labels`, so marks left by other parts (finished, or being split by other threads)
    /// never match, and nothing is cleared.
    side: Vec<AtomicU32>,
    labels: AtomicU32,
    leaf: usize,
}

impl<const D: usize> Dissection<'_, D> {
    /// Orders the part `nodes` in place: `nodes[k]` becomes the vertex eliminated k-th of
    /// the part. (The result depends on the part's set of vertices only, not on their
    /// arrangement.)
    fn dissect(&self, nodes: &mut [u32]) {
        if nodes.len() <= self.leaf {
            nodes.sort_unstable();
            return;
        }
        // Widest axis of this part.
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for &v in nodes.iter() {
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
        let lower = self.labels.fetch_add(3, Relaxed);
        let (upper, cut) = (lower + 1, lower + 2);
        let side = &self.side;
        for (k, &v) in nodes.iter().enumerate() {
            side[v as usize].store(if k < mid { lower } else { upper }, Relaxed);
        }
        // Separator: the vertices of the upper half coupled to the lower half, found from
        // the stored entries of the part's columns (each coupling is stored once).
        for &c in nodes.iter() {
            let c = c as usize;
            let sc = side[c].load(Relaxed);
            for &r in &self.row_idx[self.col_ptr[c]..self.col_ptr[c + 1]] {
                let sr = side[r].load(Relaxed);
                if sc == lower && sr == upper {
                    side[r].store(cut, Relaxed);
                } else if sc == upper && sr == lower {
                    side[c].store(cut, Relaxed);
                    break;
                }
            }
        }
        // The upper half: the rest first, then the separator.
        let (lower_half, upper_half) = nodes.split_at_mut(mid);
        let mut rest = 0;
        for k in 0..upper_half.len() {
            if side[upper_half[k] as usize].load(Relaxed) == upper {
                upper_half.swap(rest, k);
                rest += 1;
            }
        }
        if rest == 0 {
            // No separation possible (a dense clique): order the part as it stands.
            nodes.sort_unstable();
            return;
        }
        let (rest_half, separator) = upper_half.split_at_mut(rest);
        if mid >= PARALLEL_PART / 2 {
            rayon::join(|| self.dissect(lower_half), || self.dissect(rest_half));
        } else {
            self.dissect(lower_half);
            self.dissect(rest_half);
        }
        separator.sort_unstable();
    }
}

#[cfg(test)]
pub(crate) mod tests {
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
    pub(crate) fn wide_grid(m: usize, reach: f64) -> (Vec<usize>, Vec<usize>, Vec<Vector<2>>) {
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

    /// The dissection as it was before it ran in place and in parallel (a full adjacency,
    /// new vectors per part): the reference the order must match exactly.
    fn reference_dissection<const D: usize>(
        n: usize,
        col_ptr: &[usize],
        row_idx: &[usize],
        points: &[Vector<D>],
        leaf: usize,
    ) -> Vec<usize> {
        let mut adj = vec![Vec::new(); n];
        for c in 0..n {
            for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
                if r != c {
                    adj[r].push(c);
                    adj[c].push(r);
                }
            }
        }
        fn dissect<const D: usize>(
            nodes: Vec<usize>,
            adj: &[Vec<usize>],
            points: &[Vector<D>],
            side: &mut [u8],
            leaf: usize,
            order: &mut Vec<usize>,
        ) {
            let mut nodes = nodes;
            if nodes.len() <= leaf {
                nodes.sort_unstable();
                order.extend(nodes);
                return;
            }
            let mut lo = [f64::INFINITY; D];
            let mut hi = [f64::NEG_INFINITY; D];
            for &v in &nodes {
                for a in 0..D {
                    lo[a] = lo[a].min(points[v][a]);
                    hi[a] = hi[a].max(points[v][a]);
                }
            }
            let axis = (0..D)
                .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
                .unwrap();
            let mid = nodes.len() / 2;
            nodes.select_nth_unstable_by(mid, |&u, &v| {
                points[u][axis].total_cmp(&points[v][axis]).then(u.cmp(&v))
            });
            let (lower, upper) = nodes.split_at(mid);
            lower.iter().for_each(|&v| side[v] = 1);
            let (mut rest, mut separator) = (Vec::new(), Vec::new());
            for &v in upper {
                if adj[v].iter().any(|&u| side[u] == 1) {
                    separator.push(v);
                } else {
                    rest.push(v);
                }
            }
            let lower = lower.to_vec();
            lower.iter().for_each(|&v| side[v] = 0);
            if rest.is_empty() {
                let mut all = lower;
                all.extend(separator);
                all.sort_unstable();
                order.extend(all);
                return;
            }
            dissect(lower, adj, points, side, leaf, order);
            dissect(rest, adj, points, side, leaf, order);
            separator.sort_unstable();
            order.extend(separator);
        }
        let mut order = Vec::new();
        let mut side = vec![0u8; n];
        dissect(
            (0..n).collect(),
            &adj,
            points,
            &mut side,
            leaf.max(1),
            &mut order,
        );
        order
    }

    #[test]
    fn nested_dissection_matches_the_reference_on_any_thread_count() {
        // Grids with short and wide stencils, a periodic seam, a jittered lattice, two
        // components, and a clique (no separator possible).
        let mut cases = vec![grid(40), wide_grid(120, 5.0), wide_grid(37, 2.5)];
        let (cp, ri, mut pts) = wide_grid(90, 3.0);
        for (i, p) in pts.iter_mut().enumerate() {
            p[0] += 0.3 * ((i as f64) * 1.7).sin();
            p[1] += 0.3 * ((i as f64) * 2.3).cos();
        }
        cases.push((cp, ri, pts));
        let (m, w) = (60usize, 3usize);
        let (mut cp, mut ri) = (vec![0], Vec::new());
        for c in 0..m * m {
            for r in c..m * m {
                // Periodic in x: column m − 1 is coupled to column 0.
                let dx = (r % m).abs_diff(c % m);
                if dx.min(m - dx) <= w && (r / m).abs_diff(c / m) <= w {
                    ri.push(r);
                }
            }
            cp.push(ri.len());
        }
        cases.push((cp, ri, wide_grid(m, 1.0).2));
        let (cp, ri, pts) = grid(30);
        let (n, k) = (cp.len() - 1, cp[cp.len() - 1]);
        let (mut cp2, mut ri2) = (cp.clone(), ri.clone());
        cp2.extend(cp[1..].iter().map(|p| p + k));
        ri2.extend(ri.iter().map(|r| r + n));
        let pts2 = pts.iter().chain(&pts).copied().collect();
        cases.push((cp2, ri2, pts2));
        let q = 80;
        let (mut cp, mut ri) = (vec![0], Vec::new());
        for c in 0..q {
            ri.extend(c..q);
            cp.push(ri.len());
        }
        cases.push((
            cp,
            ri,
            (0..q).map(|i| Vector::<2>::new(i as f64, 0.0)).collect(),
        ));
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let three = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        for (cp, ri, pts) in &cases {
            let n = cp.len() - 1;
            for leaf in [1, 16, DEFAULT_LEAF] {
                let want = reference_dissection(n, cp, ri, pts, leaf);
                assert_eq!(nested_dissection(n, cp, ri, pts, leaf), want);
                assert_eq!(
                    one.install(|| nested_dissection(n, cp, ri, pts, leaf)),
                    want
                );
                assert_eq!(
                    three.install(|| nested_dissection(n, cp, ri, pts, leaf)),
                    want
                );
            }
        }
    }
}
