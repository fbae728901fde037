//! Numbering of the velocity unknowns, with the attachments that need no constraint rows.
//!
//! The unknowns are Φ = (ω, the free control points' velocities, the SO slide): ω takes
//! scalar indices 0..3, each free control point three consecutive indices (x, y, z). Two
//! kinds of constraint are met *exactly by the numbering* instead of by KKT rows
//! (see [`Constraint::met_by_numbering`]):
//!
//! - a control point fixed to an orbit point (the origins, the SO tendon ends at the
//!   trochlea) has no unknowns: its velocity is zero and it stays where it is;
//! - control points joined to each other (the belly–tendon junctions) share their three
//!   unknowns, so they move as one point. Their forces and masses add into the shared
//!   rows, as the nodes shared by elements do in a finite-element assembly.
//!
//! This is the same physics as the rows (a constraint row with Baumgarte stabilisation
//! keeps such a point where it is to rounding), without 3 unknowns and 3 multipliers per
//! fixed point and 3 multipliers plus 3 unknowns per joined one: on the default model
//! the KKT matrix shrinks from 499 to 373 rows. What it needs is that the points start
//! exactly where the constraints want them; [`ExactGroups::snap`] puts them there, and the
//! step then keeps them there bit for bit (a shared velocity moves the joined copies
//! identically, a fixed point is never moved).

use nalgebra::Vector3;

use crate::constraint::{Constraint, ConstraintKind, StrandPoint};
use crate::error::{Result, SimError};

/// Control points grouped by the constraints met by the numbering: every point's group
/// representative (the group's first point in the flat control-point order) and, per
/// representative, the orbit point the group is fixed to, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactGroups {
    root: Vec<usize>,
    fixed: Vec<Option<Vector3<f64>>>,
}

impl ExactGroups {
    /// Groups `n_ctrl` control points (strand `s` starting at flat index
    /// `ctrl_offset[s]`) by the constraints of `exact`, each of which must be
    /// [met by the numbering](Constraint::met_by_numbering).
    ///
    /// # Errors
    /// [`SimError::Model`] naming the constraint for a point outside its strand, a
    /// constraint that needs rows, or a group fixed to two different orbit points.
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
                ConstraintKind::Fixed { at, point } => targets.push((c, flat(c, at)?, *point)),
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
        let mut fixed: Vec<Option<Vector3<f64>>> = vec![None; n_ctrl];
        let mut fixed_by: Vec<Option<&str>> = vec![None; n_ctrl];
        for (c, i, point) in targets {
            let r = root[i];
            match fixed[r] {
                Some(p) if p != point => {
                    return Err(SimError::model(
                        &c.name,
                        format!(
                            "fixes a point that {} fixes elsewhere",
                            fixed_by[r].unwrap_or("another constraint")
                        ),
                    ));
                }
                _ => {
                    fixed[r] = Some(point);
                    fixed_by[r] = Some(&c.name);
                }
            }
        }
        Ok(Self { root, fixed })
    }

    /// The first scalar unknown of every control point (`None` for a fixed one), free
    /// points numbered in flat order from `first`, joined points sharing their group's;
    /// and the number of scalar unknowns taken.
    pub fn numbering(&self, first: usize) -> (Vec<Option<usize>>, usize) {
        let mut dof = vec![None; self.root.len()];
        let mut next = first;
        for i in 0..self.root.len() {
            let r = self.root[i];
            if self.fixed[r].is_some() {
                continue;
            }
            if r == i {
                dof[i] = Some(next);
                next += 3;
            } else {
                dof[i] = dof[r];
            }
        }
        (dof, next - first)
    }

    /// Puts the control points `q` (flat order) where the constraints want them: fixed
    /// points on their orbit point, joined points on their group representative.
    pub fn snap(&self, q: &mut [Vector3<f64>]) {
        for i in 0..self.root.len().min(q.len()) {
            let r = self.root[i];
            q[i] = self.fixed[r].unwrap_or(q[r]);
        }
    }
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
        assert_eq!(dof[0], None);
        assert_eq!(dof[11], None);
        assert_eq!(dof[1], Some(3));
        assert_eq!(dof[3], Some(9));
        assert_eq!((dof[7], dof[8]), (Some(9), Some(9)));
        assert_eq!(dof[4], Some(12));
        assert_eq!(dof[10], Some(3 + 3 * 7));
        let mut q: Vec<Vector3<f64>> = (0..12).map(|i| Vector3::repeat(i as f64)).collect();
        g.snap(&mut q);
        assert_eq!(q[0], Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(q[11], Vector3::new(2.0, 0.0, 0.0));
        assert_eq!((q[7], q[8]), (q[3], q[3]));
        assert_eq!(q[3], Vector3::repeat(3.0));
        assert_eq!(q[5], Vector3::repeat(5.0));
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
