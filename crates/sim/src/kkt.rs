//! Sparse KKT solver for the velocity step (paper Eq. 2, §2.2; DESIGN §4).
//!
//! Solves the symmetric quasi-definite system
//!
//! ```text
//! [ M̃  Gᵀ ] [ Φ⁺ ]   [ r_p ]
//! [ G  −D ] [ −λ ] = [ r_d ]
//! ```
//!
//! with M̃ (`n_p × n_p`) symmetric positive definite, G (`n_d × n_p`) and D ≥ 0 diagonal
//! (usually 0). A constraint row is switched off without changing the pattern by zeroing
//! its G row and setting its D entry to 1: the row then reads `λ_k = r_d,k` (give it
//! `r_d,k = 0`) and decouples from the rest.
//!
//! The sparsity pattern is fixed for the life of a model. [`KktPattern`] collects it once,
//! [`KktPattern::finish`] does the symbolic analysis (AMD ordering for LDLᵀ, COLAMD for LU)
//! and allocates every buffer, and each step only refills the values
//! ([`KktSolver::values_mut`]), calls [`KktSolver::factor`] once and
//! [`KktSolver::solve_in_place`] as many times as there are right-hand sides (the
//! innervation step solves its three adjoint rows and a guess of the velocities in one
//! pass, [`KktSolver::solve_unrefined_many`], then refines the velocities from the guess,
//! [`KktSolver::solve_from_guess`]; DESIGN §5). Solving never refactors, and allocates
//! nothing beyond the multi-RHS scratch the caller owns.
//!
//! # Method
//! - [`KktMethod::Supernodal`] (default) and [`KktMethod::Scheduled`]: sparse LDLᵀ of the
//!   quasi-definite matrix in faer's AMD order with the whole elimination planned once
//!   per model (`kkt/scheduled.rs`, `kkt/supernodal.rs`); the supernodal one stores
//!   runs of columns with a shared pattern as dense blocks, and joins runs that follow
//!   each other in the elimination tree where the zeros this stores cost less than
//!   the updates it saves (relaxed supernodes). AMD puts low-degree dual
//!   rows (sliding points, contacts) first, where their pivot is the bare −δ and L gets
//!   entries of size 1/δ; each such row is moved to just after its first primal
//!   neighbour (`duals_after_a_neighbour`), so that its pivot is −δ minus a Schur
//!   complement. On the plant this took the stored L from 3113 to 3195 entries and
//!   the velocity solves that need a second refinement step from 14 % to 6 % in a
//!   steady hold, 59 % to 52 % in pursuit, 44 % to 37 % in a 20° saccade and 49 % to
//!   25 % in the SOP fixations; the step time in the hold did not grow (min of 15
//!   round-robin runs: 68.3 → 67.5 µs) and the SOP run took 0.96× the time.
//!   The first neighbour's coefficient can still be tiny or zero in the present state
//!   (a small basis weight at the point's u, a normal nearly orthogonal to its axis):
//!   in sampled pursuit steps up to eight dual pivots, in six constraints, were within
//!   10 % of −δ. So a pattern can
//!   name the unknowns a dual row is to follow ([`KktPattern::eliminate_after`]; the
//!   workspace names the control point that carries each constraint point most), and
//!   δ is relative to the mean |M̃ᵢᵢ| instead of the largest (one stiff coordinate
//!   reached 1e3 times the median). With both, the velocity solves that need a second
//!   refinement step went from 52 % to 2 % in pursuit, 37 % to 4 % in a 20° saccade,
//!   25 % to 2 % in SOP, 49 % to 6 % in the innervation maps and 4.6 % to 1.5 % in a
//!   steady hold, for 3.9 % more entries in L (3195 → 3319). The results moved to the
//!   converged ones: with the refinement run to 1e-15 both orders agree with the new
//!   one to 1e-8 relative, where the old one was off by up to 5e-4 relative in the
//!   saccade metrics and 0.0026° in the SOP deviations (its 1e-10·‖b‖∞ residual left
//!   the small components that loose).
//! - [`KktMethod::Ldlt`]: faer's generic sparse LDLᵀ, the reference. All three LDLᵀ
//!   methods regularise alike, as Clarabel and OSQP do: the dual diagonal gets a static
//!   −δ with δ = [`STATIC_REG_REL`] · the mean |M̃ᵢᵢ| (1 if all are 0), and a dynamic
//!   regularisation, with thresholds relative to the largest |M̃ᵢᵢ|, enforces the pivot
//!   signs +1 (primal) / −1 (dual).
//! - [`KktMethod::Lu`]: sparse LU with partial pivoting of the full matrix with the same
//!   static −δ (so a rank-deficient G behaves as with LDLᵀ); about 5× slower
//!   (rust-stack §3), kept as a fallback and for comparison.
//!
//! Every method follows each solve with iterative refinement ([`MIN_REFINEMENT_STEPS`] to
//! [`MAX_REFINEMENT_STEPS`] steps, until [`REFINE_TOL_REL`]) against
//! the exact matrix (the caller's unregularised values, which stay as factored until
//! they are next changed, multiplied with the symmetric upper storage in column groups,
//! `kkt/symv.rs`), which removes
//! the O(δ) error of the regularisation, and then checks the relative residual against
//! [`RESIDUAL_TOL_REL`]: a singular or contradictory system is an error, never a silent
//! wrong answer. The planned factorisations record
//! the diagonal P their regularisation added (they factor K + diag(P) exactly), so their
//! first refinement step takes its residual as P·x instead of a product with K; the
//! product with K that checks the result is never skipped.
//!
//! Measured and not kept (2026-12-22): refinement only where the first solve misses
//! [`REFINE_TOL_REL`]. The first solve's error is about δ relative (residual 5e-10·‖b‖∞
//! in the bench's steady hold; 5e-12 with δ = 1e-12), so a smaller δ would let most
//! solves skip the refinement step. With δ = 1e-12, the refinement only while the
//! residual is above the tolerance, and the innervation rows from forward solves alone
//! (row r of K⁻¹b is (L⁻¹Pe_r)ᵀ D⁻¹ (L⁻¹P b): each muscle's column solved over its own
//! supernodes, the globe rows' part on the 48-column trunk at the root, the velocities
//! at the chosen activations combined from those forward solves before one backward
//! sweep), the hold's `step_with_innervation` took 53.6–54.7 µs against 57.6–59.3 µs
//! (alternating runs) and the SOP deviations came nearer to a run refined to 1e-14
//! (3.4e-7° against 6.6e-6°). But: a first solve accepted at 1e-10·‖b‖∞ let one of the
//! corner points of the 30° saccade test (`fit` objective.rs) diverge at step 596 (the
//! SO trochlea slide; a normwise residual does not see the error of a small component),
//! which one forced refinement step holds; rounding amplified by 1/δ took the random
//! test system's unrefined solves up to 2.8e-7, 2.8e-6 and 2.5e-5 off the dense solution
//! at δ = 1e-10, 1e-11 and 1e-12 (the duplicate-row split 4e-5 instead of 2e-6); at
//! δ = 1e-11, which holds the saccade, 99 % of the pursuit and SOP solves still missed
//! the tolerance (only the bench's hold is that clean); and with contradictory
//! duplicate rows (λ ∼ 1/δ) the normwise rounding floor of the residual check grew past
//! their O(1) residual (a floor per row, 1e3·ε·(|K|·|x|)ᵢ, keeps the error). With δ and
//! the first refinement step as they are, the forward-solve rows (4.8 µs against 7.7 µs
//! for the four-column pass, timed alone) would leave about 0.7 µs per step by those
//! stage timings once the velocities need their own first solve again (not measured as
//! a whole): not kept for some 300 lines.
//!
//! Measured and not kept (2026-12-24): keeping a factorisation for more than one step,
//! as implicit integrators keep a Jacobian, and refining each step's velocity solve
//! against that step's exact K from it. A factor one step old saves the factorisation
//! (about 14 µs), but its first residual then needs a product with K (the P·x shortcut
//! above is exact only for the step's own factor), about 2.4 µs. So it pays only if one
//! refinement step still reaches [`REFINE_TOL_REL`]. A throwaway test counted the steps
//! a first solve of b needs, with factors of every age, along innervation-driven tracks
//! from a settled 10° hold. The steps that took more than one with a one-step-old factor:
//! - 18 of 100 in the steady hold;
//! - all 150 in a 20° refixation, 101 of them four or more.
//!
//! Older factors took more steps. Even the hold's K changes by more than the refinement
//! contracts: the QP's box, at whose top the step linearises the active force, moves
//! with the activation dynamics every step. So only a steady hold could gain, and every
//! moving experiment would lose. The velocities would also depend on the history of
//! refactorisations, and the fit's finite differences would see that.
//!
//! Measured and not built (2026-12-25): a proximal warm start, as OSQP's σ·x_prev term.
//! The regularised factor would solve (K + P) x = b + P·x_prev, x_prev the previous
//! step's solution, so that its first residual is P·(x − x_prev) instead of P·x. A
//! throwaway probe measured both, relative to ‖b‖∞, for every velocity solve of the
//! shipped runs:
//! - pursuit (1500 solves): P·x is at least 1e-9 in 1485; P·(x − x_prev) lies between
//!   1e-15 and 1e-10, 942 of them between 1e-12 and 1e-11;
//! - saccade_20 (2000): P·x 1e-10 to 1e-9 in 1944; P·(x − x_prev) mostly 1e-14 to 1e-12;
//! - sop (43.5k): P·x at least 1e-9 in all but 64; P·(x − x_prev) spread from 1e-16 to
//!   1e-11, 7 above 1e-9.
//!
//! So the first solve would mostly meet [`REFINE_TOL_REL`] (1e-10), the tolerance at
//! which an accepted first solve let the 30° saccade corner diverge (above), but only
//! 15 to 40 % would meet a safer 1e-13. And the velocities would depend on the previous
//! step's solution, which `State` would have to carry to keep runs reproducible. With
//! the innervation rows from forward solves (above), it could have saved the refinement
//! solve, about 3.6 µs of the step, in the runs where it held.
//!
//! Measured and not kept (2026-12-25, callgrind instructions per innervation step of
//! the probe's hold, 591.9k with the code here): the planned factorisations' values
//! checked for non-finite ones only once the factorisation fails, which a non-finite
//! value makes it do (it reaches the pivot of its row; the same error for every slot,
//! tested). It saved the 2.3k of the pass, but the four-lane sweep and the
//! factorisation, whose code it does not touch, compiled to 1.8k and 0.5k more
//! (three variants of the change alike): 591.9k either way.
//!
//! Reads: nothing of `Model`/`State` directly; the caller (`step.rs`) fills the values.
//! Writes: only its own buffers (it is the KKT part of the `Workspace`, STYLE §6.2).
//! Everything runs with `Par::Seq` (one simulation is single-threaded).
#![allow(non_snake_case)]

use std::collections::HashMap;
use std::fmt;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::cholesky::{
    LdltRef, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::linalg::lu::{LuRef, NumericLu, SymbolicLu, factorize_symbolic_lu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use crate::error::first_non_finite;
use crate::{Result, SimError};

mod scheduled;
mod supernodal;
mod symv;
use scheduled::{Elimination, Scheduled};
use supernodal::Supernodal;
use symv::Symv;

/// Static regularisation of the dual diagonal, relative to the mean |M̃ᵢᵢ| \[1\].
///
/// The mean, not the largest: in pursuit one stiff coordinate reached h²k ≈ 1.6 against
/// a median |M̃ᵢᵢ| of 1.3e-3, and δ then set by it was within 1e-5 of the smallest dual
/// Schur complements, so the refinement contracted by only about that much per step.
pub const STATIC_REG_REL: f64 = 1e-10;

/// Pivot threshold of the dynamic regularisation, relative to the largest |M̃ᵢᵢ| (and at
/// most a tenth of the static δ) \[1\].
pub const DYNAMIC_EPS_REL: f64 = 1e-13;

/// Value a wrong-signed or tiny pivot is replaced by (±), relative to the largest |M̃ᵢᵢ|
/// \[1\].
pub const DYNAMIC_DELTA_REL: f64 = 1e-8;

/// Iterative-refinement steps against the exact matrix every solve takes.
pub const MIN_REFINEMENT_STEPS: usize = 1;

/// Largest number of refinement steps of a solve.
pub const MAX_REFINEMENT_STEPS: usize = 4;

/// Refinement continues past [`MIN_REFINEMENT_STEPS`] while the relative residual
/// ‖Kx − b‖∞ / ‖b‖∞ is above this \[1\].
pub const REFINE_TOL_REL: f64 = 1e-10;

/// Largest accepted relative residual ‖Kx − b‖∞ / ‖b‖∞ of a solve (after refinement) \[1\].
///
/// Above it [`KktSolver::solve_in_place`] returns an error instead of a wrong answer
/// (e.g. contradictory duplicate constraint rows: the regularised solve then returns a
/// huge λ that still leaves an O(1) residual). A solve with refinement reaches about
/// `f64::EPSILON · cond(K)`, so this only trips for cond(K) ≳ 1e10 or a singular K.
pub const RESIDUAL_TOL_REL: f64 = 1e-4;

/// Which sparse factorisation [`KktSolver`] uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum KktMethod {
    /// [`KktMethod::Scheduled`]'s factorisation with the columns of L grouped into
    /// supernodes stored as dense blocks (the default).
    #[default]
    Supernodal,
    /// Quasi-definite sparse LDLᵀ in faer's AMD order (with the dual rows that come
    /// before all their primal neighbours moved after the first of them) with the whole
    /// elimination (pattern of L, row patterns, update positions) planned once, and the same
    /// regularisation as [`KktMethod::Ldlt`] (about 4× faster per factorisation than it
    /// on the plant's matrix; the reference of [`KktMethod::Supernodal`]).
    Scheduled,
    /// Quasi-definite sparse LDLᵀ by faer (AMD ordering) with sign-based regularisation
    /// (the generic reference).
    Ldlt,
    /// LU with partial pivoting of the exact matrix (about 5× slower; the fallback).
    Lu,
}

/// The fixed sparsity pattern of a KKT matrix, collected once per model.
///
/// Rows and columns `0..n_p` are primal (Φ), `n_p..n_p + n_d` dual (−λ). Entries may be
/// given in either triangle; only the upper triangle is stored, so `(i, j)` and `(j, i)`
/// are the same entry. Adding an entry twice returns the **same entry number**: the
/// caller adds all contributions into that one value (at the finished solver's
/// [`KktSolver::slot_of_entry`]).
#[derive(Clone, Debug)]
pub struct KktPattern {
    n_p: usize,
    n_d: usize,
    /// upper-triangle (row, col) -> entry number
    slot_of: HashMap<(usize, usize), usize>,
    /// entry number -> upper-triangle (row, col)
    entries: Vec<(usize, usize)>,
    /// per dual row, the primal unknowns it is to be eliminated after
    /// ([`KktPattern::eliminate_after`]; empty: after its first primal neighbour)
    follow: Vec<Vec<usize>>,
}

impl KktPattern {
    /// Starts an empty pattern for `n_p` primal and `n_d` dual unknowns.
    pub fn new(n_p: usize, n_d: usize) -> Self {
        Self {
            n_p,
            n_d,
            slot_of: HashMap::new(),
            entries: Vec::new(),
            follow: vec![Vec::new(); n_d],
        }
    }

    /// Total dimension `n_p + n_d`.
    pub fn dim(&self) -> usize {
        self.n_p + self.n_d
    }

    /// Adds entry `(row, col)` (either triangle) and returns its entry number; the
    /// finished solver's value slot of it is
    /// [`KktSolver::slot_of_entry`](KktSolver::slot_of_entry) (or
    /// [`KktSolver::slot`] by row and column).
    ///
    /// A repeated entry, or its transpose, returns the number it already has.
    ///
    /// # Panics
    /// If `row` or `col` is not below [`KktPattern::dim`] (a bug in the caller's index
    /// tables, not bad input).
    pub fn add(&mut self, row: usize, col: usize) -> usize {
        let n = self.dim();
        assert!(
            row < n && col < n,
            "KKT entry ({row}, {col}) outside a {n}×{n} matrix"
        );
        let key = (row.min(col), row.max(col));
        let next = self.entries.len();
        *self.slot_of.entry(key).or_insert_with(|| {
            self.entries.push(key);
            next
        })
    }

    /// Asks the planned factorisations to eliminate dual row `row` after every primal
    /// unknown in `primal` (by default a dual row that the fill-reducing order puts before
    /// all its primal neighbours goes just after the first of them). Name the unknowns
    /// whose coefficients in the row are large: the row's pivot is then −δ minus their
    /// Schur complement, not −δ minus that of a neighbour whose coefficient may be tiny
    /// or zero in the present state (a point's control point with a small basis weight,
    /// or an axis the normal is nearly orthogonal to), which puts entries of size 1/δ
    /// into L and slows the refinement. faer's LDLᵀ and LU ignore it.
    ///
    /// # Panics
    /// If `row` is not a dual row or an entry of `primal` not a primal one.
    pub fn eliminate_after(&mut self, row: usize, primal: &[usize]) {
        assert!(
            (self.n_p..self.dim()).contains(&row) && primal.iter().all(|&i| i < self.n_p),
            "eliminate_after: {row} must be a dual row and {primal:?} primal unknowns"
        );
        let f = &mut self.follow[row - self.n_p];
        for &i in primal {
            if !f.contains(&i) {
                f.push(i);
            }
        }
    }

    /// Builds the solver: adds the missing diagonal entries, does the symbolic analysis
    /// once and allocates the numeric storage, the scratch memory and the vectors.
    ///
    /// The value slots are the entries in upper compressed-column order (by column, then
    /// row), so that the factorisations and the refinement's products read the caller's
    /// values where they are, with no copy per step: map each entry number from
    /// [`KktPattern::add`] through [`KktSolver::slot_of_entry`] once.
    ///
    /// # Errors
    /// [`SimError::Model`] if faer's symbolic analysis fails (it only can on overflow or
    /// exhausted memory).
    pub fn finish(self, method: KktMethod) -> Result<KktSolver> {
        self.finish_planned(method, supernodal::JOIN_MAX_WIDTH)
    }

    /// [`finish`](Self::finish) with [`KktMethod::Supernodal`]'s supernodes joined up
    /// to `max_join_width` columns wide (0: the fundamental supernodes only).
    fn finish_planned(mut self, method: KktMethod, max_join_width: usize) -> Result<KktSolver> {
        let n = self.dim();
        // every row needs its diagonal: regularisation and D live there
        for i in 0..n {
            self.add(i, i);
        }
        let n_slots = self.entries.len();

        // upper CSC: sort the entries by (col, row); the slots are their positions
        let mut order: Vec<usize> = (0..n_slots).collect();
        order.sort_unstable_by_key(|&e| (self.entries[e].1, self.entries[e].0));
        let mut col_ptr = vec![0usize; n + 1];
        let mut row_idx = Vec::with_capacity(n_slots);
        let mut entry_slot = vec![0usize; n_slots];
        for (pos, &e) in order.iter().enumerate() {
            let (i, j) = self.entries[e];
            col_ptr[j + 1] += 1;
            row_idx.push(i);
            entry_slot[e] = pos;
        }
        for j in 0..n {
            col_ptr[j + 1] += col_ptr[j];
        }
        self.entries = order.iter().map(|&e| self.entries[e]).collect();
        for slot in self.slot_of.values_mut() {
            *slot = entry_slot[*slot];
        }
        let diag_upper: Vec<usize> = (0..n).map(|i| self.slot_of[&(i, i)]).collect();
        let symv = Symv::new(&col_ptr, &row_idx);
        let upper = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);

        let what = |m: String| SimError::model("KKT symbolic analysis", m);
        // AMD ordering + elimination tree (both LDLᵀ methods), once for the life of the model
        let amd_symbolic = || {
            factorize_symbolic_cholesky(
                upper.as_ref(),
                Side::Upper,
                SymmetricOrdering::Amd,
                Default::default(),
            )
            .map_err(|e| what(format!("{e:?}")))
        };
        let mut factor_req = StackReq::EMPTY;
        let factor = match method {
            KktMethod::Scheduled | KktMethod::Supernodal => {
                // faer's AMD order, then the elimination planned once
                let sym = amd_symbolic()?;
                let perm = sym
                    .perm()
                    .map_or_else(|| (0..n).collect(), |p| p.arrays().0.to_vec());
                let perm = duals_after_a_neighbour(
                    &perm,
                    self.n_p,
                    upper.col_ptr(),
                    upper.row_idx(),
                    &self.follow,
                );
                let e = Elimination::new(n, self.n_p, upper.col_ptr(), upper.row_idx(), perm);
                if method == KktMethod::Scheduled {
                    Factor::Scheduled {
                        plan: Scheduled::new(e),
                    }
                } else {
                    Factor::Supernodal {
                        plan: Supernodal::new(e, max_join_width),
                    }
                }
            }
            KktMethod::Ldlt => {
                let sym = amd_symbolic()?;
                factor_req = StackReq::any_of(&[
                    sym.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
                    sym.solve_in_place_scratch::<f64>(1, Par::Seq),
                ]);
                let signs = (0..n)
                    .map(|i| if i < self.n_p { 1i8 } else { -1i8 })
                    .collect();
                Factor::Ldlt {
                    l_values: vec![0.0; sym.len_val()],
                    reg_values: vec![0.0; n_slots],
                    signs,
                    sym,
                }
            }
            KktMethod::Lu => {
                // full pattern: mirror every off-diagonal entry
                let mut full: Vec<(usize, usize, usize, bool)> = Vec::with_capacity(2 * n_slots);
                for (s, &(i, j)) in self.entries.iter().enumerate() {
                    full.push((j, i, s, false));
                    if i != j {
                        full.push((i, j, s, true));
                    }
                }
                full.sort_unstable_by_key(|&(col, row, _, _)| (col, row));
                let mut fcol_ptr = vec![0usize; n + 1];
                let mut frow_idx = Vec::with_capacity(full.len());
                let mut slot_to_full = vec![[usize::MAX; 2]; n_slots];
                for (pos, &(col, row, s, mirror)) in full.iter().enumerate() {
                    fcol_ptr[col + 1] += 1;
                    frow_idx.push(row);
                    slot_to_full[s][usize::from(mirror)] = pos;
                }
                for j in 0..n {
                    fcol_ptr[j + 1] += fcol_ptr[j];
                }
                let full_sym = SymbolicSparseColMat::new_checked(n, n, fcol_ptr, None, frow_idx);
                // COLAMD ordering + symbolic LU, once
                let sym = factorize_symbolic_lu(full_sym.as_ref(), Default::default())
                    .map_err(|e| what(format!("{e:?}")))?;
                factor_req = StackReq::any_of(&[
                    factor_req,
                    sym.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
                    sym.solve_in_place_scratch::<f64>(1, Par::Seq),
                ]);
                let diag_full = (self.n_p..n)
                    .map(|i| slot_to_full[self.slot_of[&(i, i)]][0])
                    .collect();
                Factor::Lu {
                    diag_full,
                    full_values: vec![0.0; full.len()],
                    full_sym,
                    slot_to_full,
                    num: Box::new(NumericLu::new()),
                    sym,
                }
            }
        };

        Ok(KktSolver {
            n_p: self.n_p,
            n_d: self.n_d,
            method,
            entries: self.entries,
            slot_of: self.slot_of,
            values: vec![0.0; n_slots],
            entry_slot,
            diag_upper,
            upper,
            symv,
            factor,
            mem: MemBuffer::new(factor_req),
            rhs: vec![0.0; n],
            corr: vec![0.0; n],
            factored: false,
            delta: 0.0,
            follow: self.follow,
        })
    }
}

/// Numeric factor storage, one variant per [`KktMethod`].
enum Factor {
    Scheduled {
        plan: Scheduled,
    },
    Supernodal {
        plan: Supernodal,
    },
    Ldlt {
        sym: SymbolicCholesky<usize>,
        /// L and D of the last factorisation
        l_values: Vec<f64>,
        /// regularised matrix values, in upper-CSC order
        reg_values: Vec<f64>,
        /// +1 primal, −1 dual
        signs: Vec<i8>,
    },
    Lu {
        sym: SymbolicLu<usize>,
        num: Box<NumericLu<usize, f64>>,
        full_sym: SymbolicSparseColMat<usize>,
        /// exact values of the full (both triangles) matrix
        full_values: Vec<f64>,
        /// slot -> [position, mirrored position or usize::MAX]
        slot_to_full: Vec<[usize; 2]>,
        /// position of each dual diagonal entry in the full storage
        diag_full: Vec<usize>,
    },
}

impl Factor {
    /// The diagonal the regularisation added, by original row, for the factorisations
    /// that record it.
    fn perturbation(&self) -> Option<&[f64]> {
        match self {
            Factor::Scheduled { plan } => Some(plan.perturbation()),
            Factor::Supernodal { plan } => Some(plan.perturbation()),
            Factor::Ldlt { .. } | Factor::Lu { .. } => None,
        }
    }
}

/// A sparse KKT solver with a fixed pattern: refill values, [`factor`](Self::factor),
/// then [`solve_in_place`](Self::solve_in_place) any number of right-hand sides.
pub struct KktSolver {
    n_p: usize,
    n_d: usize,
    method: KktMethod,
    /// slot -> upper-triangle (row, col)
    entries: Vec<(usize, usize)>,
    slot_of: HashMap<(usize, usize), usize>,
    /// caller's values, slot-indexed (upper-CSC order); between a successful
    /// [`KktSolver::factor`] and the next change they are the factored matrix, against
    /// which the solves refine
    values: Vec<f64>,
    /// entry number (from [`KktPattern::add`]) -> slot
    entry_slot: Vec<usize>,
    /// slot of each diagonal entry
    diag_upper: Vec<usize>,
    upper: SymbolicSparseColMat<usize>,
    /// the column groups of `upper` for the products with K
    symv: Symv,
    factor: Factor,
    mem: MemBuffer,
    /// copy of the right-hand side during a solve
    rhs: Vec<f64>,
    /// residual and correction during refinement
    corr: Vec<f64>,
    factored: bool,
    delta: f64,
    /// the pattern's [`KktPattern::eliminate_after`] requests, per dual row
    follow: Vec<Vec<usize>>,
}

impl fmt::Debug for KktSolver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("KktSolver")
            .field("n_p", &self.n_p)
            .field("n_d", &self.n_d)
            .field("method", &self.method)
            .field("n_slots", &self.entries.len())
            .field("factored", &self.factored)
            .field("delta", &self.delta)
            .finish_non_exhaustive()
    }
}

impl KktSolver {
    /// Number of primal unknowns (rows of M̃).
    pub fn n_p(&self) -> usize {
        self.n_p
    }

    /// Number of dual unknowns (rows of G).
    pub fn n_d(&self) -> usize {
        self.n_d
    }

    /// Total dimension `n_p + n_d`.
    pub fn dim(&self) -> usize {
        self.n_p + self.n_d
    }

    /// The factorisation chosen at [`KktPattern::finish`].
    pub fn method(&self) -> KktMethod {
        self.method
    }

    /// Number of value slots (the caller's entries plus the automatic diagonals).
    pub fn n_slots(&self) -> usize {
        self.entries.len()
    }

    /// Upper-triangle `(row, col)` of every slot (`row ≤ col`), slot-indexed.
    pub fn entries(&self) -> &[(usize, usize)] {
        &self.entries
    }

    /// The slot of entry `(row, col)` (either triangle), if it is in the pattern.
    pub fn slot(&self, row: usize, col: usize) -> Option<usize> {
        self.slot_of.get(&(row.min(col), row.max(col))).copied()
    }

    /// The value slot of the entry numbered `entry` by [`KktPattern::add`].
    ///
    /// # Panics
    /// If `entry` is not a number [`KktPattern::add`] returned for this pattern.
    pub fn slot_of_entry(&self, entry: usize) -> usize {
        self.entry_slot[entry]
    }

    /// The slot-indexed values; the caller zeroes and accumulates them before
    /// [`factor`](Self::factor). Write G into the upper triangle as Gᵀ (rows `< n_p`,
    /// columns `≥ n_p`), which is the same slot as G, and −D on the dual diagonal.
    /// Changing them invalidates the factorisation until the next
    /// [`factor`](Self::factor).
    pub fn values_mut(&mut self) -> &mut [f64] {
        self.factored = false;
        &mut self.values
    }

    /// The slot-indexed values (read only).
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Sets every value to zero (invalidating the factorisation).
    pub fn set_zero(&mut self) {
        self.factored = false;
        self.values.fill(0.0);
    }

    /// Adds `v` to the value in `slot` (invalidating the factorisation).
    ///
    /// # Panics
    /// If `slot` is not below [`n_slots`](Self::n_slots).
    pub fn add_value(&mut self, slot: usize, v: f64) {
        self.factored = false;
        self.values[slot] += v;
    }

    /// Static dual regularisation δ of the last factorisation \[units of M̃\].
    pub fn static_regularization(&self) -> f64 {
        self.delta
    }

    /// Entries of the LDLᵀ factor L (fill-in diagnostic: the stored values for faer's,
    /// the structural count below the diagonal for the planned ones, whose supernodal
    /// blocks also store the zeros above their diagonals); `None` for LU.
    pub fn ldlt_factor_len(&self) -> Option<usize> {
        match &self.factor {
            Factor::Ldlt { l_values, .. } => Some(l_values.len()),
            Factor::Scheduled { plan, .. } => Some(plan.len()),
            Factor::Supernodal { plan, .. } => Some(plan.len()),
            Factor::Lu { .. } => None,
        }
    }

    /// The planned factorisations' elimination order (new position -> original row);
    /// `None` for faer's LDLᵀ and LU, which keep theirs.
    pub fn elimination_order(&self) -> Option<&[usize]> {
        match &self.factor {
            Factor::Scheduled { plan } => Some(plan.perm()),
            Factor::Supernodal { plan } => Some(plan.perm()),
            Factor::Ldlt { .. } | Factor::Lu { .. } => None,
        }
    }

    /// Whether every dual row of the elimination order comes after at least one of its
    /// primal neighbours, and after every unknown it was named to follow by
    /// [`KktPattern::eliminate_after`] (the order [`KktPattern::finish`] makes for the
    /// planned factorisations; a row without primal neighbours passes); `None` as for
    /// [`elimination_order`](Self::elimination_order).
    pub fn duals_follow_a_neighbour(&self) -> Option<bool> {
        let pos = positions(self.elimination_order()?);
        let (col_ptr, row_idx) = (self.upper.col_ptr(), self.upper.row_idx());
        Some((self.n_p..self.dim()).all(|d| {
            let mut primal = primal_neighbours(col_ptr, row_idx, self.n_p, d).peekable();
            let named = &self.follow[d - self.n_p];
            (primal.peek().is_none() || primal.any(|i| pos[i] < pos[d]))
                && named.iter().all(|&i| pos[i] < pos[d])
        }))
    }

    /// The primal unknowns dual row `row` was named to follow
    /// ([`KktPattern::eliminate_after`]); empty for a primal row or one not named.
    pub fn named_predecessors(&self, row: usize) -> &[usize] {
        row.checked_sub(self.n_p)
            .and_then(|d| self.follow.get(d))
            .map_or(&[], Vec::as_slice)
    }

    /// Names KKT row `i` as primal or dual, for error messages.
    pub fn row_name(&self, i: usize) -> String {
        if i < self.n_p {
            format!("KKT primal row {i}")
        } else {
            format!("KKT dual row {} (KKT row {i})", i - self.n_p)
        }
    }

    fn numerical(&self, row: usize, message: String) -> SimError {
        // step and time are unknown here: the caller (`step.rs`) fills them in
        SimError::Numerical {
            step: 0,
            t_s: 0.0,
            what: self.row_name(row),
            message,
        }
    }

    /// Factors the current values (numeric factorisation only; the pattern's symbolic
    /// analysis is reused).
    ///
    /// Every method factors the matrix with −δ added to each dual diagonal (δ =
    /// [`STATIC_REG_REL`] · mean |M̃ᵢᵢ|); LDLᵀ adds sign-based dynamic regularisation
    /// (+1 primal, −1 dual). The values themselves are left exact for the refinement in
    /// [`solve_in_place`](Self::solve_in_place); changing any of them (through
    /// [`values_mut`](Self::values_mut), [`set_zero`](Self::set_zero) or
    /// [`add_value`](Self::add_value)) makes the solves refuse until the next factor.
    ///
    /// # Errors
    /// [`SimError::Numerical`] (with `step = 0`, `t_s = 0`, for the caller to fill in)
    /// naming the row of the first non-finite value, or the row where the factorisation
    /// broke down (mapped back through the fill-reducing ordering; approximate for LU).
    pub fn factor(&mut self) -> Result<()> {
        self.factored = false;
        // non-finite values: name the row of the first one
        if let Some(s) = first_non_finite(&self.values) {
            let (i, j) = self.entries[s];
            // j ≥ i: a G entry names its dual row, an M̃ entry its primal row
            return Err(self.numerical(
                j,
                format!("non-finite KKT value {} at ({i}, {j})", self.values[s]),
            ));
        }
        // the largest and the mean |M̃ᵢᵢ| (summed as v/n, which cannot overflow)
        let n_p = self.n_p as f64;
        let (scale, mean) = self.diag_upper[..self.n_p]
            .iter()
            .map(|&p| self.values[p].abs())
            .fold((0.0, 0.0), |(m, s), v| (f64::max(m, v), s + v / n_p));
        let (scale, mean) = if scale > 0.0 {
            (scale, mean)
        } else {
            (1.0, 1.0)
        };
        let delta = STATIC_REG_REL * mean;
        self.delta = delta;

        // (the threshold below which a pivot is replaced stays under δ: a bare −δ pivot
        // must keep its value, and with δ relative to the mean, 1e-13 · max alone would
        // exceed δ once max/mean passes 1e3, which a model with more than 1000 primal
        // unknowns can reach)
        let (eps, dyn_delta) = (
            (DYNAMIC_EPS_REL * scale).min(0.1 * delta),
            DYNAMIC_DELTA_REL * scale,
        );
        let pivot_failed = |f: scheduled::PivotFailure| {
            (
                f.row,
                "LDLᵀ factorisation failed (non-finite pivot)".to_string(),
            )
        };
        let result = match &mut self.factor {
            // the plans subtract δ from the dual pivots themselves
            Factor::Scheduled { plan } => plan
                .factor(&self.values, delta, eps, dyn_delta)
                .map_err(pivot_failed),
            Factor::Supernodal { plan } => plan
                .factor(&self.values, delta, eps, dyn_delta)
                .map_err(pivot_failed),
            Factor::Ldlt {
                sym,
                l_values,
                reg_values,
                signs,
            } => {
                // static regularisation −δ on the dual diagonal
                reg_values.copy_from_slice(&self.values);
                for &p in &self.diag_upper[self.n_p..] {
                    reg_values[p] -= delta;
                }
                let a = SparseColMatRef::new(self.upper.as_ref(), reg_values);
                let reg = LdltRegularization {
                    dynamic_regularization_signs: Some(signs),
                    dynamic_regularization_delta: dyn_delta,
                    dynamic_regularization_epsilon: eps,
                };
                match sym.factorize_numeric_ldlt(
                    l_values,
                    a,
                    Side::Upper,
                    reg,
                    Par::Seq,
                    MemStack::new(&mut self.mem),
                    Default::default(),
                ) {
                    Ok(_) => Ok(()),
                    Err(e) => {
                        let faer::linalg::cholesky::ldlt::factor::LdltError::ZeroPivot { index } =
                            e;
                        let k = index.min(self.n_p + self.n_d - 1);
                        let row = sym.perm().map_or(k, |p| p.arrays().0[k]);
                        Err((row, format!("LDLᵀ factorisation failed ({e:?})")))
                    }
                }
            }
            Factor::Lu {
                sym,
                num,
                full_sym,
                full_values,
                slot_to_full,
                diag_full,
            } => {
                for (s, &v) in self.values.iter().enumerate() {
                    let [p, q] = slot_to_full[s];
                    full_values[p] = v;
                    if q != usize::MAX {
                        full_values[q] = v;
                    }
                }
                // the same static regularisation −δ on the dual diagonal
                for &p in diag_full.iter() {
                    full_values[p] -= delta;
                }
                let a = SparseColMatRef::new(full_sym.as_ref(), full_values);
                match sym.factorize_numeric_lu(
                    num,
                    a,
                    Par::Seq,
                    MemStack::new(&mut self.mem),
                    Default::default(),
                ) {
                    Ok(_) => Ok(()),
                    Err(e) => {
                        let row = match e {
                            faer::sparse::linalg::LuError::SymbolicSingular { index } => {
                                index.min(self.n_p + self.n_d - 1)
                            }
                            _ => self.n_p + self.n_d - 1,
                        };
                        Err((row, format!("LU factorisation failed ({e:?})")))
                    }
                }
            }
        };
        if let Err((row, msg)) = result {
            return Err(self.numerical(row, msg));
        }
        self.factored = true;
        Ok(())
    }

    /// Solves K x = b in place: on entry `rhs_and_x` is `b = (r_p, r_d)`, on exit
    /// `x = (Φ⁺, −λ)`. Refines against the exact
    /// matrix. Allocates nothing and may be called many times per factorisation.
    ///
    /// # Errors
    /// [`SimError::Model`] if [`factor`](Self::factor) has not succeeded since the last
    /// value change or `rhs_and_x` has the wrong length; [`SimError::Numerical`] naming the
    /// row of a non-finite right-hand side or solution entry, or the row of the largest
    /// residual if the relative residual exceeds [`RESIDUAL_TOL_REL`] (singular K with an
    /// inconsistent right-hand side, e.g. contradictory duplicate constraints).
    pub fn solve_in_place(&mut self, rhs_and_x: &mut [f64]) -> Result<()> {
        self.check_rhs(rhs_and_x)?;
        self.rhs.copy_from_slice(rhs_and_x);
        self.solve_kept_rhs(rhs_and_x)
    }

    /// Solves for the right-hand side kept in `self.rhs` into `x`: a first solve with the
    /// (regularised) factor of b itself, then refinement and the check.
    fn solve_kept_rhs(&mut self, x: &mut [f64]) -> Result<()> {
        x.copy_from_slice(&self.rhs);
        self.apply_inverse(x, false);
        self.corr.fill(0.0);
        self.refine(x)
    }

    /// [`solve_in_place`](Self::solve_in_place) starting from `guess`, the unrefined
    /// solve (with this factorisation, e.g. by
    /// [`solve_unrefined_many`](Self::solve_unrefined_many)) of a nearby right-hand side
    /// `guess_rhs`: the refinement starts from it instead of a first solve of b, which
    /// saves that solve. The result is checked as any solve's; a guess too far to refine
    /// from within [`MAX_REFINEMENT_STEPS`] falls back to solving b itself.
    ///
    /// # Errors
    /// As [`solve_in_place`](Self::solve_in_place), and for a `guess` or `guess_rhs` of
    /// the wrong length or not finite.
    pub fn solve_from_guess(
        &mut self,
        rhs_and_x: &mut [f64],
        guess: &[f64],
        guess_rhs: &[f64],
    ) -> Result<()> {
        self.check_rhs(rhs_and_x)?;
        self.check_vector(guess, "guess")?;
        self.check_vector(guess_rhs, "guess_rhs")?;
        self.rhs.copy_from_slice(rhs_and_x);
        for ((c, b), g) in self.corr.iter_mut().zip(&self.rhs).zip(guess_rhs) {
            *c = b - g;
        }
        rhs_and_x.copy_from_slice(guess);
        if self.refine(rhs_and_x).is_ok() {
            return Ok(());
        }
        // a guess too far to refine from within the step limit: solve b itself (an
        // error then is the system's, not the guess's)
        self.solve_kept_rhs(rhs_and_x)
    }

    /// Refines `x`, the regularised factor's solve of a right-hand side b̃, towards the
    /// solution of K x = b (b in `self.rhs`, b − b̃ in `self.corr`) and checks it.
    fn refine(&mut self, rhs_and_x: &mut [f64]) -> Result<()> {
        let b_inf = max_abs(&self.rhs);
        // refinement against the exact K, x += K_reg⁻¹ (b − K x): at least
        // MIN_REFINEMENT_STEPS, then more while the residual is above REFINE_TOL_REL·‖b‖
        // (ill-conditioned systems, such as the mass-only projection with a nearly
        // converged right-hand side), up to MAX_REFINEMENT_STEPS; the residual of the
        // last iterate is checked below
        let mut steps = 0;
        if let Some(p) = self.factor.perturbation() {
            // the planned factorisations factor K + diag(P) exactly, so the first
            // residual b − K·x is (b − b̃) + P·x up to the solve's rounding: the first
            // refinement step needs no product with K (the residual check below sees
            // the rounding)
            for ((c, pi), xi) in self.corr.iter_mut().zip(p).zip(rhs_and_x.iter()) {
                *c += pi * xi;
            }
            self.apply_inverse(rhs_and_x, true);
            steps = 1;
        }
        let mut r_inf;
        loop {
            self.symv.apply(
                self.upper.row_idx(),
                &self.values,
                rhs_and_x,
                &mut self.corr,
            );
            for (c, b) in self.corr.iter_mut().zip(&self.rhs) {
                *c = b - *c;
            }
            r_inf = max_abs(&self.corr);
            let converged = steps >= MIN_REFINEMENT_STEPS && r_inf <= REFINE_TOL_REL * b_inf;
            if converged || steps >= MAX_REFINEMENT_STEPS || !r_inf.is_finite() {
                break;
            }
            self.apply_inverse(rhs_and_x, true);
            steps += 1;
        }
        if let Some(i) = first_non_finite(rhs_and_x) {
            return Err(self.numerical(
                i,
                format!(
                    "non-finite KKT solution {} (singular matrix?)",
                    rhs_and_x[i]
                ),
            ));
        }
        // residual check: a wrong answer is an error, named by its worst row (the first
        // at ‖r‖∞, looked up only then). Floor at rounding level, 1e3·ε·‖K‖∞‖x‖∞ (a
        // converged system with a tiny rhs is fine; contradictory rows still fail because
        // their residual stays O(‖b‖)); the floor needs a pass over K, so it is only
        // computed when the plain test fails
        let fails = r_inf > RESIDUAL_TOL_REL * b_inf && {
            let floor = 1e3 * f64::EPSILON * max_abs(&self.values) * max_abs(rhs_and_x);
            r_inf > RESIDUAL_TOL_REL * b_inf + floor
        };
        if fails {
            // (the loop stopped right after computing the residual, so `corr` holds it)
            let worst = self.corr.iter().position(|c| c.abs() == r_inf).unwrap_or(0);
            return Err(self.numerical(
                worst,
                format!(
                    "KKT residual {r_inf:e} > {RESIDUAL_TOL_REL:e} · ‖b‖∞ = {:e}; \
                     singular or contradictory constraints?",
                    RESIDUAL_TOL_REL * b_inf
                ),
            ));
        }
        Ok(())
    }

    /// Solves K x ≈ b in place with one application of the regularised factor: no
    /// refinement and no residual check. For sensitivities whose accuracy only steers a
    /// choice (the innervation solver's adjoint rows, good to about δ = [`STATIC_REG_REL`]
    /// relative); anything that updates the state must use
    /// [`solve_in_place`](Self::solve_in_place), which also checks the matrix.
    ///
    /// # Errors
    /// As [`solve_in_place`](Self::solve_in_place), except the residual check.
    pub fn solve_unrefined_in_place(&mut self, rhs_and_x: &mut [f64]) -> Result<()> {
        self.check_rhs(rhs_and_x)?;
        self.apply_inverse(rhs_and_x, false);
        if let Some(i) = first_non_finite(rhs_and_x) {
            return Err(self.numerical(
                i,
                format!(
                    "non-finite KKT solution {} (singular matrix?)",
                    rhs_and_x[i]
                ),
            ));
        }
        Ok(())
    }

    /// [`solve_unrefined_in_place`](Self::solve_unrefined_in_place) for `M` right-hand
    /// sides (each of [`dim`](Self::dim) entries; the innervation solver's globe rows and
    /// its guess of the velocities) at once: the planned factorisations make one pass
    /// over L for all of them, the others solve them in turn. `work` is the caller's
    /// scratch (resized to `dim`, allocating only the first time).
    ///
    /// # Errors
    /// As [`solve_unrefined_in_place`](Self::solve_unrefined_in_place).
    pub fn solve_unrefined_many<const M: usize>(
        &mut self,
        xs: &mut [Vec<f64>; M],
        work: &mut Vec<[f64; M]>,
    ) -> Result<()> {
        self.solve_unrefined_many_units::<M, 0>([], xs, work)
    }

    /// [`solve_unrefined_many`](Self::solve_unrefined_many) with the first `U` right-hand
    /// sides the unit vectors e_{units\[c\]} (the innervation step's globe rows): the
    /// supernodal factorisation sets them straight into its work rows, so the caller
    /// neither fills those vectors nor has them read; each is resized to
    /// [`dim`](Self::dim) and overwritten with its solution. The same numbers as
    /// [`solve_unrefined_many`](Self::solve_unrefined_many) of the unit vectors.
    ///
    /// # Errors
    /// As [`solve_unrefined_many`](Self::solve_unrefined_many), and [`SimError::Model`]
    /// for `U > M` or a unit row outside the system.
    pub fn solve_unrefined_many_units<const M: usize, const U: usize>(
        &mut self,
        units: [usize; U],
        xs: &mut [Vec<f64>; M],
        work: &mut Vec<[f64; M]>,
    ) -> Result<()> {
        let n = self.dim();
        if U > M {
            return Err(SimError::model(
                "KKT solve",
                format!("{U} unit right-hand sides for {M} solves"),
            ));
        }
        if let Some(k) = units.iter().find(|&&k| k >= n) {
            return Err(SimError::model(
                "KKT solve",
                format!("unit right-hand side e_{k} of a system with {n} rows"),
            ));
        }
        // the supernodal factorisation sets the unit lanes itself; the others solve the
        // unit vectors, filled here
        let sets_units = matches!(self.factor, Factor::Supernodal { .. });
        for (x, &k) in xs.iter_mut().zip(&units) {
            if !sets_units {
                x.clear();
            }
            x.resize(n, 0.0);
            if !sets_units {
                x[k] = 1.0;
            }
        }
        self.check_factored()?;
        for x in &xs[if sets_units { U } else { 0 }..] {
            self.check_vector(x, "right-hand side")?;
        }
        match &self.factor {
            Factor::Scheduled { plan } => plan.solve_many_in_place(xs, work),
            Factor::Supernodal { plan } => plan.solve_many_in_place(units, xs, work),
            _ => {
                for x in xs.iter_mut() {
                    self.apply_inverse(x, false);
                }
            }
        }
        for x in xs.iter() {
            if let Some(i) = first_non_finite(x) {
                return Err(self.numerical(
                    i,
                    format!("non-finite KKT solution {} (singular matrix?)", x[i]),
                ));
            }
        }
        Ok(())
    }

    /// The checks every solve starts with: factored, right length, finite.
    fn check_rhs(&self, rhs_and_x: &[f64]) -> Result<()> {
        self.check_factored()?;
        self.check_vector(rhs_and_x, "right-hand side")
    }

    /// A solve needs a factorisation of the present values.
    fn check_factored(&self) -> Result<()> {
        if !self.factored {
            return Err(SimError::model(
                "KKT solve",
                "solve called without a successful factor() since the values last changed",
            ));
        }
        Ok(())
    }

    /// A vector a solve reads, named `what` in the error: right length, finite.
    fn check_vector(&self, v: &[f64], what: &str) -> Result<()> {
        let n = self.dim();
        if v.len() != n {
            return Err(SimError::model(
                "KKT solve",
                format!("{what} has {} entries, expected {n}", v.len()),
            ));
        }
        if let Some(i) = first_non_finite(v) {
            return Err(self.numerical(i, format!("non-finite {what} {}", v[i])));
        }
        Ok(())
    }

    /// Applies the factor's inverse: to `x` itself (`correction == false`), or to the
    /// residual in `self.corr`, which is then added to `x`.
    fn apply_inverse(&mut self, x: &mut [f64], correction: bool) {
        let n = self.n_p + self.n_d;
        let target: &mut [f64] = if correction { &mut self.corr } else { x };
        let stack = MemStack::new(&mut self.mem);
        match &mut self.factor {
            Factor::Scheduled { plan, .. } => plan.solve_in_place(target),
            Factor::Supernodal { plan, .. } => plan.solve_in_place(target),
            Factor::Ldlt { sym, l_values, .. } => {
                LdltRef::new(sym, l_values).solve_in_place_with_conj(
                    Conj::No,
                    MatMut::from_column_major_slice_mut(target, n, 1),
                    Par::Seq,
                    stack,
                );
            }
            Factor::Lu { sym, num, .. } => {
                LuRef::new_unchecked(sym, num).solve_in_place_with_conj(
                    Conj::No,
                    MatMut::from_column_major_slice_mut(target, n, 1),
                    Par::Seq,
                    stack,
                );
            }
        }
        if correction {
            for (xi, ci) in x.iter_mut().zip(&self.corr) {
                *xi += ci;
            }
        }
    }

    /// ‖K x − b‖∞ with the current values (those of the last [`factor`](Self::factor)
    /// call unless they have been changed since).
    ///
    /// Allocates one vector; meant for tests and diagnostics, not the hot loop.
    ///
    /// # Panics
    /// If `x` or `rhs` does not have [`dim`](Self::dim) entries.
    pub fn residual_inf(&self, x: &[f64], rhs: &[f64]) -> f64 {
        let n = self.dim();
        assert!(
            x.len() == n && rhs.len() == n,
            "residual_inf: wrong lengths"
        );
        let mut y = vec![0.0; n];
        self.symv
            .apply(self.upper.row_idx(), &self.values, x, &mut y);
        y.iter()
            .zip(rhs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }
}

/// The position of each original row in the order `perm` (new -> original): its inverse.
pub(crate) fn positions(perm: &[usize]) -> Vec<usize> {
    let mut pos = vec![0usize; perm.len()];
    for (new, &old) in perm.iter().enumerate() {
        pos[old] = new;
    }
    pos
}

/// The primal rows (below `n_p`) that dual row `d` touches, from the upper-CSC pattern.
fn primal_neighbours<'a>(
    col_ptr: &[usize],
    row_idx: &'a [usize],
    n_p: usize,
    d: usize,
) -> impl Iterator<Item = usize> + 'a {
    row_idx[col_ptr[d]..col_ptr[d + 1]]
        .iter()
        .copied()
        .filter(move |&i| i < n_p)
}

/// The elimination order `perm` (new -> original) with the dual rows moved (the others
/// keep their relative order):
/// - a dual row named to follow primal unknowns (`follow[d − n_p]`, from
///   [`KktPattern::eliminate_after`]) to just after the last of them, or after its first
///   primal neighbour if that comes later, when it comes before that one;
/// - any other dual row that comes before all of its primal neighbours to just after
///   the first of them.
///
/// Its pivot is then −δ − (the Schur complement of those unknowns), not the bare −δ,
/// whose 1/δ-sized entries in L put rounding of about δ⁻¹·ε relative into every solve.
fn duals_after_a_neighbour(
    perm: &[usize],
    n_p: usize,
    col_ptr: &[usize],
    row_idx: &[usize],
    follow: &[Vec<usize>],
) -> Vec<usize> {
    let n = perm.len();
    let pos = positions(perm);
    // the dual rows to move, under the primal unknown they follow
    let mut after: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut moved = vec![false; n];
    for &d in perm.iter().filter(|&&d| d >= n_p) {
        // the later of the last named unknown and the first primal neighbour (a row
        // named to follow unknowns that are no neighbours of it still gets one)
        let first = primal_neighbours(col_ptr, row_idx, n_p, d).min_by_key(|&i| pos[i]);
        let last_named = follow
            .get(d - n_p)
            .and_then(|f| f.iter().copied().max_by_key(|&i| pos[i]));
        let target = first.into_iter().chain(last_named).max_by_key(|&i| pos[i]);
        if let Some(p) = target
            && pos[p] > pos[d]
        {
            after[p].push(d);
            moved[d] = true;
        }
    }
    let mut out = Vec::with_capacity(n);
    for &v in perm {
        if !moved[v] {
            out.push(v);
            out.extend_from_slice(&after[v]);
        }
    }
    debug_assert_eq!(out.len(), n);
    out
}

/// ‖v‖∞ (NaNs ignored, as by `f64::max`), in four interleaved running maxima: the same
/// value as one (a maximum does not depend on the order), without one long chain of
/// dependent comparisons.
fn max_abs(v: &[f64]) -> f64 {
    let mut m = [0.0f64; 4];
    let chunks = v.chunks_exact(4);
    for (mi, x) in m.iter_mut().zip(chunks.remainder()) {
        *mi = mi.max(x.abs());
    }
    for c in chunks {
        for (mi, x) in m.iter_mut().zip(c) {
            *mi = mi.max(x.abs());
        }
    }
    m[0].max(m[1]).max(m[2].max(m[3]))
}

/// Dense reference solver and random test systems (for tests and benches).
#[doc(hidden)]
pub mod reference {
    use nalgebra::{DMatrix, DVector};

    /// Dense LU solve of the KKT system given as `(row, col)` entries (either triangle,
    /// mirrored to both; repeated entries are summed) with `values`, for comparison.
    ///
    /// Returns NaNs if the dense matrix is singular.
    pub fn solve_dense(
        n_p: usize,
        n_d: usize,
        entries: &[(usize, usize)],
        values: &[f64],
        rhs: &[f64],
    ) -> Vec<f64> {
        let n = n_p + n_d;
        let mut k = DMatrix::<f64>::zeros(n, n);
        for (&(i, j), &v) in entries.iter().zip(values) {
            k[(i, j)] += v;
            if i != j {
                k[(j, i)] += v;
            }
        }
        let b = DVector::from_column_slice(rhs);
        match k.lu().solve(&b) {
            Some(x) => x.as_slice().to_vec(),
            None => vec![f64::NAN; n],
        }
    }

    /// A seeded xorshift64* generator (no `rand` dependency).
    #[derive(Clone, Debug)]
    pub struct XorShift(u64);

    impl XorShift {
        /// Starts from `seed` (0 is replaced by a fixed non-zero seed).
        pub fn new(seed: u64) -> Self {
            Self(if seed == 0 {
                0x9E37_79B9_7F4A_7C15
            } else {
                seed
            })
        }

        /// Next raw 64-bit value.
        pub fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }

        /// Uniform in [0, 1).
        pub fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }

        /// Uniform in [lo, hi).
        pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }

        /// Uniform integer in 0..n.
        pub fn index(&mut self, n: usize) -> usize {
            (self.next_u64() % n as u64) as usize
        }
    }

    /// A random strand-like KKT system: block-tridiagonal SPD M̃ with 3×3 blocks and a G
    /// with 3 nonzeros per row, D = 0. Entries are upper-triangle triplets.
    #[derive(Clone, Debug)]
    pub struct RandomKkt {
        /// Primal dimension (a multiple of 3).
        pub n_p: usize,
        /// Dual dimension.
        pub n_d: usize,
        /// `(row, col, value)`, upper triangle, no repeats.
        pub triplets: Vec<(usize, usize, f64)>,
        /// Right-hand side `(r_p, r_d)`.
        pub rhs: Vec<f64>,
    }

    impl RandomKkt {
        /// Generates a system with `n_p` (rounded up to a multiple of 3) and `n_d` rows.
        pub fn new(n_p: usize, n_d: usize, seed: u64) -> Self {
            let mut rng = XorShift::new(seed);
            let n_p = n_p.div_ceil(3) * 3;
            let nb = n_p / 3;
            let mut m = std::collections::BTreeMap::<(usize, usize), f64>::new();
            let mut row_abs = vec![0.0; n_p];
            // symmetric 3×3 diagonal blocks and random coupling blocks to the next strand node
            for b in 0..nb {
                for r in 0..3 {
                    for c in r + 1..3 {
                        let v = rng.range(-0.5, 0.5);
                        m.insert((3 * b + r, 3 * b + c), v);
                        row_abs[3 * b + r] += v.abs();
                        row_abs[3 * b + c] += v.abs();
                    }
                }
                if b + 1 < nb {
                    for r in 0..3 {
                        for c in 0..3 {
                            let v = rng.range(-0.5, 0.5);
                            m.insert((3 * b + r, 3 * (b + 1) + c), v);
                            row_abs[3 * b + r] += v.abs();
                            row_abs[3 * (b + 1) + c] += v.abs();
                        }
                    }
                }
            }
            // diagonal dominance makes M̃ SPD
            for (i, a) in row_abs.iter().enumerate() {
                m.insert((i, i), a + rng.range(0.5, 1.5));
            }
            // G: 3 distinct columns per row, stored as Gᵀ in the upper triangle
            for k in 0..n_d {
                let mut cols: Vec<usize> = Vec::with_capacity(3);
                while cols.len() < 3 {
                    let c = rng.index(n_p);
                    if !cols.contains(&c) {
                        cols.push(c);
                    }
                }
                for c in cols {
                    let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
                    m.insert((c, n_p + k), sign * rng.range(0.5, 1.5));
                }
            }
            let triplets = m.into_iter().map(|((i, j), v)| (i, j, v)).collect();
            let rhs = (0..n_p + n_d).map(|_| rng.range(-1.0, 1.0)).collect();
            Self {
                n_p,
                n_d,
                triplets,
                rhs,
            }
        }

        /// The `(row, col)` entries.
        pub fn entries(&self) -> Vec<(usize, usize)> {
            self.triplets.iter().map(|&(i, j, _)| (i, j)).collect()
        }

        /// The values, in `triplets` order.
        pub fn values(&self) -> Vec<f64> {
            self.triplets.iter().map(|&(_, _, v)| v).collect()
        }

        /// Builds a solver for this pattern and returns it with the slot of each triplet.
        pub fn build(
            &self,
            method: super::KktMethod,
        ) -> crate::Result<(super::KktSolver, Vec<usize>)> {
            self.build_planned(method, super::supernodal::JOIN_MAX_WIDTH)
        }

        /// [`build`](Self::build) with supernodes joined up to `max_join_width` wide.
        pub fn build_planned(
            &self,
            method: super::KktMethod,
            max_join_width: usize,
        ) -> crate::Result<(super::KktSolver, Vec<usize>)> {
            let mut pattern = super::KktPattern::new(self.n_p, self.n_d);
            let entries: Vec<usize> = self
                .triplets
                .iter()
                .map(|&(i, j, _)| pattern.add(i, j))
                .collect();
            let solver = pattern.finish_planned(method, max_join_width)?;
            let slots = entries.iter().map(|&e| solver.slot_of_entry(e)).collect();
            Ok((solver, slots))
        }

        /// Writes `values` (triplet order) into `solver` through `slots`.
        pub fn load(solver: &mut super::KktSolver, slots: &[usize], values: &[f64]) {
            solver.set_zero();
            for (&s, &v) in slots.iter().zip(values) {
                solver.add_value(s, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::reference::{RandomKkt, solve_dense};
    use super::*;

    const METHODS: [KktMethod; 4] = [
        KktMethod::Supernodal,
        KktMethod::Scheduled,
        KktMethod::Ldlt,
        KktMethod::Lu,
    ];

    fn max_abs(v: &[f64]) -> f64 {
        v.iter().fold(0.0, |a, b| a.max(b.abs()))
    }

    /// The solver's four-lane ‖v‖∞ is the serial fold's value for every length and
    /// remainder, with NaNs ignored alike (an all-NaN vector gives 0 in both).
    #[test]
    fn four_lane_max_abs_is_the_serial_one() {
        for n in 0..12 {
            for special in [None, Some(f64::NAN), Some(f64::NEG_INFINITY)] {
                let mut v: Vec<f64> = (0..n).map(|i| ((i * 37) % 11) as f64 - 5.5).collect();
                if let (Some(x), true) = (special, n > 0) {
                    v[(n * 5) % n] = x;
                }
                assert_eq!(super::max_abs(&v).to_bits(), max_abs(&v).to_bits(), "{v:?}");
            }
            let nan = vec![f64::NAN; n];
            assert_eq!(super::max_abs(&nan), 0.0);
        }
    }

    fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        max_abs(&d) / max_abs(b).max(1e-300)
    }

    /// factors `sys` with `method` and solves its right-hand side
    fn solve_sparse(sys: &RandomKkt, method: KktMethod) -> (KktSolver, Vec<f64>) {
        let (mut solver, slots) = sys.build(method).unwrap();
        RandomKkt::load(&mut solver, &slots, &sys.values());
        solver.factor().unwrap();
        let mut x = sys.rhs.clone();
        solver.solve_in_place(&mut x).unwrap();
        (solver, x)
    }

    /// block residuals ‖M̃Φ + Gᵀ(−λ) − r_p‖∞ and ‖GΦ − D(−λ) − r_d‖∞ from the triplets
    fn block_residuals(sys: &RandomKkt, x: &[f64]) -> (f64, f64) {
        let mut y = vec![0.0; sys.n_p + sys.n_d];
        for &(i, j, v) in &sys.triplets {
            y[i] += v * x[j];
            if i != j {
                y[j] += v * x[i];
            }
        }
        let r: Vec<f64> = y.iter().zip(&sys.rhs).map(|(a, b)| a - b).collect();
        (max_abs(&r[..sys.n_p]), max_abs(&r[sys.n_p..]))
    }

    #[test]
    fn every_method_matches_dense() {
        for (n_p, n_d, seed) in [(300, 150, 1), (300, 180, 2), (30, 12, 3)] {
            let sys = RandomKkt::new(n_p, n_d, seed);
            let dense = solve_dense(sys.n_p, sys.n_d, &sys.entries(), &sys.values(), &sys.rhs);
            for method in METHODS {
                let (solver, x) = solve_sparse(&sys, method);
                let rel = rel_diff(&x, &dense);
                assert!(
                    rel < 1e-9,
                    "{method:?} n_p={n_p} n_d={n_d}: rel diff {rel:e}"
                );
                let (rp, rd) = block_residuals(&sys, &x);
                assert!(
                    rp < 1e-10 && rd < 1e-10,
                    "{method:?}: residuals {rp:e} {rd:e}"
                );
                assert!(solver.residual_inf(&x, &sys.rhs) < 1e-10);
                if let Some(len) = solver.ldlt_factor_len() {
                    eprintln!(
                        "n_p={n_p} n_d={n_d}: nnz(K upper)={} nnz(L)={len}",
                        solver.n_slots()
                    );
                }
            }
        }
    }

    /// `cols` solved one at a time and in one pass: (one at a time, in one pass).
    fn solved_alone_and_together<const M: usize>(
        solver: &mut KktSolver,
        cols: &[Vec<f64>; M],
    ) -> ([Vec<f64>; M], [Vec<f64>; M]) {
        let mut one = cols.clone();
        for c in &mut one {
            solver.solve_unrefined_in_place(c).unwrap();
        }
        let mut many = cols.clone();
        solver
            .solve_unrefined_many(&mut many, &mut Vec::new())
            .unwrap();
        (one, many)
    }

    /// Several right-hand sides in one pass give what one-at-a-time solves give.
    #[test]
    fn many_right_hand_sides_match_single_solves() {
        let sys = RandomKkt::new(120, 50, 11);
        for method in METHODS {
            let (mut solver, slots) = sys.build(method).unwrap();
            RandomKkt::load(&mut solver, &slots, &sys.values());
            solver.factor().unwrap();
            let n = solver.dim();
            let mut cols: [Vec<f64>; 3] = std::array::from_fn(|k| {
                (0..n)
                    .map(|i| ((i * 7 + k * 13) % 11) as f64 - 5.0)
                    .collect()
            });
            cols[1].iter_mut().for_each(|v| *v = 0.0);
            cols[1][4] = 1.0;
            let (one, cols) = solved_alone_and_together(&mut solver, &cols);
            for (a, b) in cols.iter().zip(&one) {
                assert!(rel_diff(a, b) < 1e-12, "{method:?}: {:e}", rel_diff(a, b));
            }
        }
    }

    /// Unit right-hand sides given by index solve to exactly what the same unit vectors
    /// give through `solve_unrefined_many`, with every method, whatever the unit lanes
    /// held before (they are not read) and with the other lanes alongside.
    #[test]
    fn unit_right_hand_sides_by_index_match_the_unit_vectors_exactly() {
        let sys = RandomKkt::new(120, 50, 13);
        for method in METHODS {
            let (mut solver, slots) = sys.build(method).unwrap();
            RandomKkt::load(&mut solver, &slots, &sys.values());
            solver.factor().unwrap();
            let n = solver.dim();
            let units = [0, 7, n - 1];
            let dense: Vec<f64> = (0..n).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
            let mut want: [Vec<f64>; 4] = std::array::from_fn(|c| match units.get(c) {
                Some(&k) => (0..n).map(|i| if i == k { 1.0 } else { 0.0 }).collect(),
                None => dense.clone(),
            });
            let mut work = Vec::new();
            solver.solve_unrefined_many(&mut want, &mut work).unwrap();
            // stale contents and wrong lengths in the unit lanes
            let mut got: [Vec<f64>; 4] = [vec![f64::NAN; 3], vec![2.0; n], vec![], dense.clone()];
            solver
                .solve_unrefined_many_units(units, &mut got, &mut work)
                .unwrap();
            for (c, (a, b)) in got.iter().zip(&want).enumerate() {
                let same =
                    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "{method:?}: lane {c} differs");
            }
            let mut bad: [Vec<f64>; 4] = std::array::from_fn(|_| dense.clone());
            assert!(
                solver
                    .solve_unrefined_many_units([n], &mut bad, &mut work)
                    .is_err()
            );
        }
    }

    /// The supernodal multi-RHS solve gives each lane exactly what a single solve gives
    /// (the same operations per lane, side by side), for lanes that start late, early,
    /// together or never, in every position: the innervation solver's sensitivities
    /// and its guess do not depend on which lanes are solved together.
    #[test]
    fn late_starting_right_hand_sides_match_single_solves_exactly() {
        let sys = RandomKkt::new(120, 50, 12);
        let (mut solver, slots) = sys.build(KktMethod::Supernodal).unwrap();
        RandomKkt::load(&mut solver, &slots, &sys.values());
        solver.factor().unwrap();
        let n = solver.dim();
        let dense = |k: usize| -> Vec<f64> {
            (0..n)
                .map(|i| ((i * 7 + k * 13) % 11) as f64 - 5.0)
                .collect()
        };
        let unit = |i: usize| -> Vec<f64> {
            let mut v = vec![0.0; n];
            v[i] = 1.0;
            v
        };
        let cases: Vec<[Vec<f64>; 4]> = vec![
            [unit(n - 1), unit(n - 2), unit(n - 3), dense(0)],
            [dense(1), unit(n - 1), unit(60), unit(n / 2)],
            [unit(n - 1), vec![0.0; n], unit(3), unit(n - 4)],
            [dense(2), dense(3), unit(n - 1), vec![0.0; n]],
            [vec![0.0; n], vec![0.0; n], vec![0.0; n], unit(n - 5)],
            [unit(0), unit(n - 1), unit(n - 1), unit(1)],
        ];
        for (ci, cols) in cases.iter().enumerate() {
            let (one, cols) = solved_alone_and_together(&mut solver, cols);
            for (k, (a, b)) in cols.iter().zip(&one).enumerate() {
                assert!(
                    a.iter()
                        .zip(b)
                        .all(|(x, y)| x.to_bits() == y.to_bits() || x == y),
                    "case {ci}, lane {k}"
                );
            }
        }
    }

    /// The supernodal plan regroups the scheduled factorisation's arithmetic: on
    /// strand-like systems whose fundamental supernodes span every kernel (widths 1 to
    /// 16 and rows inside a supernode up to its column 15 unrolled, the rest generic)
    /// both give the same solves to rounding, with the fundamental supernodes and with
    /// them joined (whose explicit zeros must come out as zeros).
    #[test]
    fn supernodal_matches_scheduled() {
        use super::supernodal::JOIN_MAX_WIDTH;
        let bounds = |widths: &[usize]| -> Vec<usize> {
            widths
                .iter()
                .scan(0, |end, w| {
                    *end += w;
                    Some(*end)
                })
                .collect()
        };
        for (n_p, n_d, seed) in [(300, 150, 31), (90, 40, 32), (30, 12, 33)] {
            let sys = RandomKkt::new(n_p, n_d, seed);
            let mut solved = Vec::new();
            for (method, join) in [
                (KktMethod::Supernodal, 0),
                (KktMethod::Supernodal, JOIN_MAX_WIDTH),
                (KktMethod::Scheduled, 0),
            ] {
                let (mut solver, slots) = sys.build_planned(method, join).unwrap();
                RandomKkt::load(&mut solver, &slots, &sys.values());
                solver.factor().unwrap();
                let mut raw = sys.rhs.clone();
                solver.solve_unrefined_in_place(&mut raw).unwrap();
                let mut x = sys.rhs.clone();
                solver.solve_in_place(&mut x).unwrap();
                solved.push((solver, raw, x));
            }
            let [fundamental, joined] = [0, 1].map(|i| match &solved[i].0.factor {
                Factor::Supernodal { plan } => plan.widths(),
                _ => unreachable!("the first two solvers are supernodal"),
            });
            assert!(fundamental.contains(&1) && fundamental.iter().any(|&w| w >= 3));
            if n_p == 300 {
                assert!(fundamental.iter().any(|&w| w > 16), "{fundamental:?}");
            }
            if n_p == 30 {
                assert!(
                    fundamental.iter().any(|&w| w > 4 && w <= 16),
                    "{fundamental:?}"
                );
            }
            // joining merges runs of whole fundamental supernodes, none wider than the
            // limit, and does merge some here
            let (fb, jb) = (bounds(&fundamental), bounds(&joined));
            assert!(jb.len() < fb.len(), "{fundamental:?} -> {joined:?}");
            assert!(jb.iter().all(|b| fb.contains(b)));
            for (s, &w) in joined.iter().enumerate() {
                let start = if s == 0 { 0 } else { jb[s - 1] };
                let parts = fb.iter().filter(|&&b| b > start && b <= jb[s]).count();
                assert!(parts == 1 || w <= JOIN_MAX_WIDTH, "supernode {s}: {w} wide");
            }
            // the joined plan's pivots are the fundamental one's, to rounding (which the
            // bare −δ pivots of these systems' unnamed dual rows amplify: 2e-7 measured)
            let [p0, p8] = [0, 1].map(|i| match &solved[i].0.factor {
                Factor::Supernodal { plan } => {
                    (0..n_p + n_d).map(|k| plan.pivot(k)).collect::<Vec<f64>>()
                }
                _ => unreachable!(),
            });
            assert!(rel_diff(&p0, &p8) < 1e-5, "{:e}", rel_diff(&p0, &p8));
            let (_, raw_s, x_s) = &solved[2];
            for (_, raw, x) in &solved[..2] {
                // unrefined solves carry the regularised factor's rounding (pivots of
                // −δ, about 1e-6 relative here), the refined ones do not
                assert!(rel_diff(raw, raw_s) < 1e-5, "{:e}", rel_diff(raw, raw_s));
                assert!(rel_diff(x, x_s) < 1e-12, "{:e}", rel_diff(x, x_s));
            }
        }
    }

    /// The planned factorisations record what their regularisation added to the
    /// diagonal, and it is exactly that: an unrefined solve x satisfies
    /// (K + diag(P)) x = b to rounding, while K x − b is of the size of P x. That is
    /// what lets the refined solve take its first correction without a product with K.
    #[test]
    fn recorded_perturbation_is_the_regularisation() {
        // one heavy unknown (1e9 times the others, so that it dominates the mean of
        // 300) sets the regularisation's scale (δ = STATIC_REG_REL · mean |M̃ᵢᵢ|) high
        // enough for its error to stand out of the rounding, as a stiff
        // coordinate does in the plant
        let mut sys = RandomKkt::new(300, 150, 41);
        for t in &mut sys.triplets {
            if (t.0, t.1) == (0, 0) {
                t.2 *= 1e9;
            }
        }
        for method in [KktMethod::Supernodal, KktMethod::Scheduled] {
            let (mut solver, slots) = sys.build(method).unwrap();
            RandomKkt::load(&mut solver, &slots, &sys.values());
            solver.factor().unwrap();
            let p = solver.factor.perturbation().unwrap().to_vec();
            assert!(
                p[..sys.n_p].iter().all(|&v| v == 0.0),
                "{method:?}: primal pivots"
            );
            assert!(
                p[sys.n_p..].iter().all(|&v| v < 0.0),
                "{method:?}: dual pivots"
            );
            let mut x = sys.rhs.clone();
            solver.solve_unrefined_in_place(&mut x).unwrap();
            let mut kx = vec![0.0; x.len()];
            for &(i, j, v) in &sys.triplets {
                kx[i] += v * x[j];
                if i != j {
                    kx[j] += v * x[i];
                }
            }
            let (mut plain, mut perturbed) = (0.0f64, 0.0f64);
            for i in 0..x.len() {
                plain = plain.max((kx[i] - sys.rhs[i]).abs());
                perturbed = perturbed.max((kx[i] + p[i] * x[i] - sys.rhs[i]).abs());
            }
            let b = max_abs(&sys.rhs);
            // measured: 7.4e-3 against 1.4e-12 (2.1e-12 scheduled)
            assert!(perturbed < 1e-10 * b, "{method:?}: {perturbed:e}");
            assert!(
                plain > 1e5 * perturbed,
                "{method:?}: {plain:e} {perturbed:e}"
            );
        }
    }

    /// The refinement reads the caller's values in place, so a change after the
    /// factorisation makes every solve an error until the next factor, never a
    /// refinement against a matrix that was not factored.
    #[test]
    fn changed_values_need_a_new_factorisation() {
        let sys = RandomKkt::new(30, 12, 5);
        for method in METHODS {
            let (mut solver, slots) = sys.build(method).unwrap();
            let change: [&dyn Fn(&mut KktSolver); 3] = [
                &|s| s.add_value(0, 1.0),
                &|s| s.values_mut()[1] *= 2.0,
                &|s| s.set_zero(),
            ];
            for edit in change {
                RandomKkt::load(&mut solver, &slots, &sys.values());
                solver.factor().unwrap();
                edit(&mut solver);
                let mut x = sys.rhs.clone();
                let err = solver.solve_in_place(&mut x).unwrap_err().to_string();
                assert!(err.contains("without a successful factor()"), "{err}");
                let mut cols: [Vec<f64>; 3] = std::array::from_fn(|_| sys.rhs.clone());
                assert!(
                    solver
                        .solve_unrefined_many(&mut cols, &mut Vec::new())
                        .is_err()
                );
            }
        }
    }

    /// A solve started from the unrefined solution of another right-hand side (the
    /// innervation step's guess at the previous activations) ends where a plain solve
    /// does, for a nearby right-hand side and for an unrelated one alike.
    #[test]
    fn solve_from_a_guess_matches_a_plain_solve() {
        let sys = RandomKkt::new(120, 50, 51);
        let other = RandomKkt::new(120, 50, 52);
        for method in METHODS {
            let (mut solver, slots) = sys.build(method).unwrap();
            RandomKkt::load(&mut solver, &slots, &sys.values());
            solver.factor().unwrap();
            let mut plain = sys.rhs.clone();
            solver.solve_in_place(&mut plain).unwrap();
            let nearby: Vec<f64> = sys.rhs.iter().map(|b| b * (1.0 + 1e-3)).collect();
            for guess_rhs in [nearby, other.rhs.clone()] {
                let mut guess = guess_rhs.clone();
                solver.solve_unrefined_in_place(&mut guess).unwrap();
                let mut x = sys.rhs.clone();
                solver.solve_from_guess(&mut x, &guess, &guess_rhs).unwrap();
                // both are refined to REFINE_TOL_REL: they agree to about that
                let rel = rel_diff(&x, &plain);
                assert!(rel < 1e-10, "{method:?}: {rel:e}");
                assert!(solver.residual_inf(&x, &sys.rhs) < 1e-10);
            }
            // a "guess" that is no solve of its right-hand side at all, 1e200 off: the
            // refinement cannot recover within its steps and the solve falls back to b
            let wild: Vec<f64> = (0..sys.rhs.len())
                .map(|i| 1e200 * ((i % 7) as f64 - 3.0))
                .collect();
            let mut x = sys.rhs.clone();
            solver
                .solve_from_guess(&mut x, &wild, &vec![0.0; wild.len()])
                .unwrap();
            let rel = rel_diff(&x, &plain);
            assert!(rel < 1e-10, "{method:?}: wild guess {rel:e}");
            // a bad guess is an error naming it, not a wrong answer
            let mut x = sys.rhs.clone();
            let mut bad = sys.rhs.clone();
            bad[3] = f64::NAN;
            let err = solver
                .solve_from_guess(&mut x, &bad, &sys.rhs)
                .unwrap_err()
                .to_string();
            assert!(err.contains("non-finite guess"), "{err}");
        }
    }

    /// The planned factorisations pivot every dual row after one of its primal
    /// neighbours; faer's AMD order puts low-degree dual rows first. The reordering
    /// moves only dual rows, each to just after its first primal neighbour, and keeps
    /// the order of everything else, on any order (here one with every dual row first).
    #[test]
    fn dual_rows_are_pivoted_after_a_primal_neighbour() {
        for (n_p, n_d, seed) in [(300, 150, 1), (30, 12, 3)] {
            let sys = RandomKkt::new(n_p, n_d, seed);
            for method in [KktMethod::Supernodal, KktMethod::Scheduled] {
                let (solver, _) = sys.build(method).unwrap();
                assert_eq!(solver.duals_follow_a_neighbour(), Some(true), "{method:?}");
            }
            let (solver, _) = sys.build(KktMethod::Ldlt).unwrap();
            assert_eq!(solver.duals_follow_a_neighbour(), None);
            let n = n_p + n_d;
            let (cp, ri) = (solver.upper.col_ptr(), solver.upper.row_idx());
            let duals_first: Vec<usize> = (n_p..n).rev().chain(0..n_p).collect();
            let out = duals_after_a_neighbour(&duals_first, n_p, cp, ri, &[]);
            let mut sorted = out.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..n).collect::<Vec<_>>(), "a permutation");
            let primal: Vec<usize> = out.iter().copied().filter(|&v| v < n_p).collect();
            assert_eq!(primal, (0..n_p).collect::<Vec<_>>(), "primal order kept");
            let mut without_neighbours = Vec::new();
            for (k, &d) in out.iter().enumerate().filter(|(_, d)| **d >= n_p) {
                // the primal row just before d (past other moved dual rows) is its
                // neighbour that came first
                match (
                    out[..k].iter().rev().find(|&&v| v < n_p),
                    primal_neighbours(cp, ri, n_p, d).min(),
                ) {
                    (Some(&before), Some(first)) => assert_eq!(before, first, "dual row {d}"),
                    (_, None) => without_neighbours.push(d),
                    (None, Some(_)) => panic!("dual row {d} before every primal row"),
                }
            }
            // rows with no primal neighbour stay where they were, in their order
            let kept: Vec<usize> = duals_first
                .iter()
                .copied()
                .filter(|d| without_neighbours.contains(d))
                .collect();
            assert_eq!(without_neighbours, kept);
        }
        // a hand-made pattern with a dual row that touches no primal unknown (4, which
        // stays first), one that touches 1 and 2 (5, moved after 2, the first of them in
        // this order) and one already after its neighbour (6, after 0)
        let mut pattern = KktPattern::new(4, 3);
        for (i, j) in [(0, 1), (1, 2), (2, 3), (5, 1), (5, 2), (6, 0), (6, 1)] {
            pattern.add(i, j);
        }
        let mut named = pattern.clone();
        let solver = pattern.finish(KktMethod::Supernodal).unwrap();
        let (cp, ri) = (solver.upper.col_ptr(), solver.upper.row_idx());
        let order = [4, 5, 3, 2, 0, 6, 1];
        assert_eq!(
            duals_after_a_neighbour(&order, 4, cp, ri, &[]),
            vec![4, 3, 2, 5, 0, 6, 1]
        );
        // named to follow 1, both 5 (before all its neighbours) and 6 (already after
        // its first one) go after 1, in their order
        named.eliminate_after(5, &[1]);
        named.eliminate_after(6, &[1, 0]);
        let follow = named.follow.clone();
        assert_eq!(
            duals_after_a_neighbour(&order, 4, cp, ri, &follow),
            vec![4, 3, 2, 0, 1, 5, 6]
        );
        let solver = named.finish(KktMethod::Supernodal).unwrap();
        assert_eq!(solver.duals_follow_a_neighbour(), Some(true));
        assert_eq!(solver.named_predecessors(6), &[1, 0]);
        assert!(solver.named_predecessors(4).is_empty() && solver.named_predecessors(0).is_empty());
    }

    /// A dual row whose first neighbour in the order has a tiny coefficient pivots at
    /// about the bare −δ; named to follow the neighbour with the large coefficient, it
    /// pivots at −δ minus that neighbour's Schur complement. The row touches two of six
    /// densely coupled primal unknowns, so the fill-reducing order puts it first and the
    /// reordering after whichever of the two comes first; that one gets the tiny
    /// coefficient.
    #[test]
    fn a_named_neighbour_sets_the_dual_pivot() {
        let pattern = || {
            let mut p = KktPattern::new(6, 1);
            for i in 0..6 {
                for j in i..6 {
                    p.add(i, j);
                }
            }
            p.add(0, 6);
            p.add(1, 6);
            p
        };
        let unnamed = pattern().finish(KktMethod::Supernodal).unwrap();
        let pos = positions(unnamed.elimination_order().unwrap());
        let (a, b) = if pos[0] < pos[1] { (0, 1) } else { (1, 0) };
        assert!(
            pos[6] > pos[a] && pos[6] < pos[b],
            "dual row right after its first neighbour"
        );
        let mut named = pattern();
        named.eliminate_after(6, &[b]);
        let named = named.finish(KktMethod::Supernodal).unwrap();
        let mut pivots = Vec::new();
        for mut solver in [unnamed, named] {
            for i in 0..6 {
                for j in i..6 {
                    let v = if i == j { 4.0 } else { 0.5 };
                    solver.add_value(solver.slot(i, j).unwrap(), v);
                }
            }
            solver.add_value(solver.slot(a, 6).unwrap(), 1e-9);
            solver.add_value(solver.slot(b, 6).unwrap(), 1.0);
            solver.factor().unwrap();
            let k = positions(solver.elimination_order().unwrap())[6];
            let pivot = match &solver.factor {
                Factor::Supernodal { plan } => plan.pivot(k),
                _ => unreachable!(),
            };
            pivots.push((pivot, solver.delta));
        }
        let [(bare, delta), (named_pivot, _)] = [pivots[0], pivots[1]];
        assert!(
            (bare + delta).abs() < 1e-3 * delta,
            "{bare:e} against −δ = {:e}",
            -delta
        );
        assert!(named_pivot < -0.1, "{named_pivot:e}");
    }

    /// The dynamic regularisation's threshold stays under the static δ: a dual row with
    /// no primal neighbour keeps its bare −δ pivot even where the largest |M̃ᵢᵢ| is far
    /// above the mean that sets δ (here 2000 unknowns, one of them 1e8 times heavier).
    #[test]
    fn a_bare_dual_pivot_keeps_the_static_delta() {
        let n_p = 2000;
        let mut pattern = KktPattern::new(n_p, 1);
        for i in 0..n_p {
            pattern.add(i, i);
        }
        let mut solver = pattern.finish(KktMethod::Supernodal).unwrap();
        for i in 0..n_p {
            let v = if i == 0 { 1e8 } else { 1.0 };
            solver.add_value(solver.slot(i, i).unwrap(), v);
        }
        solver.factor().unwrap();
        let p = solver.factor.perturbation().unwrap()[n_p];
        assert!(solver.delta < DYNAMIC_EPS_REL * 1e8, "the case this guards");
        assert_eq!(p, -solver.delta);
    }

    #[test]
    fn diagonals_are_added_and_duplicates_share_a_slot() {
        let mut p = KktPattern::new(2, 1);
        let a = p.add(0, 2);
        assert_eq!(p.add(2, 0), a);
        assert_eq!(p.add(0, 2), a);
        let s = p.finish(KktMethod::Ldlt).unwrap();
        assert_eq!(s.n_slots(), 4);
        for i in 0..3 {
            assert!(s.slot(i, i).is_some());
        }
        assert_eq!(s.slot(2, 0), Some(s.slot_of_entry(a)));
        assert_eq!(s.slot(0, 1), None);
        // the slots are the upper compressed-column order: (0,0) (1,1) (0,2) (2,2)
        assert_eq!(s.entries(), &[(0, 0), (1, 1), (0, 2), (2, 2)]);
        assert_eq!(s.slot_of_entry(a), 2);
    }

    #[test]
    fn refactor_with_new_values_reuses_the_pattern() {
        let sys = RandomKkt::new(300, 150, 7);
        for method in METHODS {
            let (mut solver, slots) = sys.build(method).unwrap();
            for round in 0..3 {
                // new values on the same pattern: scale M̃, perturb G
                let vals: Vec<f64> = sys
                    .triplets
                    .iter()
                    .enumerate()
                    .map(|(k, &(_, j, v))| {
                        if j >= sys.n_p {
                            v * (1.0 + 0.1 * round as f64) + 0.01 * (k % 7) as f64
                        } else {
                            v * (1.0 + round as f64)
                        }
                    })
                    .collect();
                RandomKkt::load(&mut solver, &slots, &vals);
                solver.factor().unwrap();
                let mut x = sys.rhs.clone();
                solver.solve_in_place(&mut x).unwrap();
                let dense = solve_dense(sys.n_p, sys.n_d, &sys.entries(), &vals, &sys.rhs);
                let rel = rel_diff(&x, &dense);
                assert!(rel < 1e-9, "{method:?} round {round}: rel diff {rel:e}");
            }
        }
    }

    /// The workspace must never change a result (STYLE §6.2): a reused solver gives the
    /// same bits as a fresh one.
    #[test]
    fn reused_solver_matches_fresh_bit_for_bit() {
        let sys = RandomKkt::new(300, 150, 21);
        let other = RandomKkt::new(300, 150, 22);
        for method in METHODS {
            let (_, fresh) = solve_sparse(&sys, method);
            let (mut solver, slots) = sys.build(method).unwrap();
            // factor and solve another right-hand side first
            RandomKkt::load(&mut solver, &slots, &sys.values());
            solver.factor().unwrap();
            let mut junk = other.rhs.clone();
            solver.solve_in_place(&mut junk).unwrap();
            RandomKkt::load(&mut solver, &slots, &sys.values());
            solver.factor().unwrap();
            let mut x = sys.rhs.clone();
            solver.solve_in_place(&mut x).unwrap();
            assert!(
                x.iter()
                    .zip(&fresh)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{method:?}"
            );
        }
    }

    #[test]
    fn deactivated_dual_row_gives_zero_lambda_and_leaves_the_rest() {
        let sys = RandomKkt::new(300, 150, 11);
        let k = 40;
        let col_k = sys.n_p + k;
        // same pattern, row k switched off: G row zero, D = 1 (−D on the diagonal), r_d,k = 0
        let mut off = sys.clone();
        for t in &mut off.triplets {
            if t.1 == col_k && t.0 < sys.n_p {
                t.2 = 0.0;
            }
        }
        off.triplets.push((col_k, col_k, -1.0));
        off.rhs[col_k] = 0.0;
        // the system without row k
        let mut small = RandomKkt {
            n_p: sys.n_p,
            n_d: sys.n_d - 1,
            triplets: Vec::new(),
            rhs: Vec::new(),
        };
        let shrink = |i: usize| if i > col_k { i - 1 } else { i };
        for &(i, j, v) in &sys.triplets {
            if i != col_k && j != col_k {
                small.triplets.push((shrink(i), shrink(j), v));
            }
        }
        small.rhs = sys
            .rhs
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != col_k)
            .map(|(_, &v)| v)
            .collect();
        for method in METHODS {
            let (_, x_off) = solve_sparse(&off, method);
            let (_, x_small) = solve_sparse(&small, method);
            assert!(
                x_off[col_k].abs() < 1e-14,
                "{method:?}: λ_k = {:e}",
                x_off[col_k]
            );
            let rest: Vec<f64> = x_off
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != col_k)
                .map(|(_, &v)| v)
                .collect();
            let rel = rel_diff(&rest, &x_small);
            assert!(rel < 1e-10, "{method:?}: rel diff {rel:e}");
        }
    }

    #[test]
    fn multiple_right_hand_sides_after_one_factorisation() {
        let sys = RandomKkt::new(300, 150, 5);
        let entries = sys.entries();
        let vals = sys.values();
        let mut rng = super::reference::XorShift::new(99);
        for method in METHODS {
            let (mut solver, slots) = sys.build(method).unwrap();
            RandomKkt::load(&mut solver, &slots, &vals);
            solver.factor().unwrap();
            for _ in 0..7 {
                let b: Vec<f64> = (0..solver.dim()).map(|_| rng.range(-1.0, 1.0)).collect();
                let mut x = b.clone();
                solver.solve_in_place(&mut x).unwrap();
                let dense = solve_dense(sys.n_p, sys.n_d, &entries, &vals, &b);
                assert!(rel_diff(&x, &dense) < 1e-9, "{method:?}");
                assert!(solver.residual_inf(&x, &b) < 1e-10);
            }
        }
    }

    #[test]
    fn nan_value_or_rhs_is_an_error_not_a_panic() {
        let sys = RandomKkt::new(30, 12, 4);
        for method in METHODS {
            let (mut solver, slots) = sys.build(method).unwrap();
            let mut vals = sys.values();
            // a NaN in a G entry names its dual row
            let t = sys
                .triplets
                .iter()
                .position(|&(_, j, _)| j == sys.n_p + 5)
                .unwrap();
            vals[t] = f64::NAN;
            RandomKkt::load(&mut solver, &slots, &vals);
            let err = solver.factor().unwrap_err().to_string();
            assert!(err.contains("dual row 5"), "{err}");
            // solving after a failed factorisation is an error too
            let mut x = sys.rhs.clone();
            assert!(solver.solve_in_place(&mut x).is_err());
            // a NaN in M̃ names a primal row
            let mut vals = sys.values();
            vals[0] = f64::INFINITY;
            RandomKkt::load(&mut solver, &slots, &vals);
            let err = solver.factor().unwrap_err().to_string();
            assert!(err.contains("primal row"), "{err}");
            // a NaN right-hand side
            RandomKkt::load(&mut solver, &slots, &sys.values());
            solver.factor().unwrap();
            x[sys.n_p + 2] = f64::NAN;
            let err = solver.solve_in_place(&mut x).unwrap_err().to_string();
            assert!(err.contains("dual row 2"), "{err}");
            // wrong length
            assert!(solver.solve_in_place(&mut [0.0; 3]).is_err());
        }
    }

    /// Two identical constraint rows make the exact KKT matrix singular. Both methods
    /// still factor (the −δ dual regularisation makes the matrix quasi-definite). For a
    /// consistent right-hand side (equal r_d) they return the least-norm split λ₀ = λ₁
    /// (LDLᵀ to 1e-5, 2e-6 seen since δ is relative to the mean |M̃ᵢᵢ| instead of the
    /// largest; LU only to ~1e-3; round-off in the null direction λ₀ − λ₁ is amplified by
    /// 1/δ) with both block residuals at round-off level; for contradictory r_d the solve
    /// reports an error naming the offending row instead of a wrong answer.
    #[test]
    fn rank_deficient_g() {
        let mut sys = RandomKkt::new(300, 150, 13);
        let (c0, c1) = (sys.n_p, sys.n_p + 1);
        // copy dual row 0 onto dual row 1
        sys.triplets.retain(|t| t.1 != c1 || t.0 >= sys.n_p);
        let row0: Vec<(usize, usize, f64)> = sys
            .triplets
            .iter()
            .filter(|t| t.1 == c0 && t.0 < sys.n_p)
            .map(|&(i, _, v)| (i, c1, v))
            .collect();
        sys.triplets.extend(row0);
        sys.rhs[c1] = sys.rhs[c0];
        for method in METHODS {
            let (mut solver, x) = solve_sparse(&sys, method);
            let (rp, rd) = block_residuals(&sys, &x);
            assert!(
                rp < 1e-9 && rd < 1e-9,
                "{method:?}: residuals {rp:e} {rd:e}"
            );
            let split = (x[c0] - x[c1]).abs() / x[c0].abs().max(1e-12);
            // LU's round-off in the null direction is amplified by 1/δ: split only ≈ equal
            let split_tol = if method != KktMethod::Lu { 1e-5 } else { 1e-3 };
            assert!(
                split < split_tol,
                "{method:?}: λ₀ = {:e}, λ₁ = {:e}",
                x[c0],
                x[c1]
            );
            // contradictory duplicate rows: an error, not a wrong answer
            let mut b = sys.rhs.clone();
            b[c1] += 0.5;
            let err = solver.solve_in_place(&mut b).unwrap_err().to_string();
            assert!(err.contains("dual row"), "{method:?}: {err}");
        }
    }
}
