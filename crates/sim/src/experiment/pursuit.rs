//! Runner of the smooth-pursuit strain experiment (paper §3.1, Piccirelli et al. 2007).
//!
//! 1. From primary position the eye fixates the start, +amplitude (abduction), for
//!    `settle_s` ([`crate::fixation::fixate`]).
//! 2. It tracks E(t) = A·cos(π t / T), zero elevation, Listing's law, for T seconds with
//!    the innervation QP ([`crate::track`]).
//! 3. Each tracked muscle's path is split, in primary position, into as many
//!    equal-arc-length segments as the experiment names (anterior first). The path
//!    (`segment_path`) is the paper's "EOM path", the global-layer belly and its tendon
//!    from the origin to the insertion (`"belly_and_tendon"`, the default and the shipped
//!    files' setting), or the belly alone, origin to belly–tendon junction (`"belly"`).
//!    The split points are material points (a strand and a spline parameter on it): the
//!    segment length at a frame is the arc length between the same points, across the
//!    belly–tendon junction where a segment spans it, and the stretch ratio is that
//!    length over its length at frame 1 (t = 0, the start of the movement;
//!    `stretch_reference = "frame1"`).
//!
//! The path is the paper's because its result depends on it: "the anterior part contains
//! more tendinous tissue and deforms the least" (§3.1). With the LR's 37.5 mm belly and
//! 7.7 mm tendon, about half the anterior third is tendon. Measured on the shipped
//! pursuit (Wei's configuration, 2026-12-24), the stretch ratios at frame 15:
//!
//! | path | LR anterior / middle / posterior | MR anterior / middle / posterior |
//! |---|---|---|
//! | `belly_and_tendon` | 1.133 / 1.306 / 1.213 | 0.859 / 0.749 / 0.798 |
//! | `belly` | 1.265 / 1.313 / 1.201 | 0.776 / 0.748 / 0.804 |
//!
//! so the paper's order (middle > posterior > anterior) holds for both muscles with the
//! paper's path, and with the belly alone the anterior segment deformed more than the
//! posterior one (before 2026-12-24 the belly alone was the only path, and that order
//! was attributed to Wei's configuration).
//!
//! Comparison (`compare.data`, a [`StretchTable`]): the paper's Table 2 metric, the mean
//! percentage difference |S_s − S_e| / S_e · 100 per segment with S the stretch ratio
//! (Wei Fig. 7 plots stretch ratios), averaged over frames 2…N — frame 1 is the
//! reference, where both are 1 by construction — and SD-normalised residuals
//! (S_s − mean) / sd, the fitter's residuals.
//!
//! Choice written down: the global layer is the one tracked because it runs the full
//! belly; the orbital layer ends on its pulley in the active-pulley variant.

use std::collections::BTreeMap;

use crate::error::{Result, SimError};
use crate::experiment::{ExperimentDef, PursuitDef};
use crate::fixation::fixate;
use crate::frame::{gaze_from_fick, listing_orientation, to_fick, to_listing};
use crate::model::{Model, Role};
use crate::pulley_travel::PulleyTravel;
use crate::spec::MuscleName;
use crate::spline;
use crate::state::State;
use crate::stretch::{HorizontalRectus, Segment, StretchTable};
use crate::table::CsvText;
use crate::track::{Plan, steps_for, track};
use crate::waveform::PursuitProtocol;
use crate::workspace::Workspace;

/// One simulated (muscle, segment, frame) stretch ratio, with the data beside it.
#[derive(Debug, Clone, PartialEq)]
pub struct StretchSample {
    /// Muscle.
    pub muscle: MuscleName,
    /// Segment name (anterior first).
    pub segment: String,
    /// MRI frame, 1-based.
    pub frame: usize,
    /// Time from movement start \[s\].
    pub t_s: f64,
    /// Simulated stretch ratio relative to frame 1 \[1\].
    pub simulated: f64,
    /// Data mean and SD at this frame, if the data have it \[1\].
    pub data: Option<(f64, f64)>,
    /// Simulated horizontal eye position (Fick, abduction +) \[deg\].
    pub eye_h_deg: f64,
    /// Target horizontal eye position \[deg\].
    pub target_h_deg: f64,
}

/// Columns of the pursuit runner's `stretch.csv`, in order.
pub const STRETCH_COLUMNS: [&str; 10] = [
    "muscle",
    "segment",
    "frame",
    "t_s",
    "simulated",
    "data_mean",
    "data_sd",
    "data_status",
    "eye_h_deg",
    "target_h_deg",
];

/// The outcome of a pursuit run.
#[derive(Debug, Clone, PartialEq)]
pub struct PursuitResult {
    /// Every (muscle, segment, frame), muscle-major, then segment, then frame.
    pub samples: Vec<StretchSample>,
    /// Status of the comparison data (MODELLED, DIGITISED, ...), if there are data.
    pub data_status: Option<String>,
    /// Largest |simulated − target| horizontal position over the movement \[deg\].
    pub max_tracking_error_deg: f64,
    /// Largest |simulated vertical position| over the movement (the target stays at 0)
    /// \[deg\], Fick.
    pub max_vertical_error_deg: f64,
    /// Largest |Listing torsion| over the movement (the innervation solver tracks
    /// Listing's law, torsion 0) \[deg\].
    pub max_listing_torsion_deg: f64,
    /// The pulleys' extremes over every step of the movement.
    pub pulley_travel: PulleyTravel,
}

/// The pursuit target: the start position until `t0`, then the half cosine.
struct PursuitPlan {
    protocol: PursuitProtocol,
    t0: f64,
}

impl PursuitPlan {
    fn h_deg(&self, t_s: f64) -> f64 {
        let tau = (t_s - self.t0).clamp(0.0, self.protocol.duration_s);
        self.protocol.position_deg(tau)
    }
}

impl Plan for PursuitPlan {
    fn orientation(&self, t_s: f64) -> nalgebra::UnitQuaternion<f64> {
        listing_orientation(&gaze_from_fick(self.h_deg(t_s), 0.0))
    }
}

/// A material point of a segmented path: the piece (strand) of the path it lies on and
/// its spline parameter there.
#[derive(Debug, Clone, Copy)]
struct PathPoint {
    piece: usize,
    u: f64,
}

/// A muscle's segmented path, its strands anterior first, and its split points u_0 … u_N.
#[derive(Debug, Clone)]
struct SplitPath {
    strands: Vec<usize>,
    points: Vec<PathPoint>,
}

/// Arc length of a strand from its anterior end, u = 1, to `u` \[m\].
fn arc_from_anterior(q: &[nalgebra::Vector3<f64>], u: f64) -> Result<f64> {
    spline::arc_length(q, u, 1.0).map(f64::abs)
}

/// The strands of a muscle's path, anterior first: its global-layer belly, and with
/// `segment_path = "belly_and_tendon"` the tendon before it. Each runs from its anterior
/// end at u = 1 to u = 0: every strand of a muscle runs from its origin end at u = 0 to
/// its insertion end at u = 1 as the model builds it (the belly's last control point
/// joins the tendon's first, the tendon's last is the insertion). (Which end lies nearer
/// the globe centre does not tell: both ends of the LR tendon lie on the globe, their
/// distances from its centre 1e-17 m apart.)
fn path_strands(model: &Model, muscle: MuscleName, segment_path: &str) -> Result<Vec<usize>> {
    let info = &model.muscles[muscle.index()];
    let belly = info
        .bellies
        .iter()
        .copied()
        .find(|&s| model.strands[s].role == Role::GlobalBelly)
        .ok_or_else(|| {
            SimError::model(
                "pursuit",
                format!("{muscle} has no global-layer belly strand to split into segments"),
            )
        })?;
    if segment_path != "belly_and_tendon" {
        return Ok(vec![belly]);
    }
    let tendon = info.tendon.ok_or_else(|| {
        SimError::model(
            "pursuit",
            format!("{muscle} has no tendon for segment_path = \"belly_and_tendon\""),
        )
    })?;
    Ok(vec![tendon, belly])
}

/// Material split points of a muscle's path ([`path_strands`]) into `n` segments of
/// equal arc length in primary position, anterior end first.
fn split_points(
    model: &Model,
    primary: &State,
    muscle: MuscleName,
    n: usize,
    segment_path: &str,
) -> Result<SplitPath> {
    let strands = path_strands(model, muscle, segment_path)?;
    let lengths = strands
        .iter()
        .map(|&s| arc_from_anterior(primary.strand_q(model, s), 0.0))
        .collect::<Result<Vec<f64>>>()?;
    let total: f64 = lengths.iter().sum();
    let mut points = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let mut target = total * k as f64 / n as f64;
        // the strand the point lies on (the last one takes the far end and rounding)
        let mut piece = 0;
        while piece + 1 < strands.len() && target > lengths[piece] {
            target -= lengths[piece];
            piece += 1;
        }
        let q = primary.strand_q(model, strands[piece]);
        // arc length from the anterior end grows as u falls: bisection to 1e-12
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if arc_from_anterior(q, 1.0 - mid)? < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        points.push(PathPoint {
            piece,
            u: 1.0 - 0.5 * (lo + hi),
        });
    }
    Ok(SplitPath { strands, points })
}

/// Segment lengths between consecutive split points at `state` \[m\].
fn segment_lengths(model: &Model, state: &State, path: &SplitPath) -> Result<Vec<f64>> {
    let arc = |piece: usize, a: f64, b: f64| -> Result<f64> {
        let q = state.strand_q(model, path.strands[piece]);
        spline::arc_length(q, a.min(b), a.max(b)).map(f64::abs)
    };
    path.points
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            if a.piece == b.piece {
                return arc(a.piece, a.u, b.u);
            }
            // to the posterior end (u = 0) of a's strand, the whole strands between, from
            // the anterior end (u = 1) of b's
            let mut len = arc(a.piece, 0.0, a.u)?;
            for k in a.piece + 1..b.piece {
                len += arc(k, 0.0, 1.0)?;
            }
            Ok(len + arc(b.piece, b.u, 1.0)?)
        })
        .collect()
}

/// How far a data row's `t_s` may lie from its frame's time in the protocol \[s\]: times
/// written to the millisecond pass. The simulation is sampled at the protocol's frame
/// times, not at the data's, so a row further off (a table digitised with other frame
/// times, `sim import-digitised`'s `frames_s`) is refused rather than compared at a time
/// it does not describe.
pub const DATA_TIME_TOLERANCE_S: f64 = 1e-3;

/// The pursuit's comparison data (`compare.data`), if it has any, read and checked as
/// [`StretchTable::load`] does, and against the experiment: every muscle it tracks has
/// data for every segment, with at least one frame after the reference frame 1 (a
/// muscle or segment without such data would drop out of the metrics unnoticed), and
/// every data row's time is its frame's time in the protocol (frame k at
/// (k − 1)·`frame_interval_s`, within [`DATA_TIME_TOLERANCE_S`]) and within its
/// `n_frames`. `sim run` and `sim validate` both read it through here.
///
/// # Errors
/// As [`StretchTable::load`], naming the file and the row and column; a
/// [`SimError::Table`] naming the file for a tracked muscle or segment without data,
/// or a row whose frame or time disagrees with the protocol.
pub fn load_data(def: &ExperimentDef, p: &PursuitDef) -> Result<Option<StretchTable>> {
    let Some(path) = def.data_path() else {
        return Ok(None);
    };
    let table = StretchTable::load(&path)?;
    for &m in &p.muscles {
        let muscle = HorizontalRectus::parse(m.as_str()).ok_or_else(|| SimError::Table {
            path: path.clone(),
            location: "column `muscle`".into(),
            message: format!("the experiment tracks {m}, and a stretch table holds LR and MR only"),
        })?;
        // (the experiment's segments are these thirds: its validation requires them)
        // frame 1 is the ratios' reference and is not compared (`mpd_percent`), so a
        // series of frame 1 alone would drop out of the metrics unnoticed
        for segment in Segment::ALL {
            let series = table.series(muscle, segment);
            if !series.iter().any(|r| r.frame > 1) {
                let what = if series.is_empty() {
                    "no rows"
                } else {
                    "only the reference frame 1, which is not compared,"
                };
                return Err(SimError::Table {
                    path: path.clone(),
                    location: "column `segment`".into(),
                    message: format!(
                        "{what} for {muscle} {segment}, which the experiment tracks \
                         (experiment.muscles, experiment.segments): it needs a row of \
                         a later frame"
                    ),
                });
            }
        }
    }
    for (k, r) in table.rows().iter().enumerate() {
        let t_frame = (r.frame as f64 - 1.0) * p.frame_interval_s;
        let location = |c: &str| format!("row {}, column `{c}`", k + 1);
        if r.frame > p.n_frames {
            return Err(SimError::Table {
                path: path.clone(),
                location: location("frame"),
                message: format!(
                    "frame {} is past the experiment's n_frames = {}",
                    r.frame, p.n_frames
                ),
            });
        }
        // the simulation is sampled at the protocol's frame times, so a row's time must
        // be that frame's (up to times written to the millisecond)
        if (r.t_s - t_frame).abs() > DATA_TIME_TOLERANCE_S {
            return Err(SimError::Table {
                path: path.clone(),
                location: location("t_s"),
                message: format!(
                    "{:.4} s, where frame {} of the experiment's protocol is at {t_frame:.4} s \
                     (frame_interval_s = {:?}): the simulation is sampled at the protocol's \
                     times, so a row's time must be its frame's within {} ms (data digitised \
                     at other times need frames_s of the protocol's, or another protocol)",
                    r.t_s,
                    r.frame,
                    p.frame_interval_s,
                    DATA_TIME_TOLERANCE_S * 1e3
                ),
            });
        }
    }
    Ok(Some(table))
}

/// Runs the pursuit experiment.
///
/// # Errors
/// [`SimError`] from loading the data, the fixation or a step (naming the step and time).
pub fn run(model: &Model, def: &ExperimentDef, p: &PursuitDef) -> Result<PursuitResult> {
    run_with_data(model, def, p, load_data(def, p)?.as_ref())
}

/// Runs the pursuit experiment against `data`, the table [`load_data`] read for `def` and
/// `p` (a fit reads it once and runs every evaluation against the same table; `None`
/// compares with nothing); the table's checks against the experiment are
/// [`load_data`]'s and are not repeated.
///
/// # Errors
/// [`SimError`] from the fixation or a step (naming the step and time).
pub fn run_with_data(
    model: &Model,
    def: &ExperimentDef,
    p: &PursuitDef,
    data: Option<&StretchTable>,
) -> Result<PursuitResult> {
    let protocol = PursuitProtocol::new(
        p.amplitude_deg,
        p.duration_s,
        p.frame_interval_s,
        p.n_frames,
    )?;
    let mut ws = Workspace::new(model)?;
    let primary = State::primary(model);
    let n_seg = p.segments.len();
    let splits = p
        .muscles
        .iter()
        .map(|&m| split_points(model, &primary, m, n_seg, &p.segment_path))
        .collect::<Result<Vec<_>>>()?;

    let start = fixate(
        model,
        &mut ws,
        &def.innervation,
        &primary,
        (p.amplitude_deg, 0.0),
        p.settle_s,
        &[None; 6],
    )?
    .at_gaze_or("pursuit start", (p.amplitude_deg, 0.0), p.settle_s)?;
    let mut state = start.state;
    let plan = PursuitPlan {
        protocol,
        t0: state.t,
    };
    let h = model.opt.h;
    // frame n (1-based) is recorded after step round((n-1)·Δ/h) of the movement
    let frame_step: Vec<usize> = protocol
        .frame_times_s()
        .iter()
        .map(|t| (t / h).round() as usize)
        .collect();
    let n_steps = steps_for(model, p.duration_s);

    // lengths[muscle][frame][segment], eye position per frame
    let mut lengths: Vec<Vec<Vec<f64>>> = vec![Vec::new(); splits.len()];
    let mut eye = Vec::new();
    let mut record = |state: &State| -> Result<()> {
        for (k, path) in splits.iter().enumerate() {
            lengths[k].push(segment_lengths(model, state, path)?);
        }
        eye.push(to_fick(&state.globe_q).h_deg);
        Ok(())
    };
    record(&state)?;
    // largest horizontal, vertical and torsional departures from the target
    let (mut max_err, mut max_v, mut max_t): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut travel = PulleyTravel::new(model)?;
    travel.observe(model, &state)?;
    let mut done = 0usize;
    let mut next_frame = 1;
    track(
        model,
        &mut ws,
        &def.innervation,
        &mut state,
        &plan,
        n_steps,
        |s, _| {
            done += 1;
            let fick = to_fick(&s.globe_q);
            max_err = max_err.max((fick.h_deg - plan.h_deg(s.t)).abs());
            max_v = max_v.max(fick.v_deg.abs());
            max_t = max_t.max(to_listing(&s.globe_q).t_deg.abs());
            travel.observe(model, s)?;
            if next_frame < frame_step.len() && done == frame_step[next_frame] {
                next_frame += 1;
                record(s)?;
            }
            Ok(())
        },
    )?;
    if next_frame < frame_step.len() {
        return Err(SimError::model(
            "pursuit",
            format!("recorded {next_frame} of {} frames", frame_step.len()),
        ));
    }

    let mut samples = Vec::new();
    for (k, &muscle) in p.muscles.iter().enumerate() {
        for (j, segment) in p.segments.iter().enumerate() {
            for (f, t) in protocol.frame_times_s().iter().enumerate() {
                let simulated = lengths[k][f][j] / lengths[k][0][j];
                let lookup = match (
                    data,
                    HorizontalRectus::parse(muscle.as_str()),
                    Segment::parse(segment),
                ) {
                    (Some(d), Some(m), Some(s)) => d.get(m, s, f + 1).map(|r| (r.mean, r.sd)),
                    _ => None,
                };
                samples.push(StretchSample {
                    muscle,
                    segment: segment.clone(),
                    frame: f + 1,
                    t_s: *t,
                    simulated,
                    data: lookup,
                    eye_h_deg: eye[f],
                    target_h_deg: protocol.position_deg(*t),
                });
            }
        }
    }
    Ok(PursuitResult {
        samples,
        data_status: data.map(|d| d.status().to_string()),
        max_tracking_error_deg: max_err,
        max_vertical_error_deg: max_v,
        max_listing_torsion_deg: max_t,
        pulley_travel: travel,
    })
}

impl PursuitResult {
    /// SD-normalised residuals (S_s − mean)/sd at every frame after the first that has
    /// data, in sample order (the fitter's residual vector).
    pub fn residuals(&self) -> Vec<f64> {
        self.compared().map(|(s, m, sd)| (s - m) / sd).collect()
    }

    fn compared(&self) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
        self.samples
            .iter()
            .filter(|s| s.frame > 1)
            .filter_map(|s| s.data.map(|(m, sd)| (s.simulated, m, sd)))
    }

    /// Mean percentage difference per muscle and segment (paper Table 2), over frames
    /// 2…N with data.
    pub fn mpd_percent(&self) -> BTreeMap<String, BTreeMap<String, f64>> {
        let mut sums: BTreeMap<(String, String), (f64, usize)> = BTreeMap::new();
        for s in self.samples.iter().filter(|s| s.frame > 1) {
            if let Some((mean, _)) = s.data {
                let e = sums
                    .entry((s.muscle.as_str().to_string(), s.segment.clone()))
                    .or_default();
                e.0 += (s.simulated - mean).abs() / mean * 100.0;
                e.1 += 1;
            }
        }
        let mut out: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
        for ((m, seg), (sum, n)) in sums {
            out.entry(m).or_default().insert(seg, sum / n as f64);
        }
        out
    }

    /// Root mean square of [`PursuitResult::residuals`] (NaN without data).
    pub fn rms_sd_residual(&self) -> f64 {
        let r = self.residuals();
        (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt()
    }

    /// The tidy `stretch.csv` table.
    pub fn to_csv(&self) -> String {
        let status = self.data_status.as_deref().unwrap_or("none");
        let banner = format!(
            "pursuit stretch ratios relative to frame 1 (Wei 2010 Fig. 7); data status: {status}"
        );
        let mut w = CsvText::new(&[banner.as_str()], &STRETCH_COLUMNS);
        for s in &self.samples {
            let (m, sd) = s.data.map_or((String::new(), String::new()), |(m, sd)| {
                (format!("{m:.6}"), format!("{sd:.6}"))
            });
            w.row(&[
                s.muscle.as_str().to_string(),
                s.segment.clone(),
                s.frame.to_string(),
                format!("{:.3}", s.t_s),
                format!("{:.6}", s.simulated),
                m,
                sd,
                if s.data.is_some() { status } else { "" }.to_string(),
                format!("{:.4}", s.eye_h_deg),
                format!("{:.4}", s.target_h_deg),
            ]);
        }
        w.into_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::ModelSpec;

    /// Seven segments of the LR's paper path (the tendon, 7.7 of 50 mm, then holds a
    /// split point): equal arc lengths, anterior first, from the insertion to the origin.
    #[test]
    fn split_points_run_from_the_insertion_in_equal_arcs() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/orbit/human_right.toml");
        let model = Model::compile(&ModelSpec::load(&path).unwrap()).unwrap();
        let primary = State::primary(&model);
        for muscle in [MuscleName::LR, MuscleName::MR] {
            let split = split_points(&model, &primary, muscle, 7, "belly_and_tendon").unwrap();
            let info = &model.muscles[muscle.index()];
            let tendon = info.tendon.unwrap();
            // the first point is the insertion (the tendon's last control point), the
            // last the origin (the belly's first)
            let first = split.points[0];
            assert_eq!(split.strands[first.piece], tendon);
            let tq = primary.strand_q(&model, tendon);
            let at = spline::point(tq, first.u).unwrap();
            assert!((at - tq[tq.len() - 1]).norm() < 1e-12, "{muscle}: {at:?}");
            let last = split.points[7];
            assert_ne!(split.strands[last.piece], tendon);
            let lengths = segment_lengths(&model, &primary, &split).unwrap();
            let total: f64 = lengths.iter().sum();
            // the second point lies inside the tendon where a seventh is shorter than it
            // (the LR's 7.7 mm against 7.2 mm; the MR's 4.9 mm against 5.4 mm: on the belly)
            let tendon_length = spline::arc_length(tq, 0.0, 1.0).unwrap();
            let second = split.points[1];
            if tendon_length > total / 7.0 {
                assert!(
                    second.piece == 0 && second.u < 1.0 - 1e-3,
                    "{muscle}: {second:?}"
                );
            } else {
                assert_eq!(second.piece, 1, "{muscle}: {second:?}");
            }
            assert_eq!(muscle == MuscleName::LR, second.piece == 0);
            for l in &lengths {
                assert!((l - total / 7.0).abs() < 1e-12, "{muscle}: {lengths:?}");
            }
        }
    }
}
