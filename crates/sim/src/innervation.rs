//! The innervation solver: per-step activations that make the globe follow a target
//! angular velocity (paper Eq. 4–6, DESIGN §5).
//!
//! Reads the velocity Jacobian of one step, H_x (the globe angular velocity ω⁺ per unit
//! activation of each muscle, one column per muscle in [`MuscleName::ALL`] order) and the
//! passive velocity v_f (ω⁺ with a = 0), both computed by the caller from the step's
//! factorisation, and writes the six activations. It solves
//!
//! ```text
//! min_a  w_x ‖H_x a + v_f − v_x‖² + w_a ‖a‖²     s.t.  l_i ≤ a_i ≤ 1
//! ```
//!
//! with l_i from [`lower_bounds`] (paper Eq. 5–6) and v_x from [`target_velocity`]. When the
//! experiment gives activation (or deactivation) time constants, [`activation_bounds`]
//! narrows the box to what first-order activation dynamics reach in one step, and the QP's
//! answer is then the activation its chosen excitation produces; the shipped experiments
//! bound the rise (τ_a = 5 ms), which fast saccades need (with it, and the saccades'
//! 0.5 ms step, no point of a random sample of the fit box diverged: datasets/experiments).
//! Prescribed muscles (the saccade experiment drives LR) are fixed by l_i = u_i = value,
//! so the QP keeps its 6×6 shape and preallocated buffers and never moves them.
//!
//! Solver: [`boxqp::solve`], an exact projected-Newton box QP warm-started from the
//! previous step's activations. It is preferred over clarabel (which the tests use as an
//! oracle) because an interior-point solver stops at a 1e-5-level distance from active
//! bounds; the fitter's finite-difference gradients would see that wobble as noise,
//! whereas the projected-Newton answer sits exactly on its bounds (rust-stack.md §4.1).
//! It is also about 100× faster.
//!
//! [`MuscleName::ALL`]: crate::spec::MuscleName::ALL

use nalgebra::{Matrix3x6, UnitQuaternion, Vector3};

use crate::boxqp;
use crate::error::{Result, SimError};
use crate::experiment::InnervationSettings;
use crate::frame;
use crate::units::DEG_S;

/// What one innervation solve did.
#[derive(Debug, Clone, PartialEq)]
pub struct QpReport {
    /// Projected-Newton iterations taken.
    pub iterations: usize,
    /// Largest |gradient| over the free variables at the end \[rad²/s²\].
    pub kkt_residual: f64,
    /// Objective value w_x ‖H_x a + v_f − v_x‖² + w_a ‖a‖² at the solution \[rad²/s²\].
    pub objective: f64,
    /// Number of muscles at a bound (prescribed muscles included).
    pub active: usize,
}

/// The innervation QP with its preallocated 6×6 buffers (DESIGN §5).
#[derive(Debug, Clone)]
pub struct InnervationQp {
    /// Weight of the velocity-tracking term w_x \[1\].
    w_velocity: f64,
    /// Weight of the activation term w_a \[1\].
    w_activation: f64,
    /// Hessian P = 2 (w_x H_xᵀH_x + w_a I), by columns (`p[j][i]` = P_ij).
    p: [[f64; 6]; 6],
    /// Linear term q = 2 w_x H_xᵀ (v_f − v_x).
    q: [f64; 6],
    /// Lower bounds.
    l: [f64; 6],
    /// Upper bounds.
    u: [f64; 6],
    /// Iterate, warm start in and solution out.
    x: [f64; 6],
}

impl InnervationQp {
    /// Builds the solver from the experiment's innervation settings.
    ///
    /// # Errors
    /// [`SimError::Model`] if w_x is negative or w_a is not positive (P must be positive
    /// definite), or either is not finite.
    pub fn new(settings: &InnervationSettings) -> Result<InnervationQp> {
        let (wx, wa) = (settings.w_velocity, settings.w_activation);
        if !(wx.is_finite() && wx >= 0.0 && wa.is_finite() && wa > 0.0) {
            return Err(SimError::model(
                "innervation QP",
                format!("need w_velocity >= 0 and w_activation > 0, got {wx:?} and {wa:?}"),
            ));
        }
        Ok(InnervationQp {
            w_velocity: wx,
            w_activation: wa,
            p: [[0.0; 6]; 6],
            q: [0.0; 6],
            l: [0.0; 6],
            u: [1.0; 6],
            x: [0.0; 6],
        })
    }

    /// Solves for the six activations, warm-started from `warm`, which receives the
    /// solution.
    ///
    /// `h_x` is the globe angular velocity per unit activation, one column per muscle in
    /// [`MuscleName::ALL`](crate::spec::MuscleName::ALL) order \[rad/s\]; `v_f` is the
    /// angular velocity with all activations zero \[rad/s\]; `v_x` the target
    /// \[rad/s\]; `lower` and `upper` the bounds, from [`lower_bounds`] and 1, or from
    /// [`activation_bounds`] \[1\]. A muscle with `prescribed[i] = Some(value)` gets
    /// l_i = u_i = value and comes back exactly equal to `value` (it is not clamped to
    /// \[0, 1\] or to the bounds).
    ///
    /// # Errors
    /// [`SimError::Model`] for non-finite input, bounds outside 0 ≤ l ≤ u ≤ 1, or a
    /// failed box-QP solve.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        h_x: &Matrix3x6<f64>,
        v_f: &Vector3<f64>,
        v_x: &Vector3<f64>,
        lower: &[f64; 6],
        upper: &[f64; 6],
        prescribed: &[Option<f64>; 6],
        warm: &mut [f64; 6],
    ) -> Result<QpReport> {
        let err = |m: String| SimError::model("innervation QP", m);
        if !(h_x
            .iter()
            .chain(v_f.iter())
            .chain(v_x.iter())
            .all(|v| v.is_finite()))
        {
            return Err(err("non-finite H_x, v_f or v_x".into()));
        }
        let (wx, wa) = (self.w_velocity, self.w_activation);
        let r = v_f - v_x;

        // P = 2 (w_x HᵀH + w_a I), q = 2 w_x Hᵀ r
        let hth = h_x.transpose() * h_x;
        let htr = h_x.transpose() * r;
        for j in 0..6 {
            for i in 0..6 {
                self.p[j][i] = 2.0 * wx * hth[(i, j)];
            }
            self.p[j][j] += 2.0 * wa;
            self.q[j] = 2.0 * wx * htr[j];
        }

        // bounds: [lower, upper], or a single point for a prescribed muscle
        for i in 0..6 {
            match prescribed[i] {
                Some(value) => {
                    if !value.is_finite() {
                        return Err(err(format!("prescribed activation {i} is {value:?}")));
                    }
                    self.l[i] = value;
                    self.u[i] = value;
                }
                None => {
                    let (l, u) = (lower[i], upper[i]);
                    // (negated, so that a NaN fails too)
                    if !(l.is_finite() && u.is_finite() && 0.0 <= l && l <= u && u <= 1.0) {
                        return Err(err(format!(
                            "bounds of activation {i} are [{l}, {u}], not in 0 <= l <= u <= 1"
                        )));
                    }
                    self.l[i] = l;
                    self.u[i] = u;
                }
            }
            self.x[i] = warm[i];
        }

        // exact box QP, warm-started
        let rep = boxqp::solve_fixed(&self.p, &self.q, &self.l, &self.u, &mut self.x)?;
        *warm = self.x;
        let active = (0..6)
            .filter(|&i| self.x[i] <= self.l[i] || self.x[i] >= self.u[i])
            .count();
        let a = nalgebra::Vector6::from_column_slice(warm);
        let objective = wx * (h_x * a + r).norm_squared() + wa * a.norm_squared();
        Ok(QpReport {
            iterations: rep.iterations,
            kkt_residual: rep.kkt_residual,
            objective,
            active,
        })
    }
}

/// Lower activation bounds l_i = a0 · c_v · c_p (paper Eq. 5–6, DESIGN §5), in
/// [`MuscleName::ALL`](crate::spec::MuscleName::ALL) order.
///
/// `h_rate_deg_s` and `v_rate_deg_s` are the eye's horizontal (abduction +) and vertical
/// (elevation +) velocities \[deg/s\]; `h_deg` and `v_deg` its Fick position \[deg\].
///
/// Reading of Eq. 5–6: c_v = max(0, (v_max − v)/v_max) and c_p = max(0, (p_max − p)/p_max),
/// where v and p are the signed components of velocity and position along the muscle's OFF
/// direction, the direction opposite to its action: adduction for LR, abduction for MR,
/// depression for SR and IO, elevation for IR and SO. A negative component means moving
/// toward (or being in) the muscle's ON direction; c_v and c_p would then exceed 1, so both
/// are clamped to at most 1 and the bound never exceeds a0. With this reading an
/// antagonist's bound vanishes in an OFF-direction saccade faster than v_max, and in an
/// eccentric OFF position beyond p_max, so it can switch off as paper §2.3 says it should.
pub fn lower_bounds(
    settings: &InnervationSettings,
    h_rate_deg_s: f64,
    v_rate_deg_s: f64,
    h_deg: f64,
    v_deg: f64,
) -> [f64; 6] {
    let (vm, pm) = (settings.v_max_deg_s, settings.p_max_deg);
    let c = |x: f64, max: f64| ((max - x) / max).clamp(0.0, 1.0);
    // sign of each muscle's OFF direction along (horizontal, vertical): LR, MR, SR, IR, SO, IO
    const OFF: [(f64, f64); 6] = [
        (-1.0, 0.0),
        (1.0, 0.0),
        (0.0, -1.0),
        (0.0, 1.0),
        (0.0, 1.0),
        (0.0, -1.0),
    ];
    OFF.map(|(sh, sv)| {
        let v = sh * h_rate_deg_s + sv * v_rate_deg_s;
        let p = sh * h_deg + sv * v_deg;
        settings.a0 * c(v, vm) * c(p, pm)
    })
}

/// [`lower_bounds`] from the globe's orientation and orbit-frame angular velocity
/// \[rad/s\]: position in Fick angles, velocity as (−ω_z, ω_x), the horizontal and vertical
/// rates at primary position (abduction is a rotation about −z, elevation about +x).
pub fn lower_bounds_at(
    settings: &InnervationSettings,
    orientation: &UnitQuaternion<f64>,
    omega: &Vector3<f64>,
) -> [f64; 6] {
    let fick = frame::to_fick(orientation);
    lower_bounds(
        settings,
        DEG_S.from_si(-omega.z),
        DEG_S.from_si(omega.x),
        fick.h_deg,
        fick.v_deg,
    )
}

/// The step's activation bounds: `lower` (from [`lower_bounds_at`]) and 1, narrowed, when
/// the settings give activation or deactivation time constants, to what first-order
/// activation dynamics can reach in one step of `h` \[s\] from the `previous` step's
/// activations.
///
/// With ȧ = (u − a)/τ and the excitation u ∈ \[0, 1\] held over the step, τ = τ_a while
/// a rises (u > a) and τ_d while it falls, a⁺ = u + (a − u)·e^(−h/τ) exactly, increasing
/// in u; so a⁺ ∈ \[a·e^(−h/τ_d), 1 − (1 − a)·e^(−h/τ_a)\], and the QP's choice of a⁺ in that
/// interval is a choice of u. A missing τ_d makes the lower end 0, a missing τ_a the upper
/// end 1 (an instant change). The lower bound is the larger of the tonic one and the
/// decay, but never above the reachable upper end: a muscle below its tonic floor rises
/// to it as fast as its dynamics allow. Without either τ the bounds are \[`lower`, 1\]
/// (paper Eq. 4–6).
///
/// Why the shipped experiments bound the rise: without it, a 30° saccade at a stiff
/// tendon (1198 MPa) and strong muscles (`fl_active_force_scale` 2) had the QP jump SO
/// from 0.05 to 0.64 in one 1 ms step once LR saturated, and diverged two steps later,
/// while the step still lagged the active stiffness and damping by one step. The step
/// now linearises the active force at the top of this box ([`crate::track::track`]), so
/// a rise adds numerical damping instead of explicit stiffness (on the ascending limb of
/// the force–length curve, where the default model works); that took the divergent
/// runs of a random strong-muscle sample at 1 ms without the bound from 14 of 137 to 4
/// (`datasets/experiments/README.md`). With the bound (τ_a = 5 ms) and 1 ms steps 1 of
/// 277 still diverged, so the shipped saccades also take 0.5 ms steps (none of 277).
/// The shipped experiments keep the paper's instant switch-off: a fall leaves M̃
/// linearised above the applied activation, which is stable.
pub fn activation_bounds(
    settings: &InnervationSettings,
    lower: &[f64; 6],
    previous: &[f64; 6],
    h: f64,
) -> ([f64; 6], [f64; 6]) {
    let keep = |tau: Option<f64>| tau.map_or(0.0, |tau| (-h / tau).exp());
    let (rise, fall) = (
        keep(settings.activation_time_constant_s),
        keep(settings.deactivation_time_constant_s),
    );
    let previous = previous.map(|a| a.clamp(0.0, 1.0));
    let upper = previous.map(|a| 1.0 - (1.0 - a) * rise);
    let lower = std::array::from_fn(|i| lower[i].max(previous[i] * fall).min(upper[i]));
    (lower, upper)
}

/// Target globe angular velocity v_x \[rad/s\] (DESIGN §5): the desired angular velocity
/// plus `gain_per_s` \[1/s\] times the spatial orientation error, the rotation vector
/// \[rad\] of desired · current⁻¹ (orbit frame, shortest rotation), so a pure error e
/// decays as ė = −gain · e.
pub fn target_velocity(
    current: &UnitQuaternion<f64>,
    desired: &UnitQuaternion<f64>,
    desired_omega: &Vector3<f64>,
    gain_per_s: f64,
) -> Vector3<f64> {
    let error = (desired * current.inverse()).scaled_axis();
    desired_omega + gain_per_s * error
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::MuscleName;
    use crate::units::DEG;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };
    use nalgebra::{DMatrix, DVector};
    use std::time::{Duration, Instant};

    fn rad(deg: f64) -> f64 {
        DEG.to_si(deg)
    }

    struct XorShift(u64);
    impl XorShift {
        /// Uniform in [−1, 1).
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    fn settings() -> InnervationSettings {
        InnervationSettings {
            w_velocity: 1.0,
            w_activation: 1e-3,
            a0: 0.05,
            v_max_deg_s: 20.0,
            p_max_deg: 30.0,
            feedback_gain_per_s: 20.0,
            activation_time_constant_s: None,
            deactivation_time_constant_s: None,
        }
    }

    /// H_x with the structure of six pulling directions: LR/MR about ∓z, SR/IR about ±x
    /// with some torsion, SO/IO about ∓x with more torsion, perturbed and scaled.
    fn random_h(r: &mut XorShift) -> Matrix3x6<f64> {
        let axes = [
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, -0.3, 0.1),
            Vector3::new(-1.0, 0.3, 0.1),
            Vector3::new(-0.6, -0.8, 0.2),
            Vector3::new(0.6, 0.8, 0.2),
        ];
        let mut h = Matrix3x6::zeros();
        for (j, a) in axes.iter().enumerate() {
            let d = (a + 0.2 * Vector3::new(r.next(), r.next(), r.next())).normalize();
            let k = 10.0 * (1.0 + 0.5 * r.next());
            h.set_column(j, &(k * d));
        }
        h
    }

    fn objective(h: &Matrix3x6<f64>, r: &Vector3<f64>, a: &[f64; 6], wx: f64, wa: f64) -> f64 {
        let av = nalgebra::Vector6::from_column_slice(a);
        wx * (h * av + r).norm_squared() + wa * av.norm_squared()
    }

    /// The boxqp answer is feasible, satisfies the KKT conditions, and matches clarabel
    /// (built once, updated in place) with an objective no worse, all against the
    /// problem assembled in the test from H, v_f and v_x (checking against the solver's
    /// own P and q would let a wrong assembly through: a 10× activation penalty did).
    #[test]
    fn matches_clarabel_on_random_instances() {
        let s = settings();
        let mut qp = InnervationQp::new(&s).unwrap();
        let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);

        // clarabel problem: ½aᵀPa + qᵀa, A = [−I; I], b = [−l; 1]
        let colptr: Vec<usize> = (0..=6).map(|j| j * (j + 1) / 2).collect();
        let rowval: Vec<usize> = (0..6).flat_map(|j| 0..=j).collect();
        let p_csc = CscMatrix::new(6, 6, colptr, rowval, vec![1.0; 21]);
        let a_csc = CscMatrix::new(
            12,
            6,
            (0..=6).map(|j| 2 * j).collect(),
            (0..6).flat_map(|j| [j, 6 + j]).collect(),
            (0..6).flat_map(|_| [-1.0, 1.0]).collect(),
        );
        let mut b = vec![0.0; 12];
        b[6..].fill(1.0);
        let cones = [SupportedConeT::NonnegativeConeT(12)];
        // two oracles: clarabel's default tolerances (timed) and tight ones (compared)
        let build = |tol: Option<f64>| {
            let mut cs = DefaultSettingsBuilder::default();
            cs.verbose(false)
                .presolve_enable(false)
                .input_sparse_dropzeros(false);
            if let Some(t) = tol {
                cs.tol_gap_abs(t).tol_gap_rel(t).tol_feas(t).tol_ktratio(t);
            }
            let cs = cs.build().unwrap();
            DefaultSolver::new(&p_csc, &[0.0; 6], &a_csc, &b, &cones, cs).unwrap()
        };
        let mut default = build(None);
        let mut oracle = build(Some(1e-12));
        let mut max_da_default = 0.0f64;
        let (mut max_da, mut max_df, mut min_df) = (0.0f64, f64::NEG_INFINITY, f64::INFINITY);
        let (mut t_box, mut t_cl) = (Duration::ZERO, Duration::ZERO);
        let mut warm = [0.0; 6];
        let mut n_active = 0;
        let n = 200;
        for _ in 0..n {
            let h = random_h(&mut rng);
            let v_f = 2.0 * Vector3::new(rng.next(), rng.next(), rng.next());
            let v_x = 5.0 * Vector3::new(rng.next(), rng.next(), rng.next());
            let lower: [f64; 6] = std::array::from_fn(|_| 0.05 * (rng.next() + 1.0));
            let t0 = Instant::now();
            let rep = qp
                .solve(&h, &v_f, &v_x, &lower, &[1.0; 6], &[None; 6], &mut warm)
                .unwrap();
            t_box += t0.elapsed();
            n_active += rep.active;

            // (a) bounds
            for i in 0..6 {
                assert!(
                    warm[i] >= lower[i] && warm[i] <= 1.0,
                    "bound {i}: {}",
                    warm[i]
                );
            }
            // the problem, assembled here from H, v_f and v_x (not read back from the
            // solver, whose assembly is what is under test): the objective
            // w_x‖H a + r‖² + w_a‖a‖², r = v_f − v_x, is ½aᵀPa + qᵀa + const with
            // P = 2(w_x HᵀH + w_a I) and q = 2 w_x Hᵀr
            let r = v_f - v_x;
            let p_own = DMatrix::from_fn(6, 6, |i, j| {
                let ridge = if i == j { s.w_activation } else { 0.0 };
                2.0 * (s.w_velocity * h.column(i).dot(&h.column(j)) + ridge)
            });
            let q_own = DVector::from_fn(6, |i, _| 2.0 * s.w_velocity * h.column(i).dot(&r));
            // (b) kkt, relative to the size of the gradient's terms
            let g = &p_own * DVector::from_column_slice(&warm) + &q_own;
            let scale = 1.0 + p_own.amax() + q_own.amax();
            for i in 0..6 {
                let gi = g[i] / scale;
                if warm[i] == lower[i] {
                    assert!(gi >= -1e-9, "lower-bound gradient {i}: {gi}");
                } else if warm[i] == 1.0 {
                    assert!(gi <= 1e-9, "upper-bound gradient {i}: {gi}");
                } else {
                    assert!(gi.abs() <= 1e-9, "free gradient {i}: {gi}");
                }
            }

            // (c) clarabel, updated in place
            let q_vec: Vec<f64> = q_own.as_slice().to_vec();
            let p_nz: Vec<f64> = (0..6)
                .flat_map(|j| (0..=j).map(move |i| (i, j)))
                .map(|(i, j)| p_own[(i, j)])
                .collect();
            for i in 0..6 {
                b[i] = -lower[i];
            }
            let t0 = Instant::now();
            default.update_P(&p_nz).unwrap();
            default.update_q(&q_vec).unwrap();
            default.update_b(&b).unwrap();
            default.solve();
            t_cl += t0.elapsed();
            assert_eq!(default.solution.status, SolverStatus::Solved);
            for (w, x) in warm.iter().zip(&default.solution.x) {
                max_da_default = max_da_default.max((w - x).abs());
            }
            oracle.update_P(&p_nz).unwrap();
            oracle.update_q(&q_vec).unwrap();
            oracle.update_b(&b).unwrap();
            oracle.solve();
            assert!(
                matches!(
                    oracle.solution.status,
                    SolverStatus::Solved | SolverStatus::AlmostSolved
                ),
                "{:?}",
                oracle.solution.status
            );
            let xc: [f64; 6] = std::array::from_fn(|i| oracle.solution.x[i]);
            let fb = objective(&h, &r, &warm, s.w_velocity, s.w_activation);
            let fc = objective(&h, &r, &xc, s.w_velocity, s.w_activation);
            assert!((fb - rep.objective).abs() <= 1e-12 * (1.0 + fb));
            for i in 0..6 {
                max_da = max_da.max((warm[i] - xc[i]).abs());
            }
            max_df = max_df.max(fb - fc);
            min_df = min_df.min(fb - fc);
            assert!(fb <= fc + 1e-10, "boxqp objective {fb} > clarabel {fc}");
        }
        println!(
            "innervation QP vs clarabel over {n} instances: max |Δa| = {max_da:.3e} \
             (clarabel at default tolerances: {max_da_default:.3e}), \
             f_box − f_clarabel in [{min_df:.3e}, {max_df:.3e}], mean active bounds {:.2}; \
             rough time per solve: boxqp {:.2} µs, clarabel (update_*+solve) {:.2} µs",
            n_active as f64 / n as f64,
            t_box.as_secs_f64() * 1e6 / n as f64,
            t_cl.as_secs_f64() * 1e6 / n as f64,
        );
        assert!(max_da <= 1e-5, "max |Δa| = {max_da}");
    }

    /// A prescribed muscle comes back exactly at its value, whatever the target wants.
    #[test]
    fn prescribed_muscle_is_not_changed() {
        let s = settings();
        let mut qp = InnervationQp::new(&s).unwrap();
        let mut rng = XorShift(42);
        let lr = MuscleName::ALL[0].index();
        for value in [0.0, 0.013, 0.37, 1.0] {
            let h = random_h(&mut rng);
            let v_f = Vector3::new(rng.next(), rng.next(), rng.next());
            // a target that wants LR far from `value`
            let v_x = h.column(lr) * (1.0 - value) * 3.0;
            let mut prescribed = [None; 6];
            prescribed[lr] = Some(value);
            let mut warm = [0.5; 6];
            qp.solve(
                &h,
                &v_f,
                &v_x,
                &[0.05; 6],
                &[1.0; 6],
                &prescribed,
                &mut warm,
            )
            .unwrap();
            assert_eq!(warm[lr], value);
            for (i, a) in warm.iter().enumerate() {
                if i != lr {
                    assert!((0.05..=1.0).contains(a));
                }
            }
        }
    }

    /// Bad weights and bad bounds are errors, not panics.
    #[test]
    fn rejects_bad_input() {
        let mut s = settings();
        s.w_activation = 0.0;
        assert!(InnervationQp::new(&s).is_err());
        let mut qp = InnervationQp::new(&settings()).unwrap();
        let h = Matrix3x6::from_element(1.0);
        let z = Vector3::zeros();
        let mut warm = [0.0; 6];
        let mut lower = [0.0; 6];
        lower[2] = 1.5;
        assert!(
            qp.solve(&h, &z, &z, &lower, &[1.0; 6], &[None; 6], &mut warm)
                .is_err()
        );
        // an upper bound below the lower one
        let mut upper = [1.0; 6];
        upper[4] = 0.01;
        assert!(
            qp.solve(&h, &z, &z, &[0.05; 6], &upper, &[None; 6], &mut warm)
                .is_err()
        );
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        assert!(
            qp.solve(&h, &nan, &z, &[0.0; 6], &[1.0; 6], &[None; 6], &mut warm)
                .is_err()
        );
    }

    /// Without τ the bounds are [lower, 1]. With τ_a and τ_d: stepping the upper end from
    /// a = 0 and the lower end from a = 1 follows ȧ = (u − a)/τ exactly for u = 1 and
    /// u = 0; either alone leaves the other end instant; a tonic floor out of reach is cut
    /// to the reachable upper end; 0 ≤ l ≤ u ≤ 1 always holds, and the previous activation
    /// is always inside (holding still is always possible).
    #[test]
    fn activation_bounds_follow_first_order_dynamics() {
        let mut s = settings();
        let tonic = [0.05, 0.0, 0.05, 0.02, 0.05, 0.05];
        assert_eq!(
            activation_bounds(&s, &tonic, &[0.3; 6], 1e-3),
            (tonic, [1.0; 6])
        );
        let (tau_a, tau_d, h) = (5e-3, 20e-3, 1e-3);
        s.activation_time_constant_s = Some(tau_a);
        // rise bounded, fall instant
        let (l, u) = activation_bounds(&s, &[0.0; 6], &[0.3; 6], h);
        assert_eq!(l, [0.0; 6]);
        assert!((u[0] - (1.0 - 0.7 * (-h / tau_a).exp())).abs() < 1e-15);
        s.deactivation_time_constant_s = Some(tau_d);
        let (mut up, mut down) = ([0.0; 6], [1.0; 6]);
        for n in 1..=40 {
            up = activation_bounds(&s, &[0.0; 6], &up, h).1;
            down = activation_bounds(&s, &[0.0; 6], &down, h).0;
            let t = n as f64 * h;
            assert!(
                (up[0] - (1.0 - (-t / tau_a).exp())).abs() < 1e-12,
                "rise at {t}"
            );
            assert!((down[0] - (-t / tau_d).exp()).abs() < 1e-12, "decay at {t}");
        }
        // from rest, a floor of 0.5 is out of reach in one step: rise as fast as possible
        let (l, u) = activation_bounds(&s, &[0.5; 6], &[0.0; 6], h);
        assert_eq!(l, u);
        assert!((u[0] - (1.0 - (-h / tau_a).exp())).abs() < 1e-15);
        let mut rng = XorShift(7);
        for _ in 0..1000 {
            let prev: [f64; 6] = std::array::from_fn(|_| 0.5 + 0.5 * rng.next());
            let floor: [f64; 6] = std::array::from_fn(|_| 0.05 + 0.05 * rng.next());
            let (l, u) = activation_bounds(&s, &floor, &prev, h);
            for i in 0..6 {
                assert!(0.0 <= l[i] && l[i] <= u[i] && u[i] <= 1.0);
                assert!(l[i] >= floor[i] || l[i] == u[i]);
                assert!(l[i] <= prev[i].max(floor[i]) && prev[i] <= u[i]);
            }
        }
    }

    /// Primary position at rest: every bound is a0. Fast abduction: MR's bound vanishes,
    /// LR's stays a0. 30° abduction: MR's bound vanishes.
    #[test]
    fn lower_bounds_cases() {
        let s = settings();
        let [lr, mr, sr, ir, so, io] = MuscleName::ALL.map(|m| m.index());
        assert_eq!(lower_bounds(&s, 0.0, 0.0, 0.0, 0.0), [s.a0; 6]);
        let b = lower_bounds(&s, 100.0, 0.0, 0.0, 0.0);
        assert_eq!(b[mr], 0.0);
        assert_eq!(b[lr], s.a0);
        for i in [sr, ir, so, io] {
            assert_eq!(b[i], s.a0);
        }
        let b = lower_bounds(&s, 0.0, 0.0, 30.0, 0.0);
        assert_eq!(b[mr], 0.0);
        assert_eq!(b[lr], s.a0);
        // half-way: 10 deg/s abduction and 15 deg abduction give a0 · ½ · ½ for MR
        let b = lower_bounds(&s, 10.0, 0.0, 15.0, 0.0);
        assert!((b[mr] - 0.25 * s.a0).abs() < 1e-15);
        // elevating: SR (ON up) keeps a0, IR and SO (OFF up) drop, IO keeps a0
        let b = lower_bounds(&s, 0.0, 50.0, 0.0, 0.0);
        assert_eq!([b[sr], b[ir], b[so], b[io]], [s.a0, 0.0, 0.0, s.a0]);
        // the same through the state form: abducting is ω about −z
        let omega = Vector3::new(0.0, 0.0, -DEG_S.to_si(100.0));
        let b = lower_bounds_at(&s, &UnitQuaternion::identity(), &omega);
        assert_eq!((b[mr], b[lr]), (0.0, s.a0));
    }

    /// Zero error gives the desired velocity; a small known error gives gain × error.
    #[test]
    fn target_velocity_cases() {
        let q = frame::from_fick(frame::EyeAngles {
            h_deg: 12.0,
            v_deg: -5.0,
            t_deg: 1.0,
        });
        let w = Vector3::new(0.1, -0.2, 0.3);
        let v = target_velocity(&q, &q, &w, 20.0);
        assert!((v - w).norm() < 1e-14);
        // desired is current rotated by a small known spatial rotation e
        let e = Vector3::new(rad(0.5), rad(-0.2), rad(0.3));
        let desired = UnitQuaternion::from_scaled_axis(e) * q;
        let v = target_velocity(&q, &desired, &w, 20.0);
        assert!(
            (v - (w + 20.0 * e)).norm() < 1e-12,
            "{v} vs {}",
            w + 20.0 * e
        );
    }
}
