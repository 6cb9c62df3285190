//! Uniform-grid cell lists (rayon-parallel, 2D and 3D, periodic along any subset of axes)
//! giving flat (CSR) neighbour lists. The list of particle `i` holds every particle `j`
//! (itself included, at its sorted position) with `|q_j − q_i| < cutoff` under the
//! minimum image, sorted by index. The same lists are the sparsity pattern of the
//! constraint Jacobian `∂g_i/∂q_j` (paper §2(3)).

use crate::domain::Domain;
use crate::error::{invalid, Result};
use crate::math::Vector;
use rayon::prelude::*;

/// Grid cells allowed per particle (with at least [`MIN_CELL_CAP`] in all).
const MAX_CELLS_PER_PARTICLE: usize = 64;
/// The grid may always hold this many cells (32 MiB of cell offsets).
const MIN_CELL_CAP: usize = 1 << 22;

/// CSR neighbour lists for the first `n_query` particles against all particles.
#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    /// `start[i]..start[i+1]` indexes `index` for particle `i`.
    pub start: Vec<usize>,
    /// Neighbour indices, sorted per particle, self included.
    pub index: Vec<u32>,
    /// Per slot `s` of a pair `(i, k)` with `k` a query particle: the first slot of `k`'s
    /// list whose neighbour is `≥ i` (the lists are sorted, so the walk over the pairs
    /// `(k, j ≥ i)` starts there without a search); 0 when `k` has no list.
    pub first_from: Vec<u32>,
    /// Search radius the lists were built with.
    pub cutoff: f64,
}

impl NeighborList {
    /// Neighbours of `i` (self included).
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.index[self.start[i]..self.start[i + 1]]
    }

    /// Slot range of `i`.
    #[inline]
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.start[i]..self.start[i + 1]
    }

    /// Number of query particles.
    pub fn len(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// Whether there are no query particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The slots of `k`'s list holding neighbours `j ≥ i`, for the slot `s` of the pair
    /// `(i, k)` in `i`'s list (`k` a query particle).
    #[inline]
    pub fn from_slot(&self, s: usize, k: usize) -> std::ops::Range<usize> {
        self.first_from[s] as usize..self.start[k + 1]
    }

    /// Total number of stored pairs (self pairs included).
    pub fn pairs(&self) -> usize {
        self.index.len()
    }

    /// Builds the lists with a uniform grid of cells no smaller than `cutoff`.
    pub fn build<const D: usize>(
        positions: &[Vector<D>],
        n_query: usize,
        domain: &Domain<D>,
        cutoff: f64,
    ) -> Result<Self> {
        let mut nl = Self::default();
        nl.rebuild(
            positions,
            n_query,
            domain,
            cutoff,
            &mut CellScratch::default(),
        )?;
        Ok(nl)
    }

    /// As [`NeighborList::build`], into this list's storage and `scratch` (nothing is
    /// allocated once their capacities suffice). The lists are counted, then filled in
    /// place: the same predicate in both passes, so the result equals `build`'s.
    pub fn rebuild<const D: usize>(
        &mut self,
        positions: &[Vector<D>],
        n_query: usize,
        domain: &Domain<D>,
        cutoff: f64,
        scratch: &mut CellScratch,
    ) -> Result<()> {
        if !(cutoff.is_finite() && cutoff > 0.0) {
            return invalid(format!("neighbour cutoff must be positive, got {cutoff}"));
        }
        let n = positions.len();
        if n > u32::MAX as usize {
            return invalid("more than 2^32 particles are not supported");
        }
        // Grid: periodic axes cover the box exactly; open axes the particles' bounding box.
        let mut lo = Vector::<D>::zeros();
        let mut ncell = [1usize; D];
        let mut cell_len = Vector::<D>::zeros();
        for a in 0..D {
            if domain.periodic[a] {
                let l = domain.hi[a] - domain.lo[a];
                if l <= 2.0 * cutoff {
                    return invalid(format!(
                        "periodic axis {a} has length {l}, which must exceed twice the \
                         interaction radius {cutoff}"
                    ));
                }
                lo[a] = domain.lo[a];
                let c = (l / cutoff).floor() as usize;
                // With fewer than 3 cells the 3-cell stencil would visit a cell twice.
                ncell[a] = if c >= 3 { c } else { 1 };
                cell_len[a] = l / ncell[a] as f64;
            } else {
                let (mn, mx) = positions
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(mn, mx), q| {
                        (mn.min(q[a]), mx.max(q[a]))
                    });
                let (mn, mx) = if n == 0 { (0.0, 0.0) } else { (mn, mx) };
                lo[a] = mn;
                // Checked in floating point first: a huge spread must not overflow.
                let cf = ((mx - mn) / cutoff).floor() + 1.0;
                if !(cf.is_finite() && cf <= (1u64 << 31) as f64) {
                    return invalid(format!(
                        "particles spread over {:e} along axis {a}, more than 2^31 cells of \
                         the interaction radius {cutoff}; check positions and spacing",
                        mx - mn
                    ));
                }
                ncell[a] = (cf as usize).max(1);
                cell_len[a] = cutoff;
            }
        }
        let total_cells = ncell.iter().try_fold(1usize, |acc, &c| acc.checked_mul(c));
        // The grid's memory is bounded relative to the particles (64 cells per particle, at
        // least 2^22): a sparse set spread over kilometres is refused, not given gigabytes.
        let cap = n.saturating_mul(MAX_CELLS_PER_PARTICLE).max(MIN_CELL_CAP);
        let total_cells = match total_cells {
            Some(t) if t <= cap => t,
            _ => {
                return invalid(format!(
                    "{n} particles are spread over too many cells ({ncell:?}, more than {cap}) \
                     for the interaction radius {cutoff}: a particle far from the others? check \
                     positions and spacing"
                ))
            }
        };
        let cell_coord = |q: &Vector<D>| -> [usize; D] {
            let mut c = [0usize; D];
            for a in 0..D {
                let x = ((q[a] - lo[a]) / cell_len[a]).floor();
                c[a] = if x <= 0.0 {
                    0
                } else {
                    (x as usize).min(ncell[a] - 1)
                };
            }
            c
        };
        let linear = |c: &[usize; D]| -> usize {
            let mut k = 0;
            for a in (0..D).rev() {
                k = k * ncell[a] + c[a];
            }
            k
        };
        let CellScratch {
            cell_of,
            cell_start,
            fill,
            sorted,
        } = scratch;
        cell_of.resize(n, 0);
        cell_of
            .par_iter_mut()
            .zip(positions.par_iter())
            .for_each(|(c, q)| *c = linear(&cell_coord(q)) as u32);
        // Counting sort of particles by cell (deterministic: stable by index).
        cell_start.clear();
        cell_start.resize(total_cells + 1, 0);
        for &c in cell_of.iter() {
            cell_start[c as usize + 1] += 1;
        }
        for k in 0..total_cells {
            cell_start[k + 1] += cell_start[k];
        }
        fill.clear();
        fill.extend_from_slice(cell_start);
        sorted.resize(n, 0);
        for (i, &c) in cell_of.iter().enumerate() {
            sorted[fill[c as usize]] = i as u32;
            fill[c as usize] += 1;
        }
        let cutoff2 = cutoff * cutoff;
        // The 3^D stencil of neighbouring cells (1 along axes with a single cell).
        let span = |a: usize| -> isize {
            if ncell[a] == 1 {
                0
            } else {
                1
            }
        };
        let n_stencil: usize = (0..D).map(|a| 2 * span(a) as usize + 1).product();
        let (cell_start, sorted) = (&*cell_start, &*sorted);
        // Calls `visit(j)` for every j within the cutoff of particle i, by cell then index.
        let for_each_neighbour = |i: usize, visit: &mut dyn FnMut(u32)| {
            let qi = positions[i];
            let ci = cell_coord(&qi);
            for k in 0..n_stencil {
                let mut rest = k;
                let mut c = [0usize; D];
                let mut valid = true;
                for a in 0..D {
                    let width = 2 * span(a) as usize + 1;
                    let off = (rest % width) as isize - span(a);
                    rest /= width;
                    let x = ci[a] as isize + off;
                    let m = ncell[a] as isize;
                    if domain.periodic[a] {
                        c[a] = x.rem_euclid(m) as usize;
                    } else if x < 0 || x >= m {
                        valid = false;
                    } else {
                        c[a] = x as usize;
                    }
                }
                if !valid {
                    continue;
                }
                let cell = linear(&c);
                for &j in &sorted[cell_start[cell]..cell_start[cell + 1]] {
                    let d = domain.min_image(positions[j as usize] - qi);
                    if d.norm_squared() < cutoff2 {
                        visit(j);
                    }
                }
            }
        };
        // Pass 1: counts; then the offsets.
        self.start.clear();
        self.start.resize(n_query + 1, 0);
        self.start[1..]
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, c)| for_each_neighbour(i, &mut |_| *c += 1));
        for i in 0..n_query {
            self.start[i + 1] += self.start[i];
        }
        // Pass 2: fill each particle's slot range, then sort it.
        self.index.clear();
        self.index.resize(self.start[n_query], 0);
        let out = SharedSlots(self.index.as_mut_ptr());
        let start = &self.start;
        (0..n_query).into_par_iter().for_each(|i| {
            let (a, b) = (start[i], start[i + 1]);
            // SAFETY: the ranges start[i]..start[i+1] are disjoint and inside `index`
            // (its length is start[n_query]); each is written by one task only, and the
            // fill visits exactly the neighbours pass 1 counted.
            let slots = unsafe { std::slice::from_raw_parts_mut(out.get().add(a), b - a) };
            let mut k = 0;
            for_each_neighbour(i, &mut |j| {
                slots[k] = j;
                k += 1;
            });
            debug_assert_eq!(k, b - a);
            slots.sort_unstable();
        });
        self.index_first_from()?;
        self.cutoff = cutoff;
        Ok(())
    }

    /// Fills [`NeighborList::first_from`] from `start` and `index` (sorted lists).
    pub fn index_first_from(&mut self) -> Result<()> {
        if self.index.len() > u32::MAX as usize {
            return invalid("more than 2^32 neighbour pairs are not supported");
        }
        let n_query = self.len();
        self.first_from.clear();
        self.first_from.resize(self.index.len(), 0);
        let (index, start) = (&self.index, &self.start);
        self.first_from
            .par_chunks_mut(1 << 12)
            .enumerate()
            .for_each(|(c, chunk)| {
                let s0 = c << 12;
                // The owner of slot s0, then of each following slot.
                let mut i = start.partition_point(|&x| x <= s0) - 1;
                for (o, f) in chunk.iter_mut().enumerate() {
                    let s = s0 + o;
                    while start[i + 1] <= s {
                        i += 1;
                    }
                    let k = index[s] as usize;
                    if k < n_query {
                        let list = &index[start[k]..start[k + 1]];
                        *f = (start[k] + list.partition_point(|&j| (j as usize) < i)) as u32;
                    }
                }
            });
        Ok(())
    }
}

/// Reusable buffers of the cell-list build.
#[derive(Clone, Debug, Default)]
pub struct CellScratch {
    cell_of: Vec<u32>,
    cell_start: Vec<usize>,
    fill: Vec<usize>,
    sorted: Vec<u32>,
}

/// The list storage shared by the fill tasks (each writes its own slot range).
#[derive(Clone, Copy)]
struct SharedSlots(*mut u32);
// SAFETY: used only to write disjoint ranges from parallel tasks (see the fill pass).
unsafe impl Send for SharedSlots {}
unsafe impl Sync for SharedSlots {}
impl SharedSlots {
    fn get(self) -> *mut u32 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute<const D: usize>(q: &[Vector<D>], dom: &Domain<D>, r: f64, i: usize) -> Vec<u32> {
        (0..q.len())
            .filter(|&j| dom.min_image(q[j] - q[i]).norm() < r)
            .map(|j| j as u32)
            .collect()
    }

    fn pseudo_random(n: usize, seed: u64) -> impl Iterator<Item = f64> {
        let mut s = seed;
        (0..n).map(move |_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        })
    }

    #[test]
    fn rebuild_reuses_its_storage_and_matches_a_fresh_build() {
        let mut rnd = pseudo_random(2 * 500, 11);
        let q: Vec<Vector<2>> = (0..500)
            .map(|_| Vector::<2>::new(rnd.next().unwrap() * 2.0 - 1.0, rnd.next().unwrap()))
            .collect();
        let dom = Domain::<2>::new(
            Vector::<2>::new(-1.0, 0.0),
            Vector::<2>::new(1.0, 1.0),
            [true, false],
        )
        .unwrap();
        let mut nl = NeighborList::default();
        let mut scratch = CellScratch::default();
        // A larger list first, then smaller ones into the same storage.
        nl.rebuild(&q, 500, &dom, 0.2, &mut scratch).unwrap();
        for (n_query, r) in [(400, 0.12), (500, 0.1)] {
            let moved: Vec<Vector<2>> = q
                .iter()
                .map(|x| dom.wrap(x + Vector::<2>::new(0.013, 0.0)))
                .collect();
            let index_buffer = nl.index.as_ptr();
            let cells_buffer = scratch.sorted.as_ptr();
            nl.rebuild(&moved, n_query, &dom, r, &mut scratch).unwrap();
            assert_eq!(
                index_buffer,
                nl.index.as_ptr(),
                "the lists were reallocated"
            );
            assert_eq!(
                cells_buffer,
                scratch.sorted.as_ptr(),
                "the scratch was reallocated"
            );
            let fresh = NeighborList::build(&moved, n_query, &dom, r).unwrap();
            assert_eq!(nl.start, fresh.start);
            assert_eq!(nl.index, fresh.index);
            assert_eq!(nl.first_from, fresh.first_from);
            for i in (0..n_query).step_by(13) {
                assert_eq!(nl.of(i), brute(&moved, &dom, r, i).as_slice());
            }
        }
    }

    #[test]
    fn matches_brute_force_2d_and_3d_with_periodic_axes() {
        let mut rnd = pseudo_random(3 * 600, 7);
        let q2: Vec<Vector<2>> = (0..400)
            .map(|_| Vector::<2>::new(rnd.next().unwrap() * 2.0 - 1.0, rnd.next().unwrap() * 3.0))
            .collect();
        let dom2 = Domain::<2>::new(
            Vector::<2>::new(-1.0, 0.0),
            Vector::<2>::new(1.0, 3.0),
            [true, false],
        )
        .unwrap();
        let nl = NeighborList::build(&q2, 300, &dom2, 0.17).unwrap();
        for i in 0..300 {
            assert_eq!(nl.of(i), brute(&q2, &dom2, 0.17, i).as_slice());
        }
        // Each pair's walk over its partner's list starts at the partner's first j ≥ i
        // (particles 300.. have no lists: 0).
        for i in 0..300 {
            for s in nl.range(i) {
                let k = nl.index[s] as usize;
                let expect = if k < 300 {
                    let r = nl.range(k);
                    r.clone()
                        .find(|&t| nl.index[t] as usize >= i)
                        .unwrap_or(r.end)
                } else {
                    0
                };
                assert_eq!(nl.first_from[s] as usize, expect, "slot {s} of {i}");
                if k < 300 {
                    assert_eq!(nl.index[nl.first_from[s] as usize] as usize, i);
                }
            }
        }
        let q3: Vec<Vector<3>> = (0..600)
            .map(|_| {
                Vector::<3>::new(
                    rnd.next().unwrap_or(0.5),
                    rnd.next().unwrap_or(0.5),
                    rnd.next().unwrap_or(0.5),
                )
            })
            .collect();
        for periodic in [
            [true, true, true],
            [true, false, true],
            [false, false, false],
        ] {
            let dom3 =
                Domain::<3>::new(Vector::<3>::zeros(), Vector::<3>::repeat(1.0), periodic).unwrap();
            // 0.4 gives 2 cells per periodic axis: exercises the single-cell fallback.
            for r in [0.15, 0.4] {
                let nl = NeighborList::build(&q3, q3.len(), &dom3, r).unwrap();
                for i in (0..600).step_by(7) {
                    assert_eq!(nl.of(i), brute(&q3, &dom3, r, i).as_slice());
                }
            }
        }
    }

    #[test]
    fn rejects_box_too_small_for_radius() {
        let q = vec![Vector::<2>::zeros()];
        let dom =
            Domain::<2>::new(Vector::<2>::zeros(), Vector::<2>::repeat(1.0), [true, true]).unwrap();
        assert!(NeighborList::build(&q, 1, &dom, 0.6).is_err());
    }

    #[test]
    fn a_sparse_set_is_refused_instead_of_a_huge_grid() {
        // Two particles 11.6 km apart along both axes at a 0.025 m radius would need
        // 2.2e11 cells (1.7 TB of offsets); the cap is 2^22 for so few particles.
        let q = vec![Vector::<2>::zeros(), Vector::<2>::repeat(11_600.0)];
        let dom = Domain::<2>::new(
            Vector::<2>::repeat(-1.0),
            Vector::<2>::repeat(1.0),
            [false, false],
        )
        .unwrap();
        let err = NeighborList::build(&q, 2, &dom, 0.025)
            .unwrap_err()
            .to_string();
        assert!(err.contains("too many cells"), "{err}");
        // A cloud with a splash particle a few metres off is still fine.
        let mut q: Vec<Vector<2>> = (0..400)
            .map(|k| Vector::<2>::new((k % 20) as f64 * 0.01, (k / 20) as f64 * 0.01))
            .collect();
        q.push(Vector::<2>::new(30.0, 5.0));
        assert!(NeighborList::build(&q, q.len(), &dom, 0.025).is_ok());
    }
}
