//! Target eye trajectories: the desired saccades and the pursuit protocol.
//!
//! Reads nothing and writes nothing: these are pure functions of their parameters, used
//! by the experiments as the *target* that the innervation solver tracks (paper §3.1,
//! §3.2). Both are edge-unit generators (degrees, deg/s, ms); convert with
//! [`crate::units`] before they enter the simulator.
//!
//! - [`DaiSaccade`]: the Dai et al. (2016) parametric saccade (MODELLED), the stand-in for
//!   the private monkey traces Wei et al. (2010) used as "desired" saccades.
//! - [`PursuitProtocol`]: the Piccirelli et al. (2007) / Wei (2010 §3.1) horizontal
//!   pursuit, x(t) = A cos(π t / T), and its MRI frame times.

use crate::error::{Result, SimError};

/// Where parameter errors of in-code values point (see [`SimError::Invalid`]).
const MEMORY: &str = "<memory>";

/// Saccade onset/offset velocity threshold \[deg/s\], 20 deg/s (TEXT: WEI2010 Eq. 5 text,
/// "vmax … set to 20°/s (Sylvestre and Cullen, 1999)").
pub const SACCADE_THRESHOLD_DEG_S: f64 = 20.0;

/// Dai et al. (2016) code default peak-velocity scale η \[deg/s\], 600 (MODELLED,
/// DAI2016CODE; human-oriented example value, not fitted to monkeys).
pub const DAI_ETA_DEG_S: f64 = 600.0;

/// Largest η \[deg/s\] a [`DaiSaccade`] takes: about 7 times the main sequence's.
pub const MAX_ETA_DEG_S: f64 = 5000.0;

/// Smallest c \[deg\] a [`DaiSaccade`] takes.
pub const MIN_C_DEG: f64 = 0.01;

/// Largest c \[deg\] a [`DaiSaccade`] takes (a curvature scale of 100° exceeds the whole
/// oculomotor range).
pub const MAX_C_DEG: f64 = 100.0;

/// Dai et al. (2016) code default curvature parameter c \[deg\], 6 (MODELLED, DAI2016CODE).
pub const DAI_C_DEG: f64 = 6.0;

/// Width of the bracket at which the onset bisection stops \[s\], 1e-12 s.
const ONSET_TOLERANCE_S: f64 = 1e-12;

/// The Dai et al. (2016) parametric saccade, with its onset at model time t0 = 0.
///
/// With τ = A/η (A = `amplitude_deg`),
/// s(t) = c·f(η t / c) − c·f(η (t − τ) / c) + s0, where
/// f(x) = x + ¼e^(−2x) for x ≥ 0 and ¼e^(2x) for x < 0 (Dai et al. 2016, IEEE SPMB,
/// doi:10.1109/SPMB.2016.7846860; formula read from their `saccade_model.m`).
/// The velocity is analytic: v(t) = η·\[f′(η t/c) − f′(η (t − τ)/c)\] with
/// f′(x) = 1 − ½e^(−2x) (x ≥ 0), ½e^(2x) (x < 0). It rises monotonically to its peak
/// η(1 − e^(−A/c)) at t = τ/2 and falls symmetrically after, so a velocity threshold below
/// the peak is crossed exactly once on the way up.
///
/// Status: MODELLED (a published parametric model, not a recording). The shared reference
/// traces use η = 600 deg/s, c = 6 deg ([`DAI_ETA_DEG_S`], [`DAI_C_DEG`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DaiSaccade {
    /// Saccade amplitude A \[deg\], > 0 (+ = abduction for the horizontal component).
    pub amplitude_deg: f64,
    /// Peak-velocity scale η \[deg/s\], > 0; default 600 (DAI2016CODE).
    pub eta_deg_s: f64,
    /// Curvature parameter c \[deg\], > 0; default 6 (DAI2016CODE).
    pub c_deg: f64,
    /// Start position s0 \[deg\], finite; the saccade ends at s0 + A.
    pub start_deg: f64,
}

/// One sample of a saccade trace (see [`DaiSaccade::trace`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaccadeSample {
    /// Time from the onset crossing \[ms\] (t = 0 at the threshold crossing).
    pub t_ms: f64,
    /// Position \[deg\].
    pub position_deg: f64,
    /// Velocity \[deg/s\].
    pub velocity_deg_s: f64,
}

// the Dai shape function f and its derivative f'
fn dai_f(x: f64) -> f64 {
    if x >= 0.0 {
        x + 0.25 * (-2.0 * x).exp()
    } else {
        0.25 * (2.0 * x).exp()
    }
}

fn dai_f_prime(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 - 0.5 * (-2.0 * x).exp()
    } else {
        0.5 * (2.0 * x).exp()
    }
}

fn check_positive(field: &str, x: f64, unit: &str) -> Result<()> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(SimError::invalid(
            MEMORY,
            field,
            format!("expected a finite value > 0 {unit}, got {x:?}"),
        ))
    }
}

fn check_finite(field: &str, x: f64, unit: &str) -> Result<()> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(SimError::invalid(
            MEMORY,
            field,
            format!("expected a finite value {unit}, got {x:?}"),
        ))
    }
}

impl DaiSaccade {
    /// Builds a saccade and validates its parameters.
    ///
    /// # Errors
    /// [`SimError::Invalid`] if `amplitude_deg`, `eta_deg_s` or `c_deg` is not finite and
    /// positive, or `start_deg` is not finite.
    pub fn new(amplitude_deg: f64, eta_deg_s: f64, c_deg: f64, start_deg: f64) -> Result<Self> {
        let s = DaiSaccade {
            amplitude_deg,
            eta_deg_s,
            c_deg,
            start_deg,
        };
        s.validate()?;
        Ok(s)
    }

    /// A saccade of `amplitude_deg` from 0 deg with the Dai code defaults η = 600 deg/s,
    /// c = 6 deg (MODELLED, DAI2016CODE), as in the shared reference traces.
    ///
    /// # Errors
    /// As [`DaiSaccade::new`].
    pub fn with_defaults(amplitude_deg: f64) -> Result<Self> {
        Self::new(amplitude_deg, DAI_ETA_DEG_S, DAI_C_DEG, 0.0)
    }

    /// Checks that the parameters are finite and (except the start) positive.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the offending field.
    pub fn validate(&self) -> Result<()> {
        check_positive("amplitude_deg", self.amplitude_deg, "[deg]")?;
        check_positive("eta_deg_s", self.eta_deg_s, "[deg/s]")?;
        check_positive("c_deg", self.c_deg, "[deg]")?;
        check_finite("start_deg", self.start_deg, "[deg]")?;
        // (beyond these the two terms of s(t) cancel to rounding: η = 1e300 gave a trace
        // that jumped to half the amplitude and back to 0)
        for (field, x, lo, hi, unit) in [
            ("eta_deg_s", self.eta_deg_s, 1.0, MAX_ETA_DEG_S, "deg/s"),
            ("c_deg", self.c_deg, MIN_C_DEG, MAX_C_DEG, "deg"),
        ] {
            if !(lo..=hi).contains(&x) {
                return Err(SimError::invalid(
                    MEMORY,
                    field,
                    format!(
                        "{x:e} {unit} is outside [{lo}, {hi}] {unit} (the main sequence has \
                         η ≈ 500-700 deg/s, c ≈ 6 deg)"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Duration parameter τ = A/η \[s\].
    pub fn tau_s(&self) -> f64 {
        self.amplitude_deg / self.eta_deg_s
    }

    /// Peak velocity η(1 − e^(−A/c)) \[deg/s\], reached at t = τ/2 (exact for this model).
    pub fn peak_velocity_deg_s(&self) -> f64 {
        self.eta_deg_s * (1.0 - (-self.amplitude_deg / self.c_deg).exp())
    }

    /// Position s(t) \[deg\] at model time `t_s` \[s\] (t0 = 0).
    pub fn position_deg(&self, t_s: f64) -> f64 {
        let (eta, c) = (self.eta_deg_s, self.c_deg);
        let u1 = eta * t_s / c;
        let u2 = eta * (t_s - self.tau_s()) / c;
        c * dai_f(u1) - c * dai_f(u2) + self.start_deg
    }

    /// Velocity ṡ(t) \[deg/s\] at model time `t_s` \[s\], analytic.
    pub fn velocity_deg_s(&self, t_s: f64) -> f64 {
        let (eta, c) = (self.eta_deg_s, self.c_deg);
        let u1 = eta * t_s / c;
        let u2 = eta * (t_s - self.tau_s()) / c;
        eta * dai_f_prime(u1) - eta * dai_f_prime(u2)
    }

    /// Model time \[s\] at which the velocity first reaches `threshold_deg_s`.
    ///
    /// The velocity rises monotonically up to t = τ/2, so the crossing is bracketed by
    /// stepping back from τ/2 (doubling the step) until the velocity is below the
    /// threshold, then bisected to a bracket narrower than 1e-12 s. (The Python reference
    /// generator scans in 1e-5 s steps and takes the first sample at or above the
    /// threshold, so its onset is up to 1e-5 s later than this one.)
    ///
    /// # Errors
    /// [`SimError::Invalid`] if the parameters are invalid, or the threshold is not finite
    /// and positive or is not below the peak velocity (no crossing).
    pub fn onset_time_s(&self, threshold_deg_s: f64) -> Result<f64> {
        self.validate()?;
        check_positive("threshold_deg_s", threshold_deg_s, "[deg/s]")?;
        let t_peak = 0.5 * self.tau_s();
        let v_peak = self.velocity_deg_s(t_peak);
        if threshold_deg_s >= v_peak {
            return Err(SimError::invalid(
                MEMORY,
                "threshold_deg_s",
                format!(
                    "threshold {threshold_deg_s} deg/s is not below the peak velocity {} \
                     deg/s: the saccade never crosses it",
                    crate::table::readable(v_peak)
                ),
            ));
        }
        // bracket: step back from the peak until the velocity is below the threshold
        let mut step = t_peak.max(1e-6);
        let mut lo = t_peak - step;
        let mut n_steps = 0;
        while self.velocity_deg_s(lo) >= threshold_deg_s {
            step *= 2.0;
            lo = t_peak - step;
            n_steps += 1;
            if n_steps > 200 || !lo.is_finite() {
                return Err(SimError::invalid(
                    MEMORY,
                    "threshold_deg_s",
                    format!("could not bracket the {threshold_deg_s} deg/s onset crossing"),
                ));
            }
        }
        // bisect: v(lo) < threshold <= v(hi)
        let mut hi = t_peak;
        while hi - lo > ONSET_TOLERANCE_S {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break; // no representable point left between them
            }
            if self.velocity_deg_s(mid) >= threshold_deg_s {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(hi)
    }

    /// Model time \[s\] at which the velocity falls back below `threshold_deg_s`.
    ///
    /// The velocity profile is symmetric about τ/2, so this is τ − onset.
    ///
    /// # Errors
    /// As [`DaiSaccade::onset_time_s`].
    pub fn offset_time_s(&self, threshold_deg_s: f64) -> Result<f64> {
        Ok(self.tau_s() - self.onset_time_s(threshold_deg_s)?)
    }

    /// Samples the saccade on a regular grid with t = 0 at the onset crossing.
    ///
    /// The grid is t_ms = t_start_ms + i·dt_ms for i = 0, 1, … while t_ms ≤ t_end_ms (with
    /// a 1e-9 relative allowance so that an end point on the grid is included). The
    /// shared reference traces use threshold 20 deg/s, −50 … 250 ms, dt 1 ms.
    ///
    /// # Units
    /// `threshold_deg_s` \[deg/s\]; `t_start_ms`, `t_end_ms`, `dt_ms` \[ms\].
    ///
    /// # Errors
    /// As [`DaiSaccade::onset_time_s`]; [`SimError::Invalid`] if the times are not finite,
    /// `dt_ms` ≤ 0 or `t_end_ms` < `t_start_ms`.
    pub fn trace(
        &self,
        threshold_deg_s: f64,
        t_start_ms: f64,
        t_end_ms: f64,
        dt_ms: f64,
    ) -> Result<Vec<SaccadeSample>> {
        check_finite("t_start_ms", t_start_ms, "[ms]")?;
        check_finite("t_end_ms", t_end_ms, "[ms]")?;
        check_positive("dt_ms", dt_ms, "[ms]")?;
        if t_end_ms < t_start_ms {
            return Err(SimError::invalid(
                MEMORY,
                "t_end_ms",
                format!("t_end_ms = {t_end_ms} is before t_start_ms = {t_start_ms}"),
            ));
        }
        let onset_s = self.onset_time_s(threshold_deg_s)?;
        // number of grid intervals, with a small allowance for rounding of the end point
        let span = (t_end_ms - t_start_ms) / dt_ms;
        let n = (span * (1.0 + 1e-9) + 1e-9).floor() as usize;
        let samples = (0..=n)
            .map(|i| {
                let t_ms = t_start_ms + i as f64 * dt_ms;
                let t_s = onset_s + t_ms * 1e-3;
                SaccadeSample {
                    t_ms,
                    position_deg: self.position_deg(t_s),
                    velocity_deg_s: self.velocity_deg_s(t_s),
                }
            })
            .collect();
        Ok(samples)
    }
}

/// Pursuit amplitude A \[deg\], 20 (TEXT: WEI2010 §3.1, "from 20° in abduction to 20° in
/// adduction").
pub const PURSUIT_AMPLITUDE_DEG: f64 = 20.0;

/// Duration T of the analysed movement \[s\], 1 (TEXT: PIC2007, "right to left eye movement
/// lasting 1 s"; WEI2010 §3.1, sinusoidal velocity with a 2 s period).
pub const PURSUIT_DURATION_S: f64 = 1.0;

/// MRI frame interval \[s\], 0.070 (DERIVED: PIC2007 frame 3 = 140 ms, frame 6 = 350 ms).
pub const PURSUIT_FRAME_INTERVAL_S: f64 = 0.070;

/// Number of MRI frames in the 1 s movement, 15 (DERIVED upper bound: t = 0 … 980 ms; the
/// true count is not in the readable text).
pub const PURSUIT_N_FRAMES: usize = 15;

/// The horizontal smooth-pursuit protocol of Piccirelli et al. (2007) as used by Wei
/// (2010 §3.1).
///
/// Right eye, + = abduction: x(t) = A cos(π t / T) \[deg\],
/// v(t) = −A π/T sin(π t / T) \[deg/s\]; peak speed A π / T = 20π = 62.83 deg/s at
/// t = T/2 (DERIVED; Wei's printed "6.4 deg/s" contradicts the protocol and is not used).
/// MRI frames at t_n = Δ·(n − 1), n = 1 … N (Δ = 70 ms, N = 15, DERIVED).
///
/// Status: MODELLED kinematics from a TEXT protocol (the actual recorded eye positions are
/// not available).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PursuitProtocol {
    /// Amplitude A \[deg\], > 0; default 20 ([`PURSUIT_AMPLITUDE_DEG`]).
    pub amplitude_deg: f64,
    /// Movement duration T (half the sinusoid's period) \[s\], > 0; default 1.
    pub duration_s: f64,
    /// MRI frame interval Δ \[s\], > 0; default 0.070.
    pub frame_interval_s: f64,
    /// Number of MRI frames N, ≥ 1, with Δ·(N − 1) ≤ T; default 15.
    pub n_frames: usize,
}

impl Default for PursuitProtocol {
    /// The Piccirelli/Wei protocol: A = 20 deg, T = 1 s, Δ = 0.070 s, N = 15.
    fn default() -> Self {
        PursuitProtocol {
            amplitude_deg: PURSUIT_AMPLITUDE_DEG,
            duration_s: PURSUIT_DURATION_S,
            frame_interval_s: PURSUIT_FRAME_INTERVAL_S,
            n_frames: PURSUIT_N_FRAMES,
        }
    }
}

impl PursuitProtocol {
    /// Builds a protocol and validates it.
    ///
    /// # Errors
    /// As [`PursuitProtocol::validate`].
    pub fn new(
        amplitude_deg: f64,
        duration_s: f64,
        frame_interval_s: f64,
        n_frames: usize,
    ) -> Result<Self> {
        let p = PursuitProtocol {
            amplitude_deg,
            duration_s,
            frame_interval_s,
            n_frames,
        };
        p.validate()?;
        Ok(p)
    }

    /// Checks the parameters: positive finite A, T, Δ; N ≥ 1; all frames within the
    /// movement (Δ·(N − 1) ≤ T, with a 1e-9 relative allowance).
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the offending field.
    pub fn validate(&self) -> Result<()> {
        check_positive("amplitude_deg", self.amplitude_deg, "[deg]")?;
        check_positive("duration_s", self.duration_s, "[s]")?;
        check_positive("frame_interval_s", self.frame_interval_s, "[s]")?;
        if self.n_frames == 0 {
            return Err(SimError::invalid(
                MEMORY,
                "n_frames",
                "expected at least one frame",
            ));
        }
        let last_s = self.frame_interval_s * (self.n_frames - 1) as f64;
        if last_s > self.duration_s * (1.0 + 1e-9) {
            return Err(SimError::invalid(
                MEMORY,
                "n_frames",
                format!(
                    "frame {} at {last_s} s is after the end of the {} s movement",
                    self.n_frames, self.duration_s
                ),
            ));
        }
        Ok(())
    }

    /// Horizontal position x(t) = A cos(π t / T) \[deg\] (+ = abduction) at `t_s` \[s\].
    pub fn position_deg(&self, t_s: f64) -> f64 {
        self.amplitude_deg * (std::f64::consts::PI * t_s / self.duration_s).cos()
    }

    /// Horizontal velocity v(t) = −A π/T sin(π t / T) \[deg/s\] at `t_s` \[s\].
    pub fn velocity_deg_s(&self, t_s: f64) -> f64 {
        let w = std::f64::consts::PI / self.duration_s;
        -self.amplitude_deg * w * (w * t_s).sin()
    }

    /// Peak speed A π / T \[deg/s\], reached at t = T/2.
    pub fn peak_speed_deg_s(&self) -> f64 {
        self.amplitude_deg * std::f64::consts::PI / self.duration_s
    }

    /// MRI frame times t_n = Δ·(n − 1) \[s\], n = 1 … N (element 0 is frame 1).
    pub fn frame_times_s(&self) -> Vec<f64> {
        (0..self.n_frames)
            .map(|i| self.frame_interval_s * i as f64)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn sac(a: f64) -> DaiSaccade {
        DaiSaccade::with_defaults(a).unwrap()
    }

    #[test]
    fn velocity_is_the_derivative_of_position() {
        // central differences with h = 1e-6 s: truncation ~ h^2 |s'''| / 6, well below 1e-3
        let h = 1e-6;
        for a in [5.0, 10.0, 20.0, 30.0] {
            let s = sac(a);
            for i in 0..400 {
                let t = -0.05 + i as f64 * 0.5e-3 + 1.3e-7; // avoid the kinks exactly
                let fd = (s.position_deg(t + h) - s.position_deg(t - h)) / (2.0 * h);
                assert_abs_diff_eq!(s.velocity_deg_s(t), fd, epsilon = 1e-3);
            }
        }
    }

    #[test]
    fn starts_and_ends_where_it_should() {
        for a in [1.0, 10.0, 30.0] {
            let s = DaiSaccade::new(a, 600.0, 6.0, 2.5).unwrap();
            assert_abs_diff_eq!(s.position_deg(-1.0), 2.5, epsilon = 1e-12);
            assert_abs_diff_eq!(s.position_deg(1.0), 2.5 + a, epsilon = 1e-10);
            assert_abs_diff_eq!(s.velocity_deg_s(1.0), 0.0, epsilon = 1e-10);
        }
    }

    #[test]
    fn peak_velocity_matches_the_main_sequence_formula() {
        for a in [5.0, 10.0, 20.0, 30.0] {
            let s = sac(a);
            let formula = 600.0 * (1.0 - (-a / 6.0f64).exp());
            // the sampled maximum on a fine grid equals the formula (peak at tau/2)
            let sampled = (0..20_000)
                .map(|i| s.velocity_deg_s(i as f64 * 1e-5 - 0.05))
                .fold(f64::MIN, f64::max);
            assert_abs_diff_eq!(sampled, formula, epsilon = 1e-3);
            assert_abs_diff_eq!(s.velocity_deg_s(0.5 * s.tau_s()), formula, epsilon = 1e-9);
            assert_abs_diff_eq!(s.peak_velocity_deg_s(), formula, epsilon = 1e-12);
        }
    }

    #[test]
    fn onset_is_the_threshold_crossing() {
        for a in [2.0, 10.0, 30.0] {
            let s = sac(a);
            let t_on = s.onset_time_s(20.0).unwrap();
            assert_abs_diff_eq!(s.velocity_deg_s(t_on), 20.0, epsilon = 1e-6);
            assert!(s.velocity_deg_s(t_on - 1e-6) < 20.0);
            let t_off = s.offset_time_s(20.0).unwrap();
            assert_abs_diff_eq!(s.velocity_deg_s(t_off), 20.0, epsilon = 1e-6);
        }
        // the shared reference's durations (>= 20 deg/s): 43 / 60 / 77 ms
        for (a, d_ms) in [(10.0, 43.0), (20.0, 60.0), (30.0, 77.0)] {
            let s = sac(a);
            let d = s.offset_time_s(20.0).unwrap() - s.onset_time_s(20.0).unwrap();
            assert_abs_diff_eq!(d * 1e3, d_ms, epsilon = 1.0);
        }
    }

    #[test]
    fn trace_grid_and_origin() {
        let s = sac(10.0);
        let tr = s.trace(20.0, -50.0, 250.0, 1.0).unwrap();
        assert_eq!(tr.len(), 301);
        assert_eq!(tr[0].t_ms, -50.0);
        assert_eq!(tr[300].t_ms, 250.0);
        assert_eq!(tr[50].t_ms, 0.0);
        assert_abs_diff_eq!(tr[50].velocity_deg_s, 20.0, epsilon = 1e-6);
    }

    #[test]
    fn bad_parameters_are_errors_not_panics() {
        assert!(DaiSaccade::new(0.0, 600.0, 6.0, 0.0).is_err());
        assert!(DaiSaccade::new(10.0, f64::NAN, 6.0, 0.0).is_err());
        assert!(DaiSaccade::new(10.0, 600.0, -1.0, 0.0).is_err());
        assert!(DaiSaccade::new(10.0, 600.0, 6.0, f64::INFINITY).is_err());
        // beyond what the formula resolves (1e300 wrote a wrong trace with exit 0)
        for (eta, c, field) in [
            (1e300, 6.0, "eta_deg_s"),
            (600.0, 1e-300, "c_deg"),
            (600.0, 1e3, "c_deg"),
        ] {
            let e = DaiSaccade::new(10.0, eta, c, 0.0).unwrap_err().to_string();
            assert!(e.contains(field) && e.contains("is outside"), "{e}");
        }
        assert!(DaiSaccade::new(10.0, MAX_ETA_DEG_S, MIN_C_DEG, 0.0).is_ok());
        let e = DaiSaccade::new(10.0, 600.0, 0.0, 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("c_deg"), "{e}");
        let s = sac(10.0);
        let e = s.onset_time_s(1000.0).unwrap_err().to_string();
        assert!(e.contains("peak velocity"), "{e}");
        assert!(s.onset_time_s(0.0).is_err());
        assert!(s.trace(20.0, 0.0, 10.0, 0.0).is_err());
        assert!(s.trace(20.0, 10.0, 0.0, 1.0).is_err());
        // fields are public: a bad struct literal is caught where it is used
        let bad = DaiSaccade {
            c_deg: f64::NAN,
            ..s
        };
        assert!(bad.onset_time_s(20.0).is_err());
    }

    #[test]
    fn pursuit_protocol_kinematics_and_frames() {
        let p = PursuitProtocol::default();
        p.validate().unwrap();
        assert_abs_diff_eq!(p.position_deg(0.0), 20.0, epsilon = 1e-12);
        assert_abs_diff_eq!(p.position_deg(1.0), -20.0, epsilon = 1e-12);
        assert_abs_diff_eq!(p.position_deg(0.5), 0.0, epsilon = 1e-12);
        let pi = std::f64::consts::PI;
        assert_abs_diff_eq!(p.velocity_deg_s(0.5), -20.0 * pi, epsilon = 1e-12);
        assert_abs_diff_eq!(p.peak_speed_deg_s(), 20.0 * pi, epsilon = 1e-12);
        assert_abs_diff_eq!(p.peak_speed_deg_s(), 62.83, epsilon = 0.01);
        // velocity is the derivative of position
        let h = 1e-6;
        for i in 0..=20 {
            let t = i as f64 * 0.05;
            let fd = (p.position_deg(t + h) - p.position_deg(t - h)) / (2.0 * h);
            assert_abs_diff_eq!(p.velocity_deg_s(t), fd, epsilon = 1e-6);
        }
        let f = p.frame_times_s();
        assert_eq!(f.len(), 15);
        assert_eq!(f[0], 0.0);
        assert_abs_diff_eq!(f[2], 0.14, epsilon = 1e-12); // frame 3 (PIC2007)
        assert_abs_diff_eq!(f[5], 0.35, epsilon = 1e-12); // frame 6 (PIC2007)
        assert_abs_diff_eq!(f[14], 0.98, epsilon = 1e-12);
    }

    #[test]
    fn pursuit_protocol_validation() {
        assert!(PursuitProtocol::new(20.0, 1.0, 0.07, 15).is_ok());
        assert!(PursuitProtocol::new(20.0, 1.0, 0.07, 16).is_err()); // 1.05 s > 1 s
        assert!(PursuitProtocol::new(20.0, 1.0, 0.07, 0).is_err());
        assert!(PursuitProtocol::new(-1.0, 1.0, 0.07, 15).is_err());
        assert!(PursuitProtocol::new(20.0, f64::NAN, 0.07, 15).is_err());
        let e = PursuitProtocol::new(20.0, 1.0, 0.0, 15)
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame_interval_s"), "{e}");
    }
}
