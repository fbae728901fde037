//! `Workspace`: everything a step computes and reuses, allocated once per model (STYLE
//! §6.2): the KKT pattern and its value slots, the factorisation, per-strand force
//! buffers, constraint rows, right-hand sides and solutions. It never changes a result:
//! a fresh workspace and a reused one give the same numbers (tested in the pipeline
//! tests).

use crate::constraint::{Constraint, ConstraintKind, PointBasis, StrandPoint};
use crate::dofs::CtrlDof;
use crate::error::{Result, SimError};
use crate::kkt::{KktMethod, KktPattern, KktSolver};
use crate::model::Model;
use crate::state::State;
use crate::strand::StrandForces;

/// The coupling slots of the SO slide coordinate to one control point: (strand, control
/// point within the strand, the KKT value slots of its x, y and z unknowns).
pub type SlideCoupling = (usize, usize, [usize; 3]);

/// The KKT value slots of one stored 3×3 block (a, a + k) of a strand's band: entry
/// (i, j) of the block at `slots[3·i + j]`, [`NO_SLOT`] for the lower triangle of a
/// diagonal block (stored once, as its transpose). A block with a fixed control point
/// (which has no unknowns) has no slots and is not listed. A block with a control point on the
/// globe sits in ω's rows or columns and is written through that point's J (`dofs.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockSlots {
    /// Block row (control point).
    pub a: usize,
    /// Block offset: the block column is `a + k`, k ≤ 3.
    pub k: usize,
    /// The nine value slots.
    pub slots: [usize; 9],
    /// The globe points (`ExactGroups::globe_points` index) of the block's row and
    /// column control points, if they are on the globe.
    pub globe: [Option<usize>; 2],
    /// Whether the block is the strand's symmetric block as it is (no point on the globe)
    /// with every slot of its stored part: all nine off the diagonal (k > 0), the upper
    /// six on it. The step then writes the six distinct values
    /// ([`Sym3`](crate::strand::Sym3)) straight to their slots.
    pub plain: bool,
    /// For a plain block whose every column is stored in consecutive slots (rows
    /// ascending: (0..3, j), or (0..=j, j) in a diagonal block; or, off the diagonal,
    /// every row), all within a window of [`WINDOW`] values that fits in the values: the
    /// window's first slot, and the first slot of each column (row) as an offset in it. The step adds a column as one slice of a
    /// `[f64; WINDOW]` at a u8 offset, which needs no bounds check.
    pub columns: Option<(usize, [u8; 3])>,
}

/// The length of a [`BlockSlots::columns`] window: a column of up to three values at
/// any u8 offset.
pub const WINDOW: usize = u8::MAX as usize + 3;

/// One constraint row entry written into the KKT values: row value `entry` (the
/// constraint's entries in pattern order) into `slot`. `first` marks the first entry of
/// the constraint with that slot: it sets the value, later ones add to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowWrite {
    /// KKT value slot.
    pub slot: usize,
    /// Index into the constraint's row values.
    pub entry: usize,
    /// Whether this entry sets the slot (else it adds).
    pub first: bool,
}

/// Consecutive entries of a constraint's row values that set consecutive KKT value
/// slots: entries `entry..entry + len` into slots `slot..slot + len`, each the first
/// entry of its slot ([`RowWrite::first`]). The step writes a run as one pair of slices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowRun {
    /// First KKT value slot.
    pub slot: usize,
    /// First index into the constraint's row values.
    pub entry: usize,
    /// Number of entries.
    pub len: usize,
}

/// Marks an entry of [`BlockSlots`] without a slot of its own.
pub const NO_SLOT: usize = usize::MAX;

/// Scratch of one model: build one per model and do not change the model while it is in
/// use (the constraint rows of the last evaluation are reused for an identical
/// configuration).
pub struct Workspace {
    /// The KKT solver (pattern, values, factorisation).
    pub kkt: KktSolver,
    /// Value slots of the globe's 3×3 block, upper triangle, row-major (i ≤ j).
    pub globe_slots: Vec<(usize, usize, usize)>,
    /// Value slots of each strand's block band, block by block (upper triangle).
    pub strand_slots: Vec<Vec<BlockSlots>>,
    /// The SO slide coordinate's slots: its diagonal, and its coupling to the unknowns
    /// of every control point of the two SO tendon strands that has them.
    pub slide_slots: Option<(usize, Vec<SlideCoupling>)>,
    /// Scalar columns of each constraint's rows (`None` for a fixed control point).
    pub patterns: Vec<Vec<Vec<Option<usize>>>>,
    /// Where each constraint's row entries go in the KKT values, per constraint in
    /// pattern order, without the entries of fixed control points (which have no slot);
    /// entries of strand points sharing an unknown share a slot and are summed.
    pub g_writes: Vec<Vec<RowWrite>>,
    /// The same writes as the step makes them, per constraint: the entries that set
    /// their slots as runs of consecutive slots, then those that add (in `g_writes`
    /// order; each adds after its slot's first entry, as there).
    pub g_runs: Vec<(Vec<RowRun>, Vec<RowWrite>)>,
    /// Slot of each dual row's diagonal.
    pub dual_diag_slots: Vec<usize>,
    /// Row coefficient values, per constraint, in pattern order (reused by the next
    /// evaluation at the same configuration, so private to the crate).
    pub(crate) row_values: Vec<Vec<f64>>,
    /// Position error per row \[m\] (likewise).
    pub(crate) g: Vec<f64>,
    /// Largest position error of each constraint met by the numbering
    /// ([`Model::exact`]) \[m\]: 0 in any state the step made from a consistent one.
    pub(crate) g_exact: Vec<f64>,
    /// Whether each row is active this step.
    pub row_active: Vec<bool>,
    /// Strand force buffers.
    pub forces: Vec<StrandForces>,
    /// Right-hand side without activation; then the solution.
    pub x: Vec<f64>,
    /// Per-muscle right-hand-side columns ∂rhs/∂a_i (primal rows only).
    pub rhs_active: Vec<Vec<f64>>,
    /// Where each `rhs_active[i]` can be non-zero: the scalar unknowns of muscle i's
    /// contractile strands, as merged ranges. The step clears and adds into them every
    /// step and nothing else, so the dot products and sums over a column only visit these.
    pub active_ranges: [Vec<std::ops::Range<usize>>; 6],
    /// When the step solves for the activations: the globe rows of K⁻¹ (y_k = K⁻¹ e_k,
    /// k = 0..3), whose dot products with the right-hand sides are v_f and H_x, and
    /// (k = 3) the unrefined velocities at the previous step's activations, from which
    /// the velocity solve starts.
    pub adjoint: [Vec<f64>; 4],
    /// The right-hand side of `adjoint[3]`.
    pub guess_rhs: Vec<f64>,
    /// Side-by-side scratch of the four solves.
    pub adjoint_work: Vec<[f64; 4]>,
    /// Per-strand scratch for the banded products of the right-hand side.
    pub band_product: Vec<nalgebra::Vector3<f64>>,
    /// Right-hand side kept for residual checks.
    pub rhs: Vec<f64>,
    /// The configuration `row_values` and `g` were last evaluated at.
    pub(crate) constraints_at: EvaluatedAt,
    /// Per constraint: where a row's three coefficients on a globe point start in
    /// `row_values`, and which globe point it is (they are moved onto ω, c → p × c).
    pub(crate) globe_triples: Vec<Vec<(usize, usize)>>,
    /// Per globe point: p = R·r at the orientation of the state last stepped from or
    /// evaluated (set at the step's start and with every constraint evaluation) \[m\].
    pub(crate) arms: Vec<nalgebra::Vector3<f64>>,
}

/// A copy of the configuration a constraint evaluation was made at: control points,
/// orientation and trochlea parameters, compared bit for bit.
#[derive(Debug, Clone, Default)]
pub(crate) struct EvaluatedAt {
    valid: bool,
    q: Vec<nalgebra::Vector3<f64>>,
    globe_q: [f64; 4],
    trochlea_u: Vec<f64>,
}

impl EvaluatedAt {
    /// Whether `state`'s configuration is exactly the recorded one.
    pub(crate) fn matches(&self, state: &State) -> bool {
        let same = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        self.valid
            && same(self.globe_q.as_slice(), state.globe_q.coords.as_slice())
            && same(&self.trochlea_u, &state.trochlea_u)
            && self.q.len() == state.q.len()
            && self
                .q
                .iter()
                .zip(&state.q)
                .all(|(a, b)| same(a.as_slice(), b.as_slice()))
    }

    /// Records `state`'s configuration.
    pub(crate) fn record(&mut self, state: &State) {
        self.valid = true;
        self.q.clone_from(&state.q);
        self.globe_q
            .copy_from_slice(state.globe_q.coords.as_slice());
        self.trochlea_u.clone_from(&state.trochlea_u);
    }
}

impl Workspace {
    /// Allocates the workspace and does the KKT symbolic analysis.
    ///
    /// # Errors
    /// As [`KktPattern::finish`].
    pub fn new(model: &Model) -> Result<Workspace> {
        Self::with_method(model, KktMethod::default())
    }

    /// As [`Workspace::new`] with a chosen factorisation.
    ///
    /// # Errors
    /// As [`KktPattern::finish`].
    pub fn with_method(model: &Model, method: KktMethod) -> Result<Workspace> {
        let n_p = model.n_dof;
        let n_d = model.n_rows;
        let mut pat = KktPattern::new(n_p, n_d);
        // globe block
        let mut globe_slots = Vec::new();
        for i in 0..3 {
            for j in i..3 {
                globe_slots.push((i, j, pat.add(i, j)));
            }
        }
        // strand bands: 3x3 blocks for control points within 3 of each other
        let mut strand_slots = Vec::with_capacity(model.strands.len());
        for (s, info) in model.strands.iter().enumerate() {
            let n = info.strand.n_ctrl();
            let mut slots = Vec::new();
            for a in 0..n {
                for b in a..(a + 4).min(n) {
                    let mut blk = BlockSlots {
                        a,
                        k: b - a,
                        slots: [NO_SLOT; 9],
                        globe: [model.ctrl(s, a).globe(), model.ctrl(s, b).globe()],
                        plain: false,
                        columns: None,
                    };
                    // a fixed control point has no rows or columns; a diagonal block is
                    // stored as its upper triangle
                    if let (Some(ra), Some(cb)) = (model.dof(s, a), model.dof(s, b)) {
                        for i in 0..3 {
                            for j in 0..3 {
                                if b > a || i <= j {
                                    blk.slots[3 * i + j] = pat.add(ra + i, cb + j);
                                }
                            }
                        }
                    }
                    blk.plain = blk.globe == [None, None]
                        && blk
                            .slots
                            .iter()
                            .enumerate()
                            .all(|(e, &slot)| (slot != NO_SLOT) == (b > a || e / 3 <= e % 3));
                    // (a block without unknowns, at a fixed control point, has nothing
                    // to write)
                    if blk.slots.iter().any(|&e| e != NO_SLOT) {
                        slots.push(blk);
                    }
                }
            }
            strand_slots.push(slots);
        }
        // the SO slide coordinate: diagonal and couplings to both tendon strands
        let slide_slots = model.trochlea_slide.map(|t| {
            let diag = pat.add(t.dof, t.dof);
            let mut cpl = Vec::new();
            for s in [t.proximal, t.distal] {
                for a in 0..model.strands[s].strand.n_ctrl() {
                    if let Some(d) = model.dof(s, a) {
                        let slots = [0, 1, 2].map(|axis| pat.add(d + axis, t.dof));
                        cpl.push((s, a, slots));
                    }
                }
            }
            (diag, cpl)
        });
        // constraint rows
        let mut patterns = Vec::with_capacity(model.constraints.len());
        let mut g_slots = Vec::with_capacity(model.constraints.len());
        let mut row_values = Vec::with_capacity(model.constraints.len());
        let mut dual_diag_slots = vec![0; n_d];
        let mut globe_triples = Vec::with_capacity(model.constraints.len());
        for (ci, c) in model.constraints.iter().enumerate() {
            check_strand_points(model, c)?;
            globe_triples.push(globe_triples_of(model, c)?);
            let rows = c.pattern(&model.knots, &|s, k| model.dof(s, k));
            let main = main_columns(model, c);
            let mut slots = Vec::new();
            for (r, cols) in rows.iter().enumerate() {
                let row = n_p + model.row_offset[ci] + r;
                for col in cols {
                    slots.push(col.map_or(NO_SLOT, |col| pat.add(row, col)));
                }
                dual_diag_slots[model.row_offset[ci] + r] = pat.add(row, row);
                // eliminated after the unknowns with the largest coefficients it has
                let named: Vec<usize> = main
                    .iter()
                    .copied()
                    .filter(|m| cols.contains(&Some(*m)))
                    .collect();
                pat.eliminate_after(row, &named);
            }
            row_values.push(vec![0.0; slots.len()]);
            g_slots.push(slots);
            patterns.push(rows);
        }
        let kkt = pat.finish(method)?;
        // the pattern numbered the entries as they came; the solver's slots are its own
        let slot = |e: usize| kkt.slot_of_entry(e);
        for g in &mut globe_slots {
            g.2 = slot(g.2);
        }
        for blk in strand_slots.iter_mut().flatten() {
            for e in blk.slots.iter_mut().filter(|e| **e != NO_SLOT) {
                *e = slot(*e);
            }
            blk.columns = block_columns(blk, kkt.n_slots());
        }
        let slide_slots = slide_slots.map(|(diag, cpl)| {
            let cpl = cpl
                .into_iter()
                .map(|(s, a, e)| (s, a, e.map(slot)))
                .collect();
            (slot(diag), cpl)
        });
        for e in dual_diag_slots.iter_mut() {
            *e = slot(*e);
        }
        let g_writes: Vec<Vec<RowWrite>> = g_slots
            .iter()
            .map(|entries| {
                let mut seen = Vec::new();
                entries
                    .iter()
                    .enumerate()
                    .filter(|(_, e)| **e != NO_SLOT)
                    .map(|(entry, &e)| {
                        let slot = slot(e);
                        let first = !seen.contains(&slot);
                        seen.push(slot);
                        RowWrite { slot, entry, first }
                    })
                    .collect()
            })
            .collect();
        let dim = n_p + n_d;
        Ok(Workspace {
            kkt,
            globe_slots,
            strand_slots,
            slide_slots,
            patterns,
            g_runs: g_writes.iter().map(|w| row_runs(w)).collect(),
            g_writes,
            dual_diag_slots,
            row_values,
            g: vec![0.0; n_d],
            g_exact: vec![0.0; model.exact.len()],
            row_active: vec![true; n_d],
            forces: model
                .strands
                .iter()
                .map(|s| StrandForces::new(&s.strand))
                .collect(),
            x: vec![0.0; dim],
            rhs_active: vec![vec![0.0; dim]; 6],
            active_ranges: std::array::from_fn(|mi| {
                // the unknowns of muscle mi's contractile strands, merged into ranges
                let mut first: Vec<usize> = (0..model.strands.len())
                    .filter(|&s| model.strand_activation_index(s) == Some(mi))
                    .flat_map(|s| (0..model.strands[s].strand.n_ctrl()).map(move |k| (s, k)))
                    .filter_map(|(s, k)| model.dof(s, k))
                    .collect();
                first.sort_unstable();
                first.dedup();
                let mut ranges: Vec<std::ops::Range<usize>> = Vec::new();
                for d in first {
                    match ranges.last_mut() {
                        Some(last) if last.end == d => last.end = d + 3,
                        _ => ranges.push(d..d + 3),
                    }
                }
                ranges
            }),
            adjoint: std::array::from_fn(|_| vec![0.0; dim]),
            guess_rhs: vec![0.0; dim],
            adjoint_work: Vec::with_capacity(dim),
            band_product: vec![
                nalgebra::Vector3::zeros();
                model
                    .strands
                    .iter()
                    .map(|s| s.strand.n_ctrl())
                    .max()
                    .unwrap_or(0)
            ],
            rhs: vec![0.0; dim],
            constraints_at: EvaluatedAt::default(),
            globe_triples,
            arms: vec![nalgebra::Vector3::zeros(); model.exact_groups.globe_points().len()],
        })
    }
}

/// A constraint's [`Workspace::g_runs`] from its writes.
fn row_runs(writes: &[RowWrite]) -> (Vec<RowRun>, Vec<RowWrite>) {
    let mut runs: Vec<RowRun> = Vec::new();
    for w in writes.iter().filter(|w| w.first) {
        match runs.last_mut() {
            Some(r) if r.slot + r.len == w.slot && r.entry + r.len == w.entry => r.len += 1,
            _ => runs.push(RowRun {
                slot: w.slot,
                entry: w.entry,
                len: 1,
            }),
        }
    }
    let adds = writes.iter().filter(|w| !w.first).copied().collect();
    (runs, adds)
}

/// The [`BlockSlots::columns`] of a block among `n_slots` values, if it has them: the
/// window starts at the block's first slot, or earlier where it would run past the end.
fn block_columns(blk: &BlockSlots, n_slots: usize) -> Option<(usize, [u8; 3])> {
    if !blk.plain {
        return None;
    }
    let rows = |j: usize| if blk.k > 0 { 3 } else { j + 1 };
    let by_columns = (0..3).all(|j| (0..rows(j)).all(|i| blk.slots[3 * i + j] == blk.slots[j] + i));
    // (a block off the diagonal stored as its transpose has its rows in consecutive
    // slots; it is symmetric, so row j holds column j's values)
    let by_rows =
        blk.k > 0 && (0..3).all(|i| (0..3).all(|j| blk.slots[3 * i + j] == blk.slots[3 * i] + j));
    let starts: [usize; 3] = match (by_columns, by_rows) {
        (true, _) => std::array::from_fn(|j| blk.slots[j]),
        (false, true) => std::array::from_fn(|j| blk.slots[3 * j]),
        (false, false) => return None,
    };
    let first = *starts.iter().min()?;
    let base = first.min(n_slots.checked_sub(WINDOW)?);
    let mut offsets = [0; 3];
    for (o, start) in offsets.iter_mut().zip(starts) {
        *o = u8::try_from(start - base).ok()?;
    }
    Some((base, offsets))
}

/// The columns of the free control point that carries each strand point of `c` most: a
/// control point itself, or the free one with the largest basis weight at a material
/// point's u (the first of equal ones). The constraint's rows are
/// eliminated after them ([`KktPattern::eliminate_after`](crate::kkt::KktPattern::eliminate_after)):
/// the coefficients of the neighbour the fill-reducing order meets first can be tiny
/// (a small basis weight, or a normal nearly orthogonal to its axis), and a dual pivot
/// of about −δ slows every solve's refinement. On the plant this took the velocity
/// solves that need a second refinement step from 52 % to 36 % in pursuit with the old
/// regularisation scale (the largest |M̃ᵢᵢ|), and to 2 % with δ relative to the mean.
fn main_columns(model: &Model, c: &Constraint) -> Vec<usize> {
    let mut cols = Vec::new();
    for p in c.strand_points() {
        let free = |strand: usize, ctrl: usize| match model.ctrl(strand, ctrl) {
            CtrlDof::Free(d) => Some(d),
            _ => None,
        };
        let main = match *p {
            StrandPoint::Ctrl { strand, ctrl } => free(strand, ctrl),
            // the largest weight among the free control points (near an insertion the
            // largest may be on the globe)
            StrandPoint::Material { strand, basis, .. } => (0..4)
                .filter_map(|k| free(strand, basis.first + k).map(|d| (basis.n[k], d)))
                .reduce(|best, next| if next.0 > best.0 { next } else { best })
                .map(|(_, d)| d),
        };
        if let Some(d) = main {
            cols.extend(d..d + 3);
        }
    }
    cols
}

/// Constraint `c`'s strand points name strands and control points of the model, each
/// material point carries the basis of its strand at its u, and a trochlea names a
/// strand and one of the model's trochlea parameters.
///
/// # Errors
/// [`SimError::Model`] naming the constraint otherwise.
fn check_strand_points(model: &Model, c: &Constraint) -> Result<()> {
    let refuse = |message: String| Err(SimError::model(&c.name, message));
    let knots_of = |strand: usize| {
        model.knots.get(strand).ok_or_else(|| {
            SimError::model(
                &c.name,
                format!(
                    "strand {strand} does not exist ({} strands)",
                    model.knots.len()
                ),
            )
        })
    };
    if let ConstraintKind::Trochlea { strand, slot, .. } = c.kind {
        knots_of(strand)?;
        if slot >= model.trochlea_u0.len() {
            return refuse(format!(
                "trochlea slot {slot} does not exist ({} trochlea parameters)",
                model.trochlea_u0.len()
            ));
        }
    }
    for p in c.strand_points() {
        let (StrandPoint::Ctrl { strand, .. } | StrandPoint::Material { strand, .. }) = *p;
        let knots = knots_of(strand)?;
        match *p {
            StrandPoint::Ctrl { ctrl, .. } if ctrl >= knots.n_ctrl() => {
                return refuse(format!(
                    "control point {ctrl} of strand {strand} does not exist ({} control \
                     points)",
                    knots.n_ctrl()
                ));
            }
            StrandPoint::Material { u, .. } if !(0.0..=1.0).contains(&u) => {
                return refuse(format!(
                    "material point parameter u = {u:?} is not in [0, 1]"
                ));
            }
            StrandPoint::Material { u, basis, .. } if basis != PointBasis::at(knots, u) => {
                return refuse(format!(
                    "the material point at u = {u:?} carries another parameter's basis; build \
                     it with StrandPoint::material"
                ));
            }
            _ => {}
        }
    }
    Ok(())
}

/// Where constraint `c`'s coefficients on globe points lie in its row values: each must
/// be a control point's (x, y, z) triple within one row, which the step turns into ω
/// coefficients (the point-by-point rows: sliding points, contacts, pulleys, the
/// trochlea). Found by numbering each globe point's columns apart from everything else.
///
/// # Errors
/// [`SimError::Model`] naming the constraint for a row with a globe point's coefficients
/// axis by axis (a joint or fixed point at a material point next to an insertion), which
/// this numbering does not support.
fn globe_triples_of(model: &Model, c: &Constraint) -> Result<Vec<(usize, usize)>> {
    const MARK: usize = usize::MAX / 2;
    let marked: Vec<Option<usize>> = c
        .pattern(&model.knots, &|s, k| match model.ctrl(s, k) {
            CtrlDof::Globe(g) => Some(MARK + 3 * g),
            d => d.column(),
        })
        .into_iter()
        .flatten()
        .collect();
    let mut triples = Vec::new();
    let mut e = 0;
    while e < marked.len() {
        match marked[e] {
            Some(col) if col >= MARK => {
                let g = (col - MARK) / 3;
                if !(0..3).all(|axis| marked.get(e + axis) == Some(&Some(MARK + 3 * g + axis))) {
                    return Err(SimError::model(
                        &c.name,
                        "touches a control point on the globe axis by axis, which the \
                         exact numbering cannot move onto ω; set \
                         numerics.exact_attachments = false for such a model",
                    ));
                }
                triples.push((e, g));
                e += 3;
            }
            _ => e += 1,
        }
    }
    Ok(triples)
}
