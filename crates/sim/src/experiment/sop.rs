//! Runner of the acute superior oblique palsy experiment (paper §3.3).
//!
//! For each gaze of the grid: fixate it from primary position with the innervation QP for
//! `settle_s` ([`crate::fixation::fixate`]); then set the palsied muscle's activation to
//! zero, keep the other five at their fixation values, and simulate without the solver to
//! rest ([`crate::track::hold_until_rest`]): for at least `settle_s`, then until the
//! angular speed has stayed below `rest_speed_deg_s` for 50 ms, at most `max_settle_s`.
//! The deviation is the final orientation minus the fixated one in Fick angles
//! (horizontal abduction +, vertical elevation +, torsion extorsion +). A gaze whose
//! fixation or palsy run fails, or that is not at rest by `max_settle_s`, is kept with
//! that as its status, as in the maps runner, and left out of the metrics.
//!
//! Why to rest and not for a fixed time: on the default model the palsied eye creeps
//! with a time constant of about 0.5 s (at 10° abduction, 20° depression: 7.1°/s after
//! 0.5 s, 1.8°/s after 1 s, 0.01°/s after 3.5 s), so the deviation after 1 s, which this
//! runner reported before 2026-12-21, was 0.9° short of the rest value horizontally.

use crate::error::Result;
use crate::experiment::{ExperimentDef, SopDef};
use crate::fixation::{fixate, off_gaze, per_gaze};
use crate::frame::to_fick;
use crate::model::Model;
use crate::pulley_travel::PulleyTravel;
use crate::state::State;
use crate::table::{CsvText, finite_cell};
use crate::track::{Settled, hold_until_rest};
use crate::workspace::Workspace;

/// One grid gaze of the palsy experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct SopPoint {
    /// Horizontal gaze \[deg\].
    pub h_deg: f64,
    /// Vertical gaze \[deg\].
    pub v_deg: f64,
    /// Deviation after the palsy: horizontal, vertical, torsion \[deg\].
    pub dev_deg: [f64; 3],
    /// Fixation error before the palsy \[deg\].
    pub fixation_error_deg: f64,
    /// Angular speed at the end of the palsy run \[deg/s\].
    pub final_speed_deg_s: f64,
    /// Duration of the palsy run \[s\].
    pub palsy_s: f64,
    /// Each pulley's displacement from primary position at the end of the palsy run
    /// ([`PulleyTravel::displacements`]) \[m\]; empty where the gaze failed.
    pub pulley_m: Vec<f64>,
    /// `ok` or the error.
    pub status: String,
}

/// What one gaze's palsy run gives ([`SopPoint`] before its status).
struct Palsy {
    dev_deg: [f64; 3],
    fixation_error_deg: f64,
    final_speed_deg_s: f64,
    settled: Settled,
    pulley_m: Vec<f64>,
}

fn one(
    model: &Model,
    ws: &mut Workspace,
    def: &ExperimentDef,
    sop: &SopDef,
    travel: &PulleyTravel,
    gaze: (f64, f64),
) -> Result<Palsy> {
    let fix = fixate(
        model,
        ws,
        &def.innervation,
        &State::primary(model),
        gaze,
        sop.settle_s,
        &[None; 6],
    )?;
    let before = to_fick(&fix.state.globe_q);
    let mut a = fix.activation;
    a[sop.palsied.index()] = 0.0;
    let mut state = fix.state;
    let settled = hold_until_rest(
        model,
        ws,
        &mut state,
        a,
        (sop.settle_s, sop.max_settle_s),
        sop.rest_speed_deg_s,
    )?;
    let after = to_fick(&state.globe_q);
    Ok(Palsy {
        dev_deg: [
            after.h_deg - before.h_deg,
            after.v_deg - before.v_deg,
            after.t_deg - before.t_deg,
        ],
        fixation_error_deg: fix.error_deg,
        final_speed_deg_s: state.omega.norm().to_degrees(),
        settled,
        pulley_m: travel.displacements(model, &state)?,
    })
}

/// Runs the palsy experiment on every grid gaze (vertical-major order; the gazes side
/// by side on the current rayon pool, [`per_gaze`]).
///
/// # Errors
/// As [`Workspace::new`]; failures at a gaze are recorded in its status.
pub fn run(model: &Model, def: &ExperimentDef, sop: &SopDef) -> Result<Vec<SopPoint>> {
    let travel = PulleyTravel::new(model)?;
    let gazes: Vec<(f64, f64)> = sop.grid.gazes().collect();
    per_gaze(model, &gazes, |ws, (h, v)| {
        match one(model, ws, def, sop, &travel, (h, v)) {
            Ok(Palsy {
                dev_deg,
                fixation_error_deg: err,
                final_speed_deg_s: speed,
                settled,
                pulley_m,
            }) => SopPoint {
                h_deg: h,
                v_deg: v,
                dev_deg,
                fixation_error_deg: err,
                final_speed_deg_s: speed,
                palsy_s: settled.duration_s,
                pulley_m,
                status: if let Some(off) = off_gaze(err) {
                    // the palsy started from another gaze than the point's
                    format!("{off} before the palsy")
                } else if settled.at_rest {
                    "ok".into()
                } else {
                    format!(
                        "not at rest: {speed:.4} deg/s after {:.3} s (max_settle_s)",
                        settled.duration_s
                    )
                },
            },
            Err(e) => SopPoint {
                h_deg: h,
                v_deg: v,
                dev_deg: [f64::NAN; 3],
                fixation_error_deg: f64::NAN,
                final_speed_deg_s: f64::NAN,
                palsy_s: f64::NAN,
                pulley_m: Vec::new(),
                status: format!("failed: {e}"),
            },
        }
    })
}

/// The tidy `sop.csv` table.
pub fn to_csv(points: &[SopPoint], palsied: &str) -> String {
    let banner = format!(
        "acute {palsied} palsy (Wei 2010 s3.3): deviation after the palsy, Fick degrees (abduction, elevation, extorsion +)"
    );
    let mut w = CsvText::new(
        &[banner.as_str()],
        &[
            "h_deg",
            "v_deg",
            "dev_h_deg",
            "dev_v_deg",
            "dev_t_deg",
            "fixation_error_deg",
            "final_speed_deg_s",
            "palsy_s",
            "status",
        ],
    );
    for p in points {
        w.row(&[
            p.h_deg.to_string(),
            p.v_deg.to_string(),
            finite_cell(p.dev_deg[0], 4),
            finite_cell(p.dev_deg[1], 4),
            finite_cell(p.dev_deg[2], 4),
            finite_cell(p.fixation_error_deg, 4),
            finite_cell(p.final_speed_deg_s, 4),
            finite_cell(p.palsy_s, 3),
            p.status.clone(),
        ]);
    }
    w.into_string()
}
