//! Static fixation: the activations that hold a gaze (DESIGN §5–6; used by the innervation
//! maps and the SOP experiment).
//!
//! The eye is driven from its current state towards the Listing's-law orientation of the
//! gaze by the innervation solver ([`crate::track`] with a constant plan): each step the QP picks the
//! activations whose predicted ω⁺ best matches the target velocity (feedback on the
//! orientation error), with the paper's lower bounds. After `settle_s` the eye is at rest
//! at the gaze and the activations are the static innervation of that gaze.

use crate::error::{Result, SimError};
use crate::experiment::InnervationSettings;
use crate::frame::{gaze_from_fick, listing_orientation};
use crate::model::Model;
use crate::state::State;
use crate::track::{Hold, orientation_error_deg, steps_for, track};
use crate::workspace::Workspace;
use rayon::prelude::*;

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

/// How far a fixation may end from its gaze and still count as holding it \[deg\]:
/// the acceptance bound for the grid fixations ("within 0.2°"). A runner
/// reports a gaze fixated farther off as not reached (maps, SOP: in the point's status)
/// or refuses to start from it (pursuit, saccade), rather than use activations that do
/// not hold the gaze they are filed under.
pub const AT_GAZE_TOLERANCE_DEG: f64 = 0.2;

/// How a grid point's status begins when its fixation ended farther than
/// [`AT_GAZE_TOLERANCE_DEG`] from the gaze ([`off_gaze`]).
pub const OFF_GAZE: &str = "off gaze";

/// `None` for a fixation error within [`AT_GAZE_TOLERANCE_DEG`]; otherwise the status
/// of a grid point fixated this far off, `off gaze: <error> deg from it` (the maps and
/// the SOP report such points so, and keep their numbers: they are what the plant did,
/// not what holds the gaze).
pub fn off_gaze(error_deg: f64) -> Option<String> {
    (error_deg > AT_GAZE_TOLERANCE_DEG).then(|| format!("{OFF_GAZE}: {error_deg:.3} deg from it"))
}

impl Fixation {
    /// Whether the fixation ended within [`AT_GAZE_TOLERANCE_DEG`] of its gaze.
    pub fn at_gaze(&self) -> bool {
        self.error_deg <= AT_GAZE_TOLERANCE_DEG
    }

    /// `Ok(self)` at the gaze; otherwise [`SimError::Model`] naming `what` (the start
    /// of a run), the gaze, the error and the settling time, and what to change.
    ///
    /// # Errors
    /// When the fixation ended farther than [`AT_GAZE_TOLERANCE_DEG`] from its gaze.
    pub fn at_gaze_or(self, what: &str, gaze_deg: (f64, f64), settle_s: f64) -> Result<Self> {
        if self.at_gaze() {
            return Ok(self);
        }
        Err(SimError::model(
            what,
            format!(
                "the eye is {:.2} deg from the gaze ({:?}, {:?}) deg after settle_s = {settle_s:?} s \
                 of fixation (tolerance {AT_GAZE_TOLERANCE_DEG} deg): lengthen settle_s, or \
                 check the innervation settings (feedback_gain_per_s, the weights, the activation \
                 time constants) or whether the muscles are strong enough to hold the gaze",
                self.error_deg, gaze_deg.0, gaze_deg.1
            ),
        ))
    }
}

/// Drives `start` to the Listing orientation of the Fick gaze (`h_deg`, `v_deg`) for
/// `settle_s` seconds with the innervation QP; `prescribed` muscles keep their value.
///
/// # Errors
/// As [`crate::track::track`].
pub fn fixate(
    model: &Model,
    ws: &mut Workspace,
    settings: &InnervationSettings,
    start: &State,
    gaze_deg: (f64, f64),
    settle_s: f64,
    prescribed: &[Option<f64>; 6],
) -> Result<Fixation> {
    let plan = Hold {
        orientation: listing_orientation(&gaze_from_fick(gaze_deg.0, gaze_deg.1)),
        prescribed: *prescribed,
    };
    let mut state = start.clone();
    let n = steps_for(model, settle_s);
    track(model, ws, settings, &mut state, &plan, n, |_, _| Ok(()))?;
    Ok(Fixation {
        error_deg: orientation_error_deg(&state, &plan.orientation),
        speed_deg_s: state.omega.norm().to_degrees(),
        activation: state.activation,
        state,
    })
}

/// `f` at every gaze of `gazes`, on the current rayon pool, each call with a workspace
/// of its own thread; the results in the gazes' order. The grid experiments (maps, SOP)
/// run their independent fixations this way: a gaze's result does not depend on which
/// workspace ran it or what it ran before (every step refills what it reads), so the
/// numbers are the same for any thread count (tested).
///
/// # Errors
/// As [`Workspace::new`].
pub fn per_gaze<T: Send>(
    model: &Model,
    gazes: &[(f64, f64)],
    f: impl Fn(&mut Workspace, (f64, f64)) -> T + Sync + Send,
) -> Result<Vec<T>> {
    // a workspace that cannot be built is the run's error, reported once
    Workspace::new(model)?;
    gazes
        .par_iter()
        .map_init(
            || Workspace::new(model),
            |ws, &gaze| match ws {
                Ok(ws) => Ok(f(ws, gaze)),
                Err(e) => Err(SimError::model("workspace", e.to_string())),
            },
        )
        .collect()
}
