//! Numbering of the velocity unknowns, with the attachments that need no constraint rows.
//!
//! The unknowns are Φ = (ω, the free control points' velocities, the SO slide): ω takes
//! scalar indices 0..3, each free control point three consecutive indices (x, y, z). Three
//! kinds of constraint are met *exactly by the numbering* instead of by KKT rows
//! (see [`Constraint::met_by_numbering`]):
//!
//! - a control point fixed to an orbit point (the origins, the SO tendon ends at the
//!   trochlea) has no unknowns: its velocity is zero and it stays where it is;
//! - control points joined to each other (the belly–tendon junctions) share their three
//!   unknowns, so they move as one point. Their forces and masses add into the shared
//!   rows, as the nodes shared by elements do in a finite-element assembly;
//! - a control point attached to a globe-body point r (the insertions) has no unknowns of
//!   its own either: its velocity is q̇ = ω × p = J·ω with p = R·r and J = −\[p\]×, so
//!   everything the step writes for it goes to the ω rows through J (a force f as the
//!   torque Jᵀf = p × f, a band block B with a neighbour b as Jᵀ·B, its own block as
//!   Jᵀ·B·J, a constraint row's coefficients c as p × c), and after the step it is put
//!   at R⁺·r. The row formulation linearises the insertion the same way (its rows hold
//!   ṗ = ω × R·r), so the two differ by the Baumgarte rows' O(h²) drift, not in the
//!   linearisation: neither has the insertion's geometric stiffness ∂(p × f)/∂θ.
//!
//! This is the same physics as the rows (a constraint row with Baumgarte stabilisation
//! keeps such a point where it is to rounding), without 3 unknowns and 3 multipliers per
//! fixed or inserted point and 3 multipliers plus 3 unknowns per joined one: on the
//! default model the KKT matrix shrinks from 507 to 345 rows (`numerics.exact_attachments =
//! false` keeps the rows). What it needs is that the
//! points start exactly where the constraints want them; [`ExactGroups::snap`] puts them
//! there, and the step then keeps them there bit for bit (a shared velocity moves the
//! joined copies identically, a fixed point is never moved, an inserted one is placed
//! from the orientation by the constraint's own formula).

use nalgebra::{UnitQuaternion, Vector3};

use crate::constraint::{Constraint, ConstraintKind, StrandPoint};
use crate::error::{Result, SimError};

/// What carries a control point's velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CtrlDof {
    /// Fixed to an orbit point: no unknowns, zero velocity.
    Fixed,
    /// Three unknowns from this scalar index (x; y and z follow), its own or shared with
    /// the points joined to it.
    Free(usize),
    /// Attached to the globe at body point [`ExactGroups::globe_points`]`[g]`: no unknowns
    /// of its own, velocity ω × R·r, expressed in the ω columns 0..3.
    Globe(usize),
}

impl CtrlDof {
    /// The first column its velocity is expressed in: its own unknowns, ω's (0) for a
    /// globe point, none for a fixed one.
    pub fn column(self) -> Option<usize> {
        match self {
            CtrlDof::Fixed => None,
            CtrlDof::Free(d) => Some(d),
            CtrlDof::Globe(_) => Some(0),
        }
    }

    /// Its own first unknown (`None` for a fixed or a globe point).
    pub fn own(self) -> Option<usize> {
        match self {
            CtrlDof::Free(d) => Some(d),
            _ => None,
        }
    }

    /// The globe point it is attached to, if any.
    pub fn globe(self) -> Option<usize> {
        match self {
            CtrlDof::Globe(g) => Some(g),
            _ => None,
        }
    }
}

/// What a group of control points is attached to.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Anchor {
    /// An orbit point \[m\].
    Orbit(Vector3<f64>),
    /// A globe-body point \[m\].
    Globe(Vector3<f64>),
}

/// Control points grouped by the constraints met by the numbering: every point's group
/// representative (the group's first point in the flat control-point order) and, per
/// representative, the orbit or globe-body point the group is attached to, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactGroups {
    root: Vec<usize>,
    anchor: Vec<Option<Anchor>>,
    /// the globe-body points, in order of their group's representative
    globe_points: Vec<Vector3<f64>>,
    /// per representative: its index in `globe_points`
    globe_index: Vec<Option<usize>>,
}

impl ExactGroups {
    /// Groups `n_ctrl` control points (strand `s` starting at flat index
    /// `ctrl_offset[s]`) by the constraints of `exact`, each of which must be
    /// [met by the numbering](Constraint::met_by_numbering).
    ///
    /// # Errors
    /// [`SimError::Model`] naming the constraint for a point outside its strand, a
    /// constraint that needs rows, a group attached to two different points, two points
    /// of one strand in one group, or two globe-attached points on one strand (whose band
    /// block would need both points' transforms at once; set
    /// `numerics.exact_attachments = false` for such a model).
    pub fn new(n_ctrl: usize, ctrl_offset: &[usize], exact: &[Constraint]) -> Result<Self> {
        let mut parent: Vec<usize> = (0..n_ctrl).collect();
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let flat = |c: &Constraint, p: &StrandPoint| -> Result<usize> {
            let StrandPoint::Ctrl { strand, ctrl } = *p else {
                return Err(SimError::model(&c.name, "not met by the numbering"));
            };
            let end = ctrl_offset.get(strand + 1).copied().unwrap_or(n_ctrl);
            match ctrl_offset.get(strand).map(|o| o + ctrl) {
                Some(i) if i < end => Ok(i),
                _ => Err(SimError::model(
                    &c.name,
                    format!("control point {ctrl} of strand {strand} does not exist"),
                )),
            }
        };
        // the strands each group has a point on (a group may hold one point per strand:
        // two points of one strand sharing unknowns would fold the strand's band onto
        // itself)
        let strand_of = |i: usize| ctrl_offset.partition_point(|&o| o <= i).saturating_sub(1);
        let mut strands: Vec<Vec<usize>> = (0..n_ctrl).map(|i| vec![strand_of(i)]).collect();
        let mut targets = Vec::new();
        for c in exact {
            match &c.kind {
                ConstraintKind::Fixed { at, point } => {
                    targets.push((c, flat(c, at)?, Anchor::Orbit(*point)));
                }
                ConstraintKind::Insertion { at, r_body } => {
                    targets.push((c, flat(c, at)?, Anchor::Globe(*r_body)));
                }
                ConstraintKind::Joint { a, b } => {
                    let (ra, rb) = (
                        find(&mut parent, flat(c, a)?),
                        find(&mut parent, flat(c, b)?),
                    );
                    if ra == rb {
                        continue;
                    }
                    if strands[ra].iter().any(|s| strands[rb].contains(s)) {
                        return Err(SimError::model(
                            &c.name,
                            "joins two control points of one strand (directly or through \
                             other joints)",
                        ));
                    }
                    // the smaller index represents the group
                    let (keep, gone) = (ra.min(rb), ra.max(rb));
                    parent[gone] = keep;
                    let moved = std::mem::take(&mut strands[gone]);
                    strands[keep].extend(moved);
                }
                _ => return Err(SimError::model(&c.name, "not met by the numbering")),
            }
        }
        let root: Vec<usize> = (0..n_ctrl).map(|i| find(&mut parent, i)).collect();
        let mut anchor: Vec<Option<Anchor>> = vec![None; n_ctrl];
        let mut anchored_by: Vec<Option<&str>> = vec![None; n_ctrl];
        for (c, i, point) in targets {
            let r = root[i];
            match anchor[r] {
                Some(p) if p != point => {
                    return Err(SimError::model(
                        &c.name,
                        format!(
                            "attaches a point that {} attaches elsewhere",
                            anchored_by[r].unwrap_or("another constraint")
                        ),
                    ));
                }
                _ => {
                    anchor[r] = Some(point);
                    anchored_by[r] = Some(&c.name);
                }
            }
        }
        let mut globe_points = Vec::new();
        let mut globe_index = vec![None; n_ctrl];
        // (strand, the constraint that put a point of it on the globe)
        let mut globe_strands: Vec<(usize, &str)> = Vec::new();
        for r in 0..n_ctrl {
            if let (true, Some(Anchor::Globe(b))) = (root[r] == r, anchor[r]) {
                let name = anchored_by[r].unwrap_or("an insertion");
                if let Some((s, other)) = globe_strands.iter().find(|(s, _)| strands[r].contains(s))
                {
                    return Err(SimError::model(
                        name,
                        format!(
                            "puts a control point of strand {s} on the globe, which {other} \
                             already does; set numerics.exact_attachments = false for such \
                             a model"
                        ),
                    ));
                }
                globe_strands.extend(strands[r].iter().map(|s| (*s, name)));
                globe_index[r] = Some(globe_points.len());
                globe_points.push(b);
            }
        }
        Ok(Self {
            root,
            anchor,
            globe_points,
            globe_index,
        })
    }

    /// The globe-body points \[m\] that [`CtrlDof::Globe`] indexes.
    pub fn globe_points(&self) -> &[Vector3<f64>] {
        &self.globe_points
    }

    /// What carries every control point's velocity: free points numbered in flat order
    /// from `first` (joined points sharing their group's unknowns); and the number of
    /// scalar unknowns taken.
    pub fn numbering(&self, first: usize) -> (Vec<CtrlDof>, usize) {
        let mut dof = vec![CtrlDof::Fixed; self.root.len()];
        let mut next = first;
        for i in 0..self.root.len() {
            let r = self.root[i];
            dof[i] = match (self.anchor[r], self.globe_index[r]) {
                (Some(Anchor::Orbit(_)), _) => CtrlDof::Fixed,
                (Some(Anchor::Globe(_)), Some(g)) => CtrlDof::Globe(g),
                _ if r == i => {
                    next += 3;
                    CtrlDof::Free(next - 3)
                }
                _ => dof[r],
            };
        }
        (dof, next - first)
    }

    /// Puts the control points `q` (flat order) where the constraints want them, the
    /// globe at `globe_q`: fixed points on their orbit point, globe points on R·r, joined
    /// points on their group representative.
    pub fn snap(&self, q: &mut [Vector3<f64>], globe_q: &UnitQuaternion<f64>) {
        for i in 0..self.root.len().min(q.len()) {
            let r = self.root[i];
            q[i] = match self.anchor[r] {
                Some(Anchor::Orbit(p)) => p,
                Some(Anchor::Globe(b)) => globe_point(globe_q, &b),
                None => q[r],
            };
        }
    }
}

/// The orbit position R·r of globe-body point `r_body` with the globe at `globe_q`: the
/// one formula the insertion's constraint, the snap and the step's placement share, so
/// that a placed point meets its constraint bit for bit.
pub fn globe_point(globe_q: &UnitQuaternion<f64>, r_body: &Vector3<f64>) -> Vector3<f64> {
    globe_q * r_body
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctrl(strand: usize, ctrl: usize) -> StrandPoint {
        StrandPoint::Ctrl { strand, ctrl }
    }

    fn fixed(name: &str, at: StrandPoint, x: f64) -> Constraint {
        Constraint {
            name: name.into(),
            kind: ConstraintKind::Fixed {
                at,
                point: Vector3::new(x, 0.0, 0.0),
            },
        }
    }

    fn joint(name: &str, a: StrandPoint, b: StrandPoint) -> Constraint {
        Constraint {
            name: name.into(),
            kind: ConstraintKind::Joint { a, b },
        }
    }

    /// Three strands of 4 points: strand 0's first point fixed, the ends of strands 0
    /// and 1 joined to the start of strand 2 (a two-layer junction), strand 2's end
    /// fixed through a chain of one joint.
    #[test]
    fn fixed_points_lose_their_unknowns_and_joined_ones_share_them() {
        let exact = [
            fixed("origin", ctrl(0, 0), 1.0),
            joint("junction 0", ctrl(0, 3), ctrl(2, 0)),
            joint("junction 1", ctrl(1, 3), ctrl(2, 0)),
            fixed("end", ctrl(2, 3), 2.0),
        ];
        let g = ExactGroups::new(12, &[0, 4, 8], &exact).unwrap();
        let (dof, n) = g.numbering(3);
        // free: 1, 2, 3 (shared with 7 and 8), 4, 5, 6, 9, 10
        assert_eq!(n, 3 * 8);
        assert_eq!(dof[0], CtrlDof::Fixed);
        assert_eq!(dof[11], CtrlDof::Fixed);
        assert_eq!(dof[1], CtrlDof::Free(3));
        assert_eq!(dof[3], CtrlDof::Free(9));
        assert_eq!((dof[7], dof[8]), (CtrlDof::Free(9), CtrlDof::Free(9)));
        assert_eq!(dof[4], CtrlDof::Free(12));
        assert_eq!(dof[10], CtrlDof::Free(3 + 3 * 7));
        let mut q: Vec<Vector3<f64>> = (0..12).map(|i| Vector3::repeat(i as f64)).collect();
        g.snap(&mut q, &UnitQuaternion::identity());
        assert_eq!(q[0], Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(q[11], Vector3::new(2.0, 0.0, 0.0));
        assert_eq!((q[7], q[8]), (q[3], q[3]));
        assert_eq!(q[3], Vector3::repeat(3.0));
        assert_eq!(q[5], Vector3::repeat(5.0));
    }

    fn insertion(name: &str, at: StrandPoint, r: Vector3<f64>) -> Constraint {
        Constraint {
            name: name.into(),
            kind: ConstraintKind::Insertion { at, r_body: r },
        }
    }

    /// A globe-attached point takes no unknowns and is expressed in ω's columns; a point
    /// joined to it moves with the globe too; the snap puts both at R·r.
    #[test]
    fn globe_points_move_with_the_globe() {
        let r = Vector3::new(0.0, 0.012, 0.001);
        let exact = [
            insertion("insertion", ctrl(0, 3), r),
            joint("junction", ctrl(1, 0), ctrl(0, 3)),
        ];
        let g = ExactGroups::new(8, &[0, 4], &exact).unwrap();
        let (dof, n) = g.numbering(3);
        assert_eq!(n, 3 * 6);
        assert_eq!(g.globe_points(), &[r]);
        assert_eq!((dof[3], dof[4]), (CtrlDof::Globe(0), CtrlDof::Globe(0)));
        assert_eq!(dof[3].column(), Some(0));
        assert_eq!(dof[3].own(), None);
        assert_eq!(dof[0], CtrlDof::Free(3));
        assert_eq!(dof[5], CtrlDof::Free(3 + 3 * 3));
        let turn = UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.2, 0.3));
        let mut q = vec![Vector3::zeros(); 8];
        g.snap(&mut q, &turn);
        assert_eq!(q[3], globe_point(&turn, &r));
        assert_eq!(q[4], q[3]);
        assert!((q[3] - turn * r).norm() == 0.0 && q[3] != r);
        // a second globe point on one strand, and a point both fixed and inserted, are
        // errors naming the constraint
        let two = [
            insertion("ins A", ctrl(0, 3), r),
            insertion("ins B", ctrl(0, 0), r),
        ];
        let e = ExactGroups::new(8, &[0, 4], &two).unwrap_err().to_string();
        assert!(
            e.contains("ins A") && e.contains("ins B") && e.contains("strand 0"),
            "{e}"
        );
        let both = [
            fixed("origin", ctrl(0, 3), 1.0),
            insertion("ins", ctrl(0, 3), r),
        ];
        let e = ExactGroups::new(8, &[0, 4], &both).unwrap_err().to_string();
        assert!(e.contains("ins") && e.contains("elsewhere"), "{e}");
    }

    /// A group fixed to two different points, a missing point and a row constraint are
    /// errors naming the constraint.
    #[test]
    fn contradictions_and_bad_points_are_errors() {
        let exact = [
            fixed("a", ctrl(0, 0), 1.0),
            joint("j", ctrl(0, 0), ctrl(1, 0)),
            fixed("b", ctrl(1, 0), 2.0),
        ];
        let e = ExactGroups::new(8, &[0, 4], &exact)
            .unwrap_err()
            .to_string();
        assert!(e.contains('b') && e.contains("elsewhere"), "{e}");
        let same = [fixed("a", ctrl(0, 0), 1.0), fixed("b", ctrl(0, 0), 1.0)];
        assert!(ExactGroups::new(8, &[0, 4], &same).is_ok());
        let missing = [fixed("far", ctrl(0, 4), 1.0)];
        let e = ExactGroups::new(8, &[0, 4], &missing)
            .unwrap_err()
            .to_string();
        assert!(e.contains("far"), "{e}");
        // two points of one strand in one group, directly or through a third strand
        let same = [joint("self", ctrl(0, 0), ctrl(0, 3))];
        let e = ExactGroups::new(8, &[0, 4], &same).unwrap_err().to_string();
        assert!(e.contains("self") && e.contains("one strand"), "{e}");
        let chain = [
            joint("j1", ctrl(0, 3), ctrl(1, 0)),
            joint("j2", ctrl(1, 0), ctrl(0, 2)),
        ];
        let e = ExactGroups::new(8, &[0, 4], &chain)
            .unwrap_err()
            .to_string();
        assert!(e.contains("j2"), "{e}");
        let lock = [Constraint {
            name: "lock".into(),
            kind: ConstraintKind::GlobeLock,
        }];
        let e = ExactGroups::new(8, &[0, 4], &lock).unwrap_err().to_string();
        assert!(e.contains("lock"), "{e}");
    }
}
