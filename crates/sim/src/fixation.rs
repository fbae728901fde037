//! Static fixation: the activations that hold a gaze (DESIGN §5–6; used by the innervation
//! maps and the SOP experiment).
//!
//! The eye is driven from its current state towards the Listing's-law orientation of the
//! gaze by the innervation solver ([`crate::innervation`]): each step the QP picks the
//! activations whose predicted ω⁺ best matches the target velocity (feedback on the
//! orientation error), with the paper's lower bounds. After `settle_s` the eye is at rest
//! at the gaze and the activations are the static innervation of that gaze.

use nalgebra::Vector3;

use crate::error::Result;
use crate::experiment::InnervationSettings;
use crate::frame::{gaze_from_fick, listing_orientation};
use crate::innervation::{InnervationQp, lower_bounds_at, target_velocity};
use crate::model::Model;
use crate::state::State;
use crate::step::{Sensitivity, StepInput, step_driven};
use crate::workspace::Workspace;

/// The result of a fixation.
#[derive(Debug, Clone, PartialEq)]
pub struct Fixation {
    /// The settled state.
    pub state: State,
    /// The activations holding it, [`crate::spec::MuscleName::ALL`] order \[1\].
    pub activation: [f64; 6],
    /// Angle between the reached and the desired orientation \[deg\].
    pub error_deg: f64,
    /// Angular speed at the end \[deg/s\].
    pub speed_deg_s: f64,
}

/// Drives `start` to the Listing orientation of the Fick gaze (`h_deg`, `v_deg`) for
/// `settle_s` seconds with the innervation QP; `prescribed` muscles keep their value.
///
/// # Errors
/// As [`step_driven`] and [`InnervationQp`].
pub fn fixate(
    model: &Model,
    ws: &mut Workspace,
    settings: &InnervationSettings,
    start: &State,
    gaze_deg: (f64, f64),
    settle_s: f64,
    prescribed: &[Option<f64>; 6],
) -> Result<Fixation> {
    let desired = listing_orientation(&gaze_from_fick(gaze_deg.0, gaze_deg.1));
    let mut qp = InnervationQp::new(settings)?;
    let mut state = start.clone();
    let mut warm = state.activation;
    let n = (settle_s / model.opt.h).round().max(1.0) as usize;
    let gain = settings.feedback_gain_per_s;
    for _ in 0..n {
        let mut choose = |sens: &Sensitivity, s: &State| -> Result<[f64; 6]> {
            let v_x = target_velocity(&s.globe_q, &desired, &Vector3::zeros(), gain);
            let lower = lower_bounds_at(settings, &s.globe_q, &s.omega);
            qp.solve(&sens.h_x, &sens.v_f, &v_x, &lower, prescribed, &mut warm)?;
            Ok(warm)
        };
        let input = StepInput {
            activation: state.activation,
            lock_globe: false,
        };
        step_driven(model, &mut state, ws, &input, Some(&mut choose))?;
    }
    Ok(Fixation {
        error_deg: (desired * state.globe_q.inverse()).angle().to_degrees(),
        speed_deg_s: state.omega.norm().to_degrees(),
        activation: state.activation,
        state,
    })
}
