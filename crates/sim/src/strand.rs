//! Strands: the B-spline bodies of muscle bellies and tendons, with their mass matrix,
//! internal forces and stiffness (DESIGN §2, paper §2.1–2.2).
//!
//! A strand is p(u) = Σ N_i(u) q_i ([`crate::spline`]) with rest shape q̄. Built once
//! (Model side) from the rest shape, per-control-point radii, density and a material kind,
//! it precomputes at every quadrature point ([`crate::quadrature`]):
//! - the rest length density L(u) = |p̄'(u)|;
//! - the area A(u) = π r(u)², where r(u) = Σ N_i(u) r_i interpolates the radii with the same
//!   B-spline basis (so r > 0 wherever every r_i > 0, and A is smooth along the strand);
//! - the consistent mass matrix M_ij = ∫ ρ A N_i N_j L du (times I₃), stored banded.
//!
//! Per evaluation ([`Strand::forces_into`], reads q and q̇, writes a caller-owned
//! [`StrandForces`] without allocating):
//! - strain ε = |p'|/L − 1 and strain rate ε̇ = t·ṗ'/L at the quadrature points, t = p'/|p'|;
//! - tension T(u) and the generalised force f_i = −∫ T t N_i' du (virtual work of the strain
//!   energy ∫ W(ε) L du with W' = T);
//! - the stiffness of the passive/elastic part,
//!   K_ij = ∂f_i/∂q_j = −∫ N_i' N_j' \[ (dT/dε)/L · t tᵀ + T/|p'| · (I − t tᵀ) \] du,
//!   3×3 blocks, block-banded with bandwidth 3, and the active part's per unit activation
//!   (or folded in at a given activation, [`StrandForces::folded_activation`], as the time
//!   step does). The active force a·fl·fv itself is returned per unit activation, so the
//!   innervation solver sees a force affine in a: f = f_passive + a · f_active_per_unit_a.
//!
//! The points of one knot span share its four control points, so the evaluation takes
//! them together: every per-point quantity of a span is an array with one lane per
//! point, and a span's terms of each control point's force and of each stiffness block
//! are summed over its points before they are added (the curves too are evaluated by
//! lane, `CurveSpline::eval_lanes`; only their end rules go point by point). On the plant (17 strands, 268 points, 4 per span) this took the forces of a
//! step from 19.4 to 17.1 µs (min of 6 alternating runs; 232k → 166k instructions) and
//! the steady hold step with the innervation QP from 63.9 to 61.0 µs (min of 12; 746k →
//! 680k instructions) against the same operations one point at a time, whose sums ran
//! in another order: the pursuit and saccade_20 metrics moved by at most 1e-11 relative.
//!
//! Materials ([`StrandKind`]):
//! - contractile: T = A σ_max (a·fl(λ)·fv(V) + fp(λ)), λ = (1 + ε)·l_ratio the length
//!   normalised by l_opt, and V = ε̇ · L_muscle a **local** lengthening velocity: the rate at
//!   which the whole belly (rest length L_muscle) would lengthen if it strained uniformly at
//!   the local rate (DESIGN §2);
//! - elastic (tendons, couplings): T = E A ε for ε > 0, E A c ε for ε ≤ 0, with the small
//!   compressive fraction c kept for stability.

use std::array::from_fn;

use nalgebra::{DMatrix, Matrix3, Vector3};

use crate::curves::MuscleLaw;
use crate::error::{Result, SimError, any_non_finite};
use crate::quadrature::{GaussRule, QuadratureTable};
use crate::spline;

/// Default stiffness fraction an elastic strand keeps in compression \[1\], default 0.1.
///
/// Tendons are slack in compression (DESIGN §2) with a small stiffness for stability. At
/// 1e-3 the slope ratio at the kink (1000:1) made the linearly implicit step spike when a
/// tendon went slack (measured: an IR tendon jumped to 840 gf for one step after all
/// muscles were relaxed); at 0.1 the same run is smooth and energy never rises.
pub const DEFAULT_COMPRESSIVE_FRACTION: f64 = 0.1;

/// The material of a strand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StrandKind {
    /// A muscle belly (one per layer): σ = σ_max (a·fl·fv + fp).
    Contractile {
        /// Maximum isometric stress σ_max = F_layer / A_max \[Pa\].
        sigma_max: f64,
        /// Rest (primary-position) belly length / optimal fibre length l_opt \[1\]; λ = (1+ε)·l_ratio.
        l_ratio: f64,
        /// Rest length of the muscle belly L_muscle, used in V = ε̇·L_muscle \[m\].
        muscle_rest_length: f64,
    },
    /// A tendon or coupling: σ = E ε in tension, c E ε in compression.
    Elastic {
        /// Young's modulus E \[Pa\].
        youngs_modulus: f64,
        /// Fraction c of E kept in compression \[1\], default [`DEFAULT_COMPRESSIVE_FRACTION`].
        compressive_fraction: f64,
    },
}

impl StrandKind {
    /// An elastic kind with the default compressive fraction.
    pub fn elastic(youngs_modulus: f64) -> Self {
        StrandKind::Elastic {
            youngs_modulus,
            compressive_fraction: DEFAULT_COMPRESSIVE_FRACTION,
        }
    }

    fn validate(&self, what: &str) -> Result<()> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::model(
                    what,
                    format!("`{name}` must be finite and > 0, got {v:?}"),
                ))
            }
        };
        match *self {
            StrandKind::Contractile {
                sigma_max,
                l_ratio,
                muscle_rest_length,
            } => {
                positive("sigma_max", sigma_max)?;
                positive("l_ratio", l_ratio)?;
                positive("muscle_rest_length", muscle_rest_length)
            }
            StrandKind::Elastic {
                youngs_modulus,
                compressive_fraction,
            } => {
                positive("youngs_modulus", youngs_modulus)?;
                if !(compressive_fraction.is_finite()
                    && (0.0..=1.0).contains(&compressive_fraction))
                {
                    return Err(SimError::model(
                        what,
                        format!(
                            "`compressive_fraction` must be in [0, 1], got {compressive_fraction:?}"
                        ),
                    ));
                }
                Ok(())
            }
        }
    }
}

/// A symmetric n×n matrix with bandwidth 3, upper band stored: `bands[i][k]` = M\[i\]\[i+k\].
#[derive(Debug, Clone, PartialEq)]
pub struct BandedScalar {
    bands: Vec<[f64; 4]>,
}

impl BandedScalar {
    /// The zero matrix of size n.
    pub fn zeros(n: usize) -> Self {
        BandedScalar {
            bands: vec![[0.0; 4]; n],
        }
    }

    /// Size n.
    pub fn n(&self) -> usize {
        self.bands.len()
    }

    /// Entry (i, j); zero outside the band.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        if b - a > 3 || b >= self.n() {
            0.0
        } else {
            self.bands[a][b - a]
        }
    }

    /// The stored upper band, row by row: `bands()[i][k]` = M\[i\]\[i+k\] (k ≤ 3).
    pub fn bands(&self) -> &[[f64; 4]] {
        &self.bands
    }

    /// Calls `visit(i, j, m_ij)` for every stored entry with j ≥ i.
    pub fn for_each_upper(&self, mut visit: impl FnMut(usize, usize, f64)) {
        let n = self.n();
        for (i, row) in self.bands.iter().enumerate() {
            for (k, &v) in row.iter().enumerate() {
                if i + k < n {
                    visit(i, i + k, v);
                }
            }
        }
    }

    /// out = (M ⊗ I₃) v for per-control-point vectors.
    pub fn mul_vec3_into(&self, v: &[Vector3<f64>], out: &mut [Vector3<f64>]) {
        debug_assert_eq!(v.len(), self.n());
        debug_assert_eq!(out.len(), self.n());
        let n = self.n();
        let (v, out) = (&v[..n], &mut out[..n]);
        out.iter_mut().for_each(|o| *o = Vector3::zeros());
        // every stored entry (i, j ≥ i), row by row: out_i += m·v_j, and off the diagonal
        // out_j += m·v_i. The rows whose band lies inside (i + 3 < n) written out, so
        // that their indices need no bounds checks; then the last three rows' entries
        let full = n.saturating_sub(3);
        for (i, m) in self.bands[..full].iter().enumerate() {
            out[i] += v[i] * m[0];
            for k in 1..4 {
                out[i] += v[i + k] * m[k];
                out[i + k] += v[i] * m[k];
            }
        }
        for (i, m) in self.bands.iter().enumerate().skip(full) {
            out[i] += v[i] * m[0];
            for k in 1..n - i {
                out[i] += v[i + k] * m[k];
                out[i + k] += v[i] * m[k];
            }
        }
    }

    /// Adds scale·(M ⊗ I₃) into a dense matrix at row/column `offset` (dof 3i + c).
    pub fn add_into_dense(&self, scale: f64, offset: usize, out: &mut DMatrix<f64>) {
        self.for_each_upper(|i, j, m| {
            for c in 0..3 {
                out[(offset + 3 * i + c, offset + 3 * j + c)] += scale * m;
                if i != j {
                    out[(offset + 3 * j + c, offset + 3 * i + c)] += scale * m;
                }
            }
        });
    }
}

/// A symmetric 3×3 block stored as its six distinct entries \[xx, yy, zz, xy, xz, yz\].
pub type Sym3 = [f64; 6];

/// The full matrix of a [`Sym3`].
#[inline]
pub fn sym3_matrix(s: &Sym3) -> Matrix3<f64> {
    Matrix3::new(s[0], s[3], s[4], s[3], s[1], s[5], s[4], s[5], s[2])
}

/// A symmetric block matrix of n×n 3×3 blocks with block bandwidth 3, upper band stored:
/// `blocks[i][k]` = K_{i,i+k}; K_{j,i} = K_{i,j}ᵀ.
///
/// Every block of a strand's linearisation is itself symmetric (each is a sum of
/// scalars w·N'_a·N'_b times matrices α·t tᵀ + β·I), so a block is stored as its six
/// distinct entries ([`Sym3`]): two thirds of the memory a step's bands pass through.
#[derive(Debug, Clone, PartialEq)]
pub struct BandedBlocks {
    blocks: Vec<[Sym3; 4]>,
}

impl BandedBlocks {
    /// The zero matrix with n block rows.
    pub fn zeros(n: usize) -> Self {
        BandedBlocks {
            blocks: vec![[[0.0; 6]; 4]; n],
        }
    }

    /// Number of block rows n.
    pub fn n(&self) -> usize {
        self.blocks.len()
    }

    /// Sets every block to zero.
    pub fn fill_zero(&mut self) {
        self.blocks.iter_mut().for_each(|r| *r = [[0.0; 6]; 4]);
    }

    /// Block (i, j); zero outside the band.
    pub fn get(&self, i: usize, j: usize) -> Matrix3<f64> {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        if b - a > 3 || b >= self.n() {
            Matrix3::zeros()
        } else {
            // (symmetric: K_ji = K_ijᵀ = K_ij)
            sym3_matrix(&self.blocks[a][b - a])
        }
    }

    /// The stored upper block band: `blocks()[i][k]` = K_{i,i+k}.
    pub fn blocks(&self) -> &[[Sym3; 4]] {
        &self.blocks
    }

    /// Calls `visit(i, j, K_ij)` for every stored block with j ≥ i.
    pub fn for_each_upper(&self, mut visit: impl FnMut(usize, usize, &Matrix3<f64>)) {
        let n = self.n();
        for (i, row) in self.blocks.iter().enumerate() {
            for (k, b) in row.iter().enumerate() {
                if i + k < n {
                    visit(i, i + k, &sym3_matrix(b));
                }
            }
        }
    }

    /// out = K v.
    pub fn mul_vec3_into(&self, v: &[Vector3<f64>], out: &mut [Vector3<f64>]) {
        debug_assert_eq!(v.len(), self.n());
        out.iter_mut().for_each(|o| *o = Vector3::zeros());
        self.for_each_upper(|i, j, k| {
            out[i] += k * v[j];
            if i != j {
                out[j] += k.transpose() * v[i];
            }
        });
    }

    /// Adds scale·K into a dense matrix at row/column `offset` (dof 3i + c).
    pub fn add_into_dense(&self, scale: f64, offset: usize, out: &mut DMatrix<f64>) {
        self.for_each_upper(|i, j, k| {
            for r in 0..3 {
                for c in 0..3 {
                    out[(offset + 3 * i + r, offset + 3 * j + c)] += scale * k[(r, c)];
                    if i != j {
                        out[(offset + 3 * j + c, offset + 3 * i + r)] += scale * k[(r, c)];
                    }
                }
            }
        });
    }
}

/// Caller-owned buffers filled by [`Strand::forces_into`]; create once with
/// [`StrandForces::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct StrandForces {
    /// Passive (contractile: fp) or elastic generalised force per control point \[N\].
    pub passive: Vec<Vector3<f64>>,
    /// Active generalised force at a = 1 (includes fl·fv) \[N\]; zero for elastic strands.
    pub active_per_unit_a: Vec<Vector3<f64>>,
    /// passive + a · active_per_unit_a \[N\].
    pub total: Vec<Vector3<f64>>,
    /// ∂f_passive/∂q, block-banded \[N/m\].
    pub stiffness: BandedBlocks,
    /// ∂f_active/∂q̇ per unit activation (the force–velocity slope), block-banded
    /// \[N·s/m\]; zero for elastic strands. The time step treats this damping linearly
    /// implicitly at its input's activation (an upper bound of the applied one in a
    /// driven step), so the new velocity stays affine in the applied activation.
    pub active_damping_per_unit_a: BandedBlocks,
    /// ∂f_active/∂q per unit activation (length slope of fl and the geometric term of
    /// the active tension), block-banded \[N/m\]; zero for elastic strands. Folded in
    /// like the damping in the time step.
    pub active_stiffness_per_unit_a: BandedBlocks,
    /// ∂f_passive/∂q̇ (the passive viscosity of contractile strands), block-banded
    /// \[N·s/m\].
    pub damping: BandedBlocks,
    /// Strain ε at each quadrature point \[1\].
    pub strain: Vec<f64>,
    /// Strain rate ε̇ at each quadrature point \[1/s\].
    pub strain_rate: Vec<f64>,
    /// Total tension T at each quadrature point (at the given activation) \[N\]. Along a
    /// stiff tendon it can ripple about the force the strand transmits (see
    /// [`crate::insertion`] for the muscle force at the insertion).
    pub tension: Vec<f64>,
    /// Drop the geometric stiffness where the tension is negative (default true): the
    /// time step needs a positive-definite M̃, and a compressed string's geometric term
    /// (buckling) would break it. `false` gives the exact Jacobian (checks and tests).
    pub clamp_compression: bool,
    /// Factor c on the rest length density for this evaluation (default 1): the SO tendon
    /// strands exchange rest length at the trochlea as the tendon slides through it.
    pub rest_scale: f64,
    /// Elastic strands: the generalised force conjugate to c, F_c = −∂V/∂c \[N·m\].
    pub rest_force: f64,
    /// Elastic strands: ∂F_c/∂c \[N·m\].
    pub rest_force_dc: f64,
    /// Elastic strands: ∂f_i/∂c per control point (= ∂F_c/∂q_i by symmetry) \[N\].
    pub force_dc: Vec<Vector3<f64>>,
    /// Input (default `None`): with `Some(a)`, the active stiffness and damping per unit
    /// activation are folded, times `a`, into [`stiffness`](Self::stiffness) and
    /// [`damping`](Self::damping), and the two per-unit-a matrices are left zero. The
    /// time step does this with its input's activation (`step::step_driven`), which halves
    /// the banded work per quadrature point.
    pub folded_activation: Option<f64>,
    /// Input (default `None`): with `Some((w_k, w_c))` the banded work is done once for
    /// the time step's linearly implicit operator: [`stiffness`](Self::stiffness)
    /// receives w_k·∂f/∂q + w_c·∂f/∂q̇ (the step passes (h², h), the part M̃ = M − h·∂f/∂q̇
    /// − h²·∂f/∂q subtracts from the mass), [`damping`](Self::damping) is left zero, and
    /// [`damping_force`](Self::damping_force) receives the product ∂f/∂q̇ · q̇ that the
    /// right-hand side needs, summed per quadrature point instead of through the band.
    pub implicit_weights: Option<(f64, f64)>,
    /// With [`implicit_weights`](Self::implicit_weights): ∂f/∂q̇ · q̇ per control point
    /// (the passive viscosity and, if folded in, the active damping) \[N\]; zero otherwise.
    pub damping_force: Vec<Vector3<f64>>,
    /// whether the per-unit-a matrices may hold values (a folded evaluation leaves them
    /// zero, so the next folded one need not clear them again)
    per_unit_a_written: bool,
    /// whether `damping` may hold values (likewise for evaluations with implicit weights)
    damping_written: bool,
}

impl StrandForces {
    /// Buffers sized for `strand`.
    pub fn new(strand: &Strand) -> Self {
        let n = strand.n_ctrl();
        let nq = strand.quadrature().len();
        StrandForces {
            passive: vec![Vector3::zeros(); n],
            active_per_unit_a: vec![Vector3::zeros(); n],
            total: vec![Vector3::zeros(); n],
            stiffness: BandedBlocks::zeros(n),
            active_damping_per_unit_a: BandedBlocks::zeros(n),
            active_stiffness_per_unit_a: BandedBlocks::zeros(n),
            damping: BandedBlocks::zeros(n),
            clamp_compression: true,
            rest_scale: 1.0,
            rest_force: 0.0,
            rest_force_dc: 0.0,
            force_dc: vec![Vector3::zeros(); n],
            folded_activation: None,
            implicit_weights: None,
            damping_force: vec![Vector3::zeros(); n],
            per_unit_a_written: true,
            damping_written: true,
            strain: vec![0.0; nq],
            strain_rate: vec![0.0; nq],
            tension: vec![0.0; nq],
        }
    }
}

/// A strand: geometry, material and everything precomputed from its rest shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Strand {
    name: String,
    kind: StrandKind,
    density: f64,
    rest: Vec<Vector3<f64>>,
    radii: Vec<f64>,
    quad: QuadratureTable,
    rest_len: Vec<f64>,
    area: Vec<f64>,
    mass: BandedScalar,
    lanes: SpanTable,
}

/// The quadrature data of one knot span laid out by lane (one lane per point), as
/// [`Strand::forces_of_spans`] reads it: built once from the quadrature table, so that an
/// evaluation neither gathers the weights and basis derivatives out of the points nor
/// forms the products of [`subtract_band`] again (they depend on the table only).
///
/// Measured (2026-12-25, callgrind on the probe's hold, with the span loop walking the
/// per-point vectors by chunks instead of by checked index): 616.3k instead of 642.2k
/// instructions per innervation step, the strand forces 106.5k instead of 131.6k;
/// the same numbers bit for bit (the same products in the same order).
#[derive(Debug, Clone, PartialEq)]
struct SpanLanes<const N: usize> {
    /// Weights w.
    w: [f64; N],
    /// Basis derivatives N'_a of the span's four control points.
    dn: [[f64; N]; 4],
    /// (w·N'_a)·N'_b for the ten pairs b ≥ a, row by row ((0,0), (0,1), … (3,3)): the
    /// coefficients of each band block, the same products in the same order as formed
    /// per evaluation before.
    wdd: [[f64; N]; 10],
}

impl<const N: usize> SpanLanes<N> {
    /// The spans of `quad`, whose rule has `N` points per span.
    fn of(quad: &QuadratureTable) -> Vec<Self> {
        debug_assert_eq!(quad.rule().points(), N);
        quad.points()
            .chunks_exact(N)
            .enumerate()
            .map(|(span, pts)| {
                debug_assert!(pts.iter().all(|p| p.span == span));
                let w: [f64; N] = from_fn(|l| pts[l].weight);
                let dn: [[f64; N]; 4] = from_fn(|a| from_fn(|l| pts[l].dn[a]));
                let wdn: [[f64; N]; 4] = from_fn(|a| from_fn(|l| w[l] * dn[a][l]));
                let mut wdd = [[0.0; N]; 10];
                let pairs = (0..4).flat_map(|a| (a..4).map(move |b| (a, b)));
                for (c, (a, b)) in wdd.iter_mut().zip(pairs) {
                    *c = from_fn(|l| wdn[a][l] * dn[b][l]);
                }
                SpanLanes { w, dn, wdd }
            })
            .collect()
    }
}

/// [`SpanLanes`] of every span, for the strand's rule.
#[derive(Debug, Clone, PartialEq)]
enum SpanTable {
    Four(Vec<SpanLanes<4>>),
    Five(Vec<SpanLanes<5>>),
}

impl SpanTable {
    fn of(quad: &QuadratureTable) -> Self {
        match quad.rule() {
            GaussRule::Four => SpanTable::Four(SpanLanes::of(quad)),
            GaussRule::Five => SpanTable::Five(SpanLanes::of(quad)),
        }
    }
}

/// The sum of one span's lanes, pairwise for four (the default rule), in order otherwise.
///
/// (Measured and not kept, 2026-12-22: the products of [`add_along_tangent`] and
/// [`subtract_band`] laid out point by point, so that these sums become whole-row vector
/// adds in the same order; bit for bit the same forces, but 669k instead of 663k
/// instructions per innervation step and no faster: medians of 15 alternating runs
/// 62.7 µs against 62.2 µs.)
#[inline(always)]
fn lane_sum<const N: usize>(v: [f64; N]) -> f64 {
    if N == 4 {
        (v[0] + v[1]) + (v[2] + v[3])
    } else {
        v.iter().fold(0.0, |s, x| s + x)
    }
}

/// Adds Σ_points c·N'_a·t to the vectors of the span's four control points from `span`:
/// the shape every force term along the tangent shares (c per point, `dn` the basis
/// derivatives, `t` the unit tangents, by lane). Nothing to add where every c is zero
/// (a tendon's active force and damping, a belly span past the force–length curve).
///
/// This and [`subtract_band`] are kept out of line (`#[inline(never)]`; they were
/// `#[inline(always)]` until 2026-12-22). Inlined, their accumulations and the span's
/// pointwise terms shared one very large loop body that kept spilling to the stack;
/// out of line, an innervation step executes 654.5k instead of 662.5k instructions
/// (callgrind) and takes less time: `step_with_innervation` 57.5 µs
/// against 59.9 µs and `full_step` 49.0 µs against 51.1 µs (medians of the divan
/// medians of 8 runs alternating with the inlined build), 0.96× each. The arithmetic is
/// the same, so are the results, bit for bit. (Only `add_along_tangent` out of line:
/// 60.6 µs against 62.0 µs in the same kind of runs of the probe loop; `tension_terms`
/// out of line as well: slower again.)
///
/// (Measured and not kept, 2026-12-25: a span's two or three terms along the tangent
/// — the passive force with the active one and the damping force, or with the
/// rest-length derivative — in one call over an array of (vectors, c) pairs, which
/// loads and arranges t and N' once for all; bit for bit the same, but the strand
/// forces executed as many instructions as before, 98.49k against 98.46k per
/// innervation step (callgrind, the probe's hold): the calls saved went into a
/// longer body.)
// (lanes and control points indexed by position on purpose: the loops unroll)
#[allow(clippy::needless_range_loop)]
#[inline(never)]
fn add_along_tangent<const N: usize>(
    out: &mut [Vector3<f64>],
    span: usize,
    c: &[f64; N],
    dn: &[[f64; N]; 4],
    t: &[[f64; N]; 3],
) {
    if c.iter().all(|&x| x == 0.0) {
        return;
    }
    // (one bounds check for the four control points)
    let out = &mut out[span..span + 4];
    let tc: [[f64; N]; 3] = from_fn(|i| from_fn(|l| t[i][l] * c[l]));
    for a in 0..4 {
        let f: [f64; 3] = from_fn(|i| lane_sum::<N>(from_fn(|l| tc[i][l] * dn[a][l])));
        out[a] += Vector3::from(f);
    }
}

/// Subtracts Σ_points w·N'_a·N'_b·D from the blocks (a, b ≥ a) of the span from `span`,
/// D = α·t tᵀ + β·I per point (`along` α, `iso` β, by lane; `wdd` the span's
/// [`SpanLanes::wdd`]): the shape every linearisation term (−∫ N'_i N'_j D du) shares.
/// D is symmetric, and so is each block.
/// Out of line for the reason given at [`add_along_tangent`].
///
/// With `SETS_LAST` the blocks of the pairs (a, 3) are set to minus their sums instead
/// (0 − x, the number a cleared block holds after the subtraction): spans taken in
/// order, span s is the first to reach K_{s+a, s+3}, so a band filled this way needs
/// clearing only in its first three rows (the first span's other pairs), not
/// throughout; the padding past the last row is never written.
///
/// (The β·I part costs nothing of its own per pair: D is formed once per span, β added
/// to its three diagonal entries, and each pair takes the lane sums of D's six
/// entries, which it needs anyway. Summing β's part apart would add a seventh lane sum
/// per pair, and round the diagonal differently.)
///
/// (Measured and not kept, 2026-12-24: the sums of one row a of blocks taken over the
/// four columns b side by side, one vector per entry, from the basis derivatives laid
/// out by point, instead of one horizontal lane sum per entry; the same products in
/// the same order, so bit for bit the same, but the compiler spilled the broadcast
/// coefficients to the stack: 685 instead of 555 instructions per call, callgrind on
/// the bench's hold.)
// (lanes and control points indexed by position on purpose: the loops unroll)
#[allow(clippy::needless_range_loop)]
#[inline(never)]
fn subtract_band<const N: usize, const SETS_LAST: bool>(
    blocks: &mut BandedBlocks,
    span: usize,
    wdd: &[[f64; N]; 10],
    t: &[[f64; N]; 3],
    along: &[f64; N],
    iso: &[f64; N],
) {
    let at: [[f64; N]; 3] = from_fn(|i| from_fn(|l| t[i][l] * along[l]));
    let entry = |i: usize, j: usize| -> [f64; N] {
        from_fn(|l| at[i][l] * t[j][l] + if i == j { iso[l] } else { 0.0 })
    };
    // xx, yy, zz, xy, xz, yz
    let dm = [
        entry(0, 0),
        entry(1, 1),
        entry(2, 2),
        entry(0, 1),
        entry(0, 2),
        entry(1, 2),
    ];
    // (one bounds check for the span's four block rows)
    let rows = &mut blocks.blocks[span..span + 4];
    let mut pair = 0;
    for a in 0..4 {
        for b in a..4 {
            let c = &wdd[pair];
            pair += 1;
            let [xx, yy, zz, xy, xz, yz]: [f64; 6] =
                from_fn(|e| lane_sum::<N>(from_fn(|l| dm[e][l] * c[l])));
            for (v, x) in rows[a][b - a].iter_mut().zip([xx, yy, zz, xy, xz, yz]) {
                if SETS_LAST && b == 3 {
                    // (the number a zeroed block would hold after the subtraction)
                    *v = 0.0 - x;
                } else {
                    *v -= x;
                }
            }
        }
    }
}

impl Strand {
    /// Builds a strand from its rest control points and per-control-point radii.
    ///
    /// # Units
    /// `rest` \[m\], `radii` \[m\], `density` \[kg/m³\] (muscle ≈ 1060).
    ///
    /// # Errors
    /// [`SimError::Model`] naming the strand for fewer than 4 control points, radii of the
    /// wrong count, a non-finite control point, a non-positive or non-finite radius,
    /// density or material constant, or a zero-length rest tangent.
    pub fn new(
        name: &str,
        rest: Vec<Vector3<f64>>,
        radii: Vec<f64>,
        density: f64,
        kind: StrandKind,
        rule: GaussRule,
    ) -> Result<Self> {
        let what = format!("strand `{name}`");
        let err = |m: String| SimError::model(what.clone(), m);
        let n = rest.len();
        let quad = QuadratureTable::new(n, rule)
            .map_err(|_| err(format!("needs at least 4 control points, got {n}")))?;
        if let Some(i) = rest.iter().position(|q| !q.iter().all(|x| x.is_finite())) {
            return Err(err(format!("rest control point {i} is not finite")));
        }
        if radii.len() != n {
            return Err(err(format!("{} radii for {n} control points", radii.len())));
        }
        if let Some(i) = radii.iter().position(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(err(format!(
                "radius {i} must be finite and > 0 m, got {:?}",
                radii[i]
            )));
        }
        if !(density.is_finite() && density > 0.0) {
            return Err(err(format!(
                "density must be finite and > 0 kg/m³, got {density:?}"
            )));
        }
        kind.validate(&what)?;

        // rest length density and area at every quadrature point
        let mut rest_len = Vec::with_capacity(quad.len());
        let mut area = Vec::with_capacity(quad.len());
        for p in quad.points() {
            let d: Vector3<f64> = (0..4).map(|k| rest[p.span + k] * p.dn[k]).sum();
            rest_len.push(d.norm());
            let r: f64 = (0..4).map(|k| radii[p.span + k] * p.n[k]).sum();
            area.push(std::f64::consts::PI * r * r);
        }
        let l_max = rest_len.iter().copied().fold(0.0, f64::max);
        if let Some(k) = rest_len
            .iter()
            .position(|&l| !l.is_finite() || l <= 1e-9 * l_max)
        {
            return Err(err(format!(
                "zero-length rest tangent at u = {:.6}",
                quad.points()[k].u
            )));
        }

        // consistent mass matrix, upper band
        let mut mass = BandedScalar::zeros(n);
        for (k, p) in quad.points().iter().enumerate() {
            let c = p.weight * density * area[k] * rest_len[k];
            for a in 0..4 {
                for b in a..4 {
                    mass.bands[p.span + a][b - a] += c * p.n[a] * p.n[b];
                }
            }
        }
        let lanes = SpanTable::of(&quad);
        Ok(Strand {
            name: name.to_string(),
            kind,
            density,
            rest,
            radii,
            quad,
            rest_len,
            area,
            mass,
            lanes,
        })
    }

    /// Replaces the rest length density L(u) at the quadrature points, keeping the rest
    /// shape and the mass matrix. The strain at the rest shape becomes |p̄'|/L − 1: this
    /// is how the plant pre-strains tendons and bellies so that they carry the
    /// primary-position tension in equilibrium (DESIGN §3).
    ///
    /// # Errors
    /// [`SimError::Model`] for a wrong count or a non-finite or non-positive value.
    pub fn with_rest_length_density(mut self, rest_len: Vec<f64>) -> Result<Self> {
        if rest_len.len() != self.rest_len.len() {
            return Err(SimError::model(
                format!("strand `{}`", self.name),
                format!(
                    "{} rest lengths for {} quadrature points",
                    rest_len.len(),
                    self.rest_len.len()
                ),
            ));
        }
        if let Some(k) = rest_len.iter().position(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(SimError::model(
                format!("strand `{}`", self.name),
                format!(
                    "rest length density {} at quadrature point {k} must be finite and > 0",
                    rest_len[k]
                ),
            ));
        }
        self.rest_len = rest_len;
        Ok(self)
    }

    /// Replaces the kind (material) keeping the geometry (used to set a contractile
    /// strand's normalisation after its rest shape is known).
    pub fn with_kind(mut self, kind: StrandKind) -> Result<Self> {
        kind.validate(&format!("strand `{}`", self.name))?;
        self.kind = kind;
        Ok(self)
    }

    /// Builds a strand whose rest shape is fitted to a polyline, passing through it at
    /// the arc lengths `pins` \[m\] ([`spline::fit_polyline_pinned`]).
    ///
    /// # Errors
    /// As [`spline::fit_polyline_pinned`] and [`Strand::new`].
    #[allow(clippy::too_many_arguments)]
    pub fn from_polyline(
        name: &str,
        path: &[Vector3<f64>],
        pins: &[f64],
        n_ctrl: usize,
        radii: Vec<f64>,
        density: f64,
        kind: StrandKind,
        rule: GaussRule,
    ) -> Result<Self> {
        let rest = spline::fit_polyline_pinned(path, n_ctrl, pins)
            .map_err(|e| SimError::model(format!("strand `{name}`"), e.to_string()))?;
        Self::new(name, rest, radii, density, kind, rule)
    }

    /// Name used in error messages.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Material.
    pub fn kind(&self) -> &StrandKind {
        &self.kind
    }

    /// Number of control points n.
    pub fn n_ctrl(&self) -> usize {
        self.rest.len()
    }

    /// Rest control points q̄ \[m\].
    pub fn rest(&self) -> &[Vector3<f64>] {
        &self.rest
    }

    /// Per-control-point radii \[m\].
    pub fn radii(&self) -> &[f64] {
        &self.radii
    }

    /// Density ρ \[kg/m³\].
    pub fn density(&self) -> f64 {
        self.density
    }

    /// The quadrature table.
    pub fn quadrature(&self) -> &QuadratureTable {
        &self.quad
    }

    /// Rest length density L = |p̄'| at each quadrature point \[m\].
    pub fn rest_length_density(&self) -> &[f64] {
        &self.rest_len
    }

    /// Cross-section area A at each quadrature point \[m²\].
    pub fn areas(&self) -> &[f64] {
        &self.area
    }

    /// Largest cross-section area at a quadrature point \[m²\].
    pub fn max_area(&self) -> f64 {
        self.area.iter().copied().fold(0.0, f64::max)
    }

    /// Rest length ∫ L du \[m\].
    pub fn rest_length(&self) -> f64 {
        self.quad
            .points()
            .iter()
            .zip(&self.rest_len)
            .map(|(p, l)| p.weight * l)
            .sum()
    }

    /// The consistent mass matrix (scalar part; the full matrix is M ⊗ I₃) \[kg\].
    pub fn mass(&self) -> &BandedScalar {
        &self.mass
    }

    /// Total mass Σ_ij M_ij = ρ ∫ A L du (since Σ N_i = 1) \[kg\].
    pub fn total_mass(&self) -> f64 {
        let mut s = 0.0;
        self.mass
            .for_each_upper(|i, j, m| s += if i == j { m } else { 2.0 * m });
        s
    }

    fn check_state(&self, q: &[Vector3<f64>], q_dot: Option<&[Vector3<f64>]>) -> Result<()> {
        let n = self.n_ctrl();
        let err = |m: String| SimError::model(format!("strand `{}`", self.name), m);
        if q.len() != n || q_dot.is_some_and(|v| v.len() != n) {
            return Err(err(format!(
                "expected {n} control points and velocities, got {} and {}",
                q.len(),
                q_dot.map_or(n, <[_]>::len)
            )));
        }
        let bad = |v: &[Vector3<f64>]| {
            any_non_finite(v.iter().flat_map(|x| [x.x, x.y, x.z]))
                .then(|| v.iter().position(|x| !x.iter().all(|c| c.is_finite())))
                .flatten()
        };
        if let Some(i) = bad(q) {
            return Err(err(format!("control point {i} is not finite")));
        }
        if let Some(i) = q_dot.and_then(bad) {
            return Err(err(format!("control point velocity {i} is not finite")));
        }
        Ok(())
    }

    /// Strain ε at each quadrature point into `out` (length = quadrature points).
    ///
    /// # Errors
    /// [`SimError::Model`] for a wrong length, non-finite q or a zero-length tangent.
    pub fn strains_into(&self, q: &[Vector3<f64>], out: &mut [f64]) -> Result<()> {
        self.check_state(q, None)?;
        for (k, p) in self.quad.points().iter().enumerate() {
            let d: Vector3<f64> = (0..4).map(|a| q[p.span + a] * p.dn[a]).sum();
            out[k] = d.norm() / self.rest_len[k] - 1.0;
        }
        Ok(())
    }

    /// Fills `out` with the forces and passive stiffness at (q, q̇) and activation a ∈ \[0, 1\].
    /// Does not allocate.
    ///
    /// # Units
    /// q \[m\], q̇ \[m/s\]; forces \[N\], stiffness \[N/m\].
    ///
    /// # Errors
    /// [`SimError::Model`] naming the strand for wrong lengths, non-finite q or q̇, an
    /// activation outside \[0, 1\], a zero-length tangent |p'| = 0 (t undefined), or `out`
    /// built for another strand.
    pub fn forces_into(
        &self,
        q: &[Vector3<f64>],
        q_dot: &[Vector3<f64>],
        activation: f64,
        law: &MuscleLaw,
        out: &mut StrandForces,
    ) -> Result<()> {
        self.check_state(q, Some(q_dot))?;
        self.forces_into_finite(q, q_dot, activation, law, out)
    }

    /// [`Strand::forces_into`] for a state the caller has found finite (the time step
    /// checks every strand's in one pass): the same, without the finiteness scan of `q`
    /// and `q_dot` (their lengths are still checked).
    ///
    /// # Errors
    /// As [`Strand::forces_into`]; a non-finite `q` or `q_dot` is not named as such.
    pub(crate) fn forces_into_finite(
        &self,
        q: &[Vector3<f64>],
        q_dot: &[Vector3<f64>],
        activation: f64,
        law: &MuscleLaw,
        out: &mut StrandForces,
    ) -> Result<()> {
        let n = self.n_ctrl();
        if q.len() != n || q_dot.len() != n {
            return self.check_state(q, Some(q_dot));
        }
        if !(0.0..=1.0).contains(&activation) {
            return Err(SimError::model(
                format!("strand `{}`", self.name),
                format!("activation must be in [0, 1], got {activation:?}"),
            ));
        }
        // buffers must come from StrandForces::new(self)
        let sized = |v: usize, want: usize| v == want;
        if !(sized(out.passive.len(), n)
            && sized(out.active_per_unit_a.len(), n)
            && sized(out.total.len(), n)
            && sized(out.stiffness.n(), n)
            && sized(out.active_damping_per_unit_a.n(), n)
            && sized(out.active_stiffness_per_unit_a.n(), n)
            && sized(out.damping.n(), n)
            && sized(out.force_dc.len(), n)
            && sized(out.damping_force.len(), n)
            && sized(out.strain.len(), self.quad.len())
            && sized(out.strain_rate.len(), self.quad.len())
            && sized(out.tension.len(), self.quad.len()))
        {
            return Err(SimError::model(
                format!("strand `{}`", self.name),
                "StrandForces buffers were built for another strand",
            ));
        }

        // clear the outputs
        out.passive.iter_mut().for_each(|f| *f = Vector3::zeros());
        out.active_per_unit_a
            .iter_mut()
            .for_each(|f| *f = Vector3::zeros());
        // the stiffness only where its first span adds instead of setting (rows 0 to 2,
        // `subtract_band`'s `SETS_LAST`), and the padding past its last row, which no
        // span writes (but a caller may have). Measured (2026-12-25, callgrind on the
        // probe's hold): 3.9k fewer instructions per innervation step than clearing
        // the whole band (a memset of 1.3 kB per strand), bit for bit the same band
        let rows = &mut out.stiffness.blocks;
        rows.iter_mut().take(3).for_each(|r| *r = [[0.0; 6]; 4]);
        for (r, row) in rows.iter_mut().enumerate().skip(n.saturating_sub(3)) {
            row[n - r..].fill([0.0; 6]);
        }
        if out.per_unit_a_written {
            out.active_damping_per_unit_a.fill_zero();
            out.active_stiffness_per_unit_a.fill_zero();
        }
        out.per_unit_a_written = out.folded_activation.is_none();
        if out.damping_written {
            out.damping.fill_zero();
        }
        out.damping_written = out.implicit_weights.is_none();
        out.damping_force
            .iter_mut()
            .for_each(|f| *f = Vector3::zeros());
        out.rest_force = 0.0;
        out.rest_force_dc = 0.0;
        out.force_dc.iter_mut().for_each(|f| *f = Vector3::zeros());
        // the points of one knot span share its four control points: they are taken
        // together, one lane per point (`forces_of_spans`)
        // (one instantiation per rule and material: an elastic strand's has no active or
        // viscous terms at all)
        let contractile = matches!(self.kind, StrandKind::Contractile { .. });
        match (&self.lanes, contractile) {
            (SpanTable::Four(spans), true) => {
                self.forces_of_spans::<4, true>(spans, q, q_dot, activation, law, out)?
            }
            (SpanTable::Four(spans), false) => {
                self.forces_of_spans::<4, false>(spans, q, q_dot, activation, law, out)?
            }
            (SpanTable::Five(spans), true) => {
                self.forces_of_spans::<5, true>(spans, q, q_dot, activation, law, out)?
            }
            (SpanTable::Five(spans), false) => {
                self.forces_of_spans::<5, false>(spans, q, q_dot, activation, law, out)?
            }
        }

        // total at the given activation
        for ((f, fp), fa) in out
            .total
            .iter_mut()
            .zip(&out.passive)
            .zip(&out.active_per_unit_a)
        {
            *f = fp + fa * activation;
        }
        Ok(())
    }

    /// The body of [`Strand::forces_into`] for a rule of `N` points per span: span by
    /// span, each quantity of the span's points as one array of `N` lanes (tangents,
    /// strains, tension terms, stiffness coefficients), so that the arithmetic of the
    /// points runs side by side (the curves' end rules alone go point by point). A span's
    /// terms of each control point's force and of each band block are summed over its
    /// points first ([`lane_sum`]) and then added to the outputs.
    ///
    /// `CONTRACTILE` is whether the strand is: an elastic strand's active tension, its
    /// derivatives and its viscosity are zero, and its instantiation has them as constants,
    /// so that it neither forms nor adds the terms they multiply (the active force, the
    /// damping, the active stiffness; zero for any finite activation, folded or not).
    /// Measured (2026-12-25, callgrind on the probe's hold): the strand forces 102.5k
    /// instead of 106.5k instructions per innervation step, bit for bit the same.
    ///
    /// The per-point inputs and outputs are walked span by span as arrays of `N`
    /// (`as_chunks`), and the control points of a span as one slice of four, so that
    /// the loop body indexes nothing it has to check.
    #[allow(clippy::needless_range_loop)]
    fn forces_of_spans<const N: usize, const CONTRACTILE: bool>(
        &self,
        spans: &[SpanLanes<N>],
        q: &[Vector3<f64>],
        q_dot: &[Vector3<f64>],
        activation: f64,
        law: &MuscleLaw,
        out: &mut StrandForces,
    ) -> Result<()> {
        let c_rest = out.rest_scale;
        let inv_c = 1.0 / c_rest;
        let clamp = out.clamp_compression;
        let zero = [0.0; N];
        let per_point = self
            .rest_len
            .as_chunks::<N>()
            .0
            .iter()
            .zip(self.area.as_chunks::<N>().0)
            .zip(out.strain.as_chunks_mut::<N>().0)
            .zip(out.strain_rate.as_chunks_mut::<N>().0)
            .zip(out.tension.as_chunks_mut::<N>().0);
        for (s, (sp, ((((rest_len, area), strain), strain_rate), tension))) in
            spans.iter().zip(per_point).enumerate()
        {
            let (w, dn) = (&sp.w, &sp.dn);
            let (qs, vs) = (&q[s..s + 4], &q_dot[s..s + 4]);

            // tangent p', its rate, strain and strain rate
            let mut d = [[0.0; N]; 3];
            let mut d_dot = [[0.0; N]; 3];
            for a in 0..4 {
                let (qa, va) = (qs[a], vs[a]);
                for c in 0..3 {
                    for l in 0..N {
                        d[c][l] += qa[c] * dn[a][l];
                        d_dot[c][l] += va[c] * dn[a][l];
                    }
                }
            }
            let len: [f64; N] =
                from_fn(|l| (d[0][l] * d[0][l] + d[1][l] * d[1][l] + d[2][l] * d[2][l]).sqrt());
            if let Some(l) = (0..N).find(|&l| len[l].is_nan() || len[l] <= 0.0) {
                return Err(SimError::model(
                    format!("strand `{}`", self.name),
                    format!(
                        "zero-length tangent at u = {:.6}",
                        self.quad.points()[s * N + l].u
                    ),
                ));
            }
            // (the reciprocals serve every term below, the divider being the slowest unit
            // these loops use; the strain keeps its division: ε is a small difference
            // whose rounding a correctly rounded quotient keeps smallest)
            let rest: [f64; N] = from_fn(|l| rest_len[l] * c_rest);
            let inv_len: [f64; N] = from_fn(|l| 1.0 / len[l]);
            let inv_l: [f64; N] = from_fn(|l| 1.0 / rest[l]);
            let t: [[f64; N]; 3] = from_fn(|c| from_fn(|l| d[c][l] * inv_len[l]));
            let td: [f64; N] =
                from_fn(|l| t[0][l] * d_dot[0][l] + t[1][l] * d_dot[1][l] + t[2][l] * d_dot[2][l]);
            let eps: [f64; N] = from_fn(|l| len[l] / rest[l] - 1.0);
            let eps_dot: [f64; N] = from_fn(|l| td[l] * inv_l[l]);
            *strain = eps;
            *strain_rate = eps_dot;

            // tension: passive part with its strain derivative, active part per unit a
            let [tp, dtp, ta, dta_dv, dta_de, dtp_dv] =
                match self.tension_terms(&eps, &eps_dot, area, law) {
                    terms if CONTRACTILE => terms,
                    [tp, dtp, ..] => [tp, dtp, zero, zero, zero, zero],
                };
            *tension = from_fn(|l| tp[l] + activation * ta[l]);

            // elastic strands: derivatives with respect to the rest-length factor c
            // (∂ε/∂c = −(1+ε)/c; W = ½·EA·ε² in tension, ·c_f in compression)
            if !CONTRACTILE {
                for l in 0..N {
                    let w_energy = 0.5 * dtp[l] * eps[l] * eps[l];
                    let l0 = rest_len[l];
                    out.rest_force += w[l] * l0 * (tp[l] * (1.0 + eps[l]) - w_energy);
                    out.rest_force_dc -=
                        w[l] * l0 * dtp[l] * (1.0 + eps[l]) * (1.0 + eps[l]) * inv_c;
                }
                let g: [f64; N] = from_fn(|l| w[l] * dtp[l] * (1.0 + eps[l]) * inv_c);
                add_along_tangent(&mut out.force_dc, s, &g, dn, &t);
            }

            // generalised forces f_i = −∫ T t N_i' du
            add_along_tangent(&mut out.passive, s, &from_fn(|l| -w[l] * tp[l]), dn, &t);
            if CONTRACTILE {
                add_along_tangent(
                    &mut out.active_per_unit_a,
                    s,
                    &from_fn(|l| -w[l] * ta[l]),
                    dn,
                    &t,
                );
            }

            // passive stiffness: D = (dT/dε)/L · t tᵀ + T/|p'| · (I − t tᵀ), kept as its
            // coefficients α (along t tᵀ) and β (of I). The geometric term of a
            // compressed strand is dropped: it would make the linearly implicit step's M̃
            // indefinite (buckling); the force is unchanged
            let geo: [f64; N] =
                from_fn(|l| if clamp { tp[l].max(0.0) } else { tp[l] } * inv_len[l]);
            let mut along: [f64; N] = from_fn(|l| dtp[l] * inv_l[l] - geo[l]);
            let mut iso = geo;

            // active stiffness per unit a, like the passive one
            if (0..N).any(|l| ta[l] != 0.0 || dta_de[l] != 0.0) {
                let geo_a: [f64; N] =
                    from_fn(|l| if clamp { ta[l].max(0.0) } else { ta[l] } * inv_len[l]);
                let along_a: [f64; N] = from_fn(|l| dta_de[l] * inv_l[l] - geo_a[l]);
                match out.folded_activation {
                    Some(a_fold) => {
                        for l in 0..N {
                            along[l] += along_a[l] * a_fold;
                            iso[l] += geo_a[l] * a_fold;
                        }
                    }
                    None => subtract_band::<N, false>(
                        &mut out.active_stiffness_per_unit_a,
                        s,
                        &sp.wdd,
                        &t,
                        &along_a,
                        &geo_a,
                    ),
                }
            }
            // passive damping from the viscosity, and the active damping per unit a:
            // ∂T_a/∂ṗ' = (dT_a/dε̇)/L · tᵀ along t
            let (c_passive, c_active): ([f64; N], [f64; N]) = match out.folded_activation {
                _ if !CONTRACTILE => (zero, zero),
                Some(a_fold) => (from_fn(|l| dtp_dv[l] + a_fold * dta_dv[l]), zero),
                None => (dtp_dv, dta_dv),
            };
            let c_along = |c: &[f64; N]| -> [f64; N] { from_fn(|l| c[l] * inv_l[l]) };
            match out.implicit_weights {
                Some((w_k, w_c)) if CONTRACTILE => {
                    // one band update for w_k·K + w_c·C; C·q̇ = −∫ N_i' (c/L) t (t·ṗ') du
                    for l in 0..N {
                        along[l] = along[l] * w_k + w_c * c_passive[l] * inv_l[l];
                        iso[l] *= w_k;
                    }
                    let g: [f64; N] = from_fn(|l| -w[l] * c_passive[l] * inv_l[l] * td[l]);
                    add_along_tangent(&mut out.damping_force, s, &g, dn, &t);
                }
                Some((w_k, _)) => {
                    // (an elastic strand has no damping: its term w_c·0 added nothing
                    // but, to a −0, its sign, which the band's subtraction drops again)
                    for l in 0..N {
                        along[l] *= w_k;
                        iso[l] *= w_k;
                    }
                }
                None => {
                    if c_passive.iter().any(|&c| c != 0.0) {
                        subtract_band::<N, false>(
                            &mut out.damping,
                            s,
                            &sp.wdd,
                            &t,
                            &c_along(&c_passive),
                            &zero,
                        );
                    }
                }
            }
            // (every span reaches the stiffness, in order: it sets its last column)
            subtract_band::<N, true>(&mut out.stiffness, s, &sp.wdd, &t, &along, &iso);
            if c_active.iter().any(|&c| c != 0.0) {
                subtract_band::<N, false>(
                    &mut out.active_damping_per_unit_a,
                    s,
                    &sp.wdd,
                    &t,
                    &c_along(&c_active),
                    &zero,
                );
            }
        }
        Ok(())
    }

    /// The tension terms at the points (lanes) of strain `eps`, strain rate `eps_dot`
    /// and area `area`: \[T_p, ∂T_p/∂ε, T_a, ∂T_a/∂ε̇, ∂T_a/∂ε, ∂T_p/∂ε̇\] (passive, and
    /// active per unit activation), each by lane.
    #[inline(always)]
    fn tension_terms<const N: usize>(
        &self,
        eps: &[f64; N],
        eps_dot: &[f64; N],
        area: &[f64; N],
        law: &MuscleLaw,
    ) -> [[f64; N]; 6] {
        match self.kind {
            StrandKind::Contractile {
                sigma_max,
                l_ratio,
                muscle_rest_length,
            } => {
                let lambda: [f64; N] = from_fn(|l| (1.0 + eps[l]) * l_ratio);
                let (fl, dfl) = law.fl_lanes(&lambda);
                let (fp, dfp) = law.fp_lanes(&lambda);
                let (fv, dfv) = law
                    .fv()
                    .eval_lanes::<N>(&from_fn(|l| eps_dot[l] * muscle_rest_length));
                let s: [f64; N] = from_fn(|l| area[l] * sigma_max);
                // passive viscous stress σ_max·η·V joins the passive stress
                let eta = law.passive_viscosity() * muscle_rest_length;
                [
                    from_fn(|l| s[l] * (fp[l] + eta * eps_dot[l])),
                    from_fn(|l| s[l] * dfp[l] * l_ratio),
                    from_fn(|l| s[l] * fl[l] * fv[l]),
                    from_fn(|l| s[l] * fl[l] * dfv[l] * muscle_rest_length),
                    from_fn(|l| s[l] * dfl[l] * l_ratio * fv[l]),
                    from_fn(|l| s[l] * eta),
                ]
            }
            StrandKind::Elastic {
                youngs_modulus,
                compressive_fraction,
            } => {
                let ea: [f64; N] = from_fn(|l| {
                    youngs_modulus
                        * area[l]
                        * if eps[l] > 0.0 {
                            1.0
                        } else {
                            compressive_fraction
                        }
                });
                [
                    from_fn(|l| ea[l] * eps[l]),
                    ea,
                    [0.0; N],
                    [0.0; N],
                    [0.0; N],
                    [0.0; N],
                ]
            }
        }
    }

    /// Elastic strain energy V(q) = ∫ W(ε) L du, W = ½ E A ε² in tension and ½ c E A ε² in
    /// compression, so that the elastic force is −∇V \[J\].
    ///
    /// # Errors
    /// [`SimError::Model`] for a contractile strand (its passive energy, the integral of fp,
    /// is not implemented: TODO(#strand-energy)), or as [`Strand::strains_into`].
    pub fn energy(&self, q: &[Vector3<f64>]) -> Result<f64> {
        self.energy_scaled(q, 1.0)
    }

    /// [`Strand::energy`] with the rest length density scaled by `rest_scale`.
    ///
    /// # Errors
    /// As [`Strand::energy`].
    pub fn energy_scaled(&self, q: &[Vector3<f64>], rest_scale: f64) -> Result<f64> {
        let StrandKind::Elastic {
            youngs_modulus,
            compressive_fraction,
        } = self.kind
        else {
            return Err(SimError::model(
                format!("strand `{}`", self.name),
                "energy without a muscle law is implemented for elastic strands only; use passive_energy",
            ));
        };
        self.check_state(q, None)?;
        let mut v = 0.0;
        for (k, p) in self.quad.points().iter().enumerate() {
            let d: Vector3<f64> = (0..4).map(|a| q[p.span + a] * p.dn[a]).sum();
            let l = self.rest_len[k] * rest_scale;
            let eps = d.norm() / l - 1.0;
            let c = if eps > 0.0 { 1.0 } else { compressive_fraction };
            v += p.weight * 0.5 * youngs_modulus * self.area[k] * c * eps * eps * l;
        }
        Ok(v)
    }

    /// Stored passive energy \[J\]: the elastic energy for elastic strands; for contractile
    /// strands ∫ W(ε) L du with W(ε) = A·σ_max·∫₀^ε fp((1+e)·l_r) de, the work of the passive
    /// force–length curve from the rest shape (64-interval Simpson per quadrature point;
    /// for energy checks, not for the time step). The viscous part is dissipative and has
    /// no energy.
    ///
    /// # Errors
    /// As [`Strand::strains_into`].
    pub fn passive_energy(&self, q: &[Vector3<f64>], law: &MuscleLaw) -> Result<f64> {
        let StrandKind::Contractile {
            sigma_max, l_ratio, ..
        } = self.kind
        else {
            return self.energy(q);
        };
        self.check_state(q, None)?;
        let mut v = 0.0;
        for (k, p) in self.quad.points().iter().enumerate() {
            let d: Vector3<f64> = (0..4).map(|a| q[p.span + a] * p.dn[a]).sum();
            let l = self.rest_len[k];
            let eps = d.norm() / l - 1.0;
            // simpson on [0, ε] of fp((1 + e)·l_r)
            let n = 64;
            let hstep = eps / n as f64;
            let mut acc = 0.0;
            for i in 0..=n {
                let w = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                acc += w * law.fp((1.0 + i as f64 * hstep) * l_ratio).0;
            }
            let work = acc * hstep / 3.0;
            v += p.weight * self.area[k] * sigma_max * work * l;
        }
        Ok(v)
    }
}

/// Reusable consistency checks shared by the tests and `examples/strand_check.rs`:
/// mass vs an independent integral, forces and stiffness vs finite differences, and a
/// static Newton solve for an end load.
pub mod check {
    use nalgebra::{DMatrix, DVector, Vector3};

    use super::{Strand, StrandForces, StrandKind};
    use crate::curves::MuscleLaw;
    use crate::error::{Result, SimError};
    use crate::spline::UniformKnots;

    /// Relative error of the strand's total mass against ρ ∫ π r(u)² |p̄'(u)| du by composite
    /// Simpson with `intervals_per_span` (even) intervals on every knot span, evaluated
    /// directly from the spline (not from the quadrature table).
    ///
    /// # Errors
    /// [`SimError::Model`] if `intervals_per_span` is zero or odd.
    pub fn mass_rel_err(strand: &Strand, intervals_per_span: usize) -> Result<f64> {
        if intervals_per_span == 0 || intervals_per_span % 2 == 1 {
            return Err(SimError::model(
                "mass check",
                "intervals_per_span must be even and > 0",
            ));
        }
        let knots = UniformKnots::new(strand.n_ctrl())?;
        let (rest, radii) = (strand.rest(), strand.radii());
        let f = |u: f64| {
            let b = knots.basis(u);
            let r = b.combine(&b.n, radii);
            std::f64::consts::PI * r * r * b.combine(&b.dn, rest).norm()
        };
        let mut integral = 0.0;
        for span in 0..knots.spans() {
            let (a, b) = knots.span_range(span);
            let h = (b - a) / intervals_per_span as f64;
            // stay inside the span at its ends so the basis of this span is used
            let g = |u: f64| f(u.clamp(a, b - 1e-15 * (b - a)));
            let mut s = g(a) + g(b);
            for j in 1..intervals_per_span {
                s += if j % 2 == 1 { 4.0 } else { 2.0 } * g(a + j as f64 * h);
            }
            integral += s * h / 3.0;
        }
        let reference = strand.density() * integral;
        Ok((strand.total_mass() - reference).abs() / reference)
    }

    fn passive_force(
        strand: &Strand,
        q: &[Vector3<f64>],
        law: &MuscleLaw,
        buf: &mut StrandForces,
    ) -> Result<Vec<Vector3<f64>>> {
        let zero = vec![Vector3::zeros(); q.len()];
        strand.forces_into(q, &zero, 0.0, law, buf)?;
        Ok(buf.passive.clone())
    }

    fn max_abs(v: impl Iterator<Item = f64>) -> f64 {
        v.fold(0.0, |m, x| m.max(x.abs()))
    }

    /// max |f − (−∇V)_FD| / max |f| for an elastic strand at q, with central differences of
    /// [`Strand::energy`] and step `h` \[m\].
    ///
    /// # Errors
    /// [`SimError::Model`] for a contractile strand, or as [`Strand::forces_into`].
    pub fn force_fd_rel_err(
        strand: &Strand,
        q: &[Vector3<f64>],
        law: &MuscleLaw,
        h: f64,
    ) -> Result<f64> {
        if !matches!(strand.kind(), StrandKind::Elastic { .. }) {
            return Err(SimError::model(
                "force check",
                "needs an elastic strand (energy)",
            ));
        }
        let mut buf = StrandForces::new(strand);
        let f = passive_force(strand, q, law, &mut buf)?;
        let mut qp = q.to_vec();
        let mut err: f64 = 0.0;
        for i in 0..q.len() {
            for c in 0..3 {
                qp[i][c] = q[i][c] + h;
                let vp = strand.energy(&qp)?;
                qp[i][c] = q[i][c] - h;
                let vm = strand.energy(&qp)?;
                qp[i][c] = q[i][c];
                let fd = -(vp - vm) / (2.0 * h);
                err = err.max((fd - f[i][c]).abs());
            }
        }
        Ok(err / max_abs(f.iter().flat_map(|v| v.iter().copied())))
    }

    /// Central-difference Jacobian ∂f_passive/∂q at q with step `h` (dense 3n × 3n).
    ///
    /// # Errors
    /// As [`Strand::forces_into`].
    pub fn fd_passive_jacobian(
        strand: &Strand,
        q: &[Vector3<f64>],
        law: &MuscleLaw,
        h: f64,
    ) -> Result<DMatrix<f64>> {
        fd_jacobian(strand, q, law, h, |f| &f.passive)
    }

    fn fd_jacobian(
        strand: &Strand,
        q: &[Vector3<f64>],
        law: &MuscleLaw,
        h: f64,
        pick: impl Fn(&StrandForces) -> &Vec<Vector3<f64>>,
    ) -> Result<DMatrix<f64>> {
        let n = q.len();
        let zero = vec![Vector3::zeros(); n];
        let mut buf = StrandForces::new(strand);
        let mut jac = DMatrix::zeros(3 * n, 3 * n);
        let mut qp = q.to_vec();
        for j in 0..n {
            for c in 0..3 {
                qp[j][c] = q[j][c] + h;
                strand.forces_into(&qp, &zero, 0.0, law, &mut buf)?;
                let fp = pick(&buf).clone();
                qp[j][c] = q[j][c] - h;
                strand.forces_into(&qp, &zero, 0.0, law, &mut buf)?;
                let fm = pick(&buf);
                qp[j][c] = q[j][c];
                for i in 0..n {
                    for r in 0..3 {
                        jac[(3 * i + r, 3 * j + c)] = (fp[i][r] - fm[i][r]) / (2.0 * h);
                    }
                }
            }
        }
        Ok(jac)
    }

    /// max |K − J_FD| / max |K|, K the assembled passive stiffness at q (activation 0) and
    /// J_FD the central-difference Jacobian of the passive force with step `h` \[m\].
    ///
    /// # Errors
    /// As [`Strand::forces_into`].
    pub fn stiffness_fd_rel_err(
        strand: &Strand,
        q: &[Vector3<f64>],
        law: &MuscleLaw,
        h: f64,
    ) -> Result<f64> {
        let n = q.len();
        let mut buf = StrandForces::new(strand);
        buf.clamp_compression = false;
        strand.forces_into(q, &vec![Vector3::zeros(); n], 0.0, law, &mut buf)?;
        let mut k = DMatrix::zeros(3 * n, 3 * n);
        buf.stiffness.add_into_dense(1.0, 0, &mut k);
        let j = fd_passive_jacobian(strand, q, law, h)?;
        Ok((&k - &j).abs().max() / k.abs().max())
    }

    /// Options of [`solve_end_load`].
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct NewtonOptions {
        /// Stop when |residual| ≤ tol · |load| \[1\], default 1e-11.
        ///
        /// Not much less: the residual has a rounding floor. One ulp of a control point
        /// moves a tendon's tension by about E·A·ulp(q)/|p'|; for the 3 MPa, 1.5 mm
        /// radius tendon of the tests under 0.005 N Newton reached 1.4e-14 N in one step
        /// and then stayed at 8.1e-15 N (1.6e-12 of the load) whatever it tried.
        pub tol: f64,
        /// Iteration limit, default 50.
        pub max_iter: usize,
        /// Finite-difference step for the active stiffness \[m\], default 1e-9.
        pub fd_step: f64,
    }

    impl Default for NewtonOptions {
        fn default() -> Self {
            NewtonOptions {
                tol: 1e-11,
                max_iter: 50,
                fd_step: 1e-9,
            }
        }
    }

    /// A static equilibrium found by [`solve_end_load`].
    #[derive(Debug, Clone, PartialEq)]
    pub struct EndLoadSolution {
        /// Equilibrium control points \[m\].
        pub q: Vec<Vector3<f64>>,
        /// Newton iterations used.
        pub iterations: usize,
        /// Final residual norm |f(q) + F_ext| on the free control points \[N\].
        pub residual: f64,
        /// Forces, strain and tension at the equilibrium.
        pub forces: StrandForces,
    }

    /// Control points of the rest shape stretched by `factor` about q̄_0 (a starting guess
    /// with positive tension everywhere).
    pub fn stretched_rest(strand: &Strand, factor: f64) -> Vec<Vector3<f64>> {
        let r = strand.rest();
        r.iter().map(|q| r[0] + (q - r[0]) * factor).collect()
    }

    /// Static equilibrium with q_0 fixed at `q_init[0]` and a load `load` \[N\] on the free end
    /// q_{n-1} (= p(1), the clamped end point), at constant activation and zero velocity.
    ///
    /// Newton on f(q) + F_ext = 0 over the free control points with the assembled passive
    /// stiffness; for a contractile strand with a > 0 the active stiffness (not assembled by
    /// the library, see the module docs) is added by central differences. Backtracking on
    /// the residual norm.
    ///
    /// # Errors
    /// [`SimError::Numerical`] (with `step` = Newton iteration, `t_s` = 0) if the Jacobian is
    /// singular or Newton does not converge;
    /// as [`Strand::forces_into`].
    pub fn solve_end_load(
        strand: &Strand,
        law: &MuscleLaw,
        activation: f64,
        load: Vector3<f64>,
        q_init: &[Vector3<f64>],
        opts: NewtonOptions,
    ) -> Result<EndLoadSolution> {
        let n = strand.n_ctrl();
        let nf = 3 * (n - 1);
        let zero = vec![Vector3::zeros(); n];
        let mut buf = StrandForces::new(strand);
        let fail = |it: usize, m: String| SimError::Numerical {
            step: it,
            t_s: 0.0,
            what: format!("strand `{}` static solve", strand.name()),
            message: m,
        };
        let residual = |q: &[Vector3<f64>], buf: &mut StrandForces| -> Result<DVector<f64>> {
            strand.forces_into(q, &zero, activation, law, buf)?;
            let mut r = DVector::zeros(nf);
            for i in 1..n {
                let f = buf.total[i] + if i == n - 1 { load } else { Vector3::zeros() };
                for c in 0..3 {
                    r[3 * (i - 1) + c] = f[c];
                }
            }
            Ok(r)
        };
        let scale = load.norm().max(f64::MIN_POSITIVE);
        let mut q = q_init.to_vec();
        let mut r = residual(&q, &mut buf)?;
        for it in 0..opts.max_iter {
            if r.norm() <= opts.tol * scale {
                return Ok(EndLoadSolution {
                    residual: r.norm(),
                    q,
                    iterations: it,
                    forces: buf,
                });
            }
            // jacobian on the free dofs
            let mut k = DMatrix::zeros(3 * n, 3 * n);
            buf.stiffness.add_into_dense(1.0, 0, &mut k);
            if activation > 0.0 && matches!(strand.kind(), StrandKind::Contractile { .. }) {
                let ka = super::check::fd_jacobian(strand, &q, law, opts.fd_step, |f| {
                    &f.active_per_unit_a
                })?;
                k += ka * activation;
            }
            let kf = k.view((3, 3), (nf, nf)).into_owned();
            let dq = kf
                .lu()
                .solve(&(-&r))
                .ok_or_else(|| fail(it, "singular stiffness".into()))?;

            // backtracking line search on |r|
            let r0 = r.norm();
            let mut alpha = 1.0;
            loop {
                let mut trial = q.clone();
                for i in 1..n {
                    for c in 0..3 {
                        trial[i][c] += alpha * dq[3 * (i - 1) + c];
                    }
                }
                let rt = residual(&trial, &mut buf);
                if let Ok(rt) = rt
                    && (rt.norm() < r0 || alpha < 1e-4)
                {
                    q = trial;
                    r = rt;
                    break;
                }
                alpha *= 0.5;
                if alpha < 1e-6 {
                    return Err(fail(it, "line search failed".into()));
                }
            }
        }
        // make sure buf holds the final state
        r = residual(&q, &mut buf)?;
        if r.norm() <= opts.tol * scale {
            return Ok(EndLoadSolution {
                residual: r.norm(),
                q,
                iterations: opts.max_iter,
                forces: buf,
            });
        }
        Err(fail(
            opts.max_iter,
            format!("no convergence: |r| = {:.3e} N", r.norm()),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::check::*;
    use super::*;
    use crate::curves::{FlScaling, ForceLengthCurves, ForceVelocity};
    use approx::assert_relative_eq;
    use std::path::PathBuf;

    pub(crate) fn law() -> MuscleLaw {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/curves/force_length.csv");
        MuscleLaw::new(
            ForceLengthCurves::load(&p).unwrap(),
            FlScaling::default(),
            ForceVelocity::default(),
        )
        .unwrap()
    }

    fn curved_rest(n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|i| {
                let t = i as f64 / (n - 1) as f64;
                Vector3::new(0.03 * t, 0.004 * (3.0 * t).sin(), 0.002 * t * t)
            })
            .collect()
    }

    fn elastic(rest: Vec<Vector3<f64>>, radii: Vec<f64>) -> Strand {
        Strand::new(
            "tendon",
            rest,
            radii,
            1100.0,
            StrandKind::elastic(2e6),
            GaussRule::Four,
        )
        .unwrap()
    }

    fn contractile(rest: Vec<Vector3<f64>>, radii: Vec<f64>) -> Strand {
        let kind = StrandKind::Contractile {
            sigma_max: 1.0e5,
            l_ratio: 0.9,
            muscle_rest_length: 0.035,
        };
        Strand::new("belly", rest, radii, 1060.0, kind, GaussRule::Four).unwrap()
    }

    fn radii(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| 1e-3 * (1.0 + 0.8 * (std::f64::consts::PI * i as f64 / (n - 1) as f64).sin()))
            .collect()
    }

    /// deterministic perturbation of a stretched rest shape
    fn deformed(strand: &Strand, stretch: f64, amp: f64) -> Vec<Vector3<f64>> {
        stretched_rest(strand, stretch)
            .iter()
            .enumerate()
            .map(|(i, q)| {
                q + Vector3::new(
                    (1.3 * i as f64).sin(),
                    (0.7 * i as f64).cos(),
                    (2.1 * i as f64).sin(),
                ) * amp
            })
            .collect()
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let k = StrandKind::elastic(1e6);
        let r = GaussRule::Four;
        let rest = curved_rest(5);
        assert!(Strand::new("s", rest[..3].to_vec(), vec![1e-3; 3], 1000.0, k, r).is_err());
        assert!(
            Strand::new(
                "s",
                rest.clone(),
                vec![1e-3, 1e-3, 0.0, 1e-3, 1e-3],
                1000.0,
                k,
                r
            )
            .is_err()
        );
        assert!(
            Strand::new(
                "s",
                rest.clone(),
                vec![1e-3, 1e-3, -1e-3, 1e-3, 1e-3],
                1000.0,
                k,
                r
            )
            .is_err()
        );
        assert!(Strand::new("s", rest.clone(), vec![1e-3; 4], 1000.0, k, r).is_err());
        let mut bad = rest.clone();
        bad[2].x = f64::NAN;
        let e = Strand::new("s", bad, vec![1e-3; 5], 1000.0, k, r)
            .unwrap_err()
            .to_string();
        assert!(e.contains("strand `s`") && e.contains("not finite"), "{e}");
        assert!(Strand::new("s", rest.clone(), vec![1e-3; 5], 0.0, k, r).is_err());
        assert!(
            Strand::new(
                "s",
                rest.clone(),
                vec![1e-3; 5],
                1000.0,
                StrandKind::elastic(-1.0),
                r
            )
            .is_err()
        );
        let c = StrandKind::Contractile {
            sigma_max: 0.0,
            l_ratio: 0.9,
            muscle_rest_length: 0.03,
        };
        assert!(Strand::new("s", rest.clone(), vec![1e-3; 5], 1000.0, c, r).is_err());
        let e = Strand::new("s", vec![Vector3::zeros(); 5], vec![1e-3; 5], 1000.0, k, r)
            .unwrap_err()
            .to_string();
        assert!(e.contains("zero-length rest tangent"), "{e}");
        // bad state at evaluation time
        let s = elastic(rest.clone(), vec![1e-3; 5]);
        let mut out = StrandForces::new(&s);
        let mut q = rest.clone();
        q[1].y = f64::INFINITY;
        assert!(s.forces_into(&q, &rest, 0.0, &law(), &mut out).is_err());
        assert!(s.forces_into(&rest, &rest, 1.5, &law(), &mut out).is_err());
        assert!(
            s.forces_into(&rest[..4], &rest, 0.0, &law(), &mut out)
                .is_err()
        );
        assert!(
            s.forces_into(&[Vector3::zeros(); 5], &rest, 0.0, &law(), &mut out)
                .is_err()
        );
        // a collapsed end (the last four control points at the origin, so that p' is
        // exactly zero there): the tangent vanishes on the last span only, and the
        // error names its first point
        let mut q = vec![Vector3::zeros(); 5];
        q[0] = Vector3::new(0.01, 0.0, 0.0);
        let e = s
            .forces_into(&q, &rest, 0.0, &law(), &mut out)
            .unwrap_err()
            .to_string();
        let last = s.quadrature().points().iter().rev().nth(3).unwrap();
        assert!(
            e.contains("zero-length tangent") && e.contains(&format!("u = {:.6}", last.u)),
            "{e}"
        );
    }

    #[test]
    fn mass_matrix_is_banded_spd_and_has_the_right_total() {
        let s = contractile(curved_rest(9), radii(9));
        let n = s.n_ctrl();
        let m = s.mass();
        // band structure: only |i − j| ≤ 3 is stored
        assert_eq!(m.bands().len(), n);
        for i in 0..n {
            for j in 0..n {
                if i.abs_diff(j) > 3 {
                    assert_eq!(m.get(i, j), 0.0);
                } else {
                    assert_eq!(m.get(i, j), m.get(j, i));
                }
            }
            assert!(m.get(i, i) > 0.0);
        }
        // the last rows' out-of-range band slots stay zero
        assert_eq!(m.bands()[n - 1][1..], [0.0; 3]);
        // spd: cholesky of the dense copy (test only)
        let mut dense = DMatrix::zeros(3 * n, 3 * n);
        m.add_into_dense(1.0, 0, &mut dense);
        assert_relative_eq!(dense.clone(), dense.transpose());
        assert!(dense.clone().cholesky().is_some());
        // m · v agrees with the dense product
        let v: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(i as f64, 1.0, -(i as f64).sqrt()))
            .collect();
        let mut mv = vec![Vector3::zeros(); n];
        m.mul_vec3_into(&v, &mut mv);
        let vd = nalgebra::DVector::from_iterator(3 * n, v.iter().flat_map(|x| x.iter().copied()));
        let dv = &dense * vd;
        for i in 0..n {
            for c in 0..3 {
                assert_relative_eq!(mv[i][c], dv[3 * i + c], max_relative = 1e-12);
            }
        }
        // total mass vs an independent fine integral
        let err = mass_rel_err(&s, 400).unwrap();
        assert!(err < 1e-6, "mass rel err {err}");
        // and a gross check: ρ · A · L for a uniform straight strand
        let straight: Vec<_> = (0..7)
            .map(|i| Vector3::new(0.005 * i as f64, 0.0, 0.0))
            .collect();
        let u = elastic(straight, vec![2e-3; 7]);
        assert_relative_eq!(
            u.total_mass(),
            1100.0 * std::f64::consts::PI * 4e-6 * 0.03,
            max_relative = 1e-12
        );
    }

    #[test]
    fn elastic_force_is_minus_energy_gradient() {
        let s = elastic(curved_rest(7), radii(7));
        // stretched everywhere, and a case with some compressed points
        for (stretch, amp) in [(1.05, 3e-4), (0.995, 2e-4)] {
            let q = deformed(&s, stretch, amp);
            let err = force_fd_rel_err(&s, &q, &law(), 1e-8).unwrap();
            assert!(err < 1e-6, "force fd rel err {err} at stretch {stretch}");
        }
    }

    /// The contractile passive energy's gradient is minus the passive force (a = 0, no
    /// viscosity at rest): the energy used by the plant's energy test is the right one.
    #[test]
    fn contractile_passive_energy_gradient_is_the_passive_force() {
        let law = law();
        let c = contractile(curved_rest(7), radii(7));
        let q = deformed(&c, 1.11, 3e-4);
        let mut out = StrandForces::new(&c);
        c.forces_into(&q, &[Vector3::zeros(); 7], 0.0, &law, &mut out)
            .unwrap();
        let h = 1e-8;
        let mut worst: f64 = 0.0;
        let scale = out.passive.iter().map(|f| f.norm()).fold(0.0, f64::max);
        for i in 0..7 {
            for k in 0..3 {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[i][k] += h;
                qm[i][k] -= h;
                let g = (c.passive_energy(&qp, &law).unwrap()
                    - c.passive_energy(&qm, &law).unwrap())
                    / (2.0 * h);
                worst = worst.max((-g - out.passive[i][k]).abs());
            }
        }
        assert!(
            worst < 1e-4 * scale,
            "energy gradient vs force: {worst:e} (force scale {scale:e})"
        );
    }

    /// The folded linearisation terms of the time step are the Jacobians of the forces
    /// they linearise: the active force per unit activation w.r.t. q (length slope and
    /// geometric term; checked at q̇ = 0, because the stiffness omits the q-dependence of
    /// the strain rate inside fv, a velocity-proportional term) and w.r.t. q̇
    /// (force–velocity slope), and the passive force w.r.t. q̇ (viscosity), the latter two
    /// while every point lengthens, away from fv's kink at V = 0.
    #[test]
    fn active_and_viscous_linearisations_match_finite_differences() {
        let law = law().with_passive_viscosity(1.0).unwrap();
        let c = contractile(curved_rest(7), radii(7));
        let q = deformed(&c, 1.02, 2e-4);
        // lengthening everywhere: velocity proportional to the distance along x
        let qd: Vec<Vector3<f64>> = q
            .iter()
            .map(|p| Vector3::new(p.x * 2.0, 0.0, 0.0))
            .collect();
        let mut out = StrandForces::new(&c);
        out.clamp_compression = false;
        c.forces_into(&q, &qd, 1.0, &law, &mut out).unwrap();
        let mut at_rest = StrandForces::new(&c);
        at_rest.clamp_compression = false;
        c.forces_into(&q, &[Vector3::zeros(); 7], 1.0, &law, &mut at_rest)
            .unwrap();
        let eval = |q: &[Vector3<f64>], qd: &[Vector3<f64>]| {
            let mut o = StrandForces::new(&c);
            c.forces_into(q, qd, 1.0, &law, &mut o).unwrap();
            (o.active_per_unit_a, o.passive)
        };
        let h = 1e-9;
        let (mut e_ka, mut e_ca, mut e_cp) = (0.0_f64, 0.0_f64, 0.0_f64);
        let (mut s_ka, mut s_ca, mut s_cp) = (0.0_f64, 0.0_f64, 0.0_f64);
        for j in 0..7 {
            for k in 0..3 {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[j][k] += h;
                qm[j][k] -= h;
                let still = vec![Vector3::zeros(); 7];
                let (ap, _) = eval(&qp, &still);
                let (am, _) = eval(&qm, &still);
                let (mut vp, mut vm) = (qd.clone(), qd.clone());
                vp[j][k] += h;
                vm[j][k] -= h;
                let (avp, pvp) = eval(&q, &vp);
                let (avm, pvm) = eval(&q, &vm);
                for i in 0..7 {
                    let fd_ka = (ap[i] - am[i]) / (2.0 * h);
                    let fd_ca = (avp[i] - avm[i]) / (2.0 * h);
                    let fd_cp = (pvp[i] - pvm[i]) / (2.0 * h);
                    let ka = at_rest
                        .active_stiffness_per_unit_a
                        .get(i, j)
                        .column(k)
                        .into_owned();
                    let ca = out
                        .active_damping_per_unit_a
                        .get(i, j)
                        .column(k)
                        .into_owned();
                    let cp = out.damping.get(i, j).column(k).into_owned();
                    e_ka = e_ka.max((fd_ka - ka).amax());
                    e_ca = e_ca.max((fd_ca - ca).amax());
                    e_cp = e_cp.max((fd_cp - cp).amax());
                    s_ka = s_ka.max(ka.amax());
                    s_ca = s_ca.max(ca.amax());
                    s_cp = s_cp.max(cp.amax());
                }
            }
        }
        assert!(s_ka > 0.0 && s_ca > 0.0 && s_cp > 0.0);
        assert!(e_ka < 1e-5 * s_ka, "active stiffness: {e_ka:e} vs {s_ka:e}");
        assert!(e_ca < 1e-5 * s_ca, "active damping: {e_ca:e} vs {s_ca:e}");
        assert!(e_cp < 1e-5 * s_cp, "passive damping: {e_cp:e} vs {s_cp:e}");
    }

    /// With implicit weights (w_k, w_c) the one band holds w_k·K + w_c·C of the separate
    /// evaluation (same folded activation), `damping` stays zero even after a separate
    /// evaluation wrote it, and `damping_force` is C·q̇ through the band; the forces are
    /// unchanged.
    #[test]
    fn implicit_weights_fold_the_damping_into_one_band() {
        let law = law().with_passive_viscosity(1.0).unwrap();
        let c = contractile(curved_rest(7), radii(7));
        let q = deformed(&c, 1.02, 2e-4);
        let qd: Vec<Vector3<f64>> = q
            .iter()
            .map(|p| Vector3::new(p.x * 2.0, 0.3 * p.y, 0.0))
            .collect();
        let mut sep = StrandForces::new(&c);
        sep.folded_activation = Some(0.4);
        c.forces_into(&q, &qd, 0.7, &law, &mut sep).unwrap();
        // reuse the same buffers: the stale damping band must be cleared
        let mut fused = sep.clone();
        let (w_k, w_c) = (1e-6, 1e-3);
        fused.implicit_weights = Some((w_k, w_c));
        c.forces_into(&q, &qd, 0.7, &law, &mut fused).unwrap();
        assert_eq!(fused.total, sep.total);
        let (mut err, mut scale, mut c_scale) = (0.0_f64, 0.0_f64, 0.0_f64);
        for i in 0..7 {
            let mut cq = Vector3::zeros();
            for (j, qdj) in qd.iter().enumerate() {
                let want = sep.stiffness.get(i, j) * w_k + sep.damping.get(i, j) * w_c;
                err = err.max((fused.stiffness.get(i, j) - want).amax());
                scale = scale.max(want.amax());
                c_scale = c_scale.max((sep.damping.get(i, j) * w_c).amax());
                assert_eq!(fused.damping.get(i, j), Matrix3::zeros());
                cq += sep.damping.get(i, j) * qdj;
            }
            let e = (fused.damping_force[i] - cq).amax();
            assert!(e <= 1e-12 * cq.amax().max(1e-30), "C·q̇ row {i}: {e:e}");
        }
        assert!(
            c_scale > 1e-6 * scale,
            "the damping must matter in this check"
        );
        assert!(err <= 1e-12 * scale, "fused band: {err:e} vs {scale:e}");
    }

    /// The rest-length-factor outputs are derivatives of the energy and the force: F_c =
    /// −∂V/∂c, ∂F_c/∂c, and ∂f/∂c (the couplings of the SO sliding coordinate).
    #[test]
    fn rest_scale_derivatives_match_finite_differences() {
        let law = law();
        let s = elastic(curved_rest(7), radii(7));
        let q = deformed(&s, 1.03, 2e-4);
        let eval = |c: f64| {
            let mut o = StrandForces::new(&s);
            o.rest_scale = c;
            s.forces_into(&q, &[Vector3::zeros(); 7], 0.0, &law, &mut o)
                .unwrap();
            o
        };
        let c = 1.01;
        let h = 1e-7;
        let o = eval(c);
        let fc = -(s.energy_scaled(&q, c + h).unwrap() - s.energy_scaled(&q, c - h).unwrap())
            / (2.0 * h);
        assert_relative_eq!(o.rest_force, fc, max_relative = 1e-6);
        let dfc = (eval(c + h).rest_force - eval(c - h).rest_force) / (2.0 * h);
        assert_relative_eq!(o.rest_force_dc, dfc, max_relative = 1e-5);
        let (op, om) = (eval(c + h), eval(c - h));
        for i in 0..7 {
            let fd = (op.passive[i] - om.passive[i]) / (2.0 * h);
            assert_relative_eq!(
                o.force_dc[i],
                fd,
                max_relative = 1e-5,
                epsilon = 1e-6 * o.rest_force.abs()
            );
        }
    }

    #[test]
    fn stiffness_matches_fd_jacobian() {
        let law = law();
        let s = elastic(curved_rest(7), radii(7));
        let q = deformed(&s, 1.05, 3e-4);
        let err = stiffness_fd_rel_err(&s, &q, &law, 1e-8).unwrap();
        assert!(err < 1e-6, "elastic stiffness rel err {err}");
        // passive part of a contractile strand, stretched into the passive range (λ ≈ 1.0)
        let c = contractile(curved_rest(7), radii(7));
        let q = deformed(&c, 1.11, 3e-4);
        let err = stiffness_fd_rel_err(&c, &q, &law, 1e-8).unwrap();
        assert!(err < 1e-6, "contractile passive stiffness rel err {err}");
        // stiffness blocks are symmetric and the band is block-banded
        let mut out = StrandForces::new(&c);
        c.forces_into(&q, &[Vector3::zeros(); 7], 0.5, &law, &mut out)
            .unwrap();
        for i in 0..7_usize {
            for j in 0..7_usize {
                if i.abs_diff(j) > 3 {
                    assert_eq!(out.stiffness.get(i, j), Matrix3::zeros());
                }
                assert_relative_eq!(out.stiffness.get(i, j), out.stiffness.get(j, i).transpose());
            }
        }
    }

    /// The five-point rule takes the span-batched evaluation with five lanes (the
    /// default four): its elastic force is minus the energy gradient, and its elastic
    /// and contractile passive stiffness match finite differences of the force, as the
    /// four-point rule's do.
    #[test]
    fn five_point_rule_forces_and_stiffness_match_finite_differences() {
        let law = law();
        let e = Strand::new(
            "tendon",
            curved_rest(7),
            radii(7),
            1100.0,
            StrandKind::elastic(2e6),
            GaussRule::Five,
        )
        .unwrap();
        assert_eq!(e.quadrature().len(), 5 * 4);
        for (stretch, amp) in [(1.05, 3e-4), (0.995, 2e-4)] {
            let q = deformed(&e, stretch, amp);
            let err = force_fd_rel_err(&e, &q, &law, 1e-8).unwrap();
            assert!(err < 1e-6, "force fd rel err {err} at stretch {stretch}");
            let err = stiffness_fd_rel_err(&e, &q, &law, 1e-8).unwrap();
            assert!(
                err < 1e-6,
                "elastic stiffness rel err {err} at stretch {stretch}"
            );
        }
        let kind = StrandKind::Contractile {
            sigma_max: 1.0e5,
            l_ratio: 0.9,
            muscle_rest_length: 0.035,
        };
        let c = Strand::new(
            "belly",
            curved_rest(7),
            radii(7),
            1060.0,
            kind,
            GaussRule::Five,
        )
        .unwrap();
        let q = deformed(&c, 1.11, 3e-4);
        let err = stiffness_fd_rel_err(&c, &q, &law, 1e-8).unwrap();
        assert!(err < 1e-6, "contractile passive stiffness rel err {err}");
    }

    /// A span whose points are partly past the force–length curve's support (active
    /// tension zero) and partly inside it still gets the active stiffness of exactly its
    /// active points: the span-wide test for active terms adds nothing for the others.
    /// Checked against central differences of the active force, with both rules, on a
    /// strand stretched more and more along its length (λ from about 1 to about 7), and
    /// less and less (so that both the first and the last points of a span can be the
    /// active ones).
    #[test]
    fn spans_with_and_without_active_tension_linearise_exactly() {
        let law = law();
        let kind = StrandKind::Contractile {
            sigma_max: 1.0e5,
            l_ratio: 0.9,
            muscle_rest_length: 0.035,
        };
        let rules = [(GaussRule::Four, 4), (GaussRule::Five, 5)];
        for ((rule, n), rising) in rules.into_iter().flat_map(|r| [(r, true), (r, false)]) {
            let c = Strand::new("belly", curved_rest(7), radii(7), 1060.0, kind, rule).unwrap();
            let r = c.rest().to_vec();
            let q: Vec<Vector3<f64>> = r
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let t = i as f64 / 6.0;
                    let t = if rising { t } else { 1.0 - t };
                    r[6] + (p - r[6]) * (1.0 + 2.5 * t * t)
                })
                .collect();
            let still = vec![Vector3::zeros(); 7];
            let eval = |q: &[Vector3<f64>], a: f64| {
                let mut o = StrandForces::new(&c);
                o.clamp_compression = false;
                c.forces_into(q, &still, a, &law, &mut o).unwrap();
                o
            };
            let (at0, at1) = (eval(&q, 0.0), eval(&q, 1.0));
            let active: Vec<bool> = at1
                .tension
                .iter()
                .zip(&at0.tension)
                .map(|(t1, t0)| t1 != t0)
                .collect();
            assert!(
                active
                    .chunks_exact(n)
                    .any(|s| s.contains(&true) && s.contains(&false)),
                "{rule:?} rising {rising}: some span has active and inactive points"
            );
            // the active stiffness at q̇ = 0, then the active damping (force–velocity
            // slope) while every point lengthens (away from fv's kink at V = 0)
            let (err, scale) = fd_against(
                &q,
                |x| eval(x, 0.0),
                |i, j| at0.active_stiffness_per_unit_a.get(i, j),
            );
            assert!(scale > 0.0);
            assert!(
                err < 1e-5 * scale,
                "{rule:?} rising {rising}: active stiffness {err:e} vs {scale:e}"
            );
            let qd: Vec<Vector3<f64>> = q
                .iter()
                .map(|p| Vector3::new(p.x * 2.0, 0.0, 0.0))
                .collect();
            let eval_v = |qd: &[Vector3<f64>]| {
                let mut o = StrandForces::new(&c);
                c.forces_into(&q, qd, 1.0, &law, &mut o).unwrap();
                o
            };
            let at = eval_v(&qd);
            let (err, scale) =
                fd_against(&qd, eval_v, |i, j| at.active_damping_per_unit_a.get(i, j));
            assert!(scale > 0.0);
            assert!(
                err < 1e-5 * scale,
                "{rule:?} rising {rising}: active damping {err:e} vs {scale:e}"
            );
        }
    }

    /// Central differences (step 1e-9) of the active force per unit a of `eval` in each
    /// entry of `x` (7 control points) against the blocks `analytic(i, j)`: the largest
    /// difference and the largest analytic entry.
    fn fd_against(
        x: &[Vector3<f64>],
        eval: impl Fn(&[Vector3<f64>]) -> StrandForces,
        analytic: impl Fn(usize, usize) -> Matrix3<f64>,
    ) -> (f64, f64) {
        let h = 1e-9;
        let (mut err, mut scale) = (0.0_f64, 0.0_f64);
        for j in 0..7 {
            for k in 0..3 {
                let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
                xp[j][k] += h;
                xm[j][k] -= h;
                let (fp, fm) = (eval(&xp), eval(&xm));
                for i in 0..7 {
                    let fd = (fp.active_per_unit_a[i] - fm.active_per_unit_a[i]) / (2.0 * h);
                    let an = analytic(i, j).column(k).into_owned();
                    err = err.max((fd - an).amax());
                    scale = scale.max(an.amax());
                }
            }
        }
        (err, scale)
    }

    #[test]
    fn active_force_is_affine_in_activation() {
        let law = law();
        let c = contractile(curved_rest(7), radii(7));
        let q = deformed(&c, 1.08, 2e-4);
        let q_dot: Vec<_> = (0..7)
            .map(|i| Vector3::new(0.01 * i as f64, 0.0, 0.0))
            .collect();
        let mut f0 = StrandForces::new(&c);
        let mut f1 = StrandForces::new(&c);
        c.forces_into(&q, &q_dot, 0.0, &law, &mut f0).unwrap();
        c.forces_into(&q, &q_dot, 0.7, &law, &mut f1).unwrap();
        assert_eq!(f0.passive, f1.passive);
        assert_eq!(f0.stiffness, f1.stiffness);
        for i in 0..7 {
            assert_relative_eq!(
                f1.total[i],
                f0.passive[i] + f0.active_per_unit_a[i] * 0.7,
                epsilon = 1e-14
            );
        }
        assert!(f0.active_per_unit_a.iter().any(|f| f.norm() > 1e-6));
        // lengthening raises the active force (fv > 1)
        let mut fs = StrandForces::new(&c);
        c.forces_into(&q, &[Vector3::zeros(); 7], 0.0, &law, &mut fs)
            .unwrap();
        assert!(f0.active_per_unit_a[6].norm() > fs.active_per_unit_a[6].norm());
        // elastic strands have no active part
        let e = elastic(curved_rest(7), radii(7));
        let mut fe = StrandForces::new(&e);
        e.forces_into(&q, &q_dot, 1.0, &law, &mut fe).unwrap();
        assert!(fe.active_per_unit_a.iter().all(|f| *f == Vector3::zeros()));
    }

    #[test]
    fn uniform_stretch_gives_uniform_strain() {
        let law = law();
        // any rest shape scaled by 1.05 has ε = 0.05 everywhere
        let s = elastic(curved_rest(8), radii(8));
        let q = stretched_rest(&s, 1.05);
        let mut out = StrandForces::new(&s);
        s.forces_into(&q, &[Vector3::zeros(); 8], 0.0, &law, &mut out)
            .unwrap();
        for e in &out.strain {
            assert_relative_eq!(*e, 0.05, epsilon = 1e-12);
        }
        // uniform straight strand: interior forces vanish, ends carry ∓ E A ε t
        let straight: Vec<_> = (0..7)
            .map(|i| Vector3::new(0.005 * i as f64, 0.0, 0.0))
            .collect();
        let u = elastic(straight, vec![1e-3; 7]);
        let q = stretched_rest(&u, 1.02);
        let mut out = StrandForces::new(&u);
        u.forces_into(&q, &[Vector3::zeros(); 7], 0.0, &law, &mut out)
            .unwrap();
        let t = 2e6 * std::f64::consts::PI * 1e-6 * 0.02;
        assert_relative_eq!(
            out.passive[6],
            Vector3::new(-t, 0.0, 0.0),
            max_relative = 1e-10
        );
        assert_relative_eq!(
            out.passive[0],
            Vector3::new(t, 0.0, 0.0),
            max_relative = 1e-10
        );
        for f in &out.passive[1..6] {
            assert!(f.norm() < 1e-12 * t, "{f:?}");
        }
    }

    #[test]
    fn thicker_middle_strains_less() {
        let law = law();
        let straight: Vec<_> = (0..7)
            .map(|i| Vector3::new(0.005 * i as f64, 0.0, 0.0))
            .collect();
        let r = vec![1e-3, 1e-3, 1.5e-3, 2e-3, 1.5e-3, 1e-3, 1e-3];
        let s = elastic(straight, r);
        let sol = solve_end_load(
            &s,
            &law,
            0.0,
            Vector3::new(0.1, 0.0, 0.0),
            &stretched_rest(&s, 1.01),
            NewtonOptions::default(),
        )
        .unwrap();
        let strain = &sol.forces.strain;
        let us: Vec<f64> = s.quadrature().points().iter().map(|p| p.u).collect();
        let nearest = |u0: f64| {
            (0..us.len())
                .min_by(|&a, &b| (us[a] - u0).abs().total_cmp(&(us[b] - u0).abs()))
                .unwrap()
        };
        let mid = strain[nearest(0.5)];
        assert!(mid > 0.0);
        assert!(
            mid < 0.5 * strain[nearest(0.02)],
            "{mid} vs {}",
            strain[nearest(0.02)]
        );
        assert!(mid < 0.5 * strain[nearest(0.98)]);
    }
}
