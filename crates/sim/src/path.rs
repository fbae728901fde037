//! Primary-position muscle paths: origin → via point → tangent point → arc on the
//! globe → insertion (paper §2.2.2, DESIGN §3).
//!
//! Reads a muscle's points (SI, orbit frame) and the globe radius; writes a dense
//! polyline with its arc length, from which the strands' rest shapes are fitted. The
//! straight pieces are cut about `spacing` apart (their points lie on the line, so their
//! number does not change the path), the arc on the globe into [`ARC_SEGMENTS`] chords
//! whatever its length: a count that followed the arc's length would change by one as a
//! model parameter moves the via point or the insertion, and the path's length, and
//! everything the model derives from it, would jump there instead of moving smoothly
//! (the fitter differentiates the model by finite differences). The
//! via point is the pulley (recti), the trochlea (SO) or absent (IO, which runs from its
//! origin straight to the globe). The wrap is the shortest path from the last free
//! point to the insertion around the sphere: in the plane through the globe centre, that
//! point and the insertion, the path leaves the point along the tangent to the sphere and
//! follows the great circle to the insertion; if the straight segment does not enter
//! the sphere, there is no arc.

use nalgebra::Vector3;

use crate::error::{Result, SimError};

/// Chords of the arc on the globe, whatever its length (see the module docs). On a 12 mm
/// globe, the 256 chords of a half circle lie at most R·(1 − cos(π/512)) ≈ 0.23 µm inside
/// the sphere, and their total length is 6.3e-6 of the arc short of it (the 0.25 mm
/// chords this replaces: 0.65 µm and 1.8e-5 on any arc); on a 40° arc, 0.03 µm and 3e-7.
pub const ARC_SEGMENTS: usize = 256;

/// A dense primary-position path with cumulative arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct PrimaryPath {
    /// Points from the origin to the insertion \[m\].
    pub points: Vec<Vector3<f64>>,
    /// Cumulative arc length at each point \[m\]; `s[0] = 0`.
    pub s: Vec<f64>,
    /// Arc length at the via point (pulley or trochlea), if any \[m\].
    pub s_via: Option<f64>,
    /// Arc length where the path meets the globe (start of the wrap) \[m\].
    pub s_tangent: f64,
}

impl PrimaryPath {
    /// Builds the path. `spacing` is the target distance between the points of its
    /// straight pieces \[m\]; the arc has [`ARC_SEGMENTS`] chords.
    ///
    /// # Errors
    /// [`SimError::Model`] naming `what` if a point lies inside the globe, the insertion
    /// is not on the globe, or the geometry is degenerate.
    pub fn new(
        what: &str,
        origin: Vector3<f64>,
        via: Option<Vector3<f64>>,
        insertion: Vector3<f64>,
        radius: f64,
        spacing: f64,
    ) -> Result<PrimaryPath> {
        let err = |m: String| SimError::model(what, m);
        if (insertion.norm() - radius).abs() > 1e-6 * radius.max(1e-3) + 1e-9 {
            return Err(err(format!(
                "insertion is {:.4} mm from the globe centre, not on the {:.4} mm sphere",
                insertion.norm() * 1e3,
                radius * 1e3
            )));
        }
        for (name, p) in [("origin", Some(origin)), ("via point", via)] {
            if p.is_some_and(|p| p.norm() <= radius) {
                return Err(err(format!("{name} lies inside the globe")));
            }
        }
        // free segments, then the wrap from the last free point
        let mut points = vec![origin];
        let mut s_via = None;
        let last_free = match via {
            Some(v) => {
                push_segment(&mut points, v, spacing).map_err(err)?;
                s_via = Some(arc_length(&points).last().copied().unwrap_or(0.0));
                v
            }
            None => origin,
        };
        let (tangent, arc) = wrap(last_free, insertion, radius).ok_or_else(|| {
            err("degenerate wrap geometry (via point, centre and insertion aligned)".into())
        })?;
        push_segment(&mut points, tangent, spacing).map_err(err)?;
        let s_tangent = arc_length(&points).last().copied().unwrap_or(0.0);
        for p in arc {
            points.push(p);
        }
        if points.last() != Some(&insertion) {
            push_segment(&mut points, insertion, spacing).map_err(err)?;
        }
        points.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
        let s = arc_length(&points);
        Ok(PrimaryPath {
            points,
            s,
            s_via,
            s_tangent,
        })
    }

    /// Total length \[m\].
    pub fn length(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// Point at arc length `s` (linear interpolation) \[m\].
    pub fn point_at(&self, s: f64) -> Vector3<f64> {
        polyline_point(&self.points, &self.s, s)
    }

    /// The sub-path between arc lengths `a < b`, resampled to include both ends.
    pub fn sub_path(&self, a: f64, b: f64) -> Vec<Vector3<f64>> {
        let mut out = vec![self.point_at(a)];
        for (p, &s) in self.points.iter().zip(&self.s) {
            if s > a + 1e-12 && s < b - 1e-12 {
                out.push(*p);
            }
        }
        out.push(self.point_at(b));
        out
    }
}

/// Most points one straight piece of a path may be cut into: 10⁵ of the model's 0.25 mm
/// spacing are 25 m (a model checks its points against far smaller bounds; this keeps a
/// caller that does not from exhausting the memory).
const MAX_SEGMENT_POINTS: f64 = 1e5;

/// Appends points from the last point of `points` to `to`, about `spacing` apart.
///
/// # Errors
/// A message if the piece is not finite or would take more than [`MAX_SEGMENT_POINTS`].
fn push_segment(
    points: &mut Vec<Vector3<f64>>,
    to: Vector3<f64>,
    spacing: f64,
) -> std::result::Result<(), String> {
    let from = *points.last().unwrap_or(&to);
    let n = ((to - from).norm() / spacing).ceil().max(1.0);
    if !(n.is_finite() && n <= MAX_SEGMENT_POINTS) {
        return Err(format!(
            "a straight piece of {:.4e} mm is more than {MAX_SEGMENT_POINTS:e} points of \
             {:.4} mm",
            (to - from).norm() * 1e3,
            spacing * 1e3
        ));
    }
    let n = n as usize;
    for k in 1..=n {
        points.push(from + (to - from) * (k as f64 / n as f64));
    }
    Ok(())
}

/// The point of a polyline (`points`, at least 2, with their cumulative arc lengths `s`,
/// [`arc_length`]) at arc length `at`, clamped to the polyline (linear interpolation) \[m\].
pub(crate) fn polyline_point(points: &[Vector3<f64>], s: &[f64], at: f64) -> Vector3<f64> {
    let at = at.clamp(0.0, s.last().copied().unwrap_or(0.0));
    let k = s.partition_point(|&x| x < at).clamp(1, s.len() - 1);
    let (s0, s1) = (s[k - 1], s[k]);
    let t = if s1 > s0 { (at - s0) / (s1 - s0) } else { 0.0 };
    points[k - 1] * (1.0 - t) + points[k] * t
}

/// Cumulative arc length of a polyline.
pub(crate) fn arc_length(points: &[Vector3<f64>]) -> Vec<f64> {
    let mut s = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    for (k, p) in points.iter().enumerate() {
        if k > 0 {
            acc += (p - points[k - 1]).norm();
        }
        s.push(acc);
    }
    s
}

/// Tangent point from `v` towards `ins` and the great-circle arc from it to `ins`
/// (excluding the tangent point, including the insertion); `None` if degenerate.
fn wrap(
    v: Vector3<f64>,
    ins: Vector3<f64>,
    radius: f64,
) -> Option<(Vector3<f64>, Vec<Vector3<f64>>)> {
    let d = v.norm();
    let e1 = v / d;
    let i = ins / ins.norm();
    // in-plane unit vector perpendicular to e1, towards the insertion
    let w = i - e1 * i.dot(&e1);
    if w.norm() < 1e-9 {
        // aligned with the centre: straight if the insertion faces the point, else degenerate
        return (i.dot(&e1) > 0.0).then(|| (ins, Vec::new()));
    }
    let e2 = w.normalize();
    let beta = i.dot(&e2).atan2(i.dot(&e1));
    let alpha = (radius / d).clamp(-1.0, 1.0).acos();
    if beta <= alpha {
        // the straight segment stays outside the sphere
        return Some((ins, Vec::new()));
    }
    let on_circle = |theta: f64| radius * (e1 * theta.cos() + e2 * theta.sin());
    let n = ARC_SEGMENTS;
    // the last arc point is the insertion itself, exactly
    let arc = (1..=n)
        .map(|k| {
            if k == n {
                ins
            } else {
                on_circle(alpha + (beta - alpha) * k as f64 / n as f64)
            }
        })
        .collect();
    Some((on_circle(alpha), arc))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const R: f64 = 0.012;

    #[test]
    fn wrapped_path_is_tangent_and_on_the_sphere() {
        // planar case: via point behind, insertion in front
        let via = Vector3::new(0.015, -0.010, 0.0);
        let ins = Vector3::new(R * 0.84, R * (1.0f64 - 0.84 * 0.84).sqrt(), 0.0);
        let p = PrimaryPath::new(
            "test",
            Vector3::new(-0.01, -0.03, 0.0),
            Some(via),
            ins,
            R,
            2e-4,
        )
        .unwrap();
        let t = p.point_at(p.s_tangent);
        assert_relative_eq!(t.norm(), R, max_relative = 1e-9);
        // tangency: the free segment is perpendicular to the radius at the tangent point
        assert!((t - via).normalize().dot(&t.normalize()).abs() < 1e-9);
        // every point after the tangent point is on the sphere, none is inside
        for (q, &s) in p.points.iter().zip(&p.s) {
            assert!(q.norm() >= R * (1.0 - 1e-9));
            if s > p.s_tangent + 1e-9 {
                assert_relative_eq!(q.norm(), R, max_relative = 1e-9);
            }
        }
        // length = free segments + arc, computed independently
        let d = via.norm();
        let alpha = (R / d).acos();
        let beta = via.normalize().dot(&ins.normalize()).acos();
        let expect = (via - Vector3::new(-0.01, -0.03, 0.0)).norm()
            + (d * d - R * R).sqrt()
            + R * (beta - alpha);
        assert_relative_eq!(p.length(), expect, max_relative = 1e-6);
        assert_eq!(p.points.last(), Some(&ins));
    }

    /// The largest |second difference| of a sampled function and the largest |first
    /// difference|.
    fn differences(f: &[f64]) -> (f64, f64) {
        let d1 = f
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        let d2 = f
            .windows(3)
            .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
            .fold(0.0, f64::max);
        (d2, d1)
    }

    /// The path's length moves smoothly with the geometry: the insertion slides 0.6 mm
    /// along the globe in 1 µm steps, so an arc cut every 0.25 mm would have changed its
    /// number of chords twice or three times (each change a jump of the chord sum);
    /// with a fixed number of chords the second differences stay at rounding level.
    #[test]
    fn path_length_is_smooth_in_the_geometry() {
        let via = Vector3::new(0.015, -0.010, 0.0);
        let lengths: Vec<f64> = (0..=600)
            .map(|k| {
                let a = 0.7 + k as f64 * 1e-6 / R;
                let ins = Vector3::new(R * a.cos(), R * a.sin(), 0.0);
                PrimaryPath::new(
                    "t",
                    Vector3::new(-0.01, -0.03, 0.0),
                    Some(via),
                    ins,
                    R,
                    2.5e-4,
                )
                .unwrap()
                .length()
            })
            .collect();
        let (d2, d1) = differences(&lengths);
        // each step adds about 1 µm of arc
        assert!((0.9e-6..1.1e-6).contains(&d1), "{d1:e}");
        assert!(d2 < 1e-14, "second difference {d2:e} m");
    }

    #[test]
    fn no_wrap_when_the_segment_clears_the_globe() {
        let ins = Vector3::new(R, 0.0, 0.0);
        let p = PrimaryPath::new("test", Vector3::new(0.03, 0.0, 0.0), None, ins, R, 1e-3).unwrap();
        assert_relative_eq!(p.length(), 0.03 - R, max_relative = 1e-12);
    }

    #[test]
    fn bad_geometry_is_an_error() {
        let ins = Vector3::new(R, 0.0, 0.0);
        let e = PrimaryPath::new("LR", Vector3::new(0.001, 0.0, 0.0), None, ins, R, 1e-3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("LR") && e.contains("inside"), "{e}");
        let e = PrimaryPath::new("MR", Vector3::new(0.03, 0.0, 0.0), None, ins * 1.1, R, 1e-3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("MR") && e.contains("not on"), "{e}");
        // a point too far to cut into pieces (it ran out of memory)
        let far = Vector3::new(-1e9, -1e9, 0.0);
        let e = PrimaryPath::new("SR", far, None, ins, R, 2.5e-4)
            .unwrap_err()
            .to_string();
        assert!(e.contains("SR") && e.contains("points"), "{e}");
    }

    #[test]
    fn sub_path_and_interpolation() {
        let p = PrimaryPath::new(
            "t",
            Vector3::new(0.0, -0.04, 0.0),
            None,
            Vector3::new(0.0, -R, 0.0),
            R,
            1e-3,
        )
        .unwrap();
        let q = p.sub_path(0.005, 0.010);
        assert_relative_eq!(q[0], Vector3::new(0.0, -0.035, 0.0), epsilon = 1e-12);
        assert_relative_eq!(
            *q.last().unwrap(),
            Vector3::new(0.0, -0.030, 0.0),
            epsilon = 1e-12
        );
    }
}
