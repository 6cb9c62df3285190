//! The tree-parallel forward and backward solves.

use super::*;

fn block<'a, T: SolveScalar>(
    sym: &SymbolicSupernodalCholesky<usize>,
    values: &'a [T],
    s: usize,
) -> MatRef<'a, T> {
    let begin = sym.supernode_begin()[s];
    let end = sym.supernode_end()[s];
    let ncols = end - begin;
    let ptr = sym.col_ptr_for_val();
    let vals = &values[ptr[s]..ptr[s + 1]];
    MatRef::from_column_major_slice(vals, vals.len() / ncols, ncols)
}

/// Forward step of supernode `s`: `x_s ← L_ss⁻¹ x_s`, then `tmp ← L_below x_s` (to be
/// subtracted from the rows of the returned pattern).
fn forward_block<'a, T: SolveScalar>(
    sym: &'a SymbolicSupernodalCholesky<usize>,
    values: &[T],
    s: usize,
    xs: &mut [T],
    tmp: &mut [T],
) -> &'a [usize] {
    let l = block(sym, values, s);
    let size = l.ncols();
    let pattern = sym.supernode(s).pattern();
    let (l_top, l_bot) = l.split_at_row(size);
    let mut xt = MatMut::from_column_major_slice_mut(xs, size, 1);
    solve_lower_triangular_in_place(l_top, xt.as_mut(), Par::Seq);
    matmul(
        MatMut::from_column_major_slice_mut(&mut tmp[..pattern.len()], pattern.len(), 1),
        Accum::Replace,
        l_bot,
        xt.as_ref(),
        T::ONE,
        Par::Seq,
    );
    pattern
}

/// Backward step of supernode `s`, with `tmp` holding `x` at its pattern rows:
/// `x_s ← L_ssᵀ⁻¹ (x_s − L_belowᵀ tmp)`.
fn backward_block<T: SolveScalar>(
    sym: &SymbolicSupernodalCholesky<usize>,
    values: &[T],
    s: usize,
    xs: &mut [T],
    tmp: &[T],
) {
    let l = block(sym, values, s);
    let size = l.ncols();
    let np = sym.supernode(s).pattern().len();
    let (l_top, l_bot) = l.split_at_row(size);
    let mut xt = MatMut::from_column_major_slice_mut(xs, size, 1);
    matmul(
        xt.as_mut(),
        Accum::Add,
        l_bot.transpose(),
        MatRef::from_column_major_slice(&tmp[..np], np, 1),
        T::MINUS_ONE,
        Par::Seq,
    );
    solve_upper_triangular_in_place(l_top.transpose(), xt.as_mut(), Par::Seq);
}

impl TreeSolve {
    /// Solves `A x = b` in place, `A = P⁻¹ L Lᵀ P⁻ᵀ` with `perm` = (forward, inverse), in
    /// the precision of `values` (`f64`, or an `f32` copy of the factor's values).
    pub fn solve_in_place<T: SolveScalar>(
        &mut self,
        sym: &SymbolicSupernodalCholesky<usize>,
        values: &[T],
        perm: Option<(&[usize], &[usize])>,
        rhs: &mut [f64],
    ) {
        let n = rhs.len();
        let mut scr = std::mem::take(T::scratch(self));
        scr.x.resize(n, T::default());
        match perm {
            Some((fwd, _)) => {
                for (xi, &f) in scr.x.iter_mut().zip(fwd) {
                    *xi = T::from_f64(rhs[f]);
                }
            }
            None => {
                for (xi, &r) in scr.x.iter_mut().zip(rhs.iter()) {
                    *xi = T::from_f64(r);
                }
            }
        }
        self.forward(sym, values, &mut scr);
        self.backward(sym, values, &mut scr);
        match perm {
            Some((_, inv)) => {
                for (r, &i) in rhs.iter_mut().zip(inv) {
                    *r = scr.x[i].to_f64();
                }
            }
            None => {
                for (r, &x) in rhs.iter_mut().zip(&scr.x) {
                    *r = x.to_f64();
                }
            }
        }
        *T::scratch(self) = scr;
    }

    fn forward<T: SolveScalar>(
        &self,
        sym: &SymbolicSupernodalCholesky<usize>,
        values: &[T],
        scr: &mut SolveScratch<T>,
    ) {
        let top_index = &self.top_index;
        let x = &mut scr.x;
        // Pieces, in parallel; each writes its own columns and its own top buffer.
        run_pieces(&self.pieces, &mut scr.pieces, x, 0, &|piece, ps, xl| {
            ps.top.iter_mut().for_each(|v| *v = T::default());
            let c0 = piece.cols.start;
            for s in piece.sn.clone() {
                let pattern = forward_block(sym, values, s, &mut xl[cols(sym, s, c0)], &mut ps.tmp);
                for (&r, &t) in pattern.iter().zip(&ps.tmp) {
                    if piece.cols.contains(&r) {
                        xl[r - c0] -= t;
                    } else {
                        ps.top[top_index[r] as usize] += t;
                    }
                }
            }
        });
        for ps in &scr.pieces {
            for (&c, &v) in self.top_cols.iter().zip(&ps.top) {
                x[c] -= v;
            }
        }
        for &s in &self.top {
            let pattern = forward_block(sym, values, s, &mut x[cols(sym, s, 0)], &mut scr.top_tmp);
            for (&r, &t) in pattern.iter().zip(&scr.top_tmp) {
                x[r] -= t;
            }
        }
    }

    fn backward<T: SolveScalar>(
        &self,
        sym: &SymbolicSupernodalCholesky<usize>,
        values: &[T],
        scr: &mut SolveScratch<T>,
    ) {
        let x = &mut scr.x;
        for &s in self.top.iter().rev() {
            let pattern = sym.supernode(s).pattern();
            for (t, &r) in scr.top_tmp.iter_mut().zip(pattern) {
                *t = x[r];
            }
            backward_block(sym, values, s, &mut x[cols(sym, s, 0)], &scr.top_tmp);
        }
        for (v, &c) in scr.top_x.iter_mut().zip(&self.top_cols) {
            *v = x[c];
        }
        let top_index = &self.top_index;
        let top_x = &scr.top_x;
        run_pieces(&self.pieces, &mut scr.pieces, x, 0, &|piece, ps, xl| {
            let c0 = piece.cols.start;
            for s in piece.sn.clone().rev() {
                let pattern = sym.supernode(s).pattern();
                for (t, &r) in ps.tmp.iter_mut().zip(pattern) {
                    *t = if piece.cols.contains(&r) {
                        xl[r - c0]
                    } else {
                        top_x[top_index[r] as usize]
                    };
                }
                backward_block(sym, values, s, &mut xl[cols(sym, s, c0)], &ps.tmp);
            }
        });
    }
}
