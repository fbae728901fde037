//! Velocity-level constraints with Baumgarte stabilisation: G·Φ⁺ = −(β/h)·g
//! (paper §2.2.1, DESIGN §3).
//!
//! Each constraint contributes a fixed number of rows; each row touches a fixed set of
//! scalar velocity unknowns (its *pattern*), decided once in `Model::compile`, so the
//! KKT sparsity never changes. Per step, [`Constraint::eval_into`] writes the row
//! coefficients (in pattern order) and the position error g of each row. The unknowns
//! are numbered by `dofs.rs`: ω first, then the free control points; fixed, joined and
//! inserted control points ([`Constraint::met_by_numbering`]) take no rows by default (a
//! row touching an inserted point has its coefficients there moved onto ω by the
//! workspace, `dofs.rs`).
//!
//! Kinds: attachments to the orbit (origins) and to the globe (insertions, moving with
//! R(t)); strand-to-strand joints (belly–tendon junctions, coupling-strand ends); sliding
//! points that keep a tendon on the globe surface; unilateral contact candidates (active
//! set, switched off by the step without changing the pattern); prismatic pulleys; the
//! trochlea, through which the SO tendon slides at a tracked parameter u*; and a globe
//! lock (ω = 0) used only while settling a fixation.

use nalgebra::Vector3;

use crate::spline::UniformKnots;

/// A point of a strand: a control point, or a material point at a fixed parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StrandPoint {
    /// Control point `ctrl` of strand `strand`.
    Ctrl {
        /// Strand index.
        strand: usize,
        /// Control point index within the strand.
        ctrl: usize,
    },
    /// Material point p(u) of strand `strand`; build it with [`StrandPoint::material`].
    Material {
        /// Strand index.
        strand: usize,
        /// Curve parameter in \[0, 1\].
        u: f64,
        /// The basis at u, fixed with it (the workspace refuses one that is not
        /// [`UniformKnots::values`] at u).
        basis: PointBasis,
    },
}

/// The nonzero B-spline basis functions at a fixed parameter: N_{first+k}(u), k = 0..4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointBasis {
    /// The first control point with a nonzero basis function.
    pub first: usize,
    /// Their values.
    pub n: [f64; 4],
}

impl PointBasis {
    /// The basis of `knots` at `u`.
    pub fn at(knots: &UniformKnots, u: f64) -> Self {
        let (first, n) = knots.values(u);
        PointBasis { first, n }
    }
}

impl StrandPoint {
    /// Material point p(u) of strand `strand`, whose knots are `knots`, with its basis
    /// evaluated once here: a constraint at a fixed u reads it every evaluation.
    pub fn material(knots: &UniformKnots, strand: usize, u: f64) -> Self {
        StrandPoint::Material {
            strand,
            u,
            basis: PointBasis::at(knots, u),
        }
    }
}

/// What a constraint ties.
#[derive(Debug, Clone, PartialEq)]
pub enum ConstraintKind {
    /// A strand point fixed to an orbit point (3 rows): p − x = 0.
    Fixed {
        /// The strand point.
        at: StrandPoint,
        /// The orbit point \[m\].
        point: Vector3<f64>,
    },
    /// Two strand points coincide (3 rows): p_a − p_b = 0.
    Joint {
        /// First point.
        a: StrandPoint,
        /// Second point.
        b: StrandPoint,
    },
    /// A strand point fixed to a globe-body point (3 rows): p − R·r = 0.
    Insertion {
        /// The strand point.
        at: StrandPoint,
        /// The globe-body point \[m\].
        r_body: Vector3<f64>,
    },
    /// A material point stays on the globe surface (1 row): |p| − R = 0; sliding is free.
    Slide {
        /// The material point.
        at: StrandPoint,
    },
    /// A material point may not enter the globe (1 row, active set): |p| − R ≥ 0.
    Contact {
        /// The material point.
        at: StrandPoint,
    },
    /// A material point moves only along a line (2 rows): e_iᵀ(p − c) = 0.
    Pulley {
        /// The material point.
        at: StrandPoint,
        /// A point on the axis \[m\].
        point: Vector3<f64>,
        /// Unit axis.
        axis: Vector3<f64>,
        /// Two unit vectors perpendicular to the axis and to each other.
        normals: [Vector3<f64>; 2],
    },
    /// A strand slides through a fixed point (2 rows at the tracked parameter u*).
    Trochlea {
        /// Strand index.
        strand: usize,
        /// The fixed point \[m\].
        point: Vector3<f64>,
        /// Index of u* in `State::trochlea_u`.
        slot: usize,
    },
    /// The globe does not rotate (3 rows): ω = 0. Inactive unless the step asks for it.
    GlobeLock,
}

/// A named constraint.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// Name used in errors and reports, e.g. `LR origin (orbital)`.
    pub name: String,
    /// What it ties.
    pub kind: ConstraintKind,
}

/// Geometry a constraint needs besides its own data, borrowed from the model and state.
pub struct ConstraintContext<'a> {
    /// Control points of every strand, one slice per strand (orbit frame) \[m\].
    pub q: Vec<&'a [Vector3<f64>]>,
    /// Knot vectors of every strand.
    pub knots: &'a [UniformKnots],
    /// Globe orientation.
    pub globe_q: nalgebra::UnitQuaternion<f64>,
    /// Globe radius \[m\].
    pub radius: f64,
    /// Tracked trochlea parameters.
    pub trochlea_u: &'a [f64],
}

/// Row coefficients written by [`Constraint::eval_into`]: one value per pattern entry.
pub struct RowsOut<'a> {
    /// Values, concatenated row after row in pattern order.
    pub values: &'a mut [f64],
    /// Position error per row \[m\] (or \[rad\] for the lock).
    pub g: &'a mut [f64],
}

impl Constraint {
    /// The strand points the constraint ties (none for the trochlea and the lock).
    pub fn strand_points(&self) -> Vec<&StrandPoint> {
        match &self.kind {
            ConstraintKind::Fixed { at, .. }
            | ConstraintKind::Insertion { at, .. }
            | ConstraintKind::Slide { at }
            | ConstraintKind::Contact { at }
            | ConstraintKind::Pulley { at, .. } => vec![at],
            ConstraintKind::Joint { a, b } => vec![a, b],
            ConstraintKind::Trochlea { .. } | ConstraintKind::GlobeLock => Vec::new(),
        }
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        match self.kind {
            ConstraintKind::Fixed { .. }
            | ConstraintKind::Joint { .. }
            | ConstraintKind::Insertion { .. }
            | ConstraintKind::GlobeLock => 3,
            ConstraintKind::Slide { .. } | ConstraintKind::Contact { .. } => 1,
            ConstraintKind::Pulley { .. } | ConstraintKind::Trochlea { .. } => 2,
        }
    }

    /// True for the constraints the numbering of the unknowns meets exactly, with no rows
    /// (`dofs.rs`): a control point fixed to an orbit point, two control points joined,
    /// and a control point inserted on the globe.
    pub fn met_by_numbering(&self) -> bool {
        matches!(
            self.kind,
            ConstraintKind::Fixed {
                at: StrandPoint::Ctrl { .. },
                ..
            } | ConstraintKind::Joint {
                a: StrandPoint::Ctrl { .. },
                b: StrandPoint::Ctrl { .. },
            } | ConstraintKind::Insertion {
                at: StrandPoint::Ctrl { .. },
                ..
            }
        )
    }

    /// True for unilateral (active-set) rows.
    pub fn is_unilateral(&self) -> bool {
        matches!(self.kind, ConstraintKind::Contact { .. })
    }

    /// The scalar unknowns each row touches, in the order [`Constraint::eval_into`]
    /// writes their coefficients; `dof(s, k)` is the first column of control point k of
    /// strand s (`Model::dof`): `None` for a fixed one (whose column is then `None`: its
    /// coefficient multiplies a zero velocity), ω's for one on the globe (whose
    /// coefficients the workspace then moves onto ω).
    pub fn pattern(
        &self,
        knots: &[UniformKnots],
        dof: &dyn Fn(usize, usize) -> Option<usize>,
    ) -> Vec<Vec<Option<usize>>> {
        let col = |strand: usize, ctrl: usize, axis: usize| dof(strand, ctrl).map(|d| d + axis);
        // the scalar columns of the control points a strand point depends on, per axis
        let point_cols = |p: &StrandPoint, axis: usize| -> Vec<Option<usize>> {
            match *p {
                StrandPoint::Ctrl { strand, ctrl } => vec![col(strand, ctrl, axis)],
                StrandPoint::Material { strand, basis, .. } => {
                    (0..4).map(|k| col(strand, basis.first + k, axis)).collect()
                }
            }
        };
        // control point major, axis minor (the order of `write_projected`)
        let point_all = |p: &StrandPoint| -> Vec<Option<usize>> {
            let cols: Vec<Vec<Option<usize>>> = (0..3).map(|axis| point_cols(p, axis)).collect();
            (0..cols[0].len())
                .flat_map(|k| (0..3).map(move |axis| (k, axis)))
                .map(|(k, axis)| cols[axis][k])
                .collect()
        };
        match &self.kind {
            ConstraintKind::Fixed { at, .. } => (0..3).map(|axis| point_cols(at, axis)).collect(),
            ConstraintKind::Joint { a, b } => (0..3)
                .map(|axis| {
                    let mut v = point_cols(a, axis);
                    v.extend(point_cols(b, axis));
                    v
                })
                .collect(),
            ConstraintKind::Insertion { at, .. } => (0..3)
                .map(|axis| {
                    let mut v = vec![Some(0), Some(1), Some(2)];
                    v.extend(point_cols(at, axis));
                    v
                })
                .collect(),
            ConstraintKind::Slide { at } | ConstraintKind::Contact { at } => vec![point_all(at)],
            ConstraintKind::Pulley { at, .. } => vec![point_all(at), point_all(at)],
            ConstraintKind::Trochlea { strand, .. } => {
                let n = knots[*strand].n_ctrl();
                let cols: Vec<Option<usize>> =
                    (0..3 * n).map(|k| col(*strand, k / 3, k % 3)).collect();
                vec![cols.clone(), cols]
            }
            ConstraintKind::GlobeLock => vec![vec![Some(0)], vec![Some(1)], vec![Some(2)]],
        }
    }

    /// Writes row coefficients (pattern order) and position errors.
    pub fn eval_into(&self, ctx: &ConstraintContext<'_>, out: RowsOut<'_>) {
        let RowsOut { values, g } = out;
        self.eval(ctx, Some(values), g);
    }

    /// Writes the position errors alone, the values [`Constraint::eval_into`] writes
    /// into `out.g` (the measurement of the constraints met by the numbering, whose
    /// coefficients nothing reads).
    pub fn errors_into(&self, ctx: &ConstraintContext<'_>, g: &mut [f64]) {
        self.eval(ctx, None, g);
    }

    /// The row coefficients into `values` when given, and the position errors.
    fn eval(&self, ctx: &ConstraintContext<'_>, values: Option<&mut [f64]>, g: &mut [f64]) {
        match &self.kind {
            ConstraintKind::Fixed { at, point } => {
                let (p, w) = strand_point(ctx, at);
                if let Some(values) = values {
                    let mut k = 0;
                    for _ in 0..3 {
                        for wi in w.iter() {
                            values[k] = *wi;
                            k += 1;
                        }
                    }
                }
                for axis in 0..3 {
                    g[axis] = p[axis] - point[axis];
                }
            }
            ConstraintKind::Joint { a, b } => {
                let (pa, wa) = strand_point(ctx, a);
                let (pb, wb) = strand_point(ctx, b);
                if let Some(values) = values {
                    let mut k = 0;
                    for _ in 0..3 {
                        for wi in wa.iter() {
                            values[k] = *wi;
                            k += 1;
                        }
                        for wi in wb.iter() {
                            values[k] = -*wi;
                            k += 1;
                        }
                    }
                }
                for axis in 0..3 {
                    g[axis] = pa[axis] - pb[axis];
                }
            }
            ConstraintKind::Insertion { at, r_body } => {
                // d/dt (p − R r) = ṗ − ω × (R r) = ṗ + [R r]× ω
                let (p, w) = strand_point(ctx, at);
                let r = crate::dofs::globe_point(&ctx.globe_q, r_body);
                if let Some(values) = values {
                    let rx = r.cross_matrix();
                    let mut k = 0;
                    for axis in 0..3 {
                        for j in 0..3 {
                            values[k] = rx[(axis, j)];
                            k += 1;
                        }
                        for wi in w.iter() {
                            values[k] = *wi;
                            k += 1;
                        }
                    }
                }
                for axis in 0..3 {
                    g[axis] = p[axis] - r[axis];
                }
            }
            ConstraintKind::Slide { at } | ConstraintKind::Contact { at } => {
                // outward normal of the sphere at the point; the sphere turns in place
                let (p, w) = strand_point(ctx, at);
                let len = p.norm();
                if let Some(values) = values {
                    write_projected(values, &w, &(p / len));
                }
                g[0] = len - ctx.radius;
            }
            ConstraintKind::Pulley {
                at, point, normals, ..
            } => {
                let (p, w) = strand_point(ctx, at);
                if let Some(values) = values {
                    let half = values.len() / 2;
                    for (i, e) in normals.iter().enumerate() {
                        write_projected(&mut values[i * half..(i + 1) * half], &w, e);
                    }
                }
                for (i, e) in normals.iter().enumerate() {
                    g[i] = e.dot(&(p - point));
                }
            }
            ConstraintKind::Trochlea {
                strand,
                point,
                slot,
            } => {
                // the two directions perpendicular to the tangent at u*
                let q = ctx.q[*strand];
                let b = ctx.knots[*strand].basis(ctx.trochlea_u[*slot]);
                let p = b.combine(&b.n, q);
                let t = b.combine(&b.dn, q).normalize();
                let (e1, e2) = perpendiculars(&t);
                if let Some(values) = values {
                    let n = q.len();
                    for (i, e) in [e1, e2].iter().enumerate() {
                        let row = &mut values[i * 3 * n..(i + 1) * 3 * n];
                        row.iter_mut().for_each(|v| *v = 0.0);
                        for k in 0..4 {
                            for axis in 0..3 {
                                row[3 * (b.first + k) + axis] = e[axis] * b.n[k];
                            }
                        }
                    }
                }
                for (i, e) in [e1, e2].iter().enumerate() {
                    g[i] = e.dot(&(p - point));
                }
            }
            ConstraintKind::GlobeLock => {
                if let Some(values) = values {
                    values[..3].iter_mut().for_each(|v| *v = 1.0);
                }
                g.iter_mut().for_each(|x| *x = 0.0);
            }
        }
    }
}

/// Position of a strand point and its weights on the control points it depends on.
// (always inlined: left to itself the compiler called it, returning the point and the
// weights through memory, 2.1k instructions per innervation step)
#[inline(always)]
fn strand_point(ctx: &ConstraintContext<'_>, at: &StrandPoint) -> (Vector3<f64>, Weights) {
    match *at {
        StrandPoint::Ctrl { strand, ctrl } => (
            ctx.q[strand][ctrl],
            Weights {
                w: [1.0, 0.0, 0.0, 0.0],
                len: 1,
            },
        ),
        StrandPoint::Material { strand, basis, .. } => {
            let PointBasis { first, n } = basis;
            let q = &ctx.q[strand][first..first + 4];
            let p = q[0] * n[0] + q[1] * n[1] + q[2] * n[2] + q[3] * n[3];
            (p, Weights { w: n, len: 4 })
        }
    }
}

/// Weights of a strand point on its control points (1 for a control point, 4 for a
/// material point), without allocation.
struct Weights {
    w: [f64; 4],
    len: usize,
}

impl std::ops::Deref for Weights {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.w[..self.len]
    }
}

/// Coefficients of eᵀ·ṗ for a strand point, in the pattern order of
/// [`Constraint::pattern`] (control point major, axis minor).
fn write_projected(values: &mut [f64], w: &[f64], e: &Vector3<f64>) {
    // the pattern is (ctrl0: x, y, z), (ctrl1: x, y, z), ... (one chunk of three a
    // control point: no bounds check per value)
    for (v, wk) in values.chunks_exact_mut(3).zip(w) {
        for axis in 0..3 {
            v[axis] = wk * e[axis];
        }
    }
}

/// Two unit vectors perpendicular to unit `t` and to each other.
pub fn perpendiculars(t: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if t.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = t.cross(&helper).normalize();
    let e2 = t.cross(&e1);
    (e1, e2)
}
