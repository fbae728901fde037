//! The globe: a rigid sphere on a ball-and-socket joint at its centre, suspended by the
//! orbital tissues (paper §2.2.2, DESIGN §3).
//!
//! Reads the globe and tissue sections of a [`ModelSpec`] (converted to SI here, once).
//! The joint leaves 3 rotational DOF; the velocity unknown is the spatial angular
//! velocity ω (orbit frame). The orientation is a unit quaternion advanced by the
//! exponential map (Rodrigues' formula) after each velocity solve. The inertia is that
//! of a solid homogeneous sphere, I = 2/5·m·r² (isotropic, so the gyroscopic term
//! ω × Iω vanishes).
//!
//! The orbital tissue is the S2 per-axis form, written as a potential on the rotation
//! vector θ (Listing coordinates) from primary position,
//! E(θ) = Σ ½k·θᵢ² + ¼k₃·θᵢ⁴, plus a linear damper −b·ω. The spatial torque conjugate
//! to a spatial rotation increment δφ (θ⁺ ≈ θ + J_l⁻¹(θ)·δφ, J_l the left Jacobian of
//! SO(3)) is τ = −J_l⁻ᵀ(θ)·∇E(θ) − b·ω, so the suspension is exactly conservative
//! (the paper's energy test relies on it). Since J_l⁻ᵀ·θ = θ, the linear part is exactly
//! −k·θ; only the cubic part is rotated. Its derivative with respect to δφ, needed by
//! the linearly implicit step, is analytic ([`Globe::tissue_torque`]); the tests check
//! the torque against the energy and the derivative against differences of the torque.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::error::Result;
use crate::spec::ModelSpec;
use crate::units::{DEG, G, GF_MM_PER_DEG, GF_MM_PER_DEG3, GF_MM_S_PER_DEG, MM};

/// Globe and orbital-tissue constants, SI.
#[derive(Debug, Clone, PartialEq)]
pub struct Globe {
    /// Radius \[m\], default 12 mm.
    pub radius: f64,
    /// Mass \[kg\], default 7.5 g.
    pub mass: f64,
    /// Isotropic moment of inertia \[kg·m²\], 2/5·m·r².
    pub inertia: f64,
    /// Linear tissue stiffness k \[N·m/rad\].
    pub k_linear: f64,
    /// Cubic tissue stiffness k₃ \[N·m/rad³\].
    pub k_cubic: f64,
    /// Tissue viscosity b \[N·m·s/rad\].
    pub damping: f64,
}

/// Tissue torque and its derivatives at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TissueTorque {
    /// τ \[N·m\], orbit frame.
    pub torque: Vector3<f64>,
    /// ∂τ/∂δφ for a spatial rotation increment \[N·m/rad\].
    pub d_rotation: Matrix3<f64>,
    /// ∂τ/∂ω \[N·m·s/rad\].
    pub d_omega: Matrix3<f64>,
}

impl Globe {
    /// Converts the spec's globe and tissue sections to SI.
    ///
    /// # Errors
    /// None today beyond what [`ModelSpec::validate`] already checks; the `Result`
    /// keeps the signature of every `from_spec`.
    pub fn from_spec(spec: &ModelSpec) -> Result<Globe> {
        let radius = MM.to_si(spec.globe.radius_mm.value);
        let mass = G.to_si(spec.globe.mass_g.value);
        let t = &spec.orbital_tissue;
        Ok(Globe {
            radius,
            mass,
            inertia: 0.4 * mass * radius * radius,
            k_linear: GF_MM_PER_DEG.to_si(t.k_linear_gf_mm_per_deg.value),
            k_cubic: GF_MM_PER_DEG3.to_si(t.k_cubic_gf_mm_per_deg3.value),
            damping: GF_MM_S_PER_DEG.to_si(t.damping_gf_mm_s_per_deg.value),
        })
    }

    /// Tissue torque at orientation `q` and angular velocity `omega`.
    ///
    /// The elastic part is τ = −J_l⁻ᵀ(θ)·∇V(θ), θ the rotation vector; its stiffness with
    /// respect to a spatial increment δφ (θ → θ + J_l⁻¹·δφ) is analytic:
    ///
    /// ```text
    /// ∂τ/∂δφ = (∂τ/∂θ)·J_l⁻¹,   column k of ∂τ/∂θ = −(∂J_l⁻¹/∂θ_k)ᵀ·∇V − J_l⁻ᵀ·e_k·V_kk,
    /// ∂J_l⁻¹/∂θ_k = −½[e_k]× + (c′(a)/a)·θ_k·[θ]×² + c(a)·([e_k]×[θ]× + [θ]×[e_k]×)
    /// ```
    ///
    /// for J_l⁻¹ = I − ½\[θ\]× + c(a)·\[θ\]×², a = |θ| (see [`left_jacobian_inverse`]).
    /// It replaced central differences, which took six more torque evaluations and
    /// carried rounding of about ε/10⁻⁷ ≈ 1e-9 relative; the experiments' metrics moved
    /// by at most 2e-9 relative.
    pub fn tissue_torque(&self, q: &UnitQuaternion<f64>, omega: &Vector3<f64>) -> TissueTorque {
        let theta = q.scaled_axis();
        let (k1, k3) = (self.k_linear, self.k_cubic);
        let grad = Vector3::from_fn(|i, _| k1 * theta[i] + k3 * theta[i].powi(3));
        let jl_inv = left_jacobian_inverse(&theta);
        // conservative spring torque plus linear damper
        let torque = -(jl_inv.transpose() * grad) - self.damping * omega;
        let a = theta.norm();
        let w = theta.cross_matrix();
        let w2 = w * w;
        let (c, slope) = (jl_inv_coefficient(a), jl_inv_coefficient_slope(a));
        let mut d_theta = Matrix3::zeros();
        for k in 0..3 {
            let ek = Vector3::ith(k, 1.0).cross_matrix();
            let d_jl_inv = -0.5 * ek + (slope * theta[k]) * w2 + c * (ek * w + w * ek);
            let v_kk = k1 + 3.0 * k3 * theta[k] * theta[k];
            let col = -(d_jl_inv.transpose() * grad) - jl_inv.row(k).transpose() * v_kk;
            d_theta.set_column(k, &col);
        }
        let d_rotation = d_theta * jl_inv;
        TissueTorque {
            torque,
            d_rotation,
            d_omega: Matrix3::from_diagonal_element(-self.damping),
        }
    }

    /// Tissue potential energy at `q` \[J\].
    pub fn tissue_energy(&self, q: &UnitQuaternion<f64>) -> f64 {
        let theta = q.scaled_axis();
        theta
            .iter()
            .map(|x| 0.5 * self.k_linear * x * x + 0.25 * self.k_cubic * x.powi(4))
            .sum()
    }

    /// Kinetic energy of the globe \[J\].
    pub fn kinetic_energy(&self, omega: &Vector3<f64>) -> f64 {
        0.5 * self.inertia * omega.norm_squared()
    }

    /// Orbit-frame position of a globe-body point `r_body` \[m\].
    pub fn point(&self, q: &UnitQuaternion<f64>, r_body: &Vector3<f64>) -> Vector3<f64> {
        q * r_body
    }

    /// Velocity of a globe-body point: ω × (R·r_body) \[m/s\].
    pub fn point_velocity(
        &self,
        q: &UnitQuaternion<f64>,
        omega: &Vector3<f64>,
        r_body: &Vector3<f64>,
    ) -> Vector3<f64> {
        omega.cross(&(q * r_body))
    }
}

/// Advances an orientation by a spatial angular velocity over `h` seconds
/// (exponential map, Rodrigues' formula).
pub fn integrate_orientation(
    q: &UnitQuaternion<f64>,
    omega: &Vector3<f64>,
    h: f64,
) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(omega * h) * q
}

/// Inverse of the left Jacobian of SO(3) at rotation vector θ: for a spatial increment
/// δφ, log(exp(δφ)·exp(θ)) ≈ θ + J_l⁻¹(θ)·δφ.
pub fn left_jacobian_inverse(theta: &Vector3<f64>) -> Matrix3<f64> {
    let w = theta.cross_matrix();
    Matrix3::identity() - 0.5 * w + jl_inv_coefficient(theta.norm()) * w * w
}

/// Below this angle c(a) and c′(a)/a are taken from their series (their closed forms
/// cancel as 1/a² and 1/a⁴) \[rad\].
const JL_SERIES_BELOW: f64 = 0.1;

/// c(a) of J_l⁻¹ = I − ½\[θ\]× + c(a)·\[θ\]×², a = |θ|: (1 − (a/2)·cot(a/2))/a², and below
/// [`JL_SERIES_BELOW`] its series 1/12 + a²/720 + a⁴/30240 + a⁶/1209600 (from the series
/// of s·cot s), whose first omitted term is about 2e-15 relative there, as the closed
/// form's cancellation is about 1e-14 (8e-10 at a = 1e-3).
fn jl_inv_coefficient(a: f64) -> f64 {
    if a < JL_SERIES_BELOW {
        let a2 = a * a;
        return 1.0 / 12.0 + a2 * (1.0 / 720.0 + a2 * (1.0 / 30240.0 + a2 / 1209600.0));
    }
    let half = 0.5 * a;
    (1.0 - half / half.tan()) / (a * a)
}

/// c′(a)/a for [`jl_inv_coefficient`]: with f = 1 − s·cot s, s = a/2,
/// c′ = f′/a² − 2f/a³ and f′ = −½·cot s + (a/4)/sin²s. The closed form cancels as
/// 1/a⁴ (about 7e-6 relative at a = 0.01, 7e-10 at 0.1), so below [`JL_SERIES_BELOW`]
/// the derivative of [`jl_inv_coefficient`]'s series, 1/360 + a²/7560 + a⁴/201600, is
/// used, whose first omitted term is about 6e-11 relative there.
fn jl_inv_coefficient_slope(a: f64) -> f64 {
    if a < JL_SERIES_BELOW {
        let a2 = a * a;
        return 1.0 / 360.0 + a2 / 7560.0 + a2 * a2 / 201600.0;
    }
    let s = 0.5 * a;
    let (sin, cos) = s.sin_cos();
    let f = 1.0 - s * cos / sin;
    let df = -0.5 * cos / sin + 0.25 * a / (sin * sin);
    (df / (a * a) - 2.0 * f / (a * a * a)) / a
}

/// Degrees of the orientation angle from primary position (for tolerances and logs).
pub fn angle_from_primary_deg(q: &UnitQuaternion<f64>) -> f64 {
    DEG.from_si(q.angle())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn globe() -> Globe {
        let text = include_str!("../../../datasets/orbit/human_right.toml");
        let spec = ModelSpec::parse(std::path::Path::new("human_right.toml"), text).unwrap();
        Globe::from_spec(&spec).unwrap()
    }

    #[test]
    fn constants_in_si() {
        let g = globe();
        assert_relative_eq!(g.radius, 0.012);
        assert_relative_eq!(g.inertia, 4.32e-7, max_relative = 1e-3); // S2: 4.32e-7 kg m^2
        assert_relative_eq!(g.k_linear, 2.225e-3, max_relative = 1e-3); // S2
        assert_relative_eq!(g.damping, 2.0e-3, max_relative = 1e-3); // S2
    }

    /// The damping derivative against central differences in ω (the rotational one:
    /// the next test).
    #[test]
    fn damping_derivative_matches_finite_differences() {
        let g = globe();
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.1, 0.4));
        let w = Vector3::new(1.0, -2.0, 0.5);
        let t0 = g.tissue_torque(&q, &w);
        let eps = 1e-6;
        for j in 0..3 {
            let mut d = Vector3::zeros();
            d[j] = eps;
            let wp = w + d;
            let wm = w - d;
            let fd =
                (g.tissue_torque(&q, &wp).torque - g.tissue_torque(&q, &wm).torque) / (2.0 * eps);
            assert_relative_eq!(
                fd,
                t0.d_omega.column(j).into_owned(),
                max_relative = 1e-6,
                epsilon = 1e-12
            );
        }
    }

    /// The analytic rotational stiffness against central differences of the torque at
    /// orientations from primary position (θ = 0, where J_l⁻¹ takes its limit) to
    /// 1.2 rad. Below a = 0.1 the c′(a)/a term is beneath the differences' resolution
    /// (it enters as about k₃·a⁶/360), so the slope is checked on its own: against
    /// differences of c(a) from 0.1 rad up, against its closed form at the switch, and
    /// in the series branch against values of c′(a)/a computed with mpmath at 50
    /// digits (differentiating (1 − (a/2)·cot(a/2))/a²).
    #[test]
    fn rotational_stiffness_matches_differences_at_every_angle() {
        let g = globe();
        let w = Vector3::new(0.3, -0.2, 0.1);
        for theta in [
            Vector3::zeros(),
            Vector3::new(2e-7, -1e-7, 3e-7),
            Vector3::new(3e-3, 1e-3, -2e-3),
            Vector3::new(0.008, -0.004, 0.003),
            Vector3::new(0.05, -0.03, 0.02),
            Vector3::new(0.2, 0.1, -0.05),
            Vector3::new(0.3, -0.1, 0.4),
            Vector3::new(-0.5, 0.9, 0.6),
        ] {
            let q = UnitQuaternion::from_scaled_axis(theta);
            let k = g.tissue_torque(&q, &w).d_rotation;
            let eps = 1e-6;
            for j in 0..3 {
                let mut d = Vector3::zeros();
                d[j] = eps;
                let tp = g
                    .tissue_torque(&integrate_orientation(&q, &d, 1.0), &w)
                    .torque;
                let tm = g
                    .tissue_torque(&integrate_orientation(&q, &(-d), 1.0), &w)
                    .torque;
                let fd = (tp - tm) / (2.0 * eps);
                let scale = k.abs().max();
                assert!(
                    (fd - k.column(j)).abs().max() < 1e-7 * scale,
                    "θ = {theta:?}, column {j}: {fd:?} vs {:?}",
                    k.column(j)
                );
            }
        }
        // (c itself cancels below a ≈ 0.1, which differences of it would amplify)
        for a in [0.1, 0.3, 1.0, 2.0] {
            let h = 1e-3 * a;
            let dc = (jl_inv_coefficient(a + h) - jl_inv_coefficient(a - h)) / (2.0 * h);
            let slope = jl_inv_coefficient_slope(a);
            assert!(
                (dc / a - slope).abs() < 1e-5 * slope,
                "a = {a}: {} vs {slope}",
                dc / a
            );
        }
        // the series branch against 50-digit values rounded to f64 (mpmath 1.3.0:
        // mp.dps = 50, c(a) = (1 − (a/2)·cot(a/2))/a² and diff(c, a) / a): (a, c, c′/a)
        for (a, c_exact, slope_exact) in [
            (0.001, 0.083_333_334_722_222_26, 0.002_777_777_910_052_915),
            (0.01, 0.083_333_472_222_552_91, 0.002_777_791_005_340_609),
            (0.05, 0.083_336_805_762_248_37, 0.002_778_108_496_613_06),
            (0.09, 0.083_344_585_503_415_63, 0.002_778_849_531_884_416),
        ] {
            let (c, slope) = (jl_inv_coefficient(a), jl_inv_coefficient_slope(a));
            assert!(
                (c - c_exact).abs() < 1e-15 * c_exact,
                "a = {a}: {c} vs {c_exact}"
            );
            assert!(
                (slope - slope_exact).abs() < 1e-10 * slope_exact,
                "a = {a}: {slope} vs {slope_exact}"
            );
        }
        // the series and the closed forms meet at the switch (the float just below it)
        let at = JL_SERIES_BELOW;
        let below = f64::from_bits(at.to_bits() - 1);
        let (c0, c1) = (jl_inv_coefficient(below), jl_inv_coefficient(at));
        assert!((c0 - c1).abs() < 1e-13 * c1, "{c0} vs {c1}");
        let (s0, s1) = (
            jl_inv_coefficient_slope(below),
            jl_inv_coefficient_slope(at),
        );
        assert!((s0 - s1).abs() < 1e-8 * s1, "{s0} vs {s1}");
    }

    #[test]
    fn torque_is_minus_gradient_of_energy() {
        let g = globe();
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(-0.2, 0.05, 0.3));
        let tau = g.tissue_torque(&q, &Vector3::zeros()).torque;
        let eps = 1e-6;
        for j in 0..3 {
            let mut d = Vector3::zeros();
            d[j] = eps;
            let ep = g.tissue_energy(&integrate_orientation(&q, &d, 1.0));
            let em = g.tissue_energy(&integrate_orientation(&q, &(-d), 1.0));
            assert_relative_eq!(-(ep - em) / (2.0 * eps), tau[j], max_relative = 1e-6);
        }
    }

    #[test]
    fn rodrigues_update_rotates_points_consistently() {
        let g = globe();
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.1, 0.2, -0.3));
        let w = Vector3::new(0.0, 0.0, 2.0);
        let r = Vector3::new(0.0, g.radius, 0.0);
        let h = 1e-6;
        let p1 = g.point(&integrate_orientation(&q, &w, h), &r);
        let v = (p1 - g.point(&q, &r)) / h;
        assert_relative_eq!(
            v,
            g.point_velocity(&q, &w, &r),
            max_relative = 1e-5,
            epsilon = 1e-9
        );
        assert!((integrate_orientation(&q, &w, 0.5).norm() - 1.0).abs() < 1e-14);
    }
}
