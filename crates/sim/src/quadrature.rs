//! Gauss–Legendre quadrature per knot span, and the per-strand table of quadrature points
//! (DESIGN §2: "integrated by Gauss-Legendre quadrature per knot span (≥ 4 points)").
//!
//! Every strand integral (mass, forces, stiffness, energy) is Σ over knot spans of an
//! n-point Gauss–Legendre rule mapped to that span, exact for polynomials in u of degree
//! 2n − 1 on each span. The table stores, for each point, the span, u, the weight (in du)
//! and the four nonzero basis values and first derivatives, so the force loop never
//! evaluates a basis function. Built once per strand (Model side); read-only afterwards.

use crate::error::{Result, SimError};
use crate::spline::UniformKnots;

/// A Gauss–Legendre rule on \[−1, 1\].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GaussRule {
    /// 4 points per span, exact to degree 7 (the default).
    #[default]
    Four,
    /// 5 points per span, exact to degree 9.
    Five,
}

// nodes and weights on [-1, 1] (abramowitz & stegun table 25.4)
const NODES_4: [f64; 4] = [
    -0.861_136_311_594_052_6,
    -0.339_981_043_584_856_3,
    0.339_981_043_584_856_3,
    0.861_136_311_594_052_6,
];
const WEIGHTS_4: [f64; 4] = [
    0.347_854_845_137_453_9,
    0.652_145_154_862_546_1,
    0.652_145_154_862_546_1,
    0.347_854_845_137_453_9,
];
const NODES_5: [f64; 5] = [
    -0.906_179_845_938_664,
    -0.538_469_310_105_683_1,
    0.0,
    0.538_469_310_105_683_1,
    0.906_179_845_938_664,
];
const WEIGHTS_5: [f64; 5] = [
    0.236_926_885_056_189_1,
    0.478_628_670_499_366_5,
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_5,
    0.236_926_885_056_189_1,
];

impl GaussRule {
    /// The rule with `points` nodes.
    ///
    /// # Errors
    /// [`SimError::Model`] unless `points` is 4 or 5.
    pub fn with_points(points: usize) -> Result<Self> {
        match points {
            4 => Ok(GaussRule::Four),
            5 => Ok(GaussRule::Five),
            _ => Err(SimError::model(
                "Gauss-Legendre rule",
                format!("{points} points per span: only 4 and 5 are provided"),
            )),
        }
    }

    /// Number of nodes.
    pub fn points(self) -> usize {
        self.nodes().len()
    }

    /// Nodes on \[−1, 1\], ascending.
    pub fn nodes(self) -> &'static [f64] {
        match self {
            GaussRule::Four => &NODES_4,
            GaussRule::Five => &NODES_5,
        }
    }

    /// Weights on \[−1, 1\] (they sum to 2).
    pub fn weights(self) -> &'static [f64] {
        match self {
            GaussRule::Four => &WEIGHTS_4,
            GaussRule::Five => &WEIGHTS_5,
        }
    }

    /// Highest polynomial degree integrated exactly, 2n − 1.
    pub fn exact_degree(self) -> usize {
        2 * self.points() - 1
    }

    /// Nodes and weights mapped to \[a, b\].
    pub fn mapped(self, a: f64, b: f64) -> impl Iterator<Item = (f64, f64)> {
        let half = 0.5 * (b - a);
        let mid = 0.5 * (a + b);
        self.nodes()
            .iter()
            .zip(self.weights())
            .map(move |(x, w)| (mid + half * x, half * w))
    }
}

/// One quadrature point of a strand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadPoint {
    /// Knot span, = index of the first of the four control points with nonzero basis.
    pub span: usize,
    /// Curve parameter u ∈ (0, 1).
    pub u: f64,
    /// Weight in du (the weights of a table sum to 1).
    pub weight: f64,
    /// Basis values N_{span+k}(u).
    pub n: [f64; 4],
    /// Basis derivatives dN_{span+k}/du.
    pub dn: [f64; 4],
}

/// The quadrature points of one strand, span by span.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadratureTable {
    knots: UniformKnots,
    rule: GaussRule,
    points: Vec<QuadPoint>,
}

impl QuadratureTable {
    /// The table for a strand with `n_ctrl` control points.
    ///
    /// # Errors
    /// [`SimError::Model`] if `n_ctrl < 4`.
    pub fn new(n_ctrl: usize, rule: GaussRule) -> Result<Self> {
        let knots = UniformKnots::new(n_ctrl)?;
        let mut points = Vec::with_capacity(knots.spans() * rule.points());
        for span in 0..knots.spans() {
            let (a, b) = knots.span_range(span);
            for (u, weight) in rule.mapped(a, b) {
                let basis = knots.basis_in_span(span, u);
                points.push(QuadPoint {
                    span,
                    u,
                    weight,
                    n: basis.n,
                    dn: basis.dn,
                });
            }
        }
        Ok(QuadratureTable {
            knots,
            rule,
            points,
        })
    }

    /// The knot vector.
    pub fn knots(&self) -> UniformKnots {
        self.knots
    }

    /// The rule used on every span.
    pub fn rule(&self) -> GaussRule {
        self.rule
    }

    /// All quadrature points, ordered by span then u.
    pub fn points(&self) -> &[QuadPoint] {
        &self.points
    }

    /// Number of quadrature points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True if the table is empty (never, for a valid strand).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// ∫₀¹ f du by the table.
    pub fn integrate(&self, f: impl Fn(&QuadPoint) -> f64) -> f64 {
        self.points.iter().map(|p| p.weight * f(p)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rules_are_exact_to_degree_2n_minus_1() {
        for rule in [GaussRule::Four, GaussRule::Five] {
            let d = rule.exact_degree();
            // on [-1, 1]
            for k in 0..=d {
                let q: f64 = rule
                    .mapped(-1.0, 1.0)
                    .map(|(x, w)| w * x.powi(k as i32))
                    .sum();
                let exact = if k % 2 == 1 {
                    0.0
                } else {
                    2.0 / (k as f64 + 1.0)
                };
                assert_relative_eq!(q, exact, epsilon = 1e-14);
            }
            // and not one degree higher (the test would pass for a wrong, higher-order rule
            // only by accident; this pins the rule)
            let k = d + 1;
            let q: f64 = rule
                .mapped(-1.0, 1.0)
                .map(|(x, w)| w * x.powi(k as i32))
                .sum();
            assert!((q - 2.0 / (k as f64 + 1.0)).abs() > 1e-6);
        }
    }

    #[test]
    fn table_integrates_piecewise_polynomials_exactly() {
        for (n_ctrl, rule) in [
            (4, GaussRule::Four),
            (7, GaussRule::Four),
            (9, GaussRule::Five),
        ] {
            let t = QuadratureTable::new(n_ctrl, rule).unwrap();
            assert_eq!(t.len(), (n_ctrl - 3) * rule.points());
            assert_relative_eq!(t.integrate(|_| 1.0), 1.0, epsilon = 1e-14);
            for k in 0..=rule.exact_degree() {
                let q = t.integrate(|p| p.u.powi(k as i32));
                assert_relative_eq!(q, 1.0 / (k as f64 + 1.0), epsilon = 1e-14);
            }
            // a product of two basis functions (degree 6) is integrated exactly: compare
            // with a fine composite simpson rule
            let knots = t.knots();
            let f = |u: f64| {
                let b = knots.basis(u);
                let mut v = [0.0; 16];
                for k in 0..4 {
                    v[b.first + k] = b.n[k];
                }
                v[1] * v[2]
            };
            let q = t.integrate(|p| {
                let mut v = [0.0; 16];
                for k in 0..4 {
                    v[p.span + k] = p.n[k];
                }
                v[1] * v[2]
            });
            let m = knots.spans();
            let per = 2000;
            let h = 1.0 / (m * per) as f64;
            let mut simpson = 0.0;
            for j in 0..m * per / 2 {
                let a = 2.0 * j as f64 * h;
                simpson += h / 3.0 * (f(a) + 4.0 * f(a + h) + f(a + 2.0 * h));
            }
            assert_relative_eq!(q, simpson, epsilon = 1e-12);
        }
    }

    #[test]
    fn only_4_and_5_points() {
        assert!(GaussRule::with_points(3).is_err());
        assert_eq!(GaussRule::with_points(5).unwrap(), GaussRule::Five);
    }
}
