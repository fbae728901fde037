//! Muscle force curves: active force–length fl, passive force–length fp, force–velocity fv,
//! and the FL scaling that the fitter adjusts (paper §2.2.2, Fig. 3; DESIGN §2).
//!
//! - fl and fp are cubic B-spline curves interpolating the `MODELLED` UPAT/OpenSim (Millard
//!   2012) points of `datasets/curves/force_length.csv`, in the CSV's own normalisation:
//!   x = fibre length / optimal fibre length l_opt, value = force / F_max
//!   (`datasets/curves/README.md`). The paper's Orbit 1.8 curves are not public.
//! - fv is the paper's lengthening branch and an **estimated** Hill placeholder for
//!   shortening ([`ForceVelocity`]).
//! - [`FlScaling`] is applied in [`ForceLengthCurves::fl_scaled`] and
//!   [`ForceLengthCurves::fp_scaled`] and nowhere else.
//!
//! Read by [`crate::strand`] at every quadrature point; nothing here changes after loading.

use std::array::from_fn;
use std::path::Path;

use nalgebra::DMatrix;

use crate::error::{Result, SimError};
use crate::provenance::STATUS_VOCABULARY;
use crate::spline::UniformKnots;
use crate::table::Table;

/// `force_length.csv`'s `force_g_LR` column: `norm_force` times this \[gf\], the LR's
/// F_max (1.471 N; `datasets/curves/README.md`). The column is for readers; the loader
/// checks it against `norm_force` to [`FORCE_G_LR_TOLERANCE`].
pub const FORCE_G_LR_PER_UNIT: f64 = 150.0;

/// How far `force_g_LR` may lie from `norm_force` × [`FORCE_G_LR_PER_UNIT`] \[gf\]: the
/// two columns' printing precision (3 and 5 decimals) with room to spare.
pub const FORCE_G_LR_TOLERANCE: f64 = 0.002;

/// Curve names accepted in `force_length.csv`; a model file names its active and passive
/// curve among them (`force_model.active_curve`, `force_model.passive_curve`; the first
/// two are the defaults of [`ForceLengthCurves::load`]).
pub const CURVE_NAMES: [&str; 3] = [
    "active_fl_upat",
    "passive_fl_upat",
    "active_fl_opensim_default",
];

/// Normalised forces at or below this are treated as zero when the zero runs at the ends of
/// a curve are trimmed (the passive point 0.825 → 1e-5 is slack), \[1\], default 1e-4.
pub const ZERO_FORCE_TOL: f64 = 1e-4;

/// Largest `norm_length` (fibre length / l_opt) of `force_length.csv`: the shipped
/// curves end at 1.85; a muscle at 5 l_opt is torn, so a larger value is a wrong column.
pub const MAX_NORM_LENGTH: f64 = 5.0;

/// Largest `norm_force` (force / F_max) of `force_length.csv`: the shipped curves reach
/// 1.7; a value far beyond is a wrong unit (1e300 passed and failed later as a
/// non-finite QP naming no file).
pub const MAX_NORM_FORCE: f64 = 100.0;

/// How far the largest tabulated force of an active curve may lie from 1: the curve is
/// normalised by F_max, the force at the optimal length (a curve of peak 3 scaled every
/// muscle's force threefold, beyond the fit's `fl_active_force_scale` bounds, and ran).
pub const ACTIVE_PEAK_TOLERANCE: f64 = 0.01;

/// How far from 1 the length of an active curve's peak may lie: its length axis is
/// normalised by l_opt, the length of the peak.
pub const ACTIVE_PEAK_LENGTH_TOLERANCE: f64 = 0.1;

/// How a curve continues beyond its tabulated (trimmed) range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Beyond {
    /// Hold the end value (zero slope).
    Hold,
    /// Continue linearly with the end slope.
    Linear,
}

/// A scalar cubic B-spline y(x) on a uniform knot vector over \[x_first, x_last\],
/// interpolating tabulated points, non-negative (clamped at 0), with a rule for x outside.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveSpline {
    x_first: f64,
    x_last: f64,
    knots: UniformKnots,
    ctrl: Vec<f64>,
    below: Beyond,
    above: Beyond,
    end_values: [f64; 2],
    end_slopes: [f64; 2],
    /// 1 / (x_last − x_first)
    inv_width: f64,
    /// per knot span, the same cubic in power form: y = c₀ + c₁t + c₂t² + c₃t³ with t
    /// the spline parameter from the span's start (evaluated by Horner: no basis
    /// recursion per call, which the time step makes millions of), stored as
    /// \[c₀, c₁, c₂, c₃, 2·c₂, 3·c₃, start\]: the slope's coefficients (the same products
    /// as formed per call before) and where the span starts in the spline parameter
    /// (the knot value, stored: no division per call), one lookup per point
    poly: Vec<[f64; 7]>,
}

/// End condition of an interpolating spline.
#[derive(Debug, Clone, Copy, PartialEq)]
enum EndCondition {
    /// dy/dx = given slope.
    Slope(f64),
    /// d²y/dx² = 0.
    Natural,
}

impl CurveSpline {
    /// Interpolates (x_j, y_j) with m = N − 1 uniform knot spans over \[x_0, x_{N-1}\] and
    /// N + 2 control points; the two extra conditions are `start` and `end`.
    fn interpolate(
        what: &str,
        xs: &[f64],
        ys: &[f64],
        start: EndCondition,
        end: EndCondition,
        below: Beyond,
        above: Beyond,
    ) -> Result<Self> {
        let n_pts = xs.len();
        if n_pts < 2 {
            return Err(SimError::model(
                what,
                format!("needs at least 2 points in its support, got {n_pts}"),
            ));
        }
        let n_ctrl = n_pts + 2;
        let knots = UniformKnots::new(n_ctrl)?;
        let (x_first, x_last) = (xs[0], xs[n_pts - 1]);
        let width = x_last - x_first;
        let to_u = |x: f64| ((x - x_first) / width).clamp(0.0, 1.0);

        // one row per interpolation point, two rows for the end conditions
        let mut a = DMatrix::<f64>::zeros(n_ctrl, n_ctrl);
        let mut rhs = nalgebra::DVector::<f64>::zeros(n_ctrl);
        for (j, (&x, &y)) in xs.iter().zip(ys).enumerate() {
            let b = knots.basis(to_u(x));
            for k in 0..4 {
                a[(j, b.first + k)] = b.n[k];
            }
            rhs[j] = y;
        }
        for (row, (u, cond)) in [(0.0, start), (1.0, end)].into_iter().enumerate() {
            let b = knots.basis(u);
            let r = n_pts + row;
            match cond {
                EndCondition::Slope(s) => {
                    for k in 0..4 {
                        a[(r, b.first + k)] = b.dn[k] / width;
                    }
                    rhs[r] = s;
                }
                EndCondition::Natural => {
                    for k in 0..4 {
                        a[(r, b.first + k)] = b.ddn[k];
                    }
                }
            }
        }
        let ctrl = a
            .lu()
            .solve(&rhs)
            .filter(|c| c.iter().all(|v| v.is_finite()))
            .ok_or_else(|| {
                SimError::model(
                    what,
                    "the interpolation system is singular (points too irregular for uniform knots)",
                )
            })?;
        let mut s = CurveSpline {
            x_first,
            x_last,
            knots,
            ctrl: ctrl.iter().copied().collect(),
            below,
            above,
            end_values: [0.0; 2],
            end_slopes: [0.0; 2],
            inv_width: 1.0 / (x_last - x_first),
            poly: Vec::new(),
        };
        s.poly = (0..s.knots.spans())
            .map(|span| {
                let (u0, u1) = s.knots.span_range(span);
                let b0 = s.knots.basis_in_span(span, u0);
                let b1 = s.knots.basis_in_span(span, u1);
                let v = b0.combine(&b0.n, &s.ctrl);
                let d = b0.combine(&b0.dn, &s.ctrl);
                let dd0 = b0.combine(&b0.ddn, &s.ctrl);
                let dd1 = b1.combine(&b1.ddn, &s.ctrl);
                let [c0, c1, c2, c3] = [v, d, 0.5 * dd0, (dd1 - dd0) / (6.0 * (u1 - u0))];
                [c0, c1, c2, c3, 2.0 * c2, 3.0 * c3, u0]
            })
            .collect();
        let (v0, d0) = s.eval_inside(x_first);
        let (v1, d1) = s.eval_inside(x_last);
        s.end_values = [v0.max(0.0), v1.max(0.0)];
        s.end_slopes = [d0, d1];
        Ok(s)
    }

    /// The raw spline value and slope at x ∈ \[x_first, x_last\].
    #[inline]
    fn eval_inside(&self, x: f64) -> (f64, f64) {
        let (v, d) = self.inside_lanes(&[x]);
        (v[0], d[0])
    }

    /// [`eval_inside`](Self::eval_inside) at `N` points at once, side by side.
    ///
    /// Measured (2026-12-25, callgrind on the probe's hold), with
    /// [`UniformKnots::find_span`] converting through `i32` instead of straight to
    /// `usize`: the strand forces 102.1k instead of 102.5k instructions per innervation
    /// step; with the
    /// coefficients stored by span as one row and Horner over the lanes side by side,
    /// 98.5k; with [`eval_lanes`](Self::eval_lanes)'s test of all lanes at once, 97.0k.
    /// The same numbers bit for bit.
    #[inline(always)]
    fn inside_lanes<const N: usize>(&self, x: &[f64; N]) -> ([f64; N], [f64; N]) {
        let u: [f64; N] = from_fn(|l| (x[l] - self.x_first) * self.inv_width);
        let span: [usize; N] = from_fn(|l| self.knots.find_span(u[l]));
        // (the coefficients by coefficient, so that Horner runs over the lanes side by side)
        let row: [&[f64; 7]; N] = from_fn(|l| &self.poly[span[l]]);
        let c: [[f64; N]; 7] = from_fn(|k| from_fn(|l| row[l][k]));
        let t: [f64; N] = from_fn(|l| u[l] - c[6][l]);
        let v: [f64; N] =
            from_fn(|l| c[0][l] + t[l] * (c[1][l] + t[l] * (c[2][l] + t[l] * c[3][l])));
        let d: [f64; N] =
            from_fn(|l| (c[1][l] + t[l] * (c[4][l] + t[l] * c[5][l])) * self.inv_width);
        (v, d)
    }

    /// Value and slope dy/dx at x.
    #[inline]
    pub fn eval(&self, x: f64) -> (f64, f64) {
        if x < self.x_first {
            match self.below {
                Beyond::Hold => (self.end_values[0], 0.0),
                Beyond::Linear => {
                    let v = self.end_values[0] + self.end_slopes[0] * (x - self.x_first);
                    if v > 0.0 {
                        (v, self.end_slopes[0])
                    } else {
                        (0.0, 0.0)
                    }
                }
            }
        } else if x > self.x_last {
            match self.above {
                Beyond::Hold => (self.end_values[1], 0.0),
                Beyond::Linear => {
                    let v = self.end_values[1] + self.end_slopes[1] * (x - self.x_last);
                    if v > 0.0 {
                        (v, self.end_slopes[1])
                    } else {
                        (0.0, 0.0)
                    }
                }
            }
        } else {
            let (v, d) = self.eval_inside(x);
            if v > 0.0 { (v, d) } else { (0.0, 0.0) }
        }
    }

    /// [`eval`](Self::eval) at `N` points at once (the points of one strand span): the
    /// spline part for every lane side by side, then the end rules and the clamp at zero
    /// point by point where they apply. The same numbers as `N` calls of `eval`.
    ///
    /// (Which lanes need the rules is tested for all of them at once, without
    /// short-circuiting, so that the common case of none is one vector comparison.)
    #[inline(always)]
    pub fn eval_lanes<const N: usize>(&self, x: &[f64; N]) -> ([f64; N], [f64; N]) {
        let (mut v, mut d) = self.inside_lanes(x);
        let inside: [bool; N] =
            from_fn(|l| (x[l] >= self.x_first) & (x[l] <= self.x_last) & (v[l] > 0.0));
        if !inside.iter().fold(true, |all, &i| all & i) {
            for l in 0..N {
                if !inside[l] {
                    (v[l], d[l]) = self.eval(x[l]);
                }
            }
        }
        (v, d)
    }

    /// The interpolated range \[x_first, x_last\] (after trimming zero runs).
    pub fn range(&self) -> (f64, f64) {
        (self.x_first, self.x_last)
    }
}

/// Which end rules a curve gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CurveKind {
    Active,
    Passive,
}

/// Builds a curve from raw points: leading and trailing zero runs are trimmed to one zero
/// point, which gets a zero slope (so the curve joins its zero region C¹); an untrimmed end
/// is natural. Active curves hold their end values outside (0 outside the support for the
/// UPAT curve); passive curves are 0 below the slack point and linear above the last point.
fn build_curve(name: &str, xs: &[f64], ys: &[f64], kind: CurveKind) -> Result<CurveSpline> {
    let n = xs.len();
    if n < 4 {
        return Err(SimError::model(
            name,
            format!("needs at least 4 points, got {n}"),
        ));
    }
    if kind == CurveKind::Active {
        // (the first of equal maxima)
        let peak = (0..n).fold(0, |m, i| if ys[i] > ys[m] { i } else { m });
        if (ys[peak] - 1.0).abs() > ACTIVE_PEAK_TOLERANCE
            || (xs[peak] - 1.0).abs() > ACTIVE_PEAK_LENGTH_TOLERANCE
        {
            return Err(SimError::model(
                name,
                format!(
                    "the largest force is {} at norm_length {}, where an active curve \
                     peaks at 1 (F_max) at norm_length 1 (l_opt), to within \
                     {ACTIVE_PEAK_TOLERANCE} and {ACTIVE_PEAK_LENGTH_TOLERANCE}: is it \
                     normalised? (the model's \
                     fl_active_force_scale and fl_active_length_scale scale it)",
                    crate::table::readable(ys[peak]),
                    crate::table::readable(xs[peak])
                ),
            ));
        }
    }
    // trim zero runs
    let first_nonzero = ys.iter().position(|&y| y > ZERO_FORCE_TOL);
    let Some(first_nonzero) = first_nonzero else {
        return Err(SimError::model(name, "all forces are zero"));
    };
    let last_nonzero = ys
        .iter()
        .rposition(|&y| y > ZERO_FORCE_TOL)
        .unwrap_or(first_nonzero);
    let lo = first_nonzero.saturating_sub(1);
    let hi = if kind == CurveKind::Active {
        (last_nonzero + 1).min(n - 1)
    } else {
        n - 1
    };
    let mut y: Vec<f64> = ys[lo..=hi].to_vec();
    let x = &xs[lo..=hi];
    let trimmed_lo = ys[lo] <= ZERO_FORCE_TOL;
    let trimmed_hi = kind == CurveKind::Active && ys[hi] <= ZERO_FORCE_TOL;
    if trimmed_lo {
        y[0] = 0.0;
    }
    if trimmed_hi {
        let last = y.len() - 1;
        y[last] = 0.0;
    }
    let start = if trimmed_lo {
        EndCondition::Slope(0.0)
    } else {
        EndCondition::Natural
    };
    let end = if trimmed_hi {
        EndCondition::Slope(0.0)
    } else {
        EndCondition::Natural
    };
    let (below, above) = match kind {
        CurveKind::Active => (Beyond::Hold, Beyond::Hold),
        CurveKind::Passive => (
            if trimmed_lo {
                Beyond::Hold
            } else {
                Beyond::Linear
            },
            Beyond::Linear,
        ),
    };
    CurveSpline::interpolate(name, x, &y, start, end, below, above)
}

/// FL spline scaling, a fit parameter (DESIGN §2): applied in
/// [`ForceLengthCurves::fl_scaled`] / [`ForceLengthCurves::fp_scaled`] only.
///
/// fl_scaled(x) = active_force · fl(x / active_length), fp_scaled(x) = passive_force · fp(x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlScaling {
    /// Scale of the active curve in force \[1\], default 1.0.
    pub active_force: f64,
    /// Scale of the active curve in length (the peak moves to x = active_length) \[1\], default 1.0.
    pub active_length: f64,
    /// Scale of the passive curve in force \[1\], default 1.0.
    pub passive_force: f64,
}

impl Default for FlScaling {
    fn default() -> Self {
        FlScaling {
            active_force: 1.0,
            active_length: 1.0,
            passive_force: 1.0,
        }
    }
}

impl FlScaling {
    /// Checks every factor is finite and > 0.
    ///
    /// # Errors
    /// [`SimError::Model`] naming the bad factor.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("active_force", self.active_force),
            ("active_length", self.active_length),
            ("passive_force", self.passive_force),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::model(
                    "FL scaling",
                    format!("`{name}` must be finite and > 0, got {v:?}"),
                ));
            }
        }
        Ok(())
    }
}

/// Force–velocity multiplier fv(V), V the lengthening velocity \[m/s\] (paper §2.2.2, Fig. 3b).
///
/// - Lengthening, V ≥ 0 (paper, exactly as published for b = 0.18, a = 0.5):
///   fv = 2 − (b + a·V)/(V + b); fv(0) = 1, fv → 2 − a = 1.5 as V → ∞.
/// - Shortening, V < 0, s = −V: **ESTIMATED placeholder** (`datasets/curves/force_length.md` §2): the paper
///   uses Robinson (1981), which is not public. Hill hyperbola with the same constants,
///   fv = (b − a·s)/(s + b), clamped at 0 for s ≥ b/a (= 0.36 m/s by default).
///
/// Both constants are fields so the fitter can adjust them (suggested bounds: b 0.10–0.30
/// m/s, a/F0 0.25–1.0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceVelocity {
    /// Hill curvature velocity b \[m/s\], default 0.18.
    pub b: f64,
    /// Hill constant a/F0 \[1\], default 0.5.
    pub a_over_f0: f64,
}

impl Default for ForceVelocity {
    fn default() -> Self {
        ForceVelocity {
            b: 0.18,
            a_over_f0: 0.5,
        }
    }
}

impl ForceVelocity {
    /// Checks b > 0 and 0 < a/F0 ≤ 1, both finite.
    ///
    /// # Errors
    /// [`SimError::Model`] naming the bad constant.
    pub fn validate(&self) -> Result<()> {
        if !(self.b.is_finite() && self.b > 0.0) {
            return Err(SimError::model(
                "force-velocity",
                format!("`b` must be finite and > 0 m/s, got {:?}", self.b),
            ));
        }
        if !(self.a_over_f0.is_finite() && self.a_over_f0 > 0.0 && self.a_over_f0 <= 1.0) {
            return Err(SimError::model(
                "force-velocity",
                format!("`a_over_f0` must be in (0, 1], got {:?}", self.a_over_f0),
            ));
        }
        Ok(())
    }

    /// Maximum shortening speed b / (a/F0) \[m/s\], where fv reaches 0.
    pub fn max_shortening_speed(&self) -> f64 {
        self.b / self.a_over_f0
    }

    /// fv(V) and dfv/dV, V the lengthening velocity \[m/s\].
    #[inline]
    pub fn eval(&self, v: f64) -> (f64, f64) {
        let (f, df) = self.eval_lanes(&[v]);
        (f[0], df[0])
    }

    /// [`eval`](Self::eval) at `N` velocities at once: both branches' divisions for every
    /// lane side by side, then each lane's branch. The same numbers as `N` calls.
    #[inline(always)]
    pub fn eval_lanes<const N: usize>(&self, v: &[f64; N]) -> ([f64; N], [f64; N]) {
        let (a, b) = (self.a_over_f0, self.b);
        let inv_lengthening: [f64; N] = from_fn(|l| 1.0 / (v[l] + b));
        let inv_shortening: [f64; N] = from_fn(|l| 1.0 / (-v[l] + b));
        let mut f = [0.0; N];
        let mut df = [0.0; N];
        for l in 0..N {
            (f[l], df[l]) = if v[l] >= 0.0 {
                let inv = inv_lengthening[l];
                (2.0 - (b + a * v[l]) * inv, b * (1.0 - a) * inv * inv)
            } else {
                let s = -v[l];
                if a * s >= b {
                    (0.0, 0.0)
                } else {
                    let inv = inv_shortening[l];
                    ((b - a * s) * inv, b * (1.0 + a) * inv * inv)
                }
            };
        }
        (f, df)
    }
}

/// The force–length curves of `force_length.csv`: the active and the passive curve a
/// model names.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceLengthCurves {
    /// Active fl (by default `active_fl_upat`, the UPAT EOM parameters).
    pub active: CurveSpline,
    /// Passive fp (by default `passive_fl_upat`).
    pub passive: CurveSpline,
    /// The file they were read from and the status of their rows; `None` for curves
    /// built from points in code ([`ForceLengthCurves::from_points`]).
    pub source: Option<CurvesSource>,
}

/// Where a model's force–length curves came from, for the provenance of every output
/// that uses them (the shipped curves are MODELLED: `metrics.json` and the reports say
/// so, as `datasets/README.md` asks of a MODELLED input).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CurvesSource {
    /// The curves file as the model named it.
    pub path: std::path::PathBuf,
    /// The distinct `status` values of the two named curves' rows, in the order they
    /// first appear, joined by `/` (e.g. `MODELLED`).
    pub status: String,
}

impl ForceLengthCurves {
    /// Builds the curves from (norm_length, norm_force) points.
    ///
    /// # Errors
    /// [`SimError::Model`] for fewer than 4 points, an active curve that is not
    /// normalised ([`ACTIVE_PEAK_TOLERANCE`]), non-increasing lengths, negative or
    /// non-finite values.
    pub fn from_points(active: &[(f64, f64)], passive: &[(f64, f64)]) -> Result<Self> {
        let split = |name: &str, pts: &[(f64, f64)]| -> Result<(Vec<f64>, Vec<f64>)> {
            for (i, &(x, y)) in pts.iter().enumerate() {
                if !(x.is_finite() && y.is_finite() && y >= 0.0) {
                    return Err(SimError::model(
                        name,
                        format!("point {i} ({x}, {y}) must be finite with force ≥ 0"),
                    ));
                }
                if i > 0 && x <= pts[i - 1].0 {
                    return Err(SimError::model(
                        name,
                        format!("point {i}: lengths must be strictly increasing"),
                    ));
                }
            }
            Ok(pts.iter().copied().unzip())
        };
        let (xa, ya) = split("active fl", active)?;
        let (xp, yp) = split("passive fp", passive)?;
        Ok(ForceLengthCurves {
            active: build_curve("active fl", &xa, &ya, CurveKind::Active)?,
            passive: build_curve("passive fp", &xp, &yp, CurveKind::Passive)?,
            source: None,
        })
    }

    /// Loads `force_length.csv` (columns `curve,norm_length,norm_force,force_g_LR,status,source_id`)
    /// with the default curves, `active_fl_upat` and `passive_fl_upat`.
    ///
    /// # Errors
    /// As [`ForceLengthCurves::load_named`].
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_named(path, CURVE_NAMES[0], CURVE_NAMES[1])
    }

    /// Loads `force_length.csv` with the curves named `active` and `passive` (a model's
    /// `force_model.active_curve` and `force_model.passive_curve`). Every row of the file
    /// is checked, whichever curve it belongs to; the curves are built, and checked as
    /// curves, only for the two named.
    ///
    /// # Errors
    /// [`SimError::Io`]/[`SimError::Table`] naming the file (and the row) for a missing
    /// column, an unknown curve name, a non-finite or negative number, or a norm_length
    /// that does not increase within its curve; [`SimError::Model`] naming the file and
    /// the curve if a named curve is not among [`CURVE_NAMES`] or not in the file, or a
    /// named curve cannot be built (fewer than 4 points, all zero, or an active curve
    /// that is not normalised: [`ACTIVE_PEAK_TOLERANCE`]).
    pub fn load_named(path: &Path, active: &str, passive: &str) -> Result<Self> {
        Ok(Self::load_named_with_text(path, active, passive)?.0)
    }

    /// As [`ForceLengthCurves::load_named`], also returning the text that was read (a
    /// fit copies it into its run folder, so that the fitted model names the curves it
    /// was fitted with, as they were read (a byte-order mark dropped), even if the file
    /// changes afterwards).
    ///
    /// # Errors
    /// As [`ForceLengthCurves::load_named`].
    pub fn load_named_with_text(
        path: &Path,
        active: &str,
        passive: &str,
    ) -> Result<(Self, String)> {
        let text = crate::table::read_text(path).map_err(SimError::io(path))?;
        let t = Table::parse(
            path,
            &text,
            &[
                "curve",
                "norm_length",
                "norm_force",
                "force_g_LR",
                "status",
                "source_id",
            ],
            &[],
        )?;
        Ok((Self::from_table(&t, active, passive)?, text))
    }

    /// As [`ForceLengthCurves::load_named`], from a table already read.
    ///
    /// # Errors
    /// As [`ForceLengthCurves::load_named`].
    pub fn from_table(t: &Table, active: &str, passive: &str) -> Result<Self> {
        let mut pts: [(Vec<f64>, Vec<f64>); CURVE_NAMES.len()] = Default::default();
        // the statuses of the two named curves' rows
        let mut statuses: Vec<&str> = Vec::new();
        for row in 0..t.len() {
            let name = t.one_of(row, "curve", &CURVE_NAMES)?;
            let c = CURVE_NAMES.iter().position(|n| *n == name).unwrap_or(0);
            let x = t.f64(row, "norm_length")?;
            let y = t.f64_non_negative(row, "norm_force")?;
            if t.str(row, "source_id")?.trim().is_empty() {
                return Err(SimError::Table {
                    path: t.path().to_path_buf(),
                    location: format!("row {}, column `source_id`", row + 1),
                    message: format!(
                        "curve `{name}`: empty; every row names its source \
                         (datasets/sources.csv)"
                    ),
                });
            }
            let status = t.str(row, "status")?.trim();
            if !STATUS_VOCABULARY.contains(&status) {
                let what = if status.is_empty() {
                    "the status is empty".to_string()
                } else {
                    format!("the status `{status}` is not a status")
                };
                return Err(SimError::Table {
                    path: t.path().to_path_buf(),
                    location: format!("row {}, column `status`", row + 1),
                    message: format!(
                        "curve `{name}`: {what} (every row says where it came from, one \
                         of {} as datasets/README.md defines them)",
                        STATUS_VOCABULARY.join(", ")
                    ),
                });
            }
            if name == active || name == passive {
                statuses.push(status);
            }
            for (column, v, ok, open_low, hi) in [
                (
                    "norm_length",
                    x,
                    x > 0.0 && x <= MAX_NORM_LENGTH,
                    true,
                    MAX_NORM_LENGTH,
                ),
                ("norm_force", y, y <= MAX_NORM_FORCE, false, MAX_NORM_FORCE),
            ] {
                if !ok {
                    let range = format!("{}0, {hi}]", if open_low { "(" } else { "[" });
                    return Err(SimError::Table {
                        path: t.path().to_path_buf(),
                        location: format!("row {}, column `{column}`", row + 1),
                        message: format!(
                            "curve `{name}`: {v:?} is outside {range} (a length over l_opt, a \
                             force over F_max)"
                        ),
                    });
                }
            }
            // the LR force in gf is for readers (norm_force × 150 gf, the LR's F_max) and
            // is not used, but a required column is checked: it took any text, and any
            // number, before
            let force_g = t.f64_non_negative(row, "force_g_LR")?;
            if (force_g - FORCE_G_LR_PER_UNIT * y).abs() > FORCE_G_LR_TOLERANCE {
                return Err(SimError::Table {
                    path: t.path().to_path_buf(),
                    location: format!("row {}, column `force_g_LR`", row + 1),
                    message: format!(
                        "curve `{name}`: {force_g:?} gf, where norm_force {y:?} × \
                         {FORCE_G_LR_PER_UNIT} gf (the LR's F_max) gives {} gf",
                        crate::table::readable(FORCE_G_LR_PER_UNIT * y)
                    ),
                });
            }
            if let Some(&prev) = pts[c].0.last()
                && x <= prev
            {
                return Err(SimError::Table {
                    path: t.path().to_path_buf(),
                    location: format!("row {}, column `norm_length`", row + 1),
                    message: format!(
                        "curve `{name}`: norm_length {x:?} does not increase (previous {prev:?})"
                    ),
                });
            }
            pts[c].0.push(x);
            pts[c].1.push(y);
        }
        let file = t.path().display().to_string();
        let present: Vec<&str> = (0..CURVE_NAMES.len())
            .filter(|&c| !pts[c].0.is_empty())
            .map(|c| CURVE_NAMES[c])
            .collect();
        let get = |name: &str, kind| {
            let what = format!("{file}: curve `{name}`");
            let Some(c) = CURVE_NAMES.iter().position(|n| *n == name) else {
                return Err(SimError::model(
                    what,
                    format!("not a known curve name (known: {})", CURVE_NAMES.join(", ")),
                ));
            };
            if pts[c].0.is_empty() {
                return Err(SimError::model(
                    what,
                    format!("missing from the file (it has: {})", present.join(", ")),
                ));
            }
            build_curve(&what, &pts[c].0, &pts[c].1, kind)
        };
        Ok(ForceLengthCurves {
            active: get(active, CurveKind::Active)?,
            passive: get(passive, CurveKind::Passive)?,
            source: Some(CurvesSource {
                path: t.path().to_path_buf(),
                status: crate::provenance::join_distinct(statuses),
            }),
        })
    }

    /// Unscaled active fl(x) and dfl/dx, x = length / l_opt.
    #[inline]
    pub fn fl(&self, x: f64) -> (f64, f64) {
        self.active.eval(x)
    }

    /// Unscaled passive fp(x) and dfp/dx.
    #[inline]
    pub fn fp(&self, x: f64) -> (f64, f64) {
        self.passive.eval(x)
    }

    /// Scaled active curve active_force · fl(x / active_length) and its x-derivative.
    #[inline]
    pub fn fl_scaled(&self, s: &FlScaling, x: f64) -> (f64, f64) {
        let (v, d) = self.fl_scaled_lanes(s, &[x]);
        (v[0], d[0])
    }

    /// Scaled passive curve passive_force · fp(x) and its x-derivative.
    #[inline]
    pub fn fp_scaled(&self, s: &FlScaling, x: f64) -> (f64, f64) {
        let (v, d) = self.fp_scaled_lanes(s, &[x]);
        (v[0], d[0])
    }

    /// [`fl_scaled`](Self::fl_scaled) at `N` points at once (the same numbers).
    #[inline(always)]
    pub fn fl_scaled_lanes<const N: usize>(
        &self,
        s: &FlScaling,
        x: &[f64; N],
    ) -> ([f64; N], [f64; N]) {
        scaled_lanes(&self.active, 1.0 / s.active_length, s.active_force, x)
    }

    /// [`fp_scaled`](Self::fp_scaled) at `N` points at once (the same numbers).
    #[inline(always)]
    pub fn fp_scaled_lanes<const N: usize>(
        &self,
        s: &FlScaling,
        x: &[f64; N],
    ) -> ([f64; N], [f64; N]) {
        scaled_lanes(&self.passive, 1.0, s.passive_force, x)
    }
}

/// force · curve(x · inv) and its x-derivative force · curve'(x · inv) · inv, by lane (the
/// passive curve has inv = 1, which changes no number: x · 1 = x).
#[inline(always)]
fn scaled_lanes<const N: usize>(
    curve: &CurveSpline,
    inv: f64,
    force: f64,
    x: &[f64; N],
) -> ([f64; N], [f64; N]) {
    let (v, d) = curve.eval_lanes::<N>(&from_fn(|l| x[l] * inv));
    (from_fn(|l| force * v[l]), from_fn(|l| force * d[l] * inv))
}

/// Everything a contractile strand needs besides its geometry: the curves, their scaling
/// and the force–velocity constants. Validated at construction.
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleLaw {
    curves: ForceLengthCurves,
    scaling: FlScaling,
    fv: ForceVelocity,
    passive_viscosity: f64,
}

impl MuscleLaw {
    /// Bundles and validates.
    ///
    /// # Errors
    /// [`SimError::Model`] for an invalid scaling or force–velocity constant.
    pub fn new(curves: ForceLengthCurves, scaling: FlScaling, fv: ForceVelocity) -> Result<Self> {
        scaling.validate()?;
        fv.validate()?;
        Ok(MuscleLaw {
            curves,
            scaling,
            fv,
            passive_viscosity: 0.0,
        })
    }

    /// Loads the curves from `path` with default scaling and force–velocity constants.
    ///
    /// # Errors
    /// As [`ForceLengthCurves::load`].
    pub fn load_default(path: &Path) -> Result<Self> {
        Self::new(
            ForceLengthCurves::load(path)?,
            FlScaling::default(),
            ForceVelocity::default(),
        )
    }

    /// With a passive viscosity η \[s/m\]: a contractile strand adds the viscous stress
    /// σ_max·η·V (V the local lengthening rate, as in fv) to its passive stress.
    ///
    /// # Errors
    /// [`SimError::Model`] for a negative or non-finite η.
    pub fn with_passive_viscosity(mut self, eta: f64) -> Result<Self> {
        if !(eta.is_finite() && eta >= 0.0) {
            return Err(SimError::model(
                "muscle law",
                format!("passive viscosity must be finite and >= 0 s/m, got {eta:?}"),
            ));
        }
        self.passive_viscosity = eta;
        Ok(self)
    }

    /// Passive viscosity η \[s/m\], default 0.
    pub fn passive_viscosity(&self) -> f64 {
        self.passive_viscosity
    }

    /// The curves.
    pub fn curves(&self) -> &ForceLengthCurves {
        &self.curves
    }

    /// The FL scaling.
    pub fn scaling(&self) -> &FlScaling {
        &self.scaling
    }

    /// The force–velocity constants.
    pub fn fv(&self) -> &ForceVelocity {
        &self.fv
    }

    /// Scaled fl(λ) and dfl/dλ.
    #[inline]
    pub fn fl(&self, lambda: f64) -> (f64, f64) {
        self.curves.fl_scaled(&self.scaling, lambda)
    }

    /// Scaled fp(λ) and dfp/dλ.
    #[inline]
    pub fn fp(&self, lambda: f64) -> (f64, f64) {
        self.curves.fp_scaled(&self.scaling, lambda)
    }

    /// [`fl`](Self::fl) at `N` stretches at once (the same numbers).
    #[inline(always)]
    pub fn fl_lanes<const N: usize>(&self, lambda: &[f64; N]) -> ([f64; N], [f64; N]) {
        self.curves.fl_scaled_lanes(&self.scaling, lambda)
    }

    /// [`fp`](Self::fp) at `N` stretches at once (the same numbers).
    #[inline(always)]
    pub fn fp_lanes<const N: usize>(&self, lambda: &[f64; N]) -> ([f64; N], [f64; N]) {
        self.curves.fp_scaled_lanes(&self.scaling, lambda)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::path::PathBuf;

    fn csv_path() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../datasets/curves/force_length.csv")
    }

    fn curves() -> ForceLengthCurves {
        ForceLengthCurves::load(&csv_path()).unwrap()
    }

    fn raw(curve: &str) -> Vec<(f64, f64)> {
        let t = Table::read(
            &csv_path(),
            &[
                "curve",
                "norm_length",
                "norm_force",
                "force_g_LR",
                "status",
                "source_id",
            ],
            &[],
        )
        .unwrap();
        (0..t.len())
            .filter(|&r| t.str(r, "curve").unwrap() == curve)
            .map(|r| {
                (
                    t.f64(r, "norm_length").unwrap(),
                    t.f64(r, "norm_force").unwrap(),
                )
            })
            .collect()
    }

    #[test]
    fn curves_reproduce_the_tabulated_points() {
        let c = curves();
        for (x, y) in raw("active_fl_upat") {
            assert!(
                (c.fl(x).0 - y).abs() < 2e-4,
                "fl({x}) = {} vs {y}",
                c.fl(x).0
            );
        }
        for (x, y) in raw("passive_fl_upat") {
            assert!(
                (c.fp(x).0 - y).abs() < 2e-4,
                "fp({x}) = {} vs {y}",
                c.fp(x).0
            );
        }
        // a model may name another curve of the file as its active one
        let d = ForceLengthCurves::load_named(
            &csv_path(),
            "active_fl_opensim_default",
            "passive_fl_upat",
        )
        .unwrap();
        for (x, y) in raw("active_fl_opensim_default") {
            assert!((d.fl(x).0 - y).abs() < 2e-4);
        }
        assert_ne!(d.active, c.active);
        assert_eq!(d.passive, c.passive);
        // a name the file does not have, or that no file may have, is refused by name
        let e = ForceLengthCurves::load_named(&csv_path(), "active_fl_upat", "passive_fl_orbit")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("force_length.csv")
                && e.contains("`passive_fl_orbit`: not a known curve name"),
            "{e}"
        );
    }

    /// The power-form evaluation is the same cubic as the B-spline basis combination.
    #[test]
    fn power_form_matches_the_basis_combination() {
        let c = curves();
        let s = &c.active;
        let width = s.x_last - s.x_first;
        for k in 0..=1000 {
            let x = s.x_first + width * k as f64 / 1000.0;
            let b = s.knots.basis((x - s.x_first) / width);
            let v = b.combine(&b.n, &s.ctrl);
            let d = b.combine(&b.dn, &s.ctrl) / width;
            let (pv, pd) = s.eval_inside(x);
            assert!((pv - v).abs() < 1e-12, "value at {x}: {pv} vs {v}");
            assert!(
                (pd - d).abs() < 1e-9 * d.abs().max(1.0),
                "slope at {x}: {pd} vs {d}"
            );
        }
    }

    #[test]
    fn fl_peaks_at_one_and_vanishes_outside_its_support() {
        let c = curves();
        let (mut best_x, mut best) = (0.0, 0.0);
        for j in 0..=20_000 {
            let x = 0.4 + 1.6 * j as f64 / 20_000.0;
            let v = c.fl(x).0;
            assert!(v >= 0.0);
            if v > best {
                best = v;
                best_x = x;
            }
        }
        assert!((best - 1.0).abs() < 1e-2, "peak {best}");
        assert!((best_x - 1.0).abs() < 1e-2, "peak at {best_x}");
        for x in [0.0, 0.3, 0.5, 0.549, 1.801, 1.9, 3.0] {
            assert_eq!(c.fl(x), (0.0, 0.0), "fl({x})");
        }
    }

    #[test]
    fn fp_is_zero_below_slack_and_keeps_rising() {
        let c = curves();
        for x in [0.0, 0.5, 0.8, 0.81, 0.82] {
            assert_eq!(c.fp(x), (0.0, 0.0), "fp({x})");
        }
        // linear beyond the last point with the published slope 3.448
        let (v1, d1) = c.fp(1.7);
        let (v2, d2) = c.fp(2.0);
        assert!(v2 > v1 && v1 > c.fp(1.6).0);
        assert_relative_eq!(d1, d2, epsilon = 1e-12);
        assert!((d1 - 3.448).abs() < 0.02, "slope {d1}");
        // slope matches the value by central differences inside the range
        for x in [0.9, 1.1, 1.37] {
            let h = 1e-6;
            let fd = (c.fp(x + h).0 - c.fp(x - h).0) / (2.0 * h);
            assert_relative_eq!(fd, c.fp(x).1, max_relative = 1e-6);
            let fd = (c.fl(x + h).0 - c.fl(x - h).0) / (2.0 * h);
            assert_relative_eq!(fd, c.fl(x).1, max_relative = 1e-6);
        }
    }

    /// The lane evaluations give the scalar ones' numbers bit for bit, each lane on its
    /// own: inside the interpolated range, beyond both ends (held, linear, clamped at
    /// zero) and at NaN, where lanes take the end rules point by point, and for the
    /// force–velocity curve on both branches and past the shortening limit in one call.
    #[test]
    fn lane_evaluations_are_the_scalar_ones() {
        let c = curves();
        let same = |a: (f64, f64), b: (f64, f64)| {
            a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits()
        };
        // 405 inputs: every one lands in a lane of the chunks of 3 and of 5 below
        let xs: Vec<f64> = (0..=401)
            .map(|k| -0.2 + 2.6 * k as f64 / 401.0)
            .chain([f64::NAN, f64::INFINITY, f64::NEG_INFINITY])
            .collect();
        assert_eq!(xs.len() % 15, 0);
        for curve in [&c.active, &c.passive] {
            for w in xs.chunks_exact(3) {
                let x = [w[0], w[1], w[2], w[0] * 0.5 + 0.4];
                let (v, d) = curve.eval_lanes(&x);
                for l in 0..4 {
                    let want = curve.eval(x[l]);
                    assert!(same((v[l], d[l]), want), "x = {}: {:?}", x[l], want);
                }
            }
        }
        let fv = ForceVelocity::default();
        for w in xs.chunks_exact(5) {
            // velocities from −0.6 to 0.6 m/s (the shortening limit b/a = 0.36)
            let v: [f64; 5] = std::array::from_fn(|l| (w[l] - 1.1) * 0.5);
            let (f, df) = fv.eval_lanes(&v);
            for l in 0..5 {
                assert!(same((f[l], df[l]), fv.eval(v[l])), "V = {}", v[l]);
            }
        }
    }

    #[test]
    fn force_velocity_branches() {
        let fv = ForceVelocity::default();
        assert_eq!(fv.eval(0.0).0, 1.0);
        assert_relative_eq!(fv.eval(1e9).0, 1.5, epsilon = 1e-8);
        // half the eccentric rise at V = b
        assert_relative_eq!(fv.eval(0.18).0, 1.25, epsilon = 1e-12);
        // published slopes at V = 0: 2.78 (lengthening), 8.33 (shortening)
        assert_relative_eq!(fv.eval(0.0).1, 0.5 / 0.18, epsilon = 1e-12);
        assert_relative_eq!(fv.eval(-1e-12).1, 1.5 / 0.18, max_relative = 1e-9);
        // shortening reaches zero at the max speed 0.36 m/s and stays there
        assert_relative_eq!(fv.max_shortening_speed(), 0.36, epsilon = 1e-12);
        assert!(fv.eval(-0.359).0 > 0.0);
        assert_eq!(fv.eval(-0.36).0, 0.0);
        assert_eq!(fv.eval(-1.0).0, 0.0);
        // 900 deg/s at 12 mm (0.19 m/s shortening) gives ≈ 0.23
        assert!((fv.eval(-0.19).0 - 0.23).abs() < 0.01);
        // derivatives by central differences
        for v in [-0.3, -0.1, 0.05, 0.4] {
            let h = 1e-7;
            let fd = (fv.eval(v + h).0 - fv.eval(v - h).0) / (2.0 * h);
            assert_relative_eq!(fd, fv.eval(v).1, max_relative = 1e-6);
        }
        assert!(
            ForceVelocity {
                b: 0.0,
                a_over_f0: 0.5
            }
            .validate()
            .is_err()
        );
        assert!(
            ForceVelocity {
                b: 0.18,
                a_over_f0: f64::NAN
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn scaling_changes_the_curves_as_defined() {
        let c = curves();
        let s = FlScaling {
            active_force: 0.8,
            active_length: 1.1,
            passive_force: 2.0,
        };
        for x in [0.7, 1.0, 1.1, 1.3] {
            let (v, d) = c.fl_scaled(&s, x);
            let (v0, d0) = c.fl(x / 1.1);
            assert_relative_eq!(v, 0.8 * v0, epsilon = 1e-15);
            assert_relative_eq!(d, 0.8 * d0 / 1.1, epsilon = 1e-15);
            assert_relative_eq!(c.fp_scaled(&s, x).0, 2.0 * c.fp(x).0, epsilon = 1e-15);
        }
        // the peak moves to x = 1.1 and drops to 0.8
        assert!((c.fl_scaled(&s, 1.1).0 - 0.8).abs() < 1e-3);
        assert_eq!(c.fl_scaled(&FlScaling::default(), 0.93), c.fl(0.93));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(
                FlScaling {
                    active_length: bad,
                    ..Default::default()
                }
                .validate()
                .is_err()
            );
            assert!(
                FlScaling {
                    passive_force: bad,
                    ..Default::default()
                }
                .validate()
                .is_err()
            );
        }
        assert!(
            MuscleLaw::new(
                c,
                FlScaling {
                    active_force: -1.0,
                    ..Default::default()
                },
                ForceVelocity::default()
            )
            .is_err()
        );
    }

    fn load_text(text: &str) -> Result<ForceLengthCurves> {
        let dir = std::env::temp_dir().join(format!("sim-curves-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("bad-{}.csv", text.len()));
        std::fs::write(&p, text).unwrap();
        let r = ForceLengthCurves::load(&p);
        let _ = std::fs::remove_file(&p);
        r
    }

    fn good_text() -> String {
        std::fs::read_to_string(csv_path()).unwrap()
    }

    #[test]
    fn loader_rejects_bad_files_naming_file_and_row() {
        // missing column
        let text = good_text()
            .replace("force_g_LR,", "")
            .replace(",MODELLED", "MODELLED");
        let e = load_text(&text).unwrap_err().to_string();
        assert!(
            e.contains("bad-") && e.contains("missing column `force_g_LR`"),
            "{e}"
        );
        // unknown curve name in data row 3
        let mut lines: Vec<String> = good_text().lines().map(str::to_string).collect();
        let hdr = lines.iter().position(|l| l.starts_with("curve,")).unwrap();
        let mut bad = lines.clone();
        bad[hdr + 3] = bad[hdr + 3].replace("active_fl_upat", "active_fl_orbit");
        let e = load_text(&bad.join("\n")).unwrap_err().to_string();
        assert!(
            e.contains("bad-") && e.contains("row 3") && e.contains("active_fl_orbit"),
            "{e}"
        );
        // NaN in data row 5
        let mut bad = lines.clone();
        bad[hdr + 5] = "active_fl_upat,0.600,NaN,10.031,MODELLED,UPAT2018".into();
        let e = load_text(&bad.join("\n")).unwrap_err().to_string();
        assert!(
            e.contains("bad-") && e.contains("row 5") && e.contains("norm_force"),
            "{e}"
        );
        // a force far beyond F_max (1e300 failed later as a non-finite QP, naming no file)
        let mut bad = lines.clone();
        bad[hdr + 4] = "active_fl_upat,0.575,1e300,10.031,MODELLED,UPAT2018".into();
        let e = load_text(&bad.join("\n")).unwrap_err().to_string();
        assert!(
            e.contains("bad-") && e.contains("row 4, column `norm_force`") && e.contains("outside"),
            "{e}"
        );
        // non-increasing length in data row 7
        bad = lines.clone();
        bad[hdr + 7] = "active_fl_upat,0.625,0.27298,40.948,MODELLED,UPAT2018".into();
        let e = load_text(&bad.join("\n")).unwrap_err().to_string();
        assert!(
            e.contains("bad-") && e.contains("row 7") && e.contains("does not increase"),
            "{e}"
        );
        // the unread gf column and the source, which took any text and nothing
        for (row, column) in [
            (
                "active_fl_upat,0.600,0.1,abc,MODELLED,UPAT2018",
                "row 5, column `force_g_LR`",
            ),
            (
                "active_fl_upat,0.600,0.1,,MODELLED,UPAT2018",
                "row 5, column `force_g_LR`",
            ),
            (
                "active_fl_upat,0.600,0.1,15.0,MODELLED, ",
                "row 5, column `source_id`",
            ),
            (
                "active_fl_upat,0.600,0.1,16.0,MODELLED,UPAT2018",
                "row 5, column `force_g_LR`: curve `active_fl_upat`: 16.0 gf, where norm_force",
            ),
        ] {
            let mut bad = lines.clone();
            bad[hdr + 5] = row.into();
            let e = load_text(&bad.join("\n")).unwrap_err().to_string();
            assert!(e.contains("bad-") && e.contains(column), "{row}: {e}");
        }
        // negative force
        lines[hdr + 2] = "active_fl_upat,0.525,-0.1,0,MODELLED,UPAT2018".into();
        let e = load_text(&lines.join("\n")).unwrap_err().to_string();
        assert!(e.contains("row 2") && e.contains(">= 0"), "{e}");
    }

    /// An active curve must be normalised, peak 1 at length 1: the shipped one scaled
    /// threefold, 1.5 % too strong, or with one spike, is refused naming the file and
    /// the curve (the threefold one and the spike ran, every muscle's force scaled).
    #[test]
    fn an_active_curve_that_is_not_normalised_is_refused() {
        let scaled = |factor: f64, only: Option<&str>| -> String {
            good_text()
                .lines()
                .map(|l| {
                    let cells: Vec<&str> = l.split(',').collect();
                    let hit = cells[0] == "active_fl_upat" && only.is_none_or(|x| cells[1] == x);
                    if !hit {
                        return format!("{l}\n");
                    }
                    let f = factor * cells[2].parse::<f64>().unwrap();
                    let g = f * FORCE_G_LR_PER_UNIT;
                    format!(
                        "{},{},{f:.5},{g:.3},{}\n",
                        cells[0],
                        cells[1],
                        cells[4..].join(",")
                    )
                })
                .collect()
        };
        assert!(load_text(&scaled(1.0, None)).is_ok());
        for (text, peak) in [
            (
                scaled(3.0, None),
                "the largest force is 3.000 at norm_length 1.000",
            ),
            (
                scaled(1.015, None),
                "the largest force is 1.015 at norm_length 1",
            ),
            (scaled(7.0, Some("0.700")), "is 2.377 at norm_length 0.700"),
        ] {
            let e = load_text(&text).unwrap_err().to_string();
            assert!(
                e.contains("bad-") && e.contains("curve `active_fl_upat`") && e.contains(peak),
                "{e}"
            );
        }
        // within the tolerance
        assert!(load_text(&scaled(1.005, None)).is_ok());
    }

    /// The curves keep their file and the status of their own rows (the shipped ones:
    /// MODELLED), which every run's metrics and report state; the rows of a curve the
    /// model does not use do not count, and an empty status is refused by row.
    #[test]
    fn curves_carry_the_status_of_their_own_rows() {
        let source = curves().source.unwrap();
        assert_eq!(source.path, csv_path());
        assert_eq!(source.status, "MODELLED");
        let lines: Vec<String> = good_text().lines().map(str::to_string).collect();
        let relabel = |curve: &str, status: &str, only_first: bool| -> String {
            let mut done = false;
            lines
                .iter()
                .map(|l| {
                    if l.starts_with(curve) && !(only_first && done) {
                        done = true;
                        l.replace(",MODELLED,", &format!(",{status},"))
                    } else {
                        l.clone()
                    }
                })
                .collect::<Vec<_>>()
                .join("\n")
        };
        let other = relabel("active_fl_opensim_default,", "TEXT", false);
        assert!(other.contains(",TEXT,"));
        assert_eq!(
            load_text(&other).unwrap().source.unwrap().status,
            "MODELLED"
        );
        let mixed = relabel("passive_fl_upat,", "DIGITISED", true);
        assert_eq!(
            load_text(&mixed).unwrap().source.unwrap().status,
            "MODELLED/DIGITISED"
        );
        let hdr = lines.iter().position(|l| l.starts_with("curve,")).unwrap();
        let mut empty = lines.clone();
        empty[hdr + 2] = empty[hdr + 2].replace(",MODELLED,", ",,");
        let e = load_text(&empty.join("\n")).unwrap_err().to_string();
        assert!(
            e.contains("bad-") && e.contains("row 2, column `status`") && e.contains("empty"),
            "{e}"
        );
        // a word outside the vocabulary is refused the same way (it reached metrics.json
        // as `MODELLED/BOGUS`)
        let mut bogus = lines.clone();
        bogus[hdr + 3] = bogus[hdr + 3].replace(",MODELLED,", ",BOGUS,");
        let e = load_text(&bogus.join("\n")).unwrap_err().to_string();
        assert!(
            e.contains("row 3, column `status`") && e.contains("`BOGUS` is not a status"),
            "{e}"
        );
        assert!(
            ForceLengthCurves::from_points(&raw("active_fl_upat"), &raw("passive_fl_upat"))
                .unwrap()
                .source
                .is_none()
        );
    }
}
