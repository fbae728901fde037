//! Runner of the innervation-maps experiment (paper Fig. 5): the static activation of every
//! muscle holding each gaze of a grid.
//!
//! Reads a [`MapsDef`] and its model; each grid gaze is fixated from primary position with
//! the innervation QP ([`crate::fixation::fixate`]) for `settle_s`; writes one tidy row per
//! gaze: `h_deg, v_deg` (Fick, abduction and elevation +), the six activations, and the
//! fixation error and final speed, and a status: `ok` only for a gaze held within
//! [`crate::fixation::AT_GAZE_TOLERANCE_DEG`] (0.2°), `off gaze: …` for one the plant
//! fixated farther off (activations saturated at an extreme gaze: what the plant did,
//! not what holds the gaze), `failed: …` for one whose fixation failed.

use crate::error::Result;
use crate::experiment::{ExperimentDef, MapsDef};
use crate::fixation::{fixate, off_gaze, per_gaze};
use crate::model::Model;
use crate::pulley_travel::PulleyTravel;
use crate::spec::MuscleName;
use crate::state::State;
use crate::table::{CsvText, finite_cell};

/// One grid gaze.
#[derive(Debug, Clone, PartialEq)]
pub struct MapPoint {
    /// Horizontal gaze, abduction + \[deg\].
    pub h_deg: f64,
    /// Vertical gaze, elevation + \[deg\].
    pub v_deg: f64,
    /// Static activations \[1\].
    pub activation: [f64; 6],
    /// Fixation error at the end \[deg\].
    pub error_deg: f64,
    /// Angular speed at the end \[deg/s\].
    pub speed_deg_s: f64,
    /// Each pulley's displacement from primary position at the end
    /// ([`PulleyTravel::displacements`]) \[m\]; empty where the gaze failed.
    pub pulley_m: Vec<f64>,
    /// `ok`, `off gaze: <error> deg from it` ([`off_gaze`]), or the error that
    /// stopped this fixation (its numbers are then NaN and the row's cells are left
    /// empty).
    pub status: String,
}

/// Fixates every gaze of the grid (vertical-major order; the gazes side by side on the
/// current rayon pool, [`per_gaze`]). A gaze whose fixation fails
/// (for example the SO tendon sliding out of its proximal strand at an extreme gaze) is
/// kept as a failed point with the error as its status; the others still run.
///
/// # Errors
/// As [`Workspace::new`](crate::workspace::Workspace::new).
pub fn run(model: &Model, def: &ExperimentDef, maps: &MapsDef) -> Result<Vec<MapPoint>> {
    let start = State::primary(model);
    let travel = PulleyTravel::new(model)?;
    let gazes: Vec<(f64, f64)> = maps.grid.gazes().collect();
    per_gaze(model, &gazes, |ws, (h, v)| {
        // a gaze the plant cannot reach is recorded as failed, with its reason
        let fixed = fixate(
            model,
            ws,
            &def.innervation,
            &start,
            (h, v),
            maps.settle_s,
            &[None; 6],
        );
        match fixed.and_then(|f| Ok((travel.displacements(model, &f.state)?, f))) {
            Ok((pulley_m, f)) => MapPoint {
                h_deg: h,
                v_deg: v,
                activation: f.activation,
                error_deg: f.error_deg,
                speed_deg_s: f.speed_deg_s,
                pulley_m,
                status: off_gaze(f.error_deg).unwrap_or_else(|| "ok".into()),
            },
            Err(e) => MapPoint {
                h_deg: h,
                v_deg: v,
                activation: [f64::NAN; 6],
                error_deg: f64::NAN,
                speed_deg_s: f64::NAN,
                pulley_m: Vec::new(),
                status: format!("failed: {e}"),
            },
        }
    })
}

/// The tidy `maps.csv` table.
pub fn to_csv(points: &[MapPoint]) -> String {
    let mut header = vec!["h_deg", "v_deg"];
    header.extend(MuscleName::ALL.iter().map(|m| m.as_str()));
    header.extend(["fixation_error_deg", "final_speed_deg_s", "status"]);
    let mut w = CsvText::new(
        &[
            "innervation maps (Wei 2010 Fig. 5): static activations holding each Fick gaze (abduction, elevation +), Listing's law",
        ],
        &header,
    );
    for p in points {
        let mut row = vec![format!("{}", p.h_deg), format!("{}", p.v_deg)];
        row.extend(p.activation.iter().map(|a| finite_cell(*a, 6)));
        // (to 1e-6 deg: the held gazes' errors are about 1e-4 deg, which 4 decimals
        // rounded alike)
        row.push(finite_cell(p.error_deg, 6));
        row.push(finite_cell(p.speed_deg_s, 4));
        row.push(p.status.clone());
        w.row(&row);
    }
    w.into_string()
}
