//! How far each rectus pulley slides along its axis, against the model's travel limits.
//!
//! A pulley is a prismatic joint (`model::PulleyInfo`): its material point stays on
//! the pulley's axis line and slides along it freely. The model file's
//! `pulley_travel_mm` is the range the reference dossier thinks plausible (an
//! insertion's AP travel over ±30° ab/adduction, S8), and the plant does not enforce
//! it. What a run does with it is report it: every run records the extremes of each
//! pulley's displacement from its place in primary position over the states it
//! observed, and names the pulleys that left their range (`metrics.json`:
//! `pulley_travel_mm` and `pulleys_beyond_travel`; `sim run` and `sim simulate` also
//! warn). A pulley beyond its range means the run's results rest on pulley positions
//! the model's own data call implausible.

use std::path::Path;

use serde_json::{Map, Value, json};

use crate::error::Result;
use crate::model::Model;
use crate::spec::MuscleName;
use crate::spline;
use crate::state::State;
use crate::units::MM;

/// The extremes of each pulley's displacement over the states observed.
#[derive(Debug, Clone, PartialEq)]
pub struct PulleyTravel {
    /// The muscles with a pulley, in model order.
    muscles: Vec<MuscleName>,
    /// Each pulley point's coordinate along its axis in primary position \[m\].
    x0: Vec<f64>,
    /// Each pulley's travel limits, the model's \[m\].
    limits: Vec<[f64; 2]>,
    /// Lowest and highest displacement seen \[m\] (+∞ and −∞ before any state).
    min: Vec<f64>,
    max: Vec<f64>,
}

impl PulleyTravel {
    /// Nothing observed yet; the zero of each displacement is the pulley point's place
    /// in `State::primary(model)`.
    ///
    /// # Errors
    /// As [`spline::point`] for a pulley point outside its strand.
    pub fn new(model: &Model) -> Result<Self> {
        let primary = State::primary(model);
        let (mut muscles, mut x0, mut limits) = (Vec::new(), Vec::new(), Vec::new());
        for m in &model.muscles {
            if let Some(p) = &m.pulley {
                muscles.push(m.name);
                x0.push(coordinate(model, &primary, p)?);
                limits.push(p.travel);
            }
        }
        let n = muscles.len();
        Ok(PulleyTravel {
            muscles,
            x0,
            limits,
            min: vec![f64::INFINITY; n],
            max: vec![f64::NEG_INFINITY; n],
        })
    }

    /// Each pulley's displacement along its axis from primary position at `state` \[m\],
    /// in model order.
    ///
    /// # Errors
    /// As [`PulleyTravel::new`].
    pub fn displacements(&self, model: &Model, state: &State) -> Result<Vec<f64>> {
        model
            .muscles
            .iter()
            .filter_map(|m| m.pulley.as_ref())
            .zip(&self.x0)
            .map(|(p, x0)| Ok(coordinate(model, state, p)? - x0))
            .collect()
    }

    /// Takes `state` into the extremes.
    ///
    /// # Errors
    /// As [`PulleyTravel::new`].
    pub fn observe(&mut self, model: &Model, state: &State) -> Result<()> {
        let d = self.displacements(model, state)?;
        self.take(&d);
        Ok(())
    }

    /// Takes displacements (as [`PulleyTravel::displacements`] returns them) into the
    /// extremes; non-finite ones are skipped.
    pub fn take(&mut self, displacements: &[f64]) {
        for ((lo, hi), &d) in self.min.iter_mut().zip(&mut self.max).zip(displacements) {
            if d.is_finite() {
                *lo = lo.min(d);
                *hi = hi.max(d);
            }
        }
    }

    /// Whether any state was observed.
    pub fn is_empty(&self) -> bool {
        self.min.iter().all(|m| m.is_infinite())
    }

    /// The muscles whose pulley went beyond the model's travel limits (a pulley never
    /// observed is not; ±∞ compare as inside).
    pub fn beyond(&self) -> Vec<MuscleName> {
        self.muscles
            .iter()
            .zip(&self.limits)
            .zip(self.min.iter().zip(&self.max))
            .filter(|((_, [lo_lim, hi_lim]), (lo, hi))| {
                lo.is_finite() && (**lo < *lo_lim || **hi > *hi_lim)
            })
            .map(|((m, _), _)| *m)
            .collect()
    }

    /// `{muscle: {min_mm, max_mm, limits_mm}}` (min and max null before any state).
    pub fn to_json(&self) -> Value {
        let mut out = Map::new();
        for ((m, limits), (lo, hi)) in self
            .muscles
            .iter()
            .zip(&self.limits)
            .zip(self.min.iter().zip(&self.max))
        {
            let mm = |x: f64| x.is_finite().then(|| MM.from_si(x));
            out.insert(
                m.as_str().to_string(),
                json!({
                    "min_mm": mm(*lo),
                    "max_mm": mm(*hi),
                    "limits_mm": [MM.from_si(limits[0]), MM.from_si(limits[1])],
                }),
            );
        }
        Value::Object(out)
    }

    /// The warning for the pulleys beyond their limits, if any ([`warning`]).
    pub fn warning(&self, recorded_in: &Path) -> Option<String> {
        let beyond = self.beyond();
        let names: Vec<&str> = beyond.iter().map(|m| m.as_str()).collect();
        warning(&names, recorded_in)
    }
}

/// The warning a command prints when the pulleys of `muscles` went beyond the model's
/// travel limits (`recorded_in`: the file whose `pulley_travel_mm` holds the extremes);
/// `None` for no muscle.
pub fn warning(muscles: &[&str], recorded_in: &Path) -> Option<String> {
    (!muscles.is_empty()).then(|| {
        format!(
            "warning: the {} pulley{} went beyond the model's pulley_travel_mm, which the \
             plant does not enforce: see pulley_travel_mm in {}",
            muscles.join(", "),
            if muscles.len() == 1 { "" } else { "s" },
            recorded_in.display()
        )
    })
}

/// The pulley point's coordinate along the pulley axis \[m\].
fn coordinate(model: &Model, state: &State, p: &crate::model::PulleyInfo) -> Result<f64> {
    // (the last constrained point: the one nearest the globe)
    let (strand, u) = p.points.last().copied().unwrap_or((0, 0.5));
    Ok((spline::point(state.strand_q(model, strand), u)? - p.point).dot(&p.axis))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::ModelSpec;

    fn model_with_travel(mm: f64) -> Model {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/orbit/human_right.toml");
        let mut model = Model::compile(&ModelSpec::load(&path).unwrap()).unwrap();
        for m in &mut model.muscles {
            if let Some(p) = &mut m.pulley {
                p.travel = [-mm * 1e-3, mm * 1e-3];
            }
        }
        model
    }

    /// Primary position is the zero; a displacement outside the limits is named, one
    /// inside is not, and nothing observed names nothing.
    #[test]
    fn extremes_and_limits() {
        let model = model_with_travel(1.0);
        let mut t = PulleyTravel::new(&model).unwrap();
        assert!(t.is_empty() && t.beyond().is_empty());
        let primary = State::primary(&model);
        let d = t.displacements(&model, &primary).unwrap();
        assert_eq!(d.len(), 4, "the four recti have pulleys");
        assert!(d.iter().all(|x| *x == 0.0), "{d:?}");
        t.observe(&model, &primary).unwrap();
        assert!(t.beyond().is_empty());
        // the LR pulley 2 mm back, the MR one 0.5 mm forward
        let mut moved = vec![0.0; 4];
        moved[0] = -2e-3;
        moved[1] = 0.5e-3;
        t.take(&moved);
        assert_eq!(t.beyond(), vec![MuscleName::LR]);
        let j = t.to_json();
        assert_eq!(j["LR"]["min_mm"], json!(-2.0));
        assert_eq!(j["LR"]["max_mm"], json!(0.0));
        assert_eq!(j["MR"]["max_mm"], json!(0.5));
        assert_eq!(j["LR"]["limits_mm"], json!([-1.0, 1.0]));
        let w = t.warning(Path::new("m.json")).unwrap();
        assert!(
            w.contains("the LR pulley went beyond") && w.contains("in m.json"),
            "{w}"
        );
        assert!(warning(&[], Path::new("m.json")).is_none());
        // the default limits (±6 mm) hold it
        let mut wide = PulleyTravel::new(&model_with_travel(6.0)).unwrap();
        wide.take(&moved);
        assert!(wide.beyond().is_empty());
        // a NaN (a failed gaze) leaves the extremes as they were
        t.take(&[f64::NAN; 4]);
        assert_eq!(t.to_json()["LR"]["min_mm"], json!(-2.0));
    }

    /// Away from primary position: every control point moved by a vector d moves every
    /// material point by d (the B-spline basis sums to one), so each pulley's
    /// displacement is d along its own axis, with its sign and in metres.
    #[test]
    fn a_translation_is_read_along_each_axis() {
        let model = model_with_travel(6.0);
        let t = PulleyTravel::new(&model).unwrap();
        let mut state = State::primary(&model);
        let d = nalgebra::Vector3::new(0.7e-3, -1.3e-3, 0.4e-3);
        for q in &mut state.q {
            *q += d;
        }
        let got = t.displacements(&model, &state).unwrap();
        let axes: Vec<_> = model
            .muscles
            .iter()
            .filter_map(|m| m.pulley.as_ref().map(|p| p.axis))
            .collect();
        assert_eq!(got.len(), axes.len());
        for (g, axis) in got.iter().zip(&axes) {
            let want = d.dot(axis);
            assert!((g - want).abs() <= 1e-12, "{g} against {want}");
        }
        // (the axes differ, so the four readings do too: no one reading serves all)
        assert!(
            got.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-4),
            "{got:?}"
        );
    }
}
