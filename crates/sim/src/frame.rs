//! Eye-position coordinates: Fick angles, Listing (rotation-vector) coordinates and
//! Listing's law (DESIGN §1).
//!
//! Frame: right eye, globe-centred, orbit-fixed; x temporal, y anterior (primary line
//! of sight), z superior. Orientation R maps globe-body vectors to the orbit; gaze is
//! R·ŷ. Sign conventions for reporting: horizontal = abduction +, vertical =
//! elevation +, torsion = extorsion +. In this frame abduction is a rotation about −z,
//! elevation about +x, extorsion about +y (right-hand rule).
//!
//! Fick: R = Rz(−h)·Rx(v)·Ry(t) (horizontal about the head-fixed vertical axis first,
//! then vertical about the carried horizontal axis, then torsion about the line of
//! sight). Listing: the rotation vector r = θ·n of R from primary position, reported as
//! (horizontal −r_z, vertical r_x, torsion r_y). Listing's law is r_y = 0.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// Eye position in degrees: horizontal (abduction +), vertical (elevation +), torsion
/// (extorsion +), in one named coordinate system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EyeAngles {
    /// Horizontal, abduction positive \[deg\].
    pub h_deg: f64,
    /// Vertical, elevation positive \[deg\].
    pub v_deg: f64,
    /// Torsion, extorsion positive \[deg\].
    pub t_deg: f64,
}

/// Orientation from Fick angles.
pub fn from_fick(a: EyeAngles) -> UnitQuaternion<f64> {
    let h = a.h_deg.to_radians();
    let v = a.v_deg.to_radians();
    let t = a.t_deg.to_radians();
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -h)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), v)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), t)
}

/// Fick angles of an orientation (valid for |vertical| < 90°).
pub fn to_fick(q: &UnitQuaternion<f64>) -> EyeAngles {
    let r: Rotation3<f64> = q.to_rotation_matrix();
    let g = r * Vector3::y();
    let h = g.x.atan2(g.y);
    let v = g.z.clamp(-1.0, 1.0).asin();
    // remove the horizontal and vertical parts; what is left is Ry(t)
    let hv = Rotation3::from_axis_angle(&Vector3::z_axis(), -h)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), v);
    let m = hv.inverse() * r;
    let t = m[(0, 2)].atan2(m[(0, 0)]);
    EyeAngles {
        h_deg: h.to_degrees(),
        v_deg: v.to_degrees(),
        t_deg: t.to_degrees(),
    }
}

/// Listing (rotation-vector) coordinates of an orientation, in degrees.
pub fn to_listing(q: &UnitQuaternion<f64>) -> EyeAngles {
    let r = q.scaled_axis();
    EyeAngles {
        h_deg: -r.z.to_degrees(),
        v_deg: r.x.to_degrees(),
        t_deg: r.y.to_degrees(),
    }
}

/// Orientation from Listing coordinates (degrees).
pub fn from_listing(a: EyeAngles) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(
        a.v_deg.to_radians(),
        a.t_deg.to_radians(),
        -a.h_deg.to_radians(),
    ))
}

/// Gaze direction (unit vector, orbit frame) for Fick horizontal/vertical angles.
pub fn gaze_from_fick(h_deg: f64, v_deg: f64) -> Vector3<f64> {
    let (h, v) = (h_deg.to_radians(), v_deg.to_radians());
    Vector3::new(v.cos() * h.sin(), v.cos() * h.cos(), v.sin())
}

/// The orientation obeying Listing's law that looks along `gaze`: the rotation from
/// primary position about an axis perpendicular to the primary line of sight.
pub fn listing_orientation(gaze: &Vector3<f64>) -> UnitQuaternion<f64> {
    let y = Vector3::y();
    let g = gaze.normalize();
    UnitQuaternion::rotation_between(&y, &g).unwrap_or_else(UnitQuaternion::identity)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn fick_round_trip() {
        for h in [-30.0, -5.0, 0.0, 12.0, 30.0] {
            for v in [-25.0, 0.0, 20.0] {
                for t in [-8.0, 0.0, 3.0] {
                    let a = to_fick(&from_fick(EyeAngles {
                        h_deg: h,
                        v_deg: v,
                        t_deg: t,
                    }));
                    assert_relative_eq!(a.h_deg, h, epsilon = 1e-10);
                    assert_relative_eq!(a.v_deg, v, epsilon = 1e-10);
                    assert_relative_eq!(a.t_deg, t, epsilon = 1e-10);
                }
            }
        }
    }

    #[test]
    fn signs_follow_the_conventions() {
        // abduction moves the gaze temporally (+x), elevation up (+z)
        let g = from_fick(EyeAngles {
            h_deg: 10.0,
            v_deg: 0.0,
            t_deg: 0.0,
        }) * Vector3::y();
        assert!(g.x > 0.0);
        let g = from_fick(EyeAngles {
            h_deg: 0.0,
            v_deg: 10.0,
            t_deg: 0.0,
        }) * Vector3::y();
        assert!(g.z > 0.0);
        // extorsion moves the top of a right eye temporally (+x)
        let top = from_fick(EyeAngles {
            h_deg: 0.0,
            v_deg: 0.0,
            t_deg: 10.0,
        }) * Vector3::z();
        assert!(top.x > 0.0);
        // gaze formula agrees with the rotation
        let q = from_fick(EyeAngles {
            h_deg: 17.0,
            v_deg: -9.0,
            t_deg: 4.0,
        });
        assert_relative_eq!(
            q * Vector3::y(),
            gaze_from_fick(17.0, -9.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn listing_law_has_zero_listing_torsion_and_false_fick_torsion() {
        let g = gaze_from_fick(20.0, 20.0);
        let q = listing_orientation(&g);
        assert_relative_eq!(q * Vector3::y(), g, epsilon = 1e-12);
        let l = to_listing(&q);
        assert!(l.t_deg.abs() < 1e-10, "{l:?}");
        // in tertiary gaze Listing's law implies a non-zero Fick torsion
        let f = to_fick(&q);
        assert!(f.t_deg.abs() > 1.0, "{f:?}");
        // in secondary gaze (pure horizontal) all coordinate systems agree
        let f = to_fick(&listing_orientation(&gaze_from_fick(25.0, 0.0)));
        assert_relative_eq!(f.h_deg, 25.0, epsilon = 1e-10);
        assert!(f.t_deg.abs() < 1e-10);
        let back = to_listing(&from_listing(EyeAngles {
            h_deg: 7.0,
            v_deg: -3.0,
            t_deg: 1.0,
        }));
        assert_relative_eq!(back.h_deg, 7.0, epsilon = 1e-12);
        assert_relative_eq!(back.t_deg, 1.0, epsilon = 1e-12);
    }
}
