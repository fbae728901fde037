//! Clamped uniform cubic B-splines: the shape functions of every strand (DESIGN §2, paper §2.1).
//!
//! A strand with `n ≥ 4` control points q_0..q_{n-1} is the curve p(u) = Σ N_i(u) q_i,
//! u ∈ \[0, 1\], on the clamped uniform knot vector
//! `[0, 0, 0, 0, 1/m, 2/m, ..., (m-1)/m, 1, 1, 1, 1]` with m = n − 3 knot spans. The end
//! knots are repeated four times, so p(0) = q_0 and p(1) = q_{n-1}. On span s (u ∈
//! [s/m, (s+1)/m)) exactly the four functions N_s..N_{s+3} are nonzero; this is why every
//! per-strand matrix is block-banded with bandwidth 3.
//!
//! Basis values come from the Cox–de Boor triangle (Piegl & Tiller, *The NURBS Book*,
//! A2.2) and their derivatives from the knot-difference recursion
//! N'_{i,p} = p·N_{i,p-1}/(U_{i+p} − U_i) − p·N_{i+1,p-1}/(U_{i+p+1} − U_{i+1}).
//!
//! Reads and writes no Model/State: pure functions of control points, used by
//! [`crate::quadrature`], [`crate::curves`] and [`crate::strand`].

use nalgebra::{DMatrix, Vector3};

use crate::error::{Result, SimError};

/// Polynomial degree of every spline in the crate (cubic).
pub const DEGREE: usize = 3;

/// Smallest number of control points of a clamped cubic B-spline.
pub const MIN_CONTROL_POINTS: usize = 4;

/// The clamped uniform knot vector of a cubic B-spline with `n_ctrl` control points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UniformKnots {
    n_ctrl: usize,
}

/// The four nonzero basis functions at one parameter value, with their derivatives.
///
/// `n[k]`, `dn[k]`, `ddn[k]` belong to control point `first + k`; derivatives are with
/// respect to u ∈ \[0, 1\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Basis {
    /// Index of the first control point with a nonzero basis function (= the knot span).
    pub first: usize,
    /// Basis values N_{first+k}(u).
    pub n: [f64; 4],
    /// First derivatives dN/du.
    pub dn: [f64; 4],
    /// Second derivatives d²N/du².
    pub ddn: [f64; 4],
}

/// Point, tangent dp/du and second derivative d²p/du² of a curve at one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveSample {
    /// p(u) \[m\].
    pub point: Vector3<f64>,
    /// dp/du \[m\].
    pub tangent: Vector3<f64>,
    /// d²p/du² \[m\].
    pub second: Vector3<f64>,
}

/// Result of [`closest_point`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    /// Curve parameter of the closest point, in \[0, 1\].
    pub u: f64,
    /// The closest point p(u) \[m\].
    pub point: Vector3<f64>,
    /// Distance |p(u) − x| \[m\].
    pub distance: f64,
    /// True if Newton–Raphson converged; false if the sampling fallback was used.
    pub newton_converged: bool,
}

impl UniformKnots {
    /// The knot vector for `n_ctrl` control points.
    ///
    /// # Errors
    /// [`SimError::Model`] if `n_ctrl < 4`.
    pub fn new(n_ctrl: usize) -> Result<Self> {
        if n_ctrl < MIN_CONTROL_POINTS {
            return Err(SimError::model(
                "cubic B-spline",
                format!("needs at least {MIN_CONTROL_POINTS} control points, got {n_ctrl}"),
            ));
        }
        Ok(UniformKnots { n_ctrl })
    }

    /// Number of control points.
    pub fn n_ctrl(&self) -> usize {
        self.n_ctrl
    }

    /// Number of knot spans m = n − 3.
    pub fn spans(&self) -> usize {
        self.n_ctrl - DEGREE
    }

    /// Knot U_i, i ∈ 0..n+4 (clamped: the first and last four are 0 and 1).
    #[inline]
    pub fn knot(&self, i: usize) -> f64 {
        let m = self.spans() as f64;
        ((i as f64 - DEGREE as f64) / m).clamp(0.0, 1.0)
    }

    /// Parameter interval \[u_start, u_end\] of knot span `span`.
    pub fn span_range(&self, span: usize) -> (f64, f64) {
        let m = self.spans() as f64;
        (span as f64 / m, (span + 1) as f64 / m)
    }

    /// Knot span containing u (u is clamped to \[0, 1\]; u = 1 belongs to the last span).
    #[inline]
    pub fn find_span(&self, u: f64) -> usize {
        let m = self.spans();
        // the truncation is floor for the clamped u ≥ 0, and it saturates (NaN → 0), so
        // this never panics; no libm call. Through `i32`, not straight to `usize`: the
        // clamped u·m lies in [0, m], m far below 2³¹ spans, so the two agree, and the
        // signed conversion saturates in about half the instructions (x86-64 has no
        // unsigned one from f64 before AVX-512; measured 2026-12-25 in the force–length
        // curves' lanes, `curves.rs`)
        ((u.clamp(0.0, 1.0) * m as f64) as i32 as usize).min(m - 1)
    }

    /// The nonzero basis functions and their derivatives at u.
    #[inline]
    pub fn basis(&self, u: f64) -> Basis {
        self.basis_in_span(self.find_span(u), u)
    }

    /// The first control point with a nonzero basis function at u, and the four values
    /// N_{first+k}(u), without the derivatives (the same values as
    /// [`UniformKnots::basis`]'s, at a third of its work).
    #[inline]
    pub fn values(&self, u: f64) -> (usize, [f64; 4]) {
        let span = self.find_span(u);
        (span, self.triangle(span, u)[3])
    }

    /// The Cox–de Boor triangle at u in `span`: `nd[p][j]` = N_{k−p+j, p}(u), k = span + 3.
    #[inline]
    fn triangle(&self, span: usize, u: f64) -> [[f64; 4]; 4] {
        debug_assert!(span < self.spans(), "span {span} out of range");
        let k = span + DEGREE;
        let knot = |i: usize| self.knot(i);
        let mut nd = [[0.0_f64; 4]; 4];
        let mut left = [0.0_f64; 4];
        let mut right = [0.0_f64; 4];
        nd[0][0] = 1.0;
        for j in 1..=DEGREE {
            left[j] = u - knot(k + 1 - j);
            right[j] = knot(k + j) - u;
            let mut saved = 0.0;
            for r in 0..j {
                let temp = nd[j - 1][r] / (right[r + 1] + left[j - r]);
                nd[j][r] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            nd[j][j] = saved;
        }
        nd
    }

    /// As [`UniformKnots::basis`], with the span given (quadrature tables know it).
    pub fn basis_in_span(&self, span: usize, u: f64) -> Basis {
        let k = span + DEGREE;
        let nd = self.triangle(span, u);

        // derivatives by the knot-difference recursion, applied once and twice
        let dn3 = self.differentiate(k, 3, &nd[2][..3]);
        let dn2 = self.differentiate(k, 2, &nd[1][..2]);
        let ddn3 = self.differentiate(k, 3, &dn2[..3]);
        Basis {
            first: span,
            n: nd[3],
            dn: dn3,
            ddn: ddn3,
        }
    }

    /// Maps values (or derivatives) of the degree q−1 functions N_{k-q+1..=k} to the
    /// derivative of the degree-q functions N_{k-q..=k}.
    fn differentiate(&self, k: usize, q: usize, lower: &[f64]) -> [f64; 4] {
        let mut out = [0.0; 4];
        let qf = q as f64;
        for (j, o) in out.iter_mut().enumerate().take(q + 1) {
            let i = k - q + j;
            let a = if j >= 1 {
                lower[j - 1] / (self.knot(i + q) - self.knot(i))
            } else {
                0.0
            };
            let b = if j < q {
                lower[j] / (self.knot(i + q + 1) - self.knot(i + 1))
            } else {
                0.0
            };
            *o = qf * (a - b);
        }
        out
    }
}

impl Basis {
    /// Σ N_k c_k over the four nonzero functions, for any linear-space values `c`.
    #[inline]
    pub fn combine<T>(&self, w: &[f64; 4], c: &[T]) -> T
    where
        T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
    {
        let mut acc = c[self.first] * w[0];
        for k in 1..4 {
            acc = acc + c[self.first + k] * w[k];
        }
        acc
    }
}

/// Checks that a control polygon is usable: at least 4 points, all finite.
fn check_ctrl(ctrl: &[Vector3<f64>]) -> Result<UniformKnots> {
    let knots = UniformKnots::new(ctrl.len())?;
    if let Some(i) = ctrl.iter().position(|q| !q.iter().all(|x| x.is_finite())) {
        return Err(SimError::model(
            "cubic B-spline",
            format!("control point {i} is not finite"),
        ));
    }
    Ok(knots)
}

fn check_u(u: f64) -> Result<()> {
    if u.is_finite() {
        Ok(())
    } else {
        Err(SimError::model(
            "cubic B-spline",
            format!("parameter u = {u:?} is not finite"),
        ))
    }
}

/// Point, tangent and second derivative of the curve with control points `ctrl` at u.
///
/// # Errors
/// [`SimError::Model`] for fewer than 4 control points, a non-finite control point or a
/// non-finite u. u outside \[0, 1\] is clamped.
pub fn evaluate(ctrl: &[Vector3<f64>], u: f64) -> Result<CurveSample> {
    let knots = check_ctrl(ctrl)?;
    check_u(u)?;
    let u = u.clamp(0.0, 1.0);
    let b = knots.basis(u);
    Ok(CurveSample {
        point: b.combine(&b.n, ctrl),
        tangent: b.combine(&b.dn, ctrl),
        second: b.combine(&b.ddn, ctrl),
    })
}

/// The point p(u) \[m\].
///
/// # Errors
/// As [`evaluate`].
pub fn point(ctrl: &[Vector3<f64>], u: f64) -> Result<Vector3<f64>> {
    evaluate(ctrl, u).map(|s| s.point)
}

/// The tangent dp/du \[m\].
///
/// # Errors
/// As [`evaluate`].
pub fn tangent(ctrl: &[Vector3<f64>], u: f64) -> Result<Vector3<f64>> {
    evaluate(ctrl, u).map(|s| s.tangent)
}

/// Arc length of the curve between parameters `u0` and `u1` \[m\] (negative if
/// `u1 < u0`): ∫|p′(u)| du, a 5-point Gauss–Legendre rule on each knot span the interval
/// meets, four subintervals per span (|p′| is smooth within a span).
///
/// # Errors
/// As [`evaluate`].
pub fn arc_length(ctrl: &[Vector3<f64>], u0: f64, u1: f64) -> Result<f64> {
    let knots = check_ctrl(ctrl)?;
    check_u(u0)?;
    check_u(u1)?;
    let (a, b, sign) = if u1 >= u0 {
        (u0.clamp(0.0, 1.0), u1.clamp(0.0, 1.0), 1.0)
    } else {
        (u1.clamp(0.0, 1.0), u0.clamp(0.0, 1.0), -1.0)
    };
    let rule = crate::quadrature::GaussRule::Five;
    let mut total = 0.0;
    for span in knots.find_span(a)..=knots.find_span(b) {
        let (s0, s1) = knots.span_range(span);
        let (lo, hi) = (s0.max(a), s1.min(b));
        if hi <= lo {
            continue;
        }
        const PIECES: usize = 4;
        let d = (hi - lo) / PIECES as f64;
        for k in 0..PIECES {
            let (p0, p1) = (lo + d * k as f64, lo + d * (k + 1) as f64);
            for (u, w) in rule.mapped(p0, p1) {
                let bs = knots.basis_in_span(span, u);
                total += w * bs.combine(&bs.dn, ctrl).norm();
            }
        }
    }
    Ok(sign * total)
}

/// The second derivative d²p/du² \[m\].
///
/// # Errors
/// As [`evaluate`].
pub fn second_derivative(ctrl: &[Vector3<f64>], u: f64) -> Result<Vector3<f64>> {
    evaluate(ctrl, u).map(|s| s.second)
}

/// Least-squares fit of `n_ctrl` control points to `points` at given parameters `params`,
/// with exact end interpolation (q_0 = first point, q_{n-1} = last point).
///
/// Any curve in the spline space (for example a cubic polynomial in u) sampled at enough
/// parameters is reproduced exactly.
///
/// # Errors
/// [`SimError::Model`] for `n_ctrl < 4`, fewer than 2 points, mismatched lengths,
/// non-finite input, parameters outside \[0, 1\], or too few distinct parameters to
/// determine the interior control points.
pub fn fit_points(
    points: &[Vector3<f64>],
    params: &[f64],
    n_ctrl: usize,
) -> Result<Vec<Vector3<f64>>> {
    let ends = match points {
        [first, .., last] => Some((*first, *last)),
        _ => None,
    };
    fit_weighted(points, params, None, ends, &[], n_ctrl)
}

/// [`fit_points`] with a weight per sample (`None`: all 1; the quadrature weights of a
/// least-squares fit to a curve), the end points `ends` (q_0, q_{n-1}; `None` only
/// for fewer than 2 samples, an error) and interior points the curve must pass through,
/// `pins` (u, p(u)): equality constraints of the least-squares problem.
fn fit_weighted(
    points: &[Vector3<f64>],
    params: &[f64],
    weights: Option<&[f64]>,
    ends: Option<(Vector3<f64>, Vector3<f64>)>,
    pins: &[(f64, Vector3<f64>)],
    n_ctrl: usize,
) -> Result<Vec<Vector3<f64>>> {
    let what = "B-spline fit";
    let knots = UniformKnots::new(n_ctrl)?;
    if points.len() < 2 || points.len() != params.len() {
        return Err(SimError::model(
            what,
            format!(
                "needs ≥ 2 points with one parameter each, got {} points and {} parameters",
                points.len(),
                params.len()
            ),
        ));
    }
    if let Some(i) = points.iter().position(|q| !q.iter().all(|x| x.is_finite())) {
        return Err(SimError::model(what, format!("point {i} is not finite")));
    }
    if let Some(i) = params.iter().position(|u| !(0.0..=1.0).contains(u)) {
        return Err(SimError::model(
            what,
            format!("parameter {i} = {} is not in [0, 1]", params[i]),
        ));
    }
    let Some((first, last)) = ends else {
        return Err(SimError::model(what, "needs its two end points"));
    };
    let n_free = n_ctrl - 2;

    // a point of the curve less the two end control points' share of it
    let less_ends = |x: &Vector3<f64>, u: f64| {
        let b = knots.basis(u);
        let mut rest = *x;
        for k in 0..4 {
            let i = b.first + k;
            if i == 0 {
                rest -= first * b.n[k];
            } else if i == n_ctrl - 1 {
                rest -= last * b.n[k];
            }
        }
        (b, rest)
    };

    // normal equations for the interior control points, ends moved to the right-hand side
    let mut ata = DMatrix::<f64>::zeros(n_free, n_free);
    let mut atb = DMatrix::<f64>::zeros(n_free, 3);
    for (k, (x, &u)) in points.iter().zip(params).enumerate() {
        let w = weights.map_or(1.0, |w| w[k]);
        let (b, rhs) = less_ends(x, u);
        for ka in 0..4 {
            let ia = b.first + ka;
            if ia == 0 || ia == n_ctrl - 1 {
                continue;
            }
            for kb in 0..4 {
                let ib = b.first + kb;
                if ib == 0 || ib == n_ctrl - 1 {
                    continue;
                }
                ata[(ia - 1, ib - 1)] += w * b.n[ka] * b.n[kb];
            }
            for c in 0..3 {
                atb[(ia - 1, c)] += w * b.n[ka] * rhs[c];
            }
        }
    }

    // solve (small, dense, construction time only)
    let too_few = || {
        SimError::model(
            what,
            format!("too few distinct samples to determine {n_ctrl} control points"),
        )
    };
    let sol = if pins.is_empty() {
        ata.cholesky().ok_or_else(too_few)?.solve(&atb)
    } else {
        // [AᵀWA Cᵀ; C 0] [q; λ] = [AᵀWb; d], C the interior basis values at the pins
        // (fit_polyline_pinned checked that they lie inside the polyline)
        if ata.clone().cholesky().is_none() {
            return Err(too_few());
        }
        let n_pins = pins.len();
        let mut kkt = DMatrix::<f64>::zeros(n_free + n_pins, n_free + n_pins);
        let mut rhs = DMatrix::<f64>::zeros(n_free + n_pins, 3);
        kkt.view_mut((0, 0), (n_free, n_free)).copy_from(&ata);
        rhs.view_mut((0, 0), (n_free, 3)).copy_from(&atb);
        for (j, (u, x)) in pins.iter().enumerate() {
            let (b, d) = less_ends(x, *u);
            for k in 0..4 {
                let i = b.first + k;
                if i != 0 && i != n_ctrl - 1 {
                    kkt[(n_free + j, i - 1)] = b.n[k];
                    kkt[(i - 1, n_free + j)] = b.n[k];
                }
            }
            for c in 0..3 {
                rhs[(n_free + j, c)] = d[c];
            }
        }
        let full = kkt.full_piv_lu();
        if !full.is_invertible() {
            return Err(SimError::model(
                what,
                format!("{n_pins} pinned points cannot all be met by {n_ctrl} control points"),
            ));
        }
        full.solve(&rhs).ok_or_else(too_few)?
    };
    let mut ctrl = Vec::with_capacity(n_ctrl);
    ctrl.push(first);
    for i in 0..n_free {
        ctrl.push(Vector3::new(sol[(i, 0)], sol[(i, 1)], sol[(i, 2)]));
    }
    ctrl.push(last);
    // the pins are met, or the constraints were inconsistent: an LU of a nearly singular
    // system (more pins in a span than its four control points can meet) returns a
    // solution that misses them (by up to 55 µm in a random test with five pins in one
    // span); within 1e-9 of the samples' extent counts as met
    let extent = points
        .iter()
        .map(|q| (q - first).norm())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    for (u, x) in pins {
        let b = knots.basis(*u);
        let p: Vector3<f64> = (0..4).map(|k| ctrl[b.first + k] * b.n[k]).sum();
        let miss = (p - x).norm();
        if miss > 1e-9 * extent || !miss.is_finite() {
            return Err(SimError::model(
                what,
                format!(
                    "{} pinned points cannot all be met by {n_ctrl} control points (the one at u = {u} is missed by {miss:.3e} m)",
                    pins.len()
                ),
            ));
        }
    }
    Ok(ctrl)
}

/// Fits `n_ctrl` control points to a polyline (a muscle path from the model file), so the
/// path becomes a strand's rest shape.
///
/// The polyline is parameterised by chord length (u = arc length / total length), and
/// the fit is its least-squares projection onto the spline space with the ends
/// interpolated exactly: the control points minimise ∫ |p(s / total) − x(s)|² ds over
/// the whole polyline x(s), not over a set of its points. The integral is computed
/// exactly, by 4-point Gauss–Legendre on every piece between consecutive vertices and
/// knots (there the integrand is a polynomial of degree 6). So a path with only a few
/// vertices (origin, pulley, insertion) still determines every control point, a
/// straight polyline is reproduced exactly, and cutting a straight piece into more
/// vertices changes nothing.
///
/// Why not points: the vertices of a path, cut a whole number of points per piece,
/// appear and disappear as a model parameter moves a pulley or an insertion, and a fit
/// through the vertices jumped each time. On the default model, a 0.25 µm shift of the
/// LR pulley made the fitted LR belly 0.74 µm longer where its neighbouring shifts moved
/// it 0.04 µm, and the fitter's finite differences took that jump for a slope (one column
/// of the pursuit Jacobian was 11 to 34 % off). Points equally spaced in arc length
/// still left a kink each time a point crossed the pulley's corner; the integral moves
/// with the path's shape smoothly.
///
/// # Errors
/// [`SimError::Model`] for `n_ctrl < 4`, fewer than 2 points, non-finite points or a
/// polyline of zero length.
pub fn fit_polyline(points: &[Vector3<f64>], n_ctrl: usize) -> Result<Vec<Vector3<f64>>> {
    fit_polyline_pinned(points, n_ctrl, &[])
}

/// [`fit_polyline`] through given points of the polyline: `pins` are arc lengths along
/// it \[m\] where the curve must pass through the polyline exactly, at the same
/// chord-length parameter (u = arc length / total length). A muscle belly is pinned at
/// its pulley: the least-squares fit alone rounds the path's corner there (0.44 mm off
/// the LR pulley in the default model), and moving the fitted curve onto the pulley
/// afterwards, by the least mass-weighted change, dragged the belly–tendon junction
/// 0.4 mm into the globe and left a 74° kink between belly and tendon.
///
/// # Errors
/// As [`fit_polyline`], and for a pin outside the polyline's interior or pins the
/// control points cannot all meet.
pub fn fit_polyline_pinned(
    points: &[Vector3<f64>],
    n_ctrl: usize,
    pins: &[f64],
) -> Result<Vec<Vector3<f64>>> {
    let what = "polyline fit";
    UniformKnots::new(n_ctrl)?;
    if points.len() < 2 {
        return Err(SimError::model(
            what,
            format!("needs ≥ 2 points, got {}", points.len()),
        ));
    }
    if let Some(i) = points.iter().position(|q| !q.iter().all(|x| x.is_finite())) {
        return Err(SimError::model(what, format!("point {i} is not finite")));
    }

    // chord-length parameters of the vertices
    let s = crate::path::arc_length(points);
    let total = s[points.len() - 1];
    if total.is_nan() || total <= 0.0 {
        return Err(SimError::model(what, "the polyline has zero length"));
    }

    // Gauss–Legendre points of every piece between consecutive vertices and knots
    let n_spans = n_ctrl - 3;
    let rule = crate::quadrature::GaussRule::Four;
    let (mut samples, mut params, mut weights) = (Vec::new(), Vec::new(), Vec::new());
    for (seg, w) in s.windows(2).enumerate() {
        let (s0, s1) = (w[0], w[1]);
        if s1 <= s0 {
            continue;
        }
        let knots_inside = (1..n_spans)
            .map(|j| total * j as f64 / n_spans as f64)
            .filter(|&sk| sk > s0 && sk < s1);
        let cuts: Vec<f64> = std::iter::once(s0)
            .chain(knots_inside)
            .chain(std::iter::once(s1))
            .collect();
        let (a, b) = (points[seg], points[seg + 1]);
        for c in cuts.windows(2) {
            for (sg, wg) in rule.mapped(c[0], c[1]) {
                samples.push(a + (b - a) * ((sg - s0) / (s1 - s0)));
                params.push((sg / total).clamp(0.0, 1.0));
                weights.push(wg);
            }
        }
    }
    let ends = Some((points[0], points[points.len() - 1]));
    let mut pinned = Vec::with_capacity(pins.len());
    for &sp in pins {
        if !(sp > 0.0 && sp < total) {
            return Err(SimError::model(
                what,
                format!("pinned arc length {sp:?} m is not inside the polyline (0, {total:?}) m"),
            ));
        }
        pinned.push((sp / total, crate::path::polyline_point(points, &s, sp)));
    }
    fit_weighted(&samples, &params, Some(&weights), ends, &pinned, n_ctrl)
}

/// Closest point of the curve to `x`, by Newton–Raphson on g(u) = (p(u) − x)·p'(u) = 0
/// from the start guess `u0`, with u clamped to \[0, 1\].
///
/// If Newton fails (non-positive g'(u), non-finite step or no convergence in 30
/// iterations) the curve is sampled at 16 points per span and the best sample is refined by
/// golden-section search on the neighbouring interval; `newton_converged` is then false.
/// Newton finds the local minimum nearest `u0`, which is what a continuation (the
/// trochlea, from the previous step's u) wants.
///
/// # Errors
/// [`SimError::Model`] for fewer than 4 control points or non-finite input.
pub fn closest_point(ctrl: &[Vector3<f64>], x: &Vector3<f64>, u0: f64) -> Result<ClosestPoint> {
    const MAX_ITER: usize = 30;
    const TOL_U: f64 = 1e-13;
    let knots = check_ctrl(ctrl)?;
    check_u(u0)?;
    if !x.iter().all(|c| c.is_finite()) {
        return Err(SimError::model(
            "closest point",
            "query point is not finite",
        ));
    }
    let eval = |u: f64| {
        let b = knots.basis(u);
        (
            b.combine(&b.n, ctrl),
            b.combine(&b.dn, ctrl),
            b.combine(&b.ddn, ctrl),
        )
    };
    let done = |u: f64, newton| {
        let (p, _, _) = eval(u);
        ClosestPoint {
            u,
            point: p,
            distance: (p - x).norm(),
            newton_converged: newton,
        }
    };

    // newton–raphson on the stationarity condition
    let mut u = u0.clamp(0.0, 1.0);
    for _ in 0..MAX_ITER {
        let (p, d1, d2) = eval(u);
        let r = p - x;
        let g = r.dot(&d1);
        let gp = d1.dot(&d1) + r.dot(&d2);
        if gp.is_nan() || gp <= 0.0 || !g.is_finite() {
            break;
        }
        let u_new = (u - g / gp).clamp(0.0, 1.0);
        if (u_new - u).abs() < TOL_U {
            return Ok(done(u_new, true));
        }
        u = u_new;
    }

    // fallback: dense sampling, then golden-section refinement around the best sample
    let n_samples = 16 * knots.spans() + 1;
    let dist2 = |u: f64| (eval(u).0 - x).norm_squared();
    let step = 1.0 / (n_samples - 1) as f64;
    let mut best = 0;
    let mut best_d = f64::INFINITY;
    for j in 0..n_samples {
        let d = dist2(j as f64 * step);
        if d < best_d {
            best_d = d;
            best = j;
        }
    }
    let mut a = (best as f64 - 1.0).max(0.0) * step;
    let mut b = ((best + 1) as f64 * step).min(1.0);
    let ratio = 0.5 * (5.0_f64.sqrt() - 1.0);
    let mut c = b - ratio * (b - a);
    let mut d = a + ratio * (b - a);
    while b - a > 1e-12 {
        if dist2(c) < dist2(d) {
            b = d;
        } else {
            a = c;
        }
        c = b - ratio * (b - a);
        d = a + ratio * (b - a);
    }
    Ok(done(0.5 * (a + b), false))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The values-only basis is bit for bit the full basis's values, spans included,
    /// at knots, between them and at both ends; and they sum to one.
    #[test]
    fn values_are_the_full_basis_values() {
        for n in [4, 7, 16] {
            let knots = UniformKnots::new(n).unwrap();
            for i in 0..=200 {
                let u = i as f64 / 200.0;
                let b = knots.basis(u);
                let (first, v) = knots.values(u);
                assert_eq!(first, b.first, "n {n} u {u}");
                for (k, (x, y)) in v.iter().zip(&b.n).enumerate() {
                    assert_eq!(x.to_bits(), y.to_bits(), "n {n} u {u} k {k}");
                }
                assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn arc_length_of_a_straight_and_a_curved_spline() {
        // control points on a line, spaced unevenly: the arc length is the chord
        let line: Vec<Vector3<f64>> = [0.0, 0.5, 2.0, 2.5, 4.0, 7.0]
            .iter()
            .map(|&x| Vector3::new(x, 2.0 * x, 0.0))
            .collect();
        let full = arc_length(&line, 0.0, 1.0).unwrap();
        assert!((full - 7.0 * 5f64.sqrt()).abs() < 1e-12, "{full}");
        let (a, b) = (0.13, 0.71);
        let part = arc_length(&line, a, b).unwrap();
        let chord = (point(&line, b).unwrap() - point(&line, a).unwrap()).norm();
        assert!((part - chord).abs() < 1e-12);
        assert!((arc_length(&line, b, a).unwrap() + part).abs() < 1e-15);
        // a quarter circle of radius 1 fitted by many control points
        let n = 40;
        let pts: Vec<Vector3<f64>> = (0..=200)
            .map(|i| {
                let t = std::f64::consts::FRAC_PI_2 * i as f64 / 200.0;
                Vector3::new(t.cos(), t.sin(), 0.0)
            })
            .collect();
        let arc = fit_polyline(&pts, n).unwrap();
        let len = arc_length(&arc, 0.0, 1.0).unwrap();
        assert!((len - std::f64::consts::FRAC_PI_2).abs() < 1e-4, "{len}");
    }
    use approx::assert_relative_eq;

    fn wavy_ctrl(n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|i| {
                let t = i as f64;
                Vector3::new(t, (0.7 * t).sin(), 0.3 * (0.4 * t).cos())
            })
            .collect()
    }

    fn us() -> Vec<f64> {
        (0..=200).map(|j| j as f64 / 200.0).collect()
    }

    #[test]
    fn too_few_control_points_is_an_error() {
        assert!(UniformKnots::new(3).is_err());
        assert!(evaluate(&wavy_ctrl(3), 0.5).is_err());
        let mut c = wavy_ctrl(5);
        c[2].y = f64::NAN;
        assert!(evaluate(&c, 0.5).is_err());
        assert!(evaluate(&wavy_ctrl(5), f64::NAN).is_err());
    }

    #[test]
    fn partition_of_unity_and_non_negativity() {
        for n in [4, 5, 7, 12] {
            let k = UniformKnots::new(n).unwrap();
            for u in us() {
                let b = k.basis(u);
                let sum: f64 = b.n.iter().sum();
                assert_relative_eq!(sum, 1.0, epsilon = 1e-14);
                assert!(
                    b.n.iter().all(|&x| x >= -1e-15),
                    "negative basis at u={u}: {:?}",
                    b.n
                );
                // derivatives of a partition of unity sum to zero
                assert!(b.dn.iter().sum::<f64>().abs() < 1e-10);
                assert!(b.ddn.iter().sum::<f64>().abs() < 1e-8);
                assert!(b.first + 3 < n);
            }
        }
    }

    #[test]
    fn derivatives_match_central_differences() {
        let n = 7;
        let k = UniformKnots::new(n).unwrap();
        let full = |u: f64, which: usize| {
            let b = k.basis(u);
            let mut v = vec![0.0; n];
            let src = [b.n, b.dn, b.ddn][which];
            for j in 0..4 {
                v[b.first + j] = src[j];
            }
            v
        };
        let h = 1e-6;
        // stay off the knots, where the second derivative jumps
        for u in [0.03, 0.17, 0.31, 0.49, 0.66, 0.71, 0.97] {
            for which in 0..2 {
                let plus = full(u + h, which);
                let minus = full(u - h, which);
                let d = full(u, which + 1);
                for i in 0..n {
                    let fd = (plus[i] - minus[i]) / (2.0 * h);
                    assert!(
                        (fd - d[i]).abs() < 1e-5 * (1.0 + d[i].abs()),
                        "u={u} i={i} order={} fd={fd} an={}",
                        which + 1,
                        d[i]
                    );
                }
            }
        }
    }

    #[test]
    fn clamped_ends_interpolate_and_tangents_point_at_neighbours() {
        let c = wavy_ctrl(6);
        assert_relative_eq!(point(&c, 0.0).unwrap(), c[0], epsilon = 1e-14);
        assert_relative_eq!(point(&c, 1.0).unwrap(), c[5], epsilon = 1e-14);
        // clamped cubic: p'(0) = 3m (q1 − q0)
        let m = 3.0;
        assert_relative_eq!(
            tangent(&c, 0.0).unwrap(),
            (c[1] - c[0]) * 3.0 * m,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            tangent(&c, 1.0).unwrap(),
            (c[5] - c[4]) * 3.0 * m,
            epsilon = 1e-12
        );
    }

    #[test]
    fn curve_derivatives_match_central_differences() {
        let c = wavy_ctrl(8);
        let h = 1e-6;
        for u in [0.05, 0.33, 0.52, 0.9] {
            let s = evaluate(&c, u).unwrap();
            let fd1 = (point(&c, u + h).unwrap() - point(&c, u - h).unwrap()) / (2.0 * h);
            let fd2 = (tangent(&c, u + h).unwrap() - tangent(&c, u - h).unwrap()) / (2.0 * h);
            assert_relative_eq!(s.tangent, fd1, epsilon = 1e-7, max_relative = 1e-7);
            assert_relative_eq!(s.second, fd2, epsilon = 1e-6, max_relative = 1e-6);
        }
    }

    #[test]
    fn polyline_fit_reproduces_a_straight_line() {
        let a = Vector3::new(1.0, 2.0, 3.0);
        let b = Vector3::new(4.0, -2.0, 7.0);
        // unevenly spaced vertices on the segment
        let pts: Vec<_> = [0.0, 0.1, 0.15, 0.6, 1.0]
            .iter()
            .map(|&t| a + (b - a) * t)
            .collect();
        let ctrl = fit_polyline(&pts, 7).unwrap();
        assert_eq!(ctrl[0], a);
        assert_eq!(ctrl[6], b);
        for u in us() {
            assert_relative_eq!(point(&ctrl, u).unwrap(), a + (b - a) * u, epsilon = 1e-12);
        }
    }

    /// The fitted control points move smoothly with the polyline's shape, however its
    /// vertices fall: a bent path (origin, corner, end), each piece cut into
    /// ⌈length / 0.25 mm⌉ vertices as the model's primary paths are, with the corner
    /// moved 0.5 mm in 1 µm steps, so that the vertex counts change several times. The
    /// second differences of every coordinate stay within a few times their median (the
    /// fit's curvature in the corner's position). A fit through the vertices jumped
    /// wherever a count changed, to about 300 times that median; one through points equally
    /// spaced in arc length had a kink wherever a point crossed the corner.
    #[test]
    fn polyline_fit_is_smooth_in_the_shape() {
        let cut = |pts: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
            let mut out = vec![pts[0]];
            for w in pts.windows(2) {
                let n = ((w[1] - w[0]).norm() / 2.5e-4).ceil() as usize;
                out.extend((1..=n).map(|k| w[0] + (w[1] - w[0]) * (k as f64 / n as f64)));
            }
            out
        };
        // unpinned, and pinned at the corner (its arc length moves with it)
        let fits: Vec<Vec<Vector3<f64>>> = (0..=500)
            .map(|k| {
                let corner = Vector3::new(0.02 + k as f64 * 1e-6, 0.004, 0.001);
                let pts = cut(&[Vector3::zeros(), corner, Vector3::new(0.04, 0.0, 0.0)]);
                fit_polyline(&pts, 7).unwrap()
            })
            .collect();
        let pinned: Vec<Vec<Vector3<f64>>> = (0..=500)
            .map(|k| {
                let corner = Vector3::new(0.02 + k as f64 * 1e-6, 0.004, 0.001);
                let pts = cut(&[Vector3::zeros(), corner, Vector3::new(0.04, 0.0, 0.0)]);
                fit_polyline_pinned(&pts, 7, &[corner.norm()]).unwrap()
            })
            .collect();
        for (i, fits) in (1..6).flat_map(|i| [(i, &fits), (i, &pinned)]) {
            for c in 0..3 {
                let f: Vec<f64> = fits.iter().map(|q| q[i][c]).collect();
                let mut d2: Vec<f64> = f
                    .windows(3)
                    .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
                    .collect();
                d2.sort_by(f64::total_cmp);
                let (median, max) = (d2[d2.len() / 2], d2[d2.len() - 1]);
                assert!(
                    max <= 4.0 * median + 1e-16,
                    "control point {i}.{c}: second difference {max:e}, median {median:e}"
                );
            }
        }
    }

    /// A pinned fit passes through the polyline at the pin, where the plain fit rounds
    /// the corner; a straight line stays straight; pins outside the polyline are refused.
    #[test]
    fn pinned_polyline_fit_passes_through_its_pins() {
        let corner = Vector3::new(0.02, 0.004, 0.001);
        let end = Vector3::new(0.04, 0.0, 0.0);
        let pts = [Vector3::zeros(), corner, end];
        let (l1, total) = (corner.norm(), corner.norm() + (end - corner).norm());
        let at_corner = |c: &[Vector3<f64>]| (point(c, l1 / total).unwrap() - corner).norm();
        let plain = fit_polyline(&pts, 7).unwrap();
        let pinned = fit_polyline_pinned(&pts, 7, &[l1]).unwrap();
        assert!(at_corner(&plain) > 1e-4, "{}", at_corner(&plain));
        assert!(at_corner(&pinned) < 1e-15, "{}", at_corner(&pinned));
        assert_eq!((pinned[0], pinned[6]), (pts[0], end));
        let line = [Vector3::zeros(), end];
        let straight = fit_polyline_pinned(&line, 7, &[0.01, 0.03]).unwrap();
        for u in us() {
            assert_relative_eq!(point(&straight, u).unwrap(), end * u, epsilon = 1e-12);
        }
        for bad in [0.0, -1e-3, total, 1.0, f64::NAN] {
            assert!(fit_polyline_pinned(&pts, 7, &[bad]).is_err(), "pin {bad}");
        }
        // more pins than interior control points
        assert!(fit_polyline_pinned(&pts, 4, &[0.01, 0.02, 0.03]).is_err());
        // five pins across a corner, all in one knot span (u from 0.32 to 0.41 of 7
        // control points' [0.25, 0.5]): four basis functions cannot meet five pins, and
        // the fit is an error, not a curve off its pins or metres off the path
        let corner2 = Vector3::new(0.015, 0.004, 0.001);
        let pts2 = [Vector3::zeros(), corner2, end];
        for d in [1e-4, 5e-4, 1e-3] {
            let five: Vec<f64> = (-2..=2)
                .map(|k| corner2.norm() + d * f64::from(k))
                .collect();
            match fit_polyline_pinned(&pts2, 7, &five) {
                Err(e) => assert!(e.to_string().contains("cannot all be met"), "{e}"),
                Ok(c) => panic!("five pins {d} apart accepted: {c:?}"),
            }
        }
    }

    #[test]
    fn point_fit_reproduces_a_cubic_exactly() {
        let cubic = |u: f64| Vector3::new(u, 2.0 * u * u - u, u * u * u - 0.5 * u);
        let params: Vec<f64> = (0..=30).map(|j| j as f64 / 30.0).collect();
        let pts: Vec<_> = params.iter().map(|&u| cubic(u)).collect();
        let ctrl = fit_points(&pts, &params, 6).unwrap();
        for u in us() {
            assert_relative_eq!(point(&ctrl, u).unwrap(), cubic(u), epsilon = 1e-12);
        }
        // too few samples: an error, not a panic
        assert!(fit_points(&pts[..3], &params[..3], 8).is_err());
        assert!(fit_polyline(&[Vector3::zeros(), Vector3::zeros()], 5).is_err());
    }

    #[test]
    fn closest_point_matches_brute_force() {
        let c = wavy_ctrl(7);
        let queries = [
            Vector3::new(2.0, 1.5, 0.0),
            Vector3::new(4.5, -0.5, 1.0),
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(7.0, 3.0, 0.0),
        ];
        for x in queries {
            let brute = (0..=100_000)
                .map(|j| {
                    let u = j as f64 / 100_000.0;
                    (u, (point(&c, u).unwrap() - x).norm())
                })
                .fold(
                    (0.0, f64::INFINITY),
                    |acc, v| if v.1 < acc.1 { v } else { acc },
                );
            // Newton from a start near the answer (the continuation's use: the trochlea
            // starts from the previous step's u); a bad start's fallback is the next test
            let cp = closest_point(&c, &x, brute.0 + 0.05).unwrap();
            assert!(
                cp.distance <= brute.1 + 1e-9,
                "{x:?}: {} vs {}",
                cp.distance,
                brute.1
            );
            assert!(
                (cp.u - brute.0).abs() < 1e-4,
                "{x:?}: u {} vs {}",
                cp.u,
                brute.0
            );
            assert_relative_eq!(cp.point, point(&c, cp.u).unwrap());
        }
    }

    #[test]
    fn closest_point_fallback_finds_the_global_minimum() {
        // a u-shaped curve; the query sits at the centre of curvature region where newton
        // from a bad start can stall at g' ≤ 0
        let c = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(1.0, 1.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
        ];
        let x = Vector3::new(0.5, 0.2, 0.0);
        let brute = (0..=100_000)
            .map(|j| (point(&c, j as f64 / 1e5).unwrap() - x).norm())
            .fold(f64::INFINITY, f64::min);
        // at u0 = 0.5 the distance has a local maximum (g' < 0): newton must hand over
        let cp = closest_point(&c, &x, 0.5).unwrap();
        assert!(!cp.newton_converged);
        assert!(cp.distance <= brute + 1e-9, "{} vs {brute}", cp.distance);
    }
}
