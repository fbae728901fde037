//! Runner of the abducting-saccade experiment (paper §3.2, Sylvestre & Cullen 1999).
//!
//! The desired trace is `compare.data` (columns [`SACCADE_TRACE_COLUMNS`]; t = 0 at the
//! onset crossing; Fick horizontal and vertical, Listing torsion), interpolated linearly
//! in time. Then, on the experiment's time step:
//!
//! 1. the eye fixates the trace's first sample from primary position for `settle_s`;
//! 2. **run 1**: the innervation QP tracks the trace with every muscle free; its LR
//!    activation is "the computed LR innervation";
//! 3. the firing rate FR = max(0, b + k·E + r·Ė) of the desired trace (the experiment's
//!    b, k, r) is scaled affinely so that its first and last values equal run 1's LR
//!    activation there ([`scale_to_activation`]), then clipped to \[0, 1\], the range
//!    of an activation (not in the paper, whose scaled rate stays inside it: where run
//!    1 ends at full activation, as the shipped 30° saccade does, most of the pulse is
//!    at the clip, and run 2's drive is no pulse–step);
//! 4. **run 2**: from the same fixation, the `prescribed` muscle follows the scaled FR and
//!    the QP solves the others.
//!
//! Metrics, over `metric_window_ms` (relative to onset), from run 2 (run 1's are kept
//! beside them, in a `qp` object of `metrics.json`): RMSE of the horizontal position, RMSE of the
//! horizontal velocity (central differences of the simulated Fick angle against the
//! trace's analytic velocity), |peak simulated speed − peak desired speed|, and the
//! largest |Listing torsion − desired torsion|. The trace status (MODELLED for the
//! shipped Dai-waveform stand-ins) is carried into every output.

use crate::error::{Result, SimError};
use crate::experiment::{ExperimentDef, OCULOMOTOR_RANGE_DEG, SaccadeDef};
use crate::firing_rate::{AbnModel, scale_to_activation};
use crate::fixation::{Fixation, fixate};
use crate::frame::{gaze_from_fick, listing_orientation, to_fick, to_listing};
use crate::generate::SACCADE_TRACE_COLUMNS;
use crate::model::Model;
use crate::pulley_travel::PulleyTravel;
use crate::spec::MuscleName;
use crate::state::State;
use crate::stretch::StretchStatus;
use crate::table::{CsvText, Table};
use crate::track::{Plan, steps_for, track};
use crate::waveform::DaiSaccade;
use crate::workspace::Workspace;

/// A desired saccade trace.
#[derive(Debug, Clone, PartialEq)]
pub struct DesiredTrace {
    /// Time from onset \[s\], strictly increasing.
    pub t_s: Vec<f64>,
    /// Horizontal position, abduction + \[deg\].
    pub h_deg: Vec<f64>,
    /// Horizontal velocity \[deg/s\].
    pub h_vel_deg_s: Vec<f64>,
    /// Vertical position \[deg\].
    pub v_deg: Vec<f64>,
    /// Torsion (Listing) \[deg\].
    pub torsion_deg: Vec<f64>,
    /// The file's abducens firing rate \[spikes/s\]. The run does not read it: it
    /// computes the rate from the experiment's `fr_b`, `fr_k`, `fr_r` and the trace
    /// ([`load_desired`] checks a MODELLED trace's column against that rate).
    pub fr_spikes_s: Vec<f64>,
    /// Provenance status of the trace (one for the file).
    pub status: String,
}

impl DesiredTrace {
    /// Reads a trace file.
    ///
    /// # Errors
    /// [`SimError::Io`] or [`SimError::Table`] naming the file, row and column: missing
    /// column, non-finite number, non-increasing time, fewer than 3 samples, or more than
    /// one status.
    pub fn load(path: &std::path::Path) -> Result<DesiredTrace> {
        let t = Table::read(path, &SACCADE_TRACE_COLUMNS, &[])?;
        let err = |row: usize, col: &str, message: String| SimError::Table {
            path: path.to_path_buf(),
            location: format!("row {}, column `{col}`", row + 1),
            message,
        };
        if t.len() < 3 {
            return Err(SimError::Table {
                path: path.to_path_buf(),
                location: "rows".into(),
                message: format!("{} samples: need at least 3", t.len()),
            });
        }
        let mut out = DesiredTrace {
            t_s: Vec::with_capacity(t.len()),
            h_deg: Vec::with_capacity(t.len()),
            h_vel_deg_s: Vec::with_capacity(t.len()),
            v_deg: Vec::with_capacity(t.len()),
            torsion_deg: Vec::with_capacity(t.len()),
            fr_spikes_s: Vec::with_capacity(t.len()),
            status: t.str(0, "status")?.to_string(),
        };
        // the statuses of comparison data, as for the pursuit's stretch tables
        // (`StretchStatus`: MODELLED, DIGITISED, MEASURED; a free word passed, and skipped
        // the MODELLED trace's checks while the metrics carried it on)
        if !StretchStatus::ALL.iter().any(|s| s.as_str() == out.status) {
            return Err(err(
                0,
                "status",
                format!(
                    "`{}` is not a status of comparison data (expected one of {})",
                    out.status,
                    StretchStatus::ALL.map(StretchStatus::as_str).join(", ")
                ),
            ));
        }
        for r in 0..t.len() {
            let ts = t.f64(r, "t_s")?;
            if r > 0 && ts <= out.t_s[r - 1] {
                return Err(err(
                    r,
                    "t_s",
                    format!("{ts:?} is not after the previous row"),
                ));
            }
            out.t_s.push(ts);
            // whatever the status: an eye within the oculomotor range, at a speed below
            // MAX_EYE_SPEED_DEG_S (a 5000 deg sample of a DIGITISED trace drove LR to
            // full activation, and a 400 deg torsion became the torsional error metric)
            let angle = |col: &str, limit: f64, what: &str| -> Result<f64> {
                let x = t.f64(r, col)?;
                if x.abs() > limit {
                    return Err(err(r, col, format!("{x:?}: outside +/-{limit} {what}")));
                }
                Ok(x)
            };
            let range = "deg, the oculomotor range";
            let h = angle("h_deg", OCULOMOTOR_RANGE_DEG, range)?;
            let h_vel = angle(
                "h_vel_deg_s",
                MAX_EYE_SPEED_DEG_S,
                "deg/s (MAX_EYE_SPEED_DEG_S)",
            )?;
            let v = angle("v_deg", OCULOMOTOR_RANGE_DEG, range)?;
            let torsion = angle("torsion_deg", OCULOMOTOR_RANGE_DEG, range)?;
            // (read by nothing here, but part of the trace: checked alike)
            angle(
                "v_vel_deg_s",
                MAX_EYE_SPEED_DEG_S,
                "deg/s (MAX_EYE_SPEED_DEG_S)",
            )?;
            let fr = t.f64(r, "fr_spikes_s")?;
            if fr < 0.0 {
                return Err(err(
                    r,
                    "fr_spikes_s",
                    format!("{fr:?}: a firing rate is not negative"),
                ));
            }
            out.h_deg.push(h);
            out.h_vel_deg_s.push(h_vel);
            out.v_deg.push(v);
            out.torsion_deg.push(torsion);
            out.fr_spikes_s.push(fr);
            let st = t.str(r, "status")?;
            if st != out.status {
                return Err(err(
                    r,
                    "status",
                    format!("`{st}` differs from the first row's `{}`", out.status),
                ));
            }
        }
        Ok(out)
    }

    /// Linear interpolation of `ys` at `t_s`, held constant outside the trace.
    pub fn at(&self, ys: &[f64], t_s: f64) -> f64 {
        let n = self.t_s.len();
        if t_s <= self.t_s[0] {
            return ys[0];
        }
        if t_s >= self.t_s[n - 1] {
            return ys[n - 1];
        }
        let k = self.t_s.partition_point(|&x| x <= t_s) - 1;
        let w = (t_s - self.t_s[k]) / (self.t_s[k + 1] - self.t_s[k]);
        ys[k] + w * (ys[k + 1] - ys[k])
    }

    /// First and last time \[s\].
    pub fn span(&self) -> (f64, f64) {
        (self.t_s[0], self.t_s[self.t_s.len() - 1])
    }
}

/// One sample of a simulated saccade.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaccadeSample {
    /// Time from onset \[s\].
    pub t_s: f64,
    /// Fick horizontal and vertical, Listing torsion \[deg\].
    pub h_deg: f64,
    /// Vertical \[deg\].
    pub v_deg: f64,
    /// Listing torsion \[deg\].
    pub torsion_deg: f64,
    /// Horizontal velocity by central differences \[deg/s\] (one-sided at the ends).
    pub h_vel_deg_s: f64,
    /// Activations applied over the step that starts at this sample \[1\].
    pub activation: [f64; 6],
}

/// An `end_error_deg` beyond this \[deg\] is warned of by `sim run`: the saccade did not
/// reach its target by the end of the metric window (ASSUMED threshold: five times the
/// fixations' 0.2° tolerance, [`crate::fixation::AT_GAZE_TOLERANCE_DEG`]).
pub const END_ERROR_WARNING_DEG: f64 = 1.0;

/// Table 3 metrics of one run (and whether it reached its target, `end_error_deg`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaccadeMetrics {
    /// Horizontal position RMSE \[deg\].
    pub position_rmse_deg: f64,
    /// Vertical position RMSE \[deg\].
    pub vertical_rmse_deg: f64,
    /// Horizontal velocity RMSE \[deg/s\].
    pub velocity_rmse_deg_s: f64,
    /// |peak simulated − peak desired horizontal speed| \[deg/s\].
    pub peak_velocity_diff_deg_s: f64,
    /// Largest |torsion error| \[deg\].
    pub max_torsion_error_deg: f64,
    /// |simulated − desired horizontal position| at the window's last sample \[deg\]:
    /// whether the saccade reached its target (a 45° one ended at 31° with the LR
    /// saturated, said by its RMSE alone).
    pub end_error_deg: f64,
}

/// The outcome of a saccade run.
#[derive(Debug, Clone, PartialEq)]
pub struct SaccadeResult {
    /// The desired trace.
    pub desired: DesiredTrace,
    /// Run 1 (QP for every muscle), one sample per step.
    pub qp: Vec<SaccadeSample>,
    /// Run 2 (prescribed muscle driven by the scaled FR).
    pub driven: Vec<SaccadeSample>,
    /// The scaled firing rate, at the samples' times \[1\].
    pub fr_scaled: Vec<f64>,
    /// The pulleys' extremes over every step of both runs.
    pub pulley_travel: PulleyTravel,
    /// The prescribed muscle.
    pub prescribed: MuscleName,
    /// Metric window \[s\].
    pub window_s: [f64; 2],
}

/// Follows the desired trace from simulation time `t0` (= the trace's first sample).
struct TracePlan<'a> {
    trace: &'a DesiredTrace,
    t0: f64,
    h: f64,
    prescribed: Option<(MuscleName, &'a [f64])>,
}

impl TracePlan<'_> {
    fn trace_time(&self, t_s: f64) -> f64 {
        self.trace.span().0 + (t_s - self.t0)
    }
}

impl Plan for TracePlan<'_> {
    fn orientation(&self, t_s: f64) -> nalgebra::UnitQuaternion<f64> {
        let tt = self.trace_time(t_s);
        listing_orientation(&gaze_from_fick(
            self.trace.at(&self.trace.h_deg, tt),
            self.trace.at(&self.trace.v_deg, tt),
        ))
    }

    fn prescribed(&self, t_s: f64) -> [Option<f64>; 6] {
        let mut p = [None; 6];
        if let Some((m, values)) = self.prescribed {
            let k = ((t_s - self.t0) / self.h).round().max(0.0) as usize;
            p[m.index()] = Some(values[k.min(values.len() - 1)]);
        }
        p
    }
}

/// A failure of one of the saccade's two runs, saying which (the step and time alone
/// were the same for either).
fn in_run(e: SimError, run: &str) -> SimError {
    match e {
        SimError::Numerical {
            step,
            t_s,
            what,
            message,
        } => SimError::Numerical {
            step,
            t_s,
            what: format!("saccade {run}: {what}"),
            message,
        },
        other => other,
    }
}

/// Runs one tracking pass from `start`; returns one sample per step boundary.
fn pass(
    model: &Model,
    ws: &mut Workspace,
    def: &ExperimentDef,
    start: &State,
    plan: &TracePlan<'_>,
    n_steps: usize,
    travel: &mut PulleyTravel,
) -> Result<Vec<SaccadeSample>> {
    let mut state = start.clone();
    let sample = |s: &State| {
        let fick = to_fick(&s.globe_q);
        SaccadeSample {
            t_s: plan.trace_time(s.t),
            h_deg: fick.h_deg,
            v_deg: fick.v_deg,
            torsion_deg: to_listing(&s.globe_q).t_deg,
            h_vel_deg_s: 0.0,
            activation: s.activation,
        }
    };
    let mut out = vec![sample(&state)];
    track(
        model,
        ws,
        &def.innervation,
        &mut state,
        plan,
        n_steps,
        |s, _| {
            // the activation just applied belongs to the interval that began at the
            // previous sample
            if let Some(last) = out.last_mut() {
                last.activation = s.activation;
            }
            out.push(sample(s));
            travel.observe(model, s)
        },
    )?;
    let n = out.len();
    for k in 0..n {
        let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
        out[k].h_vel_deg_s = (out[b].h_deg - out[a].h_deg) / (out[b].t_s - out[a].t_s);
    }
    if let Some(last) = n.checked_sub(2).map(|k| out[k].activation) {
        out[n - 1].activation = last;
    }
    Ok(out)
}

/// The saccade's desired trace (`compare.data`), read and checked against the
/// experiment, so that every parameter the experiment states is one the trace has.
/// `sim run` and `sim validate` both read it through here.
///
/// Any trace ([`DesiredTrace::load`]): a status of comparison data (MODELLED,
/// DIGITISED, MEASURED, as [`crate::stretch::StretchStatus`]), every angle within the ±45° oculomotor range, every
/// speed within [`MAX_EYE_SPEED_DEG_S`], no negative firing rate; its amplitude within
/// [`AMPLITUDE_TOLERANCE_REL`] (2 %) of `amplitude_deg`, its first sample within
/// [`START_TOLERANCE_DEG`] of (`start_h_deg`, `elevation_deg`), and its first and last
/// times within [`TIME_TOLERANCE_MS`] of `t_start_ms` and `t_end_ms` (a trace in
/// milliseconds is refused here). A MODELLED trace must moreover be the one its
/// parameters generate (`sim generate saccade`: the Dai waveform of `amplitude_deg`,
/// `eta_deg_s`, `c_deg` from `start_h_deg`, onset at `onset_threshold_deg_s`, on the
/// trace's own sample interval) to the file's printing precision
/// ([`MODELLED_TOLERANCE_DEG`] in position, ten times that in deg/s of velocity), and
/// its `fr_spikes_s` the rate the experiment's `fr_b`, `fr_k`, `fr_r` give at its samples
/// ([`MODELLED_TOLERANCE_SPIKES_S`]); a measured or digitised trace has no waveform
/// parameters to agree with, and its firing-rate column is not read (the run computes
/// the rate from the experiment's parameters, as the paper does).
///
/// # Errors
/// [`SimError::Invalid`] without `compare.data`; as [`DesiredTrace::load`]; a
/// [`SimError::Table`] naming the file, the column and the experiment field it
/// disagrees with.
pub fn load_desired(def: &ExperimentDef, s: &SaccadeDef) -> Result<DesiredTrace> {
    let path = def.data_path().ok_or_else(|| {
        SimError::invalid(
            &def.path,
            "compare.data",
            "a saccade needs its desired trace",
        )
    })?;
    let desired = DesiredTrace::load(&path)?;
    let disagrees = |column: &str, message: String| SimError::Table {
        path: path.clone(),
        location: format!("column `{column}`"),
        message,
    };
    let n = desired.h_deg.len();
    let amplitude = desired.h_deg[n - 1] - desired.h_deg[0];
    if (amplitude - s.amplitude_deg).abs() > AMPLITUDE_TOLERANCE_REL * s.amplitude_deg {
        return Err(disagrees(
            "h_deg",
            format!(
                "the trace moves {amplitude:.3} deg; the experiment says amplitude_deg = {:?}",
                s.amplitude_deg
            ),
        ));
    }
    for (column, first, field, value) in [
        ("h_deg", desired.h_deg[0], "start_h_deg", s.start_h_deg),
        ("v_deg", desired.v_deg[0], "elevation_deg", s.elevation_deg),
    ] {
        if (first - value).abs() > START_TOLERANCE_DEG {
            return Err(disagrees(
                column,
                format!(
                    "the trace starts at {first:.3} deg; the experiment says {field} = {value:?}"
                ),
            ));
        }
    }
    for (at, t_s, field, value) in [
        ("first", desired.t_s[0], "t_start_ms", s.t_start_ms),
        ("last", desired.t_s[n - 1], "t_end_ms", s.t_end_ms),
    ] {
        if (t_s * 1e3 - value).abs() > TIME_TOLERANCE_MS {
            return Err(disagrees(
                "t_s",
                format!(
                    "the {at} sample is at {t_s:?} s; the experiment says {field} = {value:?} \
                     (t_s is in seconds from onset)"
                ),
            ));
        }
    }
    // the run scales the firing rate between its first and last values: they must differ
    let abn = AbnModel::new(s.fr_b, s.fr_k, s.fr_r)?;
    let (fr0, fr1) = (
        abn.rate(desired.h_deg[0], desired.h_vel_deg_s[0]),
        abn.rate(desired.h_deg[n - 1], desired.h_vel_deg_s[n - 1]),
    );
    if fr0 == fr1 {
        return Err(SimError::invalid(
            &def.path,
            "experiment.fr_b, fr_k, fr_r",
            format!(
                "the firing rate max(0, b + kE + rĖ) is {fr0:?} at both ends of the trace: \
                 the affine scaling to the computed LR innervation is undefined"
            ),
        ));
    }
    if desired.status == "MODELLED" {
        let dt_ms = (desired.t_s[1] - desired.t_s[0]) * 1e3;
        // the generator's grid is uniform: a row missing (or added) is named where the
        // step changes, not as a sample count against a grid guessed from the first step
        if let Some(k) = (1..n - 1).find(|&k| {
            ((desired.t_s[k + 1] - desired.t_s[k]) * 1e3 - dt_ms).abs() > TIME_TOLERANCE_MS
        }) {
            return Err(SimError::Table {
                path: path.clone(),
                location: format!("row {}, column `t_s`", k + 2),
                message: format!(
                    "a MODELLED trace is on a uniform grid, but t_s steps by {:.3} ms here \
                     where the first rows step by {dt_ms:.3} ms: a row missing or added?",
                    (desired.t_s[k + 1] - desired.t_s[k]) * 1e3
                ),
            });
        }
        // (the waveform's own refusals, e.g. a threshold above the peak velocity, name
        // the experiment's field)
        let in_experiment = |e: SimError| match e {
            SimError::Invalid { field, message, .. } => {
                let field = match field.as_str() {
                    "start_deg" => "start_h_deg",
                    "threshold_deg_s" => "onset_threshold_deg_s",
                    other => other,
                };
                SimError::invalid(&def.path, format!("experiment.{field}"), message)
            }
            other => other,
        };
        let generated = DaiSaccade::new(s.amplitude_deg, s.eta_deg_s, s.c_deg, s.start_h_deg)
            .and_then(|w| w.trace(s.onset_threshold_deg_s, s.t_start_ms, s.t_end_ms, dt_ms))
            .map_err(in_experiment)?;
        let field_list = "amplitude_deg, eta_deg_s, c_deg, start_h_deg, onset_threshold_deg_s";
        if generated.len() != n {
            return Err(disagrees(
                "t_s",
                format!(
                    "{n} samples, where the experiment's waveform ({field_list}, t_start_ms, \
                     t_end_ms) on the trace's {dt_ms:.3} ms grid has {}",
                    generated.len()
                ),
            ));
        }
        for (k, g) in generated.iter().enumerate() {
            // the generator writes max(0, b + kE + rĖ) of its own samples (a halved
            // column, or a trace made with other b, k, r, passed unseen)
            let fr = abn.rate(desired.h_deg[k], desired.h_vel_deg_s[k]);
            if (desired.fr_spikes_s[k] - fr).abs() > MODELLED_TOLERANCE_SPIKES_S {
                return Err(SimError::Table {
                    path: path.clone(),
                    location: format!("row {}, column `fr_spikes_s`", k + 1),
                    message: format!(
                        "{:?} in a MODELLED trace, where the experiment's fr_b, fr_k, fr_r \
                         give {fr:.3} at the trace's h_deg and h_vel_deg_s: the trace is not \
                         the one these parameters generate (`sim generate saccade`)",
                        desired.fr_spikes_s[k]
                    ),
                });
            }
            let checks = [
                ("t_s", desired.t_s[k] * 1e3, g.t_ms, TIME_TOLERANCE_MS),
                (
                    "h_deg",
                    desired.h_deg[k],
                    g.position_deg,
                    MODELLED_TOLERANCE_DEG,
                ),
                (
                    "h_vel_deg_s",
                    desired.h_vel_deg_s[k],
                    g.velocity_deg_s,
                    10.0 * MODELLED_TOLERANCE_DEG,
                ),
                (
                    "v_deg",
                    desired.v_deg[k],
                    s.elevation_deg,
                    START_TOLERANCE_DEG,
                ),
                // the generator's torsion is Listing's, 0 (a 30° sample passed and made
                // the torsional error metric 31°)
                (
                    "torsion_deg",
                    desired.torsion_deg[k],
                    0.0,
                    MODELLED_TOLERANCE_DEG,
                ),
            ];
            for (column, file, model, tol) in checks {
                if (file - model).abs() > tol {
                    return Err(SimError::Table {
                        path: path.clone(),
                        location: format!("row {}, column `{column}`", k + 1),
                        message: format!(
                            "{file:?} in a MODELLED trace, where the experiment's waveform \
                             ({field_list}, elevation_deg) gives {model:.6}: the trace is not \
                             the one these parameters generate (`sim generate saccade`)"
                        ),
                    });
                }
            }
        }
    }
    Ok(desired)
}

/// How far a trace's movement (last minus first sample) may differ from the
/// experiment's `amplitude_deg`, relative to it \[1\]: `sim generate saccade` refuses to
/// write a trace that misses it too.
pub const AMPLITUDE_TOLERANCE_REL: f64 = 0.02;

/// How far a trace's first sample may lie from the experiment's start position
/// (`start_h_deg`, `elevation_deg`) \[deg\]: a fixation, not a generator's precision.
pub const START_TOLERANCE_DEG: f64 = 0.5;

/// Fastest eye velocity a desired trace may give \[deg/s\]: the largest η a generated
/// waveform may take ([`crate::waveform::MAX_ETA_DEG_S`], about 7 times the main
/// sequence's), above every speed `sim generate saccade` writes (its peak is below η), so
/// a plausibility bound rather than a physiological limit (the shipped 30° trace peaks at
/// about 600 deg/s).
pub const MAX_EYE_SPEED_DEG_S: f64 = crate::waveform::MAX_ETA_DEG_S;

/// How far a trace's first and last times may lie from `t_start_ms` and `t_end_ms`
/// \[ms\]: half the shipped traces' 1 ms sample interval.
pub const TIME_TOLERANCE_MS: f64 = 0.5;

/// How far a MODELLED trace's positions may lie from the waveform its experiment's
/// parameters generate \[deg\]: the files print 6 decimals of position and 4 of velocity.
pub const MODELLED_TOLERANCE_DEG: f64 = 1e-4;

/// How far a MODELLED trace's `fr_spikes_s` may lie from max(0, b + kE + rĖ) of its own
/// position and velocity columns \[spikes/s\]: the generator prints the rate to 3
/// decimals (5e-4) from unrounded samples, whose printed rounding adds at most
/// k·5e-7 + r·5e-5, about 3e-5 for the shipped b, k, r.
pub const MODELLED_TOLERANCE_SPIKES_S: f64 = 1e-3;

/// Runs the saccade experiment.
///
/// # Errors
/// [`SimError`] from the trace file (named), an amplitude that disagrees with the
/// experiment's, the fixation, a step, or the FR scaling.
pub fn run(model: &Model, def: &ExperimentDef, s: &SaccadeDef) -> Result<SaccadeResult> {
    run_with_desired(model, def, s, load_desired(def, s)?)
}

/// Runs the saccade experiment along `desired`, the trace [`load_desired`] read for `def`
/// and `s` (a fit reads it once and runs every evaluation along the same trace); the
/// trace's checks against the experiment are [`load_desired`]'s and are not repeated.
/// [`start_fixation`], then [`run_from_fixation`].
///
/// # Errors
/// [`SimError`] from the fixation, a step, or the FR scaling.
pub fn run_with_desired(
    model: &Model,
    def: &ExperimentDef,
    s: &SaccadeDef,
    desired: DesiredTrace,
) -> Result<SaccadeResult> {
    let mut ws = Workspace::new(model)?;
    let fix = start_fixation(model, &mut ws, def, s, &desired)?;
    run_from_fixation(model, &mut ws, def, s, desired, &fix)
}

/// The fixation a saccade run starts from: the first gaze of `desired` held from
/// primary position for `s.settle_s` with the experiment's innervation settings. It
/// depends on nothing else of the experiment, so runs that share the model, those
/// settings, the start gaze and the settling time can share it (the fitter's three
/// saccades start at the same gaze: `fit` objective.rs). `ws` is `model`'s.
///
/// # Errors
/// [`SimError`] from the fixation, or a start it does not reach within
/// [`crate::fixation::AT_GAZE_TOLERANCE_DEG`].
pub fn start_fixation(
    model: &Model,
    ws: &mut Workspace,
    def: &ExperimentDef,
    s: &SaccadeDef,
    desired: &DesiredTrace,
) -> Result<Fixation> {
    fixate(
        model,
        ws,
        &def.innervation,
        &State::primary(model),
        (desired.h_deg[0], desired.v_deg[0]),
        s.settle_s,
        &[None; 6],
    )?
    .at_gaze_or(
        "saccade start",
        (desired.h_deg[0], desired.v_deg[0]),
        s.settle_s,
    )
}

/// The saccade experiment from `fix`, its [`start_fixation`]: (1) the QP tracks
/// `desired`, (2) the firing rate is scaled to the computed innervation, (3) the run
/// is repeated with the prescribed muscle driven by it. `ws` is `model`'s (the one that
/// fixated or another: the run does not depend on what it ran before).
///
/// # Errors
/// [`SimError`] from a step or the FR scaling.
pub fn run_from_fixation(
    model: &Model,
    ws: &mut Workspace,
    def: &ExperimentDef,
    s: &SaccadeDef,
    desired: DesiredTrace,
    fix: &Fixation,
) -> Result<SaccadeResult> {
    let (t_first, t_last) = desired.span();
    let n_steps = steps_for(model, t_last - t_first);
    let h = model.opt.h;
    let mut plan = TracePlan {
        trace: &desired,
        t0: fix.state.t,
        h,
        prescribed: None,
    };
    // (the pulleys over both runs)
    let mut travel = PulleyTravel::new(model)?;
    let qp = pass(model, ws, def, &fix.state, &plan, n_steps, &mut travel)
        .map_err(|e| in_run(e, "run 1 (the QP for every muscle)"))?;

    let abn = AbnModel::new(s.fr_b, s.fr_k, s.fr_r)?;
    let fr: Vec<f64> = qp
        .iter()
        .map(|x| {
            abn.rate(
                desired.at(&desired.h_deg, x.t_s),
                desired.at(&desired.h_vel_deg_s, x.t_s),
            )
        })
        .collect();
    let i = s.prescribed.index();
    // (a firing rate that cannot be scaled, e.g. max(0, b + kE + rĖ) zero throughout for
    // a very negative b, is the experiment's fr_b, fr_k, fr_r)
    let fr_scaled = scale_to_activation(&fr, qp[0].activation[i], qp[qp.len() - 1].activation[i])
        .map_err(|e| match e {
            SimError::Invalid { message, .. } => {
                SimError::invalid(&def.path, "experiment.fr_b, fr_k, fr_r", message)
            }
            other => other,
        })?
        .into_iter()
        .map(|a| a.clamp(0.0, 1.0))
        .collect::<Vec<_>>();
    plan.prescribed = Some((s.prescribed, &fr_scaled));
    let driven = pass(model, ws, def, &fix.state, &plan, n_steps, &mut travel)
        .map_err(|e| in_run(e, "run 2 (driven by the scaled firing rate)"))?;
    Ok(SaccadeResult {
        desired,
        qp,
        driven,
        fr_scaled,
        pulley_travel: travel,
        prescribed: s.prescribed,
        window_s: s.metric_window_ms.map(|x| x * 1e-3),
    })
}

impl SaccadeResult {
    /// The samples inside the metric window.
    fn in_window<'a>(
        &self,
        samples: &'a [SaccadeSample],
    ) -> impl Iterator<Item = &'a SaccadeSample> + 'a {
        let [a, b] = self.window_s;
        samples
            .iter()
            .filter(move |x| x.t_s >= a - 1e-9 && x.t_s <= b + 1e-9)
    }

    /// Table 3 metrics of a run's samples over the window.
    pub fn metrics_of(&self, samples: &[SaccadeSample]) -> SaccadeMetrics {
        let d = &self.desired;
        let inside: Vec<&SaccadeSample> = self.in_window(samples).collect();
        let rms = |f: &dyn Fn(&SaccadeSample) -> f64| {
            (inside.iter().map(|x| f(x).powi(2)).sum::<f64>() / inside.len().max(1) as f64).sqrt()
        };
        let peak = |f: &dyn Fn(&SaccadeSample) -> f64| {
            inside.iter().map(|x| f(x).abs()).fold(0.0, f64::max)
        };
        SaccadeMetrics {
            position_rmse_deg: rms(&|x| x.h_deg - d.at(&d.h_deg, x.t_s)),
            vertical_rmse_deg: rms(&|x| x.v_deg - d.at(&d.v_deg, x.t_s)),
            velocity_rmse_deg_s: rms(&|x| x.h_vel_deg_s - d.at(&d.h_vel_deg_s, x.t_s)),
            peak_velocity_diff_deg_s: (peak(&|x| x.h_vel_deg_s)
                - peak(&|x| d.at(&d.h_vel_deg_s, x.t_s)))
            .abs(),
            max_torsion_error_deg: peak(&|x| x.torsion_deg - d.at(&d.torsion_deg, x.t_s)),
            end_error_deg: inside
                .last()
                .map_or(f64::NAN, |x| (x.h_deg - d.at(&d.h_deg, x.t_s)).abs()),
        }
    }

    /// Position and velocity residuals of run 2 over the window, normalised by
    /// `position_scale_deg` and `velocity_scale_deg_s` (the fitter's residuals).
    pub fn residuals(&self, position_scale_deg: f64, velocity_scale_deg_s: f64) -> Vec<f64> {
        let d = &self.desired;
        self.in_window(&self.driven)
            .flat_map(|x| {
                [
                    (x.h_deg - d.at(&d.h_deg, x.t_s)) / position_scale_deg,
                    (x.h_vel_deg_s - d.at(&d.h_vel_deg_s, x.t_s)) / velocity_scale_deg_s,
                ]
            })
            .collect()
    }

    /// The tidy `trace.csv` table (run 2, with run 1's activation of the prescribed muscle).
    pub fn to_csv(&self) -> String {
        let d = &self.desired;
        let banner = format!(
            "abducting saccade (Wei 2010 s3.2): desired trace status {}; simulated = run 2, {} driven by the scaled firing rate; Fick h/v (abduction, elevation +), Listing torsion (rotation-vector r_y, extorsion +; 0 under Listing's law)",
            d.status, self.prescribed
        );
        let mut header = vec![
            "t_s",
            "h_desired_deg",
            "h_sim_deg",
            "h_vel_desired_deg_s",
            "h_vel_sim_deg_s",
            "v_desired_deg",
            "v_sim_deg",
            "torsion_desired_deg",
            "torsion_sim_deg",
        ];
        header.extend(MuscleName::ALL.iter().map(|m| m.as_str()));
        header.extend(["qp_activation_prescribed", "fr_scaled", "data_status"]);
        let mut w = CsvText::new(&[banner.as_str()], &header);
        let i = self.prescribed.index();
        for (k, x) in self.driven.iter().enumerate() {
            let mut row = vec![
                format!("{:.4}", x.t_s),
                format!("{:.5}", d.at(&d.h_deg, x.t_s)),
                format!("{:.5}", x.h_deg),
                format!("{:.3}", d.at(&d.h_vel_deg_s, x.t_s)),
                format!("{:.3}", x.h_vel_deg_s),
                format!("{:.5}", d.at(&d.v_deg, x.t_s)),
                format!("{:.5}", x.v_deg),
                format!("{:.5}", d.at(&d.torsion_deg, x.t_s)),
                format!("{:.5}", x.torsion_deg),
            ];
            row.extend(x.activation.iter().map(|a| format!("{a:.6}")));
            row.push(format!("{:.6}", self.qp[k].activation[i]));
            row.push(format!(
                "{:.6}",
                self.fr_scaled[k.min(self.fr_scaled.len() - 1)]
            ));
            row.push(d.status.clone());
            w.row(&row);
        }
        w.into_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A numerical failure of either run names the run; other errors pass unchanged.
    #[test]
    fn a_failed_run_is_named() {
        let e = SimError::Numerical {
            step: 58,
            t_s: 0.58,
            what: "SO trochlea".into(),
            message: "diverged".into(),
        };
        let named = in_run(e, "run 1 (the QP for every muscle)").to_string();
        assert_eq!(
            named,
            "step 58 (t = 0.580000 s): saccade run 1 (the QP for every muscle): SO trochlea: \
             diverged"
        );
        let other = in_run(SimError::model("x", "y"), "run 2").to_string();
        assert_eq!(other, "x: y");
    }
}
