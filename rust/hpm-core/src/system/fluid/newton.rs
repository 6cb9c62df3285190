//! The Newton matrix `A = G M⁻¹ Gᵀ` of the fluid constraints (§2(3)): its sparsity pattern
//! from the neighbour lists, its values (column scatter, and the entry-by-entry merge it is
//! tested against) and its diagonal for Jacobi preconditioning.

use super::model::{FluidModel, Geometry};
use crate::geometry::neighbors::NeighborList;
use crate::linalg::SymmetricMatrix;
use rayon::prelude::*;

/// The sparsity pattern of `G M⁻¹ Gᵀ` (lower triangle by columns), built from the
/// neighbour lists: entry `(j, i)`, `j ≥ i`, exists when `i` and `j` share a fluid neighbour.
/// Only pairs inside the kernel support at the configuration of `geom` count (skin pairs
/// of the neighbour lists are left out).
pub fn newton_pattern<const D: usize>(
    nl: &NeighborList,
    geom: &Geometry<D>,
    n_mobile: usize,
) -> SymmetricMatrix {
    // A few runs of columns in parallel, each into one array of rows: a row is marked when
    // first reached through a common neighbour, so only a column's distinct rows are kept.
    let parts: Vec<(Vec<usize>, Vec<usize>, Vec<usize>)> = (0..n_mobile)
        .into_par_iter()
        .with_min_len(n_mobile.div_ceil(4 * rayon::current_num_threads()).max(1))
        .fold(
            || (vec![usize::MAX; n_mobile], Vec::new(), Vec::new()),
            |(mut mark, mut rows, mut lens), i| {
                let from = rows.len();
                for si in nl.range(i) {
                    let k = nl.index[si] as usize;
                    if k >= n_mobile || (k != i && geom.w[si] == 0.0) {
                        continue;
                    }
                    // The lists are sorted by index: start at the first j ≥ i.
                    for sk in nl.from_slot(si, k) {
                        let j = nl.index[sk] as usize;
                        if j >= n_mobile {
                            break;
                        }
                        if mark[j] != i && (j == k || geom.w[sk] > 0.0) {
                            mark[j] = i;
                            rows.push(j);
                        }
                    }
                }
                rows[from..].sort_unstable();
                debug_assert_eq!(rows.get(from), Some(&i));
                lens.push(rows.len() - from);
                (mark, rows, lens)
            },
        )
        .collect();
    let mut col_ptr = vec![0];
    for &len in parts.iter().flat_map(|p| &p.2) {
        col_ptr.push(col_ptr[col_ptr.len() - 1] + len);
    }
    let row_idx = parts.iter().map(|p| &p.1[..]).collect::<Vec<_>>().concat();
    SymmetricMatrix {
        n: n_mobile,
        diag: col_ptr[..n_mobile].to_vec(),
        values: vec![0.0; row_idx.len()],
        col_ptr,
        row_idx,
    }
}

/// Fills the values of `A = G M⁻¹ Gᵀ` (constraints masked by `active`: an inactive
/// constraint gets an identity row and column, so the pattern never changes).
///
/// Column `i` at a time (columns in parallel): `A_ji = Σ_k (∂g_i/∂q_k)·(∂g_j/∂q_k)/m_k`
/// over the fluid neighbours `k` of `i` (ascending) and their neighbours `j ≥ i` in the
/// pattern (found from the first `j ≥ i` of `k`'s sorted list), accumulated through a
/// row-to-slot map. Each entry receives its terms in ascending `k`, so the values are those
/// of the entry-by-entry merge of the two lists ([`assemble_newton_matrix_by_merge`]) bit
/// for bit, for about an eighth of the work.
pub fn assemble_newton_matrix<const D: usize>(
    model: &FluidModel<D>,
    nl: &NeighborList,
    geom: &Geometry<D>,
    active: &[bool],
    a: &mut SymmetricMatrix,
) {
    let nm = model.n_mobile;
    let n = a.n;
    let col_ptr = &a.col_ptr;
    let row_idx = &a.row_idx;
    // Split the values into one slice per column.
    let mut columns: Vec<(usize, &mut [f64])> = Vec::with_capacity(n);
    let mut rest: &mut [f64] = &mut a.values;
    for c in 0..n {
        let (head, tail) = rest.split_at_mut(col_ptr[c + 1] - col_ptr[c]);
        columns.push((c, head));
        rest = tail;
    }
    columns.par_iter_mut().for_each_init(
        || vec![u32::MAX; n],
        |slot_of, (i, values)| {
            let i = *i;
            let rows = &row_idx[col_ptr[i]..col_ptr[i + 1]];
            values.iter_mut().for_each(|v| *v = 0.0);
            if !active[i] {
                for (v, &j) in values.iter_mut().zip(rows) {
                    *v = if j == i { 1.0 } else { 0.0 };
                }
                return;
            }
            for (s, &j) in rows.iter().enumerate() {
                slot_of[j] = s as u32;
            }
            for si in nl.range(i) {
                let k = nl.index[si] as usize;
                // Skin pairs (outside the support) contribute exact zeros: skip them.
                if k >= nm || (k != i && geom.dw[si] == 0.0) {
                    continue;
                }
                let mk = model.mass[k];
                let gik = if k == i {
                    geom.g_self[i]
                } else {
                    geom.e[si] * (geom.c[i] * mk * geom.dw[si])
                };
                // The lists are sorted by index (walls last): start at the first j ≥ i and
                // stop at the first wall.
                for sk in nl.from_slot(si, k) {
                    let j = nl.index[sk] as usize;
                    if j >= nm {
                        break;
                    }
                    // (A skin pair, outside the support, has f' = 0 and adds an exact zero:
                    // testing for it costs more than the product.)
                    let s = slot_of[j];
                    if s == u32::MAX {
                        continue;
                    }
                    // (∂g_j/∂q_k)/m_k = c_j f'(r_jk) e_jk from k's slot of the pair, whose
                    // unit vector is e_kj = −e_jk exactly.
                    values[s as usize] += if j == k {
                        gik.dot(&geom.g_self[j]) / mk
                    } else {
                        -gik.dot(&geom.e[sk]) * (geom.c[j] * geom.dw[sk])
                    };
                }
            }
            for (v, &j) in values.iter_mut().zip(rows) {
                slot_of[j] = u32::MAX;
                if !active[j] {
                    *v = 0.0;
                }
            }
        },
    );
}

/// The entry-by-entry form of [`assemble_newton_matrix`]: each `A_ji` by a merge walk of
/// the two neighbour lists. Kept as the reference the fast form is tested against.
pub fn assemble_newton_matrix_by_merge<const D: usize>(
    model: &FluidModel<D>,
    nl: &NeighborList,
    geom: &Geometry<D>,
    active: &[bool],
    entry_col: &[u32],
    a: &mut SymmetricMatrix,
) {
    let nm = model.n_mobile;
    let row_idx = &a.row_idx;
    a.values.par_iter_mut().enumerate().for_each(|(s, v)| {
        let i = entry_col[s] as usize;
        let j = row_idx[s];
        if !active[i] || !active[j] {
            *v = if i == j { 1.0 } else { 0.0 };
            return;
        }
        // A_ij = Σ_k (∂g_i/∂q_k)·(∂g_j/∂q_k)/m_k over fluid k in both lists (merge walk).
        let (ri, rj) = (nl.range(i), nl.range(j));
        let (mut si, mut sj) = (ri.start, rj.start);
        let mut acc = 0.0;
        while si < ri.end && sj < rj.end {
            let ki = nl.index[si] as usize;
            let kj = nl.index[sj] as usize;
            if ki < kj {
                si += 1;
            } else if kj < ki {
                sj += 1;
            } else {
                let k = ki;
                if k < nm {
                    let mk = model.mass[k];
                    let gik = if k == i {
                        geom.g_self[i]
                    } else {
                        geom.e[si] * (geom.c[i] * mk * geom.dw[si])
                    };
                    acc += if k == j {
                        gik.dot(&geom.g_self[j]) / mk
                    } else {
                        gik.dot(&geom.e[sj]) * (geom.c[j] * geom.dw[sj])
                    };
                }
                si += 1;
                sj += 1;
            }
        }
        *v = acc;
    });
}

/// `diag(A)_i = Σ_k |∂g_i/∂q_k|²/m_k` (inactive constraints: 1), for Jacobi preconditioning.
pub fn newton_diagonal<const D: usize>(
    model: &FluidModel<D>,
    nl: &NeighborList,
    geom: &Geometry<D>,
    active: &[bool],
    out: &mut [f64],
) {
    let nm = model.n_mobile;
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        if !active[i] {
            *o = 1.0;
            return;
        }
        let mut acc = geom.g_self[i].norm_squared() / model.mass[i];
        for s in nl.range(i) {
            let k = nl.index[s] as usize;
            if k != i && k < nm {
                let g = geom.c[i] * model.mass[k] * geom.dw[s];
                acc += g * g / model.mass[k];
            }
        }
        *o = acc;
    });
}
