//! Abducens-neuron (ABN) firing-rate model and Wei's scaling of it to an LR drive.
//!
//! Reads and writes nothing: [`AbnModel::rate`] maps a horizontal eye position and
//! velocity to a first-order firing rate (Sylvestre & Cullen 1999, paper Eq. 7, §3.2), and
//! [`scale_to_activation`] rescales a firing-rate trace affinely so that its first and
//! last values match the computed start and end innervation (paper §3.2).
//!
//! Because FR_end − FR_start = k·A for the first-order model, the scaled drive is
//! a_start + (a_end − a_start)·\[(E − E_start)/A + (r/k)·Ė/A\]: b and k drop out and only the
//! time constant r/k (0.1 s for Wei's values) shapes it, as long as the rectification at 0
//! never triggers.

use crate::error::{Result, SimError};

/// Where parameter errors of in-code values point (see [`SimError::Invalid`]).
const MEMORY: &str = "<memory>";

/// First-order ABN model FR = max(0, b + k·E + r·Ė) (Sylvestre & Cullen 1999; paper Eq. 7).
///
/// E is the horizontal eye position \[deg\] and Ė its velocity \[deg/s\], + = ON direction
/// (abduction for the ipsilateral ABN, which drives the LR). Wei's values (TEXT, WEI2010
/// §3.2: "b = 156, k = 4.2, and r = 0.42") are [`AbnModel::WEI2010`]; Wei prints no units,
/// the conventional ones used here are ASSUMED. Whether they are one cell or a population
/// statistic is not stated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AbnModel {
    /// Rate at the central eye position at rest b \[spikes/s\]; Wei 156 (TEXT, unit ASSUMED).
    pub b: f64,
    /// Position sensitivity k \[(spikes/s)/deg\]; Wei 4.2 (TEXT, unit ASSUMED).
    pub k: f64,
    /// Velocity sensitivity r \[(spikes/s)/(deg/s)\]; Wei 0.42 (TEXT, unit ASSUMED).
    pub r: f64,
}

impl Default for AbnModel {
    /// [`AbnModel::WEI2010`].
    fn default() -> Self {
        Self::WEI2010
    }
}

impl AbnModel {
    /// Wei's coefficients b = 156 spikes/s, k = 4.2 (spikes/s)/deg,
    /// r = 0.42 (spikes/s)/(deg/s) (values TEXT, WEI2010 §3.2 citing Sylvestre & Cullen
    /// 1999; units ASSUMED conventional).
    pub const WEI2010: AbnModel = AbnModel {
        b: 156.0,
        k: 4.2,
        r: 0.42,
    };

    /// Builds a model, checking that the coefficients are finite.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the first non-finite coefficient.
    pub fn new(b: f64, k: f64, r: f64) -> Result<Self> {
        for (field, x) in [("b", b), ("k", k), ("r", r)] {
            if !x.is_finite() {
                return Err(SimError::invalid(
                    MEMORY,
                    field,
                    format!("expected a finite coefficient, got {x:?}"),
                ));
            }
        }
        Ok(AbnModel { b, k, r })
    }

    /// Firing rate max(0, b + k·E + r·Ė) \[spikes/s\] at position `e_deg` \[deg\] and velocity
    /// `edot_deg_s` \[deg/s\].
    pub fn rate(&self, e_deg: f64, edot_deg_s: f64) -> f64 {
        (self.b + self.k * e_deg + self.r * edot_deg_s).max(0.0)
    }

    /// Firing rates \[spikes/s\] along a trace of positions \[deg\] and velocities \[deg/s\].
    ///
    /// # Errors
    /// [`SimError::Invalid`] if the two slices differ in length.
    pub fn rates(&self, e_deg: &[f64], edot_deg_s: &[f64]) -> Result<Vec<f64>> {
        if e_deg.len() != edot_deg_s.len() {
            return Err(SimError::invalid(
                MEMORY,
                "edot_deg_s",
                format!(
                    "{} velocities for {} positions",
                    edot_deg_s.len(),
                    e_deg.len()
                ),
            ));
        }
        Ok(e_deg
            .iter()
            .zip(edot_deg_s)
            .map(|(&e, &v)| self.rate(e, v))
            .collect())
    }
}

/// Scales a firing-rate trace affinely onto an activation range (paper §3.2).
///
/// a(t) = a_start + (a_end − a_start)·(FR(t) − FR_start)/(FR_end − FR_start), with
/// FR_start = `fr\[0\]` and FR_end = the last element: Wei's "linearly scaled such that the
/// starting and ending values match the computed innervation" (DERIVED formula). The
/// result has the same length as `fr`; its first and last values are `a_start` and
/// `a_end`.
///
/// # Units
/// `fr` in any rate unit (spikes/s); `a_start`, `a_end` and the result in activation
/// units (dimensionless).
///
/// # Errors
/// [`SimError::Invalid`] if `fr` is empty, holds a non-finite value, `a_start` or `a_end`
/// is not finite, or FR_end == FR_start (the scaling is undefined).
pub fn scale_to_activation(fr: &[f64], a_start: f64, a_end: f64) -> Result<Vec<f64>> {
    let (Some(&fr_start), Some(&fr_end)) = (fr.first(), fr.last()) else {
        return Err(SimError::invalid(
            MEMORY,
            "fr",
            "the firing-rate trace is empty",
        ));
    };
    if let Some(i) = fr.iter().position(|x| !x.is_finite()) {
        return Err(SimError::invalid(
            MEMORY,
            "fr",
            format!("sample {i} is not finite ({})", fr[i]),
        ));
    }
    for (field, x) in [("a_start", a_start), ("a_end", a_end)] {
        if !x.is_finite() {
            return Err(SimError::invalid(
                MEMORY,
                field,
                format!("expected a finite activation, got {x:?}"),
            ));
        }
    }
    let d_fr = fr_end - fr_start;
    if d_fr == 0.0 {
        return Err(SimError::invalid(
            MEMORY,
            "fr",
            format!(
                "the first and last firing rates are equal ({fr_start:?}): \
                 the affine scaling to [{a_start:?}, {a_end:?}] is undefined"
            ),
        ));
    }
    // one affine map: a = a_start + gain (fr - fr_start)
    let gain = (a_end - a_start) / d_fr;
    let mut a: Vec<f64> = fr
        .iter()
        .map(|&x| a_start + gain * (x - fr_start))
        .collect();
    // pin the end point exactly (rounding of gain * d_fr)
    if let Some(last) = a.last_mut() {
        *last = a_end;
    }
    Ok(a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::waveform::DaiSaccade;
    use approx::assert_abs_diff_eq;

    #[test]
    fn wei_values_and_rectification() {
        let m = AbnModel::default();
        assert_eq!(m, AbnModel::WEI2010);
        assert_abs_diff_eq!(m.rate(0.0, 0.0), 156.0, epsilon = 1e-12);
        assert_abs_diff_eq!(m.rate(10.0, 0.0), 198.0, epsilon = 1e-12);
        assert_abs_diff_eq!(m.rate(30.0, 100.0), 156.0 + 126.0 + 42.0, epsilon = 1e-12);
        // silent beyond the recruitment threshold -b/k = -37.14 deg
        assert_eq!(m.rate(-40.0, 0.0), 0.0);
        assert_eq!(m.rate(0.0, -1000.0), 0.0);
        assert!(AbnModel::new(f64::NAN, 1.0, 1.0).is_err());
        assert!(m.rates(&[1.0], &[]).is_err());
    }

    fn drive(model: AbnModel) -> Vec<f64> {
        let s = DaiSaccade::with_defaults(20.0).unwrap();
        let tr = s.trace(20.0, -50.0, 250.0, 1.0).unwrap();
        let fr: Vec<f64> = tr
            .iter()
            .map(|p| model.rate(p.position_deg, p.velocity_deg_s))
            .collect();
        scale_to_activation(&fr, 0.1, 0.6).unwrap()
    }

    #[test]
    fn changing_b_leaves_the_scaled_drive_unchanged() {
        // only r/k matters (abn_model.md): b and a common scale of k and r drop out
        let base = drive(AbnModel::WEI2010);
        for m in [
            AbnModel::new(80.0, 4.2, 0.42).unwrap(),
            AbnModel::new(300.0, 4.2, 0.42).unwrap(),
            AbnModel::new(156.0, 8.4, 0.84).unwrap(),
        ] {
            let other = drive(m);
            for (x, y) in base.iter().zip(&other) {
                assert_abs_diff_eq!(x, y, epsilon = 1e-12);
            }
        }
        // changing r/k does change it
        let other = drive(AbnModel::new(156.0, 4.2, 0.84).unwrap());
        let max_diff = base
            .iter()
            .zip(&other)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(max_diff > 1e-2, "{max_diff}");
    }

    #[test]
    fn scaled_drive_matches_the_closed_form() {
        // a = a0 + (a1 - a0)[(E - E0)/A + (r/k) Edot / A]
        let s = DaiSaccade::with_defaults(10.0).unwrap();
        let tr = s.trace(20.0, -50.0, 250.0, 1.0).unwrap();
        let m = AbnModel::WEI2010;
        let fr: Vec<f64> = tr
            .iter()
            .map(|p| m.rate(p.position_deg, p.velocity_deg_s))
            .collect();
        let a = scale_to_activation(&fr, 0.2, 0.5).unwrap();
        let (e0, v0) = (tr[0].position_deg, tr[0].velocity_deg_s);
        let (e1, v1) = (tr[300].position_deg, tr[300].velocity_deg_s);
        let span = (e1 - e0) + (m.r / m.k) * (v1 - v0);
        for (p, a) in tr.iter().zip(&a) {
            let closed =
                0.2 + 0.3 * ((p.position_deg - e0) + (m.r / m.k) * (p.velocity_deg_s - v0)) / span;
            assert_abs_diff_eq!(*a, closed, epsilon = 1e-12);
        }
        assert_eq!(a[0], 0.2);
        assert_eq!(a[300], 0.5);
    }

    #[test]
    fn scaling_errors() {
        let e = scale_to_activation(&[5.0, 7.0, 5.0], 0.0, 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("undefined"), "{e}");
        assert!(scale_to_activation(&[], 0.0, 1.0).is_err());
        assert!(scale_to_activation(&[1.0, f64::NAN, 2.0], 0.0, 1.0).is_err());
        assert!(scale_to_activation(&[1.0, 2.0], f64::NAN, 1.0).is_err());
    }
}
