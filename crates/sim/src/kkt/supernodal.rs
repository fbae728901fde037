//! Supernodal LDLᵀ of the quasi-definite KKT matrix, planned once per model.
//!
//! The same elimination as [`Scheduled`](super::scheduled::Scheduled) (its order,
//! the same up-looking row-by-row LDLᵀ, the same sign-based regularisation of the
//! pivots), with the columns of L grouped into *supernodes*: runs of consecutive
//! columns j, j + 1, … where each is the elimination-tree parent of the one before.
//! The fundamental ones also share the pattern of L below the run (no single-child
//! condition is needed for an up-looking factorisation): a control point's x, y and z
//! columns form one, and so do the dense trailing columns of the globe and the slide
//! coordinate. Then a supernode joins its parent when that one starts right after it,
//! while the join is at most [`JOIN_MAX_WIDTH`] wide and does not add to the modelled
//! work (`relaxed_supernodes`, as CHOLMOD's relaxed supernodes): the zeros of L this
//! stores cost less than the supernode updates it saves. On the plant's matrix as it
//! was when this was measured (337 rows, in the order with named dual-row
//! predecessors, `kkt.rs`; the matrix now has 345 rows and 49 joined supernodes) that
//! took 70 supernodes (1 to 13 wide) to 48 and the supernode updates of the factorisation from 855 to 655, for
//! 8 % more stored values and 13 % more multiply–adds (22.2k). In the order before
//! (71 → 43 supernodes, 849 → 606 updates) it took the factorisation and solves to
//! about 0.9× the instructions.
//!
//! Each supernode of width w with b rows below it is stored as one dense row-major block
//! of (w + b) × w values: its own unit lower triangle, then the b rows below. Every
//! update then reads one row index for w multiply–adds instead of one per multiply–add
//! (an up-looking row of L consumes a whole supernode at a time: a small dense triangular
//! solve, then one dot product of length w per row below), and the solves sweep the
//! same blocks. Which columns, rows and storage positions each row of L touches is
//! planned in [`Supernodal::new`]; nothing symbolic is left for the step. Every width
//! up to 16 has its own kernel with the width a constant, and so has every row inside
//! a supernode up to its column 15 (the loops unroll: on the plant's matrix, whose
//! fundamental supernodes were 1 to 13 wide, this took the factorisation to about 0.77×
//! and the solves to about 0.9× the time of kernels unrolled up to width 4 only); wider
//! supernodes take the generic ones.
//!
//! The arithmetic is the scheduled factorisation's, regrouped (dot products instead of
//! axpys), so the two agree to rounding; `kkt.rs` tests both against a dense solve.
//!
//! Measured and not kept (2026-12-18): the same arithmetic right-looking, one supernode
//! at a time. Each supernode factored its own block in place, then subtracted its
//! update from the rows below it at planned positions in the later blocks. The blocks
//! started from A scattered into them, and the rest of the pattern from zero runs.
//! That removes the per-row and per-item work of the up-looking loop, and the result
//! was bit for bit the same (checked on every factorisation of the test suite). On the
//! plant's matrix it took 147k instructions per factorisation against 180k, but more
//! time: a median of 14.4 µs against 13.8 µs over 10 alternating runs. Its updates are
//! read–modify–writes scattered over the 41 kB of blocks; the up-looking ones go to the
//! dense row vector, which stays in L1. Four-row vector updates of that variant, from
//! a column-major copy of the rows below, did not vectorise (166k instructions).
//!
//! Measured and not kept (2026-12-22; instructions per step of the `step_with_innervation`
//! hold by callgrind, whose totals were 662.6k with the code here; both variants gave
//! bit for bit the same states):
//! - The rows of one supernode t factored together, one lane each (`[f64; 4/8/16]` work
//!   rows): a row's entries of L before t depend only on its row of A and the rows of L
//!   before t, so the rows of t can go through the union of the supernodes they meet
//!   side by side, with only t's own triangle row by row. 272k instructions per
//!   factorisation against 186k, and the hold's step took 72 µs against 64 µs: the
//!   supernodes are 1 to 13 wide, so most lanes are padding, every lane does the
//!   union's work, and the scattered stores of each lane's entries and the lane-indexed
//!   scatter of A cost more than the per-row items they replace.
//! - The rows below each supernode stored by columns, so that the factorisation's dot
//!   products run four rows side by side. 272k instructions per factorisation, and the
//!   solves' strided reads, each with its bounds check, took the multi-right-hand-side
//!   sweep from 73k to 93k and the single one from 34k to 57k (step: 791k).
//!
//! Measured and not kept (2026-12-24): each supernode's unit triangle stored as its
//! inverse X = L₁₁⁻¹, so that the triangular solves of the factorisation's rows below a
//! supernode and of both sweeps become products with X, whose rows are independent (no
//! chain of dependent substitutions). A row inside the supernode then also forms its row
//! of X, X(c, u) = −(l_u + Σ_{u<t<c} l_t·X(t, u)): about Σ w³/6 ≈ 5k more multiply–adds
//! per factorisation. The same solutions to rounding (the `kkt.rs` tests passed). On the
//! bench's settled hold (minimum over 200 batches of 50 calls, two binaries alternating,
//! three runs each): single solve 3.90–3.94 → 2.91–3.02 µs, four-lane pass 7.54–7.93 →
//! 6.30–6.58 µs, but factorisation 14.3–14.8 → 17.5–18.8 µs, so the innervation step
//! (one of each) about 1.3 µs slower. The factorisation is bound by its instruction
//! count, not by the substitutions' latency: callgrind counts about 194k instructions
//! per factorisation for its 22.2k multiply–adds, 29k of them scattering A's rows into
//! the work vector (about nine per entry, two of them bounds checks) and about 34k
//! slice indexing and bounds checks elsewhere, which safe Rust keeps for indices read
//! from the plan (the workspace forbids `unsafe`).
//!
//! Measured and not kept (2026-12-24, later; callgrind instructions per step of the
//! same hold, 654.8k with the code here):
//! - Skipping a row's item when its entries in the supernode's columns are all zero
//!   (an inactive contact row has zero coefficients, 18 of the hold's 68 rows): only 24
//!   of the 678 items of a factorisation were zero, about 5 % of its multiply–adds, and
//!   the test on every item cost more than they did (660.4k).
//! - Starting each right-hand side of the four-lane sweep at its first nonzero
//!   supernode, the dense guess alone until the adjoint unit vectors join at the globe's
//!   rows (supernode 41 of 49; what it skips is products with zeros): the same 654.8k
//!   instructions, since the four lanes are one AVX2 vector and cost what one lane does.
//!
//! Measured and not kept (2026-12-25): the dot products of the rows below a supernode
//! (the factorisation's [`Block::row`] and the single-lane forward sweep) as four
//! partial sums, terms u mod 4, added pairwise at the end, so that they could run four
//! products to a vector instead of one dependent chain. The compiler did not make
//! vectors of them: 644.4k instead of 639.8k instructions per innervation step
//! (callgrind, the bench's hold), and the sums' order, hence the last bits, would have
//! changed.
//!
//! Measured and not kept (2026-12-24, evening): fused multiply–adds (`f64::mul_add`) in
//! the factorisation's and both sweeps' kernels, the residual product (`symv.rs`) and the
//! strands' tangent sums. In the x86-64-v3 build they took the innervation step from
//! 654.8k to 615.2k instructions (callgrind), but only 1–2 % of the time: four
//! alternating runs of the step bench gave `step_with_innervation` 56.7 → 55.5 µs at its
//! fastest and `full_step` 49.0 → 48.3 µs as a median; the factorisation alone went 13.6
//! → 12.8 µs. The results change in the last bits (the test suite passed). But where
//! the target has no FMA, `mul_add` is a call to libm's correctly rounded `fma`: a build
//! for plain x86-64 took `full_step` from 61 to 196 µs and the innervation step 3.5×
//! as long. Switching on `cfg(target_feature = "fma")` would keep that build fast, but
//! its numbers would then differ from the v3 build's, which `.cargo/config.toml`
//! promises they do not. Not kept for 2 %. In the same runs, unchecked indexing
//! (`get_unchecked`, with the workspace's `unsafe_code` lint lowered for the trial) in
//! the scatter of A and the rows-below loop of [`Block::row`] took the factorisation
//! from 12.7–13.1 µs to 12.7–13.0 µs: the bounds checks the plan's indices keep are
//! predicted branches, not what bounds the factorisation.
//!
//! Measured and not kept (2026-12-25, callgrind instructions per innervation step of
//! the probe's hold, 603.4k with the code here; both bit for bit the same states):
//! - The D scaling of the sweeps done by each supernode's forward kernel as it stores
//!   its rows (y(f..f + w) ← D⁻¹z) instead of a pass of its own: the separate pass runs
//!   as vectors over all rows, the per-supernode stores do not; the four-lane pass took
//!   0.6k and each single solve about 0.6k more instructions.
//! - The refinement's correction added to x as the single solve scatters its result
//!   back (x[perm[k]] += y_k), instead of a copy in the residual's place and a pass
//!   x += c: the read–modify–write scatter cost what the vector pass did (−0.06k).
//! - The dot products of the rows below a supernode ([`Block::row`], both forward
//!   kernels) started from their first product instead of from 0.0: 596.2k → 593.5k
//!   (factorisation 186.2k → 184.2k). Not the same operations: 0.0 + p is p except
//!   for p = −0.0, so a sum of zeros can change the sign of an exact zero of y (every
//!   nonzero value stays the same, and the four shipped runs above wrote identical
//!   tables), which then depends on the zeros the joined supernodes store.
//!
//! Measured and not kept (2026-12-25, later; callgrind instructions per innervation
//! step of the probe's hold, 591.9k with the code here; all bit for bit the same):
//! - The four-lane sweep's block copies (z and x in and out of y) of the supernodes
//!   wider than 8: each is a call to memcpy (more than 256 bytes), about 52 calls of
//!   64 instructions per step. Split once at row 8 (two inlined copies): sweeps 88.0k
//!   → 87.4k, but the factorisation, which it does not touch, compiled to 0.45k more
//!   (591.9k → 591.7k). Copied row by row inside the substitutions, or in copies of
//!   at most 8 rows (`chunks`), they took as much or 0.8k more.
//! - One kernel number per item, chosen in [`Supernodal::new`], so that the row loop
//!   takes one jump table instead of the width test and two: the factorisation took
//!   198.9k instead of 186.6k.
//! - Slots numbered in the order the factorisation reads A (its row k's entries one
//!   after another), so that the scatter of A reads the values in sequence: the
//!   scatter is about 11 instructions per entry (two of them the position and its
//!   bounds test), at most 9k saved; but the residual product must keep its sums in
//!   the caller's column order (`symv.rs`), so it would then read each value through a
//!   position, about 3 instructions more per entry and product (13k). Not built.
//!
//! Measured and not built (2026-12-25, later): the scatter of A as copies of runs of
//! entries consecutive in both the work vector and the slots. The plant's 3015 entries
//! of A above the diagonal (345 rows) form 1583 such runs, 1146 of them single entries
//! (153 of two, 66 of three, 106 of six): a run's dispatch would cost about what the
//! entries it saves do.

// the fixed-width kernels index small arrays by position on purpose: the loops are over
// const bounds and unroll
#![allow(clippy::needless_range_loop)]

use super::scheduled::{Elimination, PivotFailure, gather, regularised, scatter};

/// Where row k of L meets one supernode (first column `f`, width `w`, block at `base`):
/// its `cols` leading columns (all of them unless k lies inside the supernode), the
/// `n_below` rows below it that come before k (`below[below_at..]`), and the storage
/// position `dst` of L(k, f..f + cols).
#[derive(Clone, Copy, Debug)]
struct Item {
    f: u32,
    w: u16,
    cols: u16,
    below_at: u32,
    n_below: u32,
    base: u32,
    dst: u32,
}

/// The planned supernodal factorisation and its numeric storage.
#[derive(Clone, Debug)]
pub(crate) struct Supernodal {
    /// new index -> original index
    perm: Vec<usize>,
    /// original index -> new index (the inverse of `perm`)
    pos: Vec<usize>,
    /// upper part of A by new column, as in [`Elimination`] (at [`Row::a`])
    a_entries: Vec<(usize, usize)>,
    /// what the factorisation reads per row of L, in elimination order (one record per
    /// row, so that it reads no pointer arrays indexed by the row)
    rows: Vec<Row>,
    /// the supernodes in elimination order, each with where its rows below and its
    /// block are (one record per supernode, so that the sweeps read no pointer arrays)
    sns: Vec<Sn>,
    /// the rows below each supernode, increasing (at [`Sn::below`])
    below: Vec<usize>,
    /// each supernode's block (at [`Sn::blk`]): (w + b) rows of w values
    val: Vec<f64>,
    /// the supernodes each row of L meets, in order (at [`Row::items`])
    items: Vec<Item>,
    /// entries of L below the diagonal (the structural count, as for `Scheduled`)
    nnz: usize,
    /// inverse pivots 1/d
    dinv: Vec<f64>,
    /// dense work vector of the factorisation (zero between uses)
    y: Vec<f64>,
    /// work vector of the single solve
    y1: Vec<[f64; 1]>,
    /// what the regularisation added to each diagonal, by original row
    pert: Vec<f64>,
}

impl Supernodal {
    /// Plans the supernodal factorisation of an analysed pattern, with fundamental
    /// supernodes joined up to `max_join_width` columns wide (0: not joined; the plant
    /// uses [`JOIN_MAX_WIDTH`]).
    ///
    /// # Panics
    /// Never for a pattern analysed by [`Elimination::new`]: the asserts check the
    /// supernode properties that analysis guarantees.
    pub(crate) fn new(e: Elimination, max_join_width: usize) -> Self {
        let n = e.n;
        let first = relaxed_supernodes(&e, max_join_width);
        let n_sn = first.len() - 1;
        let mut sn_of = vec![0usize; n];
        for s in 0..n_sn {
            sn_of[first[s]..first[s + 1]].fill(s);
        }
        // the rows below each supernode: the pattern of its last column
        let mut below_lists: Vec<Vec<usize>> = vec![Vec::new(); n_sn];
        for (k, row) in e.rows.iter().enumerate() {
            for &i in row {
                let s = sn_of[i];
                if i + 1 == first[s + 1] {
                    below_lists[s].push(k);
                }
            }
        }
        let mut b_ptr = vec![0usize; n_sn + 1];
        let mut v_ptr = vec![0usize; n_sn + 1];
        for s in 0..n_sn {
            let w = first[s + 1] - first[s];
            assert_eq!(below_lists[s].len(), e.count[first[s + 1] - 1]);
            b_ptr[s + 1] = b_ptr[s] + below_lists[s].len();
            v_ptr[s + 1] = v_ptr[s] + (w + below_lists[s].len()) * w;
        }
        let below: Vec<usize> = below_lists.concat();
        // row plans: the supernodes each row pattern meets, in order; a row meets every
        // column of a supernode it meets before it (the columns its pattern lacks are
        // the amalgamation's explicit zeros)
        let mut row_ptr = vec![0usize; n + 1];
        let mut items = Vec::new();
        for (k, row) in e.rows.iter().enumerate() {
            let mut q = 0;
            while q < row.len() {
                let s = sn_of[row[q]];
                let (f, w) = (first[s], first[s + 1] - first[s]);
                while q < row.len() && sn_of[row[q]] == s {
                    q += 1;
                }
                let item = if k >= f + w {
                    let pos = below_lists[s]
                        .binary_search(&k)
                        .expect("row k lies below the supernode it meets");
                    Item {
                        f: narrow(f),
                        w: narrow(w),
                        cols: narrow(w),
                        below_at: narrow(b_ptr[s]),
                        n_below: narrow(pos),
                        base: narrow(v_ptr[s]),
                        dst: narrow(v_ptr[s] + (w + pos) * w),
                    }
                } else {
                    Item {
                        f: narrow(f),
                        w: narrow(w),
                        cols: narrow(k - f),
                        below_at: narrow(b_ptr[s]),
                        n_below: 0,
                        base: narrow(v_ptr[s]),
                        dst: narrow(v_ptr[s] + (k - f) * w),
                    }
                };
                items.push(item);
            }
            row_ptr[k + 1] = items.len();
        }
        let nnz = e.len();
        let rows = (0..n)
            .map(|k| Row {
                a: e.a_ptr[k]..e.a_ptr[k + 1],
                items: row_ptr[k]..row_ptr[k + 1],
                diag: e.a_diag[k],
                orig: e.perm[k],
                sign: e.sign[k],
            })
            .collect();
        Supernodal {
            val: vec![0.0; v_ptr[n_sn]],
            dinv: vec![0.0; n],
            y: vec![0.0; n],
            y1: vec![[0.0]; n],
            pert: vec![0.0; n],
            pos: super::positions(&e.perm),
            perm: e.perm,
            rows,
            a_entries: e.a_entries,
            sns: (0..n_sn)
                .map(|s| Sn {
                    f: first[s],
                    w: first[s + 1] - first[s],
                    below: b_ptr[s]..b_ptr[s + 1],
                    blk: v_ptr[s]..v_ptr[s + 1],
                })
                .collect(),
            below,
            items,
            nnz,
        }
    }

    /// The elimination order: new position -> original row.
    pub(crate) fn perm(&self) -> &[usize] {
        &self.perm
    }

    /// Entries of L below the diagonal.
    pub(crate) fn len(&self) -> usize {
        self.nnz
    }

    /// The pivot d of elimination step `k` (regularised), as factored.
    #[cfg(test)]
    pub(crate) fn pivot(&self, k: usize) -> f64 {
        1.0 / self.dinv[k]
    }

    /// The width of each supernode, in elimination order.
    #[cfg(test)]
    pub(crate) fn widths(&self) -> Vec<usize> {
        self.sns.iter().map(|s| s.w).collect()
    }

    /// Factors the matrix whose upper-CSC values are `values`, with `static_delta`
    /// subtracted from every dual diagonal and the dynamic regularisation of
    /// [`Scheduled::factor`](super::scheduled::Scheduled::factor).
    pub(crate) fn factor(
        &mut self,
        values: &[f64],
        static_delta: f64,
        eps: f64,
        delta: f64,
    ) -> Result<(), PivotFailure> {
        let (y, val, dinv) = (&mut self.y, &mut self.val, &mut self.dinv);
        for (k, row) in self.rows.iter().enumerate() {
            for &(i, p) in &self.a_entries[row.a.clone()] {
                y[i] = values[p];
            }
            let mut dk = values[row.diag];
            for it in &self.items[row.items.clone()] {
                let (f, w, c) = (it.f as usize, usize::from(it.w), usize::from(it.cols));
                let below_at = it.below_at as usize;
                // the rows read (before k) all lie before row k's own storage
                let (head, tail) = val.split_at_mut(it.dst as usize);
                let blk = Block {
                    f,
                    blk: &head[it.base as usize..],
                    below: &self.below[below_at..below_at + it.n_below as usize],
                    dinv: &dinv[f..f + c],
                };
                let out = &mut tail[..c];
                // a row below the supernode gets the kernel unrolled for its width (up to
                // 16); a row inside one, or below a wider one, the generic kernel
                dk -= if c == w {
                    with_const!(w, W => blk.row::<W>(y, out), _ => blk.row_any(w, y, out);
                        1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
                } else {
                    with_const!(c, C => blk.row_inside::<C>(w, y, out), _ => blk.row_any(w, y, out);
                        1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
                };
            }
            if !dk.is_finite() {
                // leave the work vector clean for the next factorisation
                y.fill(0.0);
                return Err(PivotFailure { row: row.orig });
            }
            let dk_reg = regularised(dk, row.sign, static_delta, eps, delta);
            self.pert[row.orig] = dk_reg - dk;
            dinv[k] = 1.0 / dk_reg;
        }
        Ok(())
    }

    /// As [`Scheduled::perturbation`](super::scheduled::Scheduled::perturbation).
    pub(crate) fn perturbation(&self) -> &[f64] {
        &self.pert
    }

    /// Solves L D Lᵀ x = b in place (original ordering in and out).
    pub(crate) fn solve_in_place(&mut self, x: &mut [f64]) {
        let mut y = std::mem::take(&mut self.y1);
        for (yi, &old) in y.iter_mut().zip(&self.perm) {
            *yi = [x[old]];
        }
        self.sweep(&mut y);
        for (yi, &old) in y.iter().zip(&self.perm) {
            x[old] = yi[0];
        }
        self.y1 = y;
    }

    /// Solves L D Lᵀ X = B in place for `M` right-hand sides at once (original
    /// ordering), one pass over L for all of them, the `M` values of each row side by
    /// side in `work` (resized to n, allocating only the first time). The first `U` are
    /// the unit vectors e_{units[c]}, set straight into the work rows: those vectors are
    /// not read (each must have n entries; they get their solutions).
    pub(crate) fn solve_many_in_place<const M: usize, const U: usize>(
        &self,
        units: [usize; U],
        xs: &mut [Vec<f64>; M],
        work: &mut Vec<[f64; M]>,
    ) {
        gather::<M, U>(&self.perm, xs, work);
        for (c, &k) in units.iter().enumerate() {
            work[self.pos[k]][c] = 1.0;
        }
        self.sweep(work);
        scatter(&self.perm, work, xs);
    }

    /// Supernode `sn`: its first column, width, rows below and block.
    #[inline(always)]
    fn supernode<'a>(&'a self, sn: &Sn) -> (usize, usize, &'a [usize], &'a [f64]) {
        let below = &self.below[sn.below.clone()];
        (sn.f, sn.w, below, &self.val[sn.blk.clone()])
    }

    /// L D Lᵀ X = B on the permuted right-hand sides, `M` per row, in place.
    fn sweep<const M: usize>(&self, y: &mut [[f64; M]]) {
        // L Z = B, one supernode at a time, then D W = Z
        for sn in &self.sns {
            let (f, w, below, blk) = self.supernode(sn);
            with_const!(w, W => forward::<W, M>(f, below, blk, y),
                _ => forward_any::<M>(w, f, below, blk, y);
                1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
        }
        for (yj, dj) in y.iter_mut().zip(&self.dinv) {
            for v in yj.iter_mut() {
                *v *= dj;
            }
        }
        // Lᵀ X = W, supernodes in reverse
        for sn in self.sns.iter().rev() {
            let (f, w, below, blk) = self.supernode(sn);
            with_const!(w, W => backward::<W, M>(f, below, blk, y),
                _ => backward_any::<M>(w, f, below, blk, y);
                1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
        }
    }
}

/// The forward sweep through one supernode of width `W` at column `f` (block `blk`,
/// rows `below` under it): z ← L₁₁⁻¹ y(f..f + W), then y_r −= L(r, f..) · z.
#[inline(always)]
fn forward<const W: usize, const M: usize>(
    f: usize,
    below: &[usize],
    blk: &[f64],
    y: &mut [[f64; M]],
) {
    // (the triangle cut to its W·W values first, so that its constant indices need no
    // bounds test each)
    let (tri, rows) = blk.split_at(W * W);
    let mut z = [[0.0; M]; W];
    z.copy_from_slice(&y[f..f + W]);
    for t in 1..W {
        for u in 0..t {
            for c in 0..M {
                z[t][c] -= tri[t * W + u] * z[u][c];
            }
        }
    }
    y[f..f + W].copy_from_slice(&z);
    for (&r, l) in below.iter().zip(rows.chunks_exact(W)) {
        let mut s = [0.0; M];
        for u in 0..W {
            for c in 0..M {
                s[c] += l[u] * z[u][c];
            }
        }
        for c in 0..M {
            y[r][c] -= s[c];
        }
    }
}

/// [`forward`] for any width.
fn forward_any<const M: usize>(
    w: usize,
    f: usize,
    below: &[usize],
    blk: &[f64],
    y: &mut [[f64; M]],
) {
    let (lo, hi) = y.split_at_mut(f + w);
    let z = &mut lo[f..];
    for t in 1..w {
        let mut acc = z[t];
        for (lv, zu) in blk[t * w..t * w + t].iter().zip(&z[..t]) {
            for c in 0..M {
                acc[c] -= lv * zu[c];
            }
        }
        z[t] = acc;
    }
    for (&r, l) in below.iter().zip(blk[w * w..].chunks_exact(w)) {
        let yr = &mut hi[r - f - w];
        for (lv, zu) in l.iter().zip(z.iter()) {
            for c in 0..M {
                yr[c] -= lv * zu[c];
            }
        }
    }
}

/// The backward sweep through one supernode of width `W`: x(f..f + W) −= Σ_r L(r, f..)ᵀ
/// y_r over the rows below, then x ← L₁₁⁻ᵀ x.
#[inline(always)]
fn backward<const W: usize, const M: usize>(
    f: usize,
    below: &[usize],
    blk: &[f64],
    y: &mut [[f64; M]],
) {
    // (the triangle cut first, as in `forward`)
    let (tri, rows) = blk.split_at(W * W);
    let mut x = [[0.0; M]; W];
    x.copy_from_slice(&y[f..f + W]);
    for (&r, l) in below.iter().zip(rows.chunks_exact(W)) {
        let yr = y[r];
        for u in 0..W {
            for c in 0..M {
                x[u][c] -= l[u] * yr[c];
            }
        }
    }
    for t in (0..W).rev() {
        for u in t + 1..W {
            for c in 0..M {
                x[t][c] -= tri[u * W + t] * x[u][c];
            }
        }
    }
    y[f..f + W].copy_from_slice(&x);
}

/// [`backward`] for any width.
fn backward_any<const M: usize>(
    w: usize,
    f: usize,
    below: &[usize],
    blk: &[f64],
    y: &mut [[f64; M]],
) {
    let (lo, hi) = y.split_at_mut(f + w);
    let x = &mut lo[f..];
    for (&r, l) in below.iter().zip(blk[w * w..].chunks_exact(w)) {
        let yr = hi[r - f - w];
        for (xu, lv) in x.iter_mut().zip(l) {
            for c in 0..M {
                xu[c] -= lv * yr[c];
            }
        }
    }
    for t in (0..w.saturating_sub(1)).rev() {
        let mut acc = x[t];
        for u in t + 1..w {
            let lv = blk[u * w + t];
            for c in 0..M {
                acc[c] -= lv * x[u][c];
            }
        }
        x[t] = acc;
    }
}

/// `$body` with the constant `$n` set to the value of `$v` when that is one of the listed
/// literals, so that the kernel `$body` calls is instantiated (and its loops unrolled)
/// for it; `$fallback` for any other value.
macro_rules! with_const {
    ($v:expr, $n:ident => $body:expr, _ => $fallback:expr; $($lit:literal)*) => {
        match $v {
            $($lit => {
                const $n: usize = $lit;
                $body
            })*
            _ => $fallback,
        }
    };
}
use with_const;

/// Row k of L as the factorisation reads it: where its entries of A are in
/// `a_entries`, its supernode items in `items`, its diagonal's slot, its original row
/// and its pivot sign (+1 primal, −1 dual).
#[derive(Clone, Debug)]
struct Row {
    a: std::ops::Range<usize>,
    items: std::ops::Range<usize>,
    diag: usize,
    orig: usize,
    sign: f64,
}

/// A supernode: its first column `f` and width `w`, and where its rows below and its
/// block are in [`Supernodal`]'s `below` and `val`.
#[derive(Clone, Debug)]
struct Sn {
    f: usize,
    w: usize,
    below: std::ops::Range<usize>,
    blk: std::ops::Range<usize>,
}

/// One supernode's part in one row k of L: its first column `f`, its block up to row
/// k's own storage (`blk`, the unit lower triangle first, then the rows below), the rows
/// below it that come before k, and its inverse pivots.
struct Block<'a> {
    f: usize,
    blk: &'a [f64],
    below: &'a [usize],
    dinv: &'a [f64],
}

impl Block<'_> {
    /// Row k against a whole supernode of width `W`: z ← L₁₁⁻¹ y(f..f + W), then
    /// y_r −= L(r, f..) · z for each row below before k, then L(k, f + t) = z_t / d_t
    /// into `out`. Returns the update Σ L(k, f + t)·z_t of the pivot and leaves
    /// y(f..f + W) zero.
    #[inline(always)]
    fn row<const W: usize>(&self, y: &mut [f64], out: &mut [f64]) -> f64 {
        let f = self.f;
        let (tri, rows) = self.blk.split_at(W * W);
        let mut z = [0.0; W];
        z.copy_from_slice(&y[f..f + W]);
        for (t, lt) in tri.chunks_exact(W).enumerate().skip(1) {
            for u in 0..t {
                z[t] -= lt[u] * z[u];
            }
        }
        for (&r, l) in self.below.iter().zip(rows.chunks_exact(W)) {
            let mut s = 0.0;
            for u in 0..W {
                s += l[u] * z[u];
            }
            y[r] -= s;
        }
        y[f..f + W].fill(0.0);
        let mut upd = 0.0;
        for ((o, zu), di) in out.iter_mut().zip(z).zip(self.dinv) {
            *o = zu * di;
            upd += *o * zu;
        }
        upd
    }

    /// Row k inside a supernode of width `w`, at its column `C` (0 < C < w): the
    /// supernode's first C columns only, which have no rows below before k; otherwise as
    /// [`Block::row`].
    #[inline(always)]
    fn row_inside<const C: usize>(&self, w: usize, y: &mut [f64], out: &mut [f64]) -> f64 {
        let f = self.f;
        let mut z = [0.0; C];
        z.copy_from_slice(&y[f..f + C]);
        for t in 1..C {
            let lt = &self.blk[t * w..t * w + t];
            for u in 0..t {
                z[t] -= lt[u] * z[u];
            }
        }
        y[f..f + C].fill(0.0);
        let mut upd = 0.0;
        for ((o, zu), di) in out.iter_mut().zip(z).zip(self.dinv) {
            *o = zu * di;
            upd += *o * zu;
        }
        upd
    }

    /// [`Block::row`] for any width `w` and the `out.len()` leading columns (fewer than
    /// w for a row k inside the supernode, which then has no rows below before k).
    fn row_any(&self, w: usize, y: &mut [f64], out: &mut [f64]) -> f64 {
        let (f, c) = (self.f, out.len());
        let (lo, hi) = y.split_at_mut(f + w);
        let z = &mut lo[f..f + c];
        for t in 1..c {
            z[t] -= dot(&self.blk[t * w..t * w + t], &z[..t]);
        }
        // (a row inside the supernode has nothing below before it, nor a block that far)
        let rows = self.blk.get(w * w..).unwrap_or_default();
        for (&r, l) in self.below.iter().zip(rows.chunks_exact(w)) {
            hi[r - f - w] -= dot(l, z);
        }
        let mut upd = 0.0;
        for ((o, zt), di) in out.iter_mut().zip(z.iter_mut()).zip(self.dinv) {
            *o = *zt * di;
            upd += *o * *zt;
            *zt = 0.0;
        }
        upd
    }
}

/// Widest supernode [`Supernodal::new`] builds by joining narrower ones (a fundamental
/// supernode may be wider). Tuned on the plant's matrix in the order before the named
/// dual-row predecessors (`kkt.rs`), with [`JOIN_ITEM_COST`]: its factorisation and
/// solves took 0.90× the instructions of the fundamental supernodes (71 → 43
/// supernodes, 849 → 606 supernode updates), against 0.92× with 16. Timed
/// (one binary, the limit switched, min of 40 to 60 round-robin runs of a steady hold
/// with the QP), 6 to 12 are alike: factorisation 15.4 → 14.3 µs, solves 19.1 → 18.8 µs,
/// the step 67.9 → 66.2 µs; with 16 the solves were slower (20.7 µs).
pub(crate) const JOIN_MAX_WIDTH: usize = 8;

/// What one supernode update of a row of L costs beyond its multiply–adds, in
/// multiply–adds, in the join decision of [`Supernodal::new`] (about what the plant's
/// factorisation took in the order before: 15 µs for 18.5k multiply–adds and 849
/// updates).
const JOIN_ITEM_COST: usize = 30;

/// The supernodes of `e`'s factor, `first[s]..first[s + 1]` the columns of supernode s.
///
/// First the fundamental ones: maximal runs of columns where each is the parent of the
/// one before and the pattern below is shared (column j's pattern is column j + 1's
/// plus row j + 1). Then runs of them are joined, as CHOLMOD's relaxed supernodes are:
/// a supernode joins the next one when its last column's parent is that one's first
/// column, the joined one is at most `max_width` wide, and the factorisation's modelled
/// work does not grow. The pattern below a joined supernode is its last part's (a
/// column's pattern below its parent lies in its parent's), so joining only adds zeros
/// of L to the dense triangle and to the rows below the earlier parts, which the
/// factorisation computes as exact zeros; in exchange each row of L meets fewer
/// supernodes (one update each), and the solves sweep fewer, wider blocks.
fn relaxed_supernodes(e: &Elimination, max_width: usize) -> Vec<usize> {
    let n = e.n;
    let mut fundamental = vec![0usize];
    let mut j = 0;
    while j < n {
        let mut end = j;
        while end + 1 < n && e.parent[end] == end + 1 && e.count[end] == e.count[end + 1] + 1 {
            end += 1;
        }
        fundamental.push(end + 1);
        j = end + 1;
    }
    // the factorisation's work on a supernode of width w with b rows below, in
    // multiply–adds: each row inside it or below it solves with the triangle up to the
    // row (about c(c + 1)/2 for c columns) and takes one dot product of length w for each
    // row below that comes before it; each such update costs JOIN_ITEM_COST more
    let tri = |c: usize| c * (c + 1) / 2;
    let work = |w: usize, b: usize| {
        let inside: usize = (1..w).map(|c| tri(c) + JOIN_ITEM_COST).sum();
        inside + b * (tri(w) + JOIN_ITEM_COST) + w * b * b.saturating_sub(1) / 2
    };
    let mut first = vec![0usize];
    // the first column of the supernode being built
    let mut start = 0usize;
    for part in fundamental.windows(2) {
        let (f, end) = (part[0], part[1]);
        let joins = f > start && e.parent[f - 1] == f && end - start <= max_width && {
            let (b_built, b_part) = (e.count[f - 1], e.count[end - 1]);
            work(end - start, b_part) <= work(f - start, b_built) + work(end - f, b_part)
        };
        if !joins {
            if f > 0 {
                first.push(f);
            }
            start = f;
        }
    }
    first.push(n);
    first
}

/// `v` in the plan's compact index type.
///
/// # Panics
/// For a pattern too large for 32-bit positions (or a supernode wider than 65535), far
/// beyond any orbit model; the plan refuses rather than truncate.
pub(super) fn narrow<T: TryFrom<usize>>(v: usize) -> T {
    T::try_from(v)
        .ok()
        .expect("KKT pattern too large for the plan's 32-bit positions")
}

/// a · b, summed in order.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y)
}
