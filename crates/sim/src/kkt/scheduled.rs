//! Sparse LDLᵀ of the quasi-definite KKT matrix with its whole elimination planned once.
//!
//! The pattern of the plant's KKT matrix never changes (contact rows are switched off by
//! their values, not removed), so everything symbolic is done once per model in
//! [`Scheduled::new`]: the fill-reducing order (faer's AMD, the same as
//! [`KktMethod::Ldlt`](super::KktMethod::Ldlt), with the dual rows that come before all
//! their primal neighbours moved after the first of them, `kkt.rs`), the elimination
//! tree, the pattern of L, and, for every row k, the sorted list of the columns i with
//! L(k,i) ≠ 0 together with the storage position of L(k,i). The numeric factorisation
//! is then Davis's up-looking LDLᵀ with no symbolic work left: for each row a scatter of
//! A(:,k), one sparse axpy per entry of the row pattern, and a division. The solves are
//! two sweeps over L's columns.
//!
//! This is what the generic simplicial factorisation does minus the per-step elimination
//! reach (and the generic dispatch): on the plant's 499 × 499 matrix (every attachment a
//! constraint row) with about 4400 entries in L it was roughly 4× faster (`cargo bench -p
//! sim --bench step`); the default model's matrix is now 345 × 345 (`dofs.rs`). The
//! pivots get the same sign-based dynamic regularisation as faer's LDLᵀ (a pivot whose
//! sign is wrong or whose magnitude is at most ε becomes ±δ), so both factor the same
//! matrix as long as no pivot is replaced (their orders differ, so a replaced pivot can
//! be a different one in each); `kkt.rs` tests them against each other and against a
//! dense solve.

/// The planned factorisation and its numeric storage.
#[derive(Clone, Debug)]
pub(crate) struct Scheduled {
    n: usize,
    /// new index -> original index
    perm: Vec<usize>,
    /// upper part of A by new column: (new row < k, position in the caller's upper-CSC
    /// values), at `a_ptr[k]..a_ptr[k + 1]`
    a_ptr: Vec<usize>,
    a_entries: Vec<(usize, usize)>,
    /// position of each new diagonal in the caller's upper-CSC values
    a_diag: Vec<usize>,
    /// L by columns: rows `l_row[l_ptr[i]..l_ptr[i + 1]]`, increasing
    l_ptr: Vec<usize>,
    l_row: Vec<usize>,
    l_val: Vec<f64>,
    /// row patterns of L: for row k, the columns i (increasing) with L(k,i) ≠ 0 and the
    /// position of L(k,i) in `l_val`, at `r_ptr[k]..r_ptr[k + 1]`
    r_ptr: Vec<usize>,
    r_col: Vec<usize>,
    r_pos: Vec<usize>,
    d: Vec<f64>,
    /// pivot sign of each new row: +1 primal, −1 dual
    sign: Vec<f64>,
    /// dense work vector (zero between uses)
    y: Vec<f64>,
    /// what the regularisation added to each diagonal, by original row
    pert: Vec<f64>,
}

/// The regularised pivot: `static_delta` subtracted from a dual pivot (sign −1), then a
/// pivot d with `sign·d ≤ eps` replaced by `sign·delta`.
///
/// Changing a pivot of an LDLᵀ factorisation as it is computed is the same as changing
/// the matrix's diagonal entry by as much, so the factor is exactly that of A + diag(P),
/// P the difference returned pivot − computed pivot (kept by the factorisations as their
/// `perturbation`, from which the solver knows the first residual without a product).
pub(crate) fn regularised(dk: f64, sign: f64, static_delta: f64, eps: f64, delta: f64) -> f64 {
    let d = if sign < 0.0 { dk - static_delta } else { dk };
    if sign * d <= eps { sign * delta } else { d }
}

/// The `M` right-hand sides `xs` (original order) side by side in `work`, row `k` holding
/// original row `perm[k]` (resized to the dimension, allocating only the first time;
/// every entry is then overwritten, so it is not cleared). Lanes `0..U` are set to zero
/// instead (`xs[..U]` are not read): the supernodal solve's unit right-hand sides.
pub(crate) fn gather<const M: usize, const U: usize>(
    perm: &[usize],
    xs: &[Vec<f64>; M],
    work: &mut Vec<[f64; M]>,
) {
    let n = perm.len();
    work.resize(n, [0.0; M]);
    // every right-hand side cut to the same length n once, so that one test of `old`
    // against n serves all M reads (not one per vector, each with its length reloaded
    // from the Vec): for the four-lane pass 6.9k → 4.9k instructions, and 7.3k → 4.9k
    // for `scatter` (callgrind, the probe's hold, 2026-12-25)
    let xs: [&[f64]; M] = std::array::from_fn(|c| if c < U { &[][..] } else { &xs[c][..n] });
    for (w, &old) in work.iter_mut().zip(perm) {
        for (c, (wc, x)) in w.iter_mut().zip(&xs).enumerate() {
            *wc = if c < U { 0.0 } else { x[old] };
        }
    }
}

/// The inverse of [`gather`]: `work` back into `xs`, original order.
pub(crate) fn scatter<const M: usize>(perm: &[usize], work: &[[f64; M]], xs: &mut [Vec<f64>; M]) {
    let n = perm.len();
    // (as in `gather`: one bounds test per row for all M vectors)
    let mut xs = xs.each_mut().map(|x| &mut x[..n]);
    for (w, &old) in work.iter().zip(perm) {
        for (x, &wc) in xs.iter_mut().zip(w) {
            x[old] = wc;
        }
    }
}

/// A pivot that broke down (non-finite), by its original row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PivotFailure {
    pub row: usize,
}

/// The symbolic analysis both planned factorisations share: A's upper part in the new
/// order, the elimination tree and the row patterns of L (Davis, LDL symbolic).
#[derive(Clone, Debug)]
pub(crate) struct Elimination {
    pub n: usize,
    /// new index -> original index
    pub perm: Vec<usize>,
    /// upper part of A by new column: (new row < k, position in the caller's upper-CSC
    /// values), at `a_ptr[k]..a_ptr[k + 1]`
    pub a_ptr: Vec<usize>,
    pub a_entries: Vec<(usize, usize)>,
    /// position of each new diagonal in the caller's upper-CSC values
    pub a_diag: Vec<usize>,
    /// parent of each column in the elimination tree (`usize::MAX` for a root)
    pub parent: Vec<usize>,
    /// entries of each column of L below the diagonal
    pub count: Vec<usize>,
    /// row patterns of L: for row k, the columns i < k (increasing) with L(k,i) ≠ 0
    pub rows: Vec<Vec<usize>>,
    /// pivot sign of each new row: +1 primal, −1 dual
    pub sign: Vec<f64>,
}

impl Elimination {
    /// Analyses the `n × n` pattern given as upper CSC (`row ≤ col`, every diagonal
    /// present) in the order `perm` (new index -> original). The first `n_p` original
    /// unknowns are primal (pivot sign +1), the rest dual (−1).
    pub(crate) fn new(
        n: usize,
        n_p: usize,
        col_ptr: &[usize],
        row_idx: &[usize],
        perm: Vec<usize>,
    ) -> Self {
        let inv = super::positions(&perm);
        // A's upper part in the new order, by column
        let mut a_diag = vec![usize::MAX; n];
        let mut by_col: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        for j in 0..n {
            for p in col_ptr[j]..col_ptr[j + 1] {
                let (a, b) = (inv[row_idx[p]], inv[j]);
                if a == b {
                    a_diag[a] = p;
                } else {
                    by_col[a.max(b)].push((a.min(b), p));
                }
            }
        }
        let mut a_ptr = vec![0usize; n + 1];
        let mut a_entries = Vec::new();
        for (k, col) in by_col.iter_mut().enumerate() {
            col.sort_unstable();
            a_entries.extend_from_slice(col);
            a_ptr[k + 1] = a_entries.len();
        }

        // elimination tree and row patterns
        let none = usize::MAX;
        let mut parent = vec![none; n];
        let mut flag = vec![none; n];
        let mut rows: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut count = vec![0usize; n];
        for k in 0..n {
            flag[k] = k;
            for &(i0, _) in &a_entries[a_ptr[k]..a_ptr[k + 1]] {
                let mut i = i0;
                while flag[i] != k {
                    if parent[i] == none {
                        parent[i] = k;
                    }
                    rows[k].push(i);
                    count[i] += 1;
                    flag[i] = k;
                    i = parent[i];
                }
            }
            rows[k].sort_unstable();
        }
        let sign = perm
            .iter()
            .map(|&old| if old < n_p { 1.0 } else { -1.0 })
            .collect();
        Elimination {
            n,
            perm,
            a_ptr,
            a_entries,
            a_diag,
            parent,
            count,
            rows,
            sign,
        }
    }

    /// Entries of L below the diagonal.
    pub(crate) fn len(&self) -> usize {
        self.count.iter().sum()
    }
}

impl Scheduled {
    /// Plans the numeric factorisation of an analysed pattern: the pattern of L by
    /// columns and, for every row, the storage positions of its entries.
    pub(crate) fn new(e: Elimination) -> Self {
        let Elimination {
            n,
            perm,
            a_ptr,
            a_entries,
            a_diag,
            count,
            rows,
            sign,
            ..
        } = e;
        let mut l_ptr = vec![0usize; n + 1];
        for i in 0..n {
            l_ptr[i + 1] = l_ptr[i] + count[i];
        }
        let mut fill = l_ptr[..n].to_vec();
        let mut l_row = vec![0usize; l_ptr[n]];
        let mut r_ptr = vec![0usize; n + 1];
        let mut r_col = Vec::with_capacity(l_ptr[n]);
        let mut r_pos = Vec::with_capacity(l_ptr[n]);
        for (k, row) in rows.iter().enumerate() {
            for &i in row {
                let p = fill[i];
                fill[i] += 1;
                l_row[p] = k;
                r_col.push(i);
                r_pos.push(p);
            }
            r_ptr[k + 1] = r_col.len();
        }
        Scheduled {
            n,
            l_val: vec![0.0; l_ptr[n]],
            d: vec![0.0; n],
            y: vec![0.0; n],
            pert: vec![0.0; n],
            perm,
            a_ptr,
            a_entries,
            a_diag,
            l_ptr,
            l_row,
            r_ptr,
            r_col,
            r_pos,
            sign,
        }
    }

    /// The elimination order: new position -> original row.
    pub(crate) fn perm(&self) -> &[usize] {
        &self.perm
    }

    /// Stored entries of L.
    pub(crate) fn len(&self) -> usize {
        self.l_val.len()
    }

    /// Factors the matrix whose upper-CSC values (in the pattern given to
    /// [`Scheduled::new`]) are `values`, with `static_delta` subtracted from every dual
    /// diagonal, and dynamic regularisation: a pivot d with `sign·d ≤ eps` becomes
    /// `sign·delta`.
    pub(crate) fn factor(
        &mut self,
        values: &[f64],
        static_delta: f64,
        eps: f64,
        delta: f64,
    ) -> Result<(), PivotFailure> {
        let y = &mut self.y;
        for k in 0..self.n {
            // scatter the upper part of column k
            for &(i, p) in &self.a_entries[self.a_ptr[k]..self.a_ptr[k + 1]] {
                y[i] = values[p];
            }
            let mut dk = values[self.a_diag[k]];
            // row k of L, one column at a time in increasing order
            for q in self.r_ptr[k]..self.r_ptr[k + 1] {
                let (i, pk) = (self.r_col[q], self.r_pos[q]);
                let yi = y[i];
                y[i] = 0.0;
                // the entries of column i above row k come before position pk
                let start = self.l_ptr[i];
                for (&r, &v) in self.l_row[start..pk].iter().zip(&self.l_val[start..pk]) {
                    y[r] -= v * yi;
                }
                let lki = yi / self.d[i];
                dk -= lki * yi;
                self.l_val[pk] = lki;
            }
            if !dk.is_finite() {
                // leave the work vector clean for the next factorisation
                y.fill(0.0);
                return Err(PivotFailure { row: self.perm[k] });
            }
            let dk_reg = regularised(dk, self.sign[k], static_delta, eps, delta);
            self.pert[self.perm[k]] = dk_reg - dk;
            self.d[k] = dk_reg;
        }
        Ok(())
    }

    /// What the last factorisation's regularisation added to each diagonal entry, by
    /// original row: the factor is exactly that of A + diag(P).
    pub(crate) fn perturbation(&self) -> &[f64] {
        &self.pert
    }

    /// Solves L D Lᵀ x = b in place (original ordering in and out).
    pub(crate) fn solve_in_place(&mut self, x: &mut [f64]) {
        let y = &mut self.y;
        for (yi, &old) in y.iter_mut().zip(&self.perm) {
            *yi = x[old];
        }
        // L z = b, by columns
        for j in 0..self.n {
            let yj = y[j];
            if yj != 0.0 {
                let cols = self.l_ptr[j]..self.l_ptr[j + 1];
                for (&r, &v) in self.l_row[cols.clone()].iter().zip(&self.l_val[cols]) {
                    y[r] -= v * yj;
                }
            }
        }
        // D w = z, then Lᵀ x = w, by columns
        for j in (0..self.n).rev() {
            let cols = self.l_ptr[j]..self.l_ptr[j + 1];
            let mut s = y[j] / self.d[j];
            for (&r, &v) in self.l_row[cols.clone()].iter().zip(&self.l_val[cols]) {
                s -= v * y[r];
            }
            y[j] = s;
        }
        for (yi, &old) in y.iter_mut().zip(&self.perm) {
            x[old] = *yi;
            *yi = 0.0;
        }
    }

    /// Solves L D Lᵀ X = B in place for `M` right-hand sides at once (original
    /// ordering), one pass over L for all of them, the `M` values of each row side by
    /// side in `work` (resized to n, allocating only the first time).
    pub(crate) fn solve_many_in_place<const M: usize>(
        &self,
        xs: &mut [Vec<f64>; M],
        work: &mut Vec<[f64; M]>,
    ) {
        gather::<M, 0>(&self.perm, xs, work);
        // L Z = B, by columns
        for j in 0..self.n {
            let yj = work[j];
            if yj == [0.0; M] {
                continue;
            }
            let cols = self.l_ptr[j]..self.l_ptr[j + 1];
            for (&r, &v) in self.l_row[cols.clone()].iter().zip(&self.l_val[cols]) {
                let yr = &mut work[r];
                for c in 0..M {
                    yr[c] -= v * yj[c];
                }
            }
        }
        // D W = Z, then Lᵀ X = W, by columns
        for j in (0..self.n).rev() {
            let mut s = work[j];
            for v in &mut s {
                *v /= self.d[j];
            }
            let cols = self.l_ptr[j]..self.l_ptr[j + 1];
            for (&r, &v) in self.l_row[cols.clone()].iter().zip(&self.l_val[cols]) {
                let yr = work[r];
                for c in 0..M {
                    s[c] -= v * yr[c];
                }
            }
            work[j] = s;
        }
        scatter(&self.perm, work, xs);
    }
}
