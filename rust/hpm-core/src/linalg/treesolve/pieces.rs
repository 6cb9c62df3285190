//! The schedule: the supernodal elimination tree cut into independent pieces and the
//! sequential top above them, with the scratch each needs ([`TreeSolve::new`]).

use super::*;

impl TreeSolve {
    /// The schedule for `sym`; `None` when the tree offers no independent pieces.
    pub fn new(sym: &SymbolicSupernodalCholesky<usize>) -> Option<Self> {
        let ns = sym.n_supernodes();
        let n = sym.nrows();
        if ns < 2 {
            return None;
        }
        let begin = sym.supernode_begin();
        let end = sym.supernode_end();
        let mut sn_of_col = vec![0usize; n];
        for s in 0..ns {
            for c in begin[s]..end[s] {
                sn_of_col[c] = s;
            }
        }
        // Supernodal elimination tree: the parent holds the first row below the block.
        let mut parent = vec![usize::MAX; ns];
        let mut work = vec![0.0f64; ns];
        let ptr = sym.col_ptr_for_val();
        for s in 0..ns {
            work[s] = (ptr[s + 1] - ptr[s]) as f64;
            if let Some(&r) = sym.supernode(s).pattern().iter().min() {
                let p = sn_of_col[r];
                if p <= s {
                    return None; // not a postordered tree
                }
                parent[s] = p;
            }
        }
        // Subtree work and first supernode (in postorder a subtree is the range first..=s).
        let mut subtree = work.clone();
        let mut first: Vec<usize> = (0..ns).collect();
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); ns];
        for s in 0..ns {
            if parent[s] != usize::MAX {
                let p = parent[s];
                subtree[p] += subtree[s];
                first[p] = first[p].min(first[s]);
                children[p].push(s);
            }
        }
        let total: f64 = work.iter().sum();
        let limit = PIECE_SHARE * total;
        let mut candidates: Vec<usize> = (0..ns).filter(|&s| parent[s] == usize::MAX).collect();
        let mut top = Vec::new();
        // Split the heaviest splittable subtree until every piece is light enough.
        while let Some((k, &c)) = candidates
            .iter()
            .enumerate()
            .filter(|(_, &c)| subtree[c] > limit && !children[c].is_empty())
            .max_by(|a, b| subtree[*a.1].total_cmp(&subtree[*b.1]).then(b.1.cmp(a.1)))
        {
            candidates.swap_remove(k);
            top.push(c);
            candidates.extend_from_slice(&children[c]);
        }
        if top.is_empty() || candidates.len() < 2 {
            return None;
        }
        candidates.sort_unstable();
        let mut pieces = Vec::with_capacity(candidates.len());
        for &c in &candidates {
            let sn = first[c]..c + 1;
            let cols = begin[sn.start]..end[c];
            pieces.push(Piece { sn, cols });
        }
        // The pieces and the top must partition the supernodes.
        let mut covered = vec![false; ns];
        for p in &pieces {
            for s in p.sn.clone() {
                if covered[s] {
                    return None;
                }
                covered[s] = true;
            }
        }
        for &s in &top {
            if covered[s] {
                return None;
            }
            covered[s] = true;
        }
        if !covered.iter().all(|&c| c) {
            return None;
        }
        top.sort_unstable();
        let mut top_index = vec![u32::MAX; n];
        let mut top_cols = Vec::new();
        for &s in &top {
            for c in begin[s]..end[s] {
                top_index[c] = top_cols.len() as u32;
                top_cols.push(c);
            }
        }
        // Everything below a piece's blocks lies in the piece or in the top.
        for p in &pieces {
            for s in p.sn.clone() {
                for &r in sym.supernode(s).pattern() {
                    if !p.cols.contains(&r) && top_index[r] == u32::MAX {
                        return None;
                    }
                }
            }
        }
        let max_pattern = (0..ns)
            .map(|s| sym.supernode(s).pattern().len())
            .max()
            .unwrap_or(0);
        let scratch = vec![
            PieceScratch {
                top: vec![0.0; top_cols.len()],
                tmp: vec![0.0; max_pattern],
            };
            pieces.len()
        ];
        // Who updates whom: d updates s when d's pattern holds a column of s.
        let mut lists: Vec<Vec<usize>> = vec![Vec::new(); ns];
        // The largest update product each supernode receives (sizes the pieces' buffers).
        let mut update_of = vec![0usize; ns];
        for d in 0..ns {
            let pattern = sym.supernode(d).pattern();
            let mut last = usize::MAX;
            for (k, &r) in pattern.iter().enumerate() {
                let t = sn_of_col[r];
                if t != last {
                    lists[t].push(d);
                    last = t;
                    let mid = pattern[k..].partition_point(|&x| x < end[t]);
                    update_of[t] = update_of[t].max((pattern.len() - k) * mid);
                }
            }
        }
        let mut updaters_ptr = Vec::with_capacity(ns + 1);
        let mut updaters = Vec::new();
        updaters_ptr.push(0);
        for l in &lists {
            updaters.extend_from_slice(l);
            updaters_ptr.push(updaters.len());
        }
        // Each piece's scratch fits its own supernodes; the top's gathers into `top_update`.
        let mut fscratch: Vec<FactorScratch> = pieces
            .iter()
            .map(|p| {
                let update = p.sn.clone().map(|s| update_of[s]).max().unwrap_or(0);
                let width = p.sn.clone().map(|s| end[s] - begin[s]).max().unwrap_or(0);
                FactorScratch::new(n, update, width, max_pattern)
            })
            .collect();
        let top_width = top.iter().map(|&s| end[s] - begin[s]).max().unwrap_or(0);
        fscratch.push(FactorScratch::new(n, 0, top_width.min(NB), 0));
        let pieces_len = pieces.len();
        let top_rows = top
            .iter()
            .map(|&s| end[s] - begin[s] + sym.supernode(s).pattern().len())
            .max()
            .unwrap_or(0);
        let top_update = (0..top_width.div_ceil(NB))
            .map(|_| {
                (
                    UpdateBuf::new(top_rows * NB),
                    Vec::with_capacity(max_pattern),
                )
            })
            .collect();
        Some(Self {
            pieces,
            top,
            top_index,
            s64: SolveScratch {
                pieces: scratch,
                top_tmp: vec![0.0; max_pattern],
                top_x: vec![0.0; top_cols.len()],
                x: vec![0.0; n],
            },
            s32: None,
            top_cols,
            updaters_ptr,
            updaters,
            fscratch,
            top_update,
            assembly_ptr: vec![0; ns + 1],
            assembly: Vec::new(),
            results: vec![Ok(()); pieces_len],
        })
    }
}
