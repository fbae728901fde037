//! Generators of the shipped MODELLED stand-in data (issue #2, DESIGN §9).
//!
//! The files in `datasets/piccirelli2007/` and `datasets/sylvestre_cullen1999/` that
//! stand in for unavailable recordings are produced by this module (through
//! `sim generate`), never typed in: a test regenerates them and compares byte for byte,
//! so the shipped numbers cannot drift from the stated formulas. Every generated file
//! starts with `#` banner lines that say MODELLED and give the formula and parameters.

use crate::error::{Result, SimError};
use crate::firing_rate::AbnModel;
use crate::spec::{ModelSpec, MuscleName};
use crate::stretch::{ModelledStretch, SegmentWeights, modelled_standin};
use crate::table::CsvText;
use crate::units::MM;
use crate::waveform::{DaiSaccade, PursuitProtocol};

/// Frames whose times are quoted in the Piccirelli 2007 abstract (TEXT); the others
/// follow from the uniform 70 ms spacing (DERIVED).
const TEXT_FRAMES: [usize; 2] = [3, 6];

/// Fixed-point text with `nd` decimals and no negative zero, so files are stable.
fn fixed(x: f64, nd: usize) -> String {
    let s = format!("{x:.nd$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// The pursuit protocol table: frame, time and the protocol's eye position/velocity.
pub fn pursuit_protocol_csv(protocol: &PursuitProtocol) -> String {
    let banner = [
        "Piccirelli et al. (2007) pursuit protocol as used by Wei et al. (2010) s3.1".to_string(),
        format!(
            "frames every {} ms over the {} s right-to-left movement ({} frames); eye x(t) = A cos(pi t / T), A = {} deg (+ = abduction), T = {} s",
            protocol.frame_interval_s * 1e3,
            protocol.duration_s,
            protocol.n_frames,
            protocol.amplitude_deg,
            protocol.duration_s
        ),
        "status_time: TEXT for frames 3 (140 ms) and 6 (350 ms) (PIC2007 abstract), DERIVED (uniform spacing) otherwise".to_string(),
        "status_eye: MODELLED (the protocol's target trajectory, not recorded eye positions)".to_string(),
        "generator: sim generate pursuit (sim::generate::pursuit_protocol_csv)".to_string(),
    ];
    let banner: Vec<&str> = banner.iter().map(String::as_str).collect();
    let mut w = CsvText::new(
        &banner,
        &[
            "frame",
            "t_s",
            "h_deg",
            "h_vel_deg_s",
            "status_time",
            "status_eye",
            "source_id",
        ],
    );
    for (i, t) in protocol.frame_times_s().into_iter().enumerate() {
        let frame = i + 1;
        w.row(&[
            frame.to_string(),
            fixed(t, 3),
            fixed(protocol.position_deg(t), 6),
            fixed(protocol.velocity_deg_s(t), 6),
            if TEXT_FRAMES.contains(&frame) {
                "TEXT"
            } else {
                "DERIVED"
            }
            .to_string(),
            "MODELLED".to_string(),
            "PIC2007;WEI2010".to_string(),
        ]);
    }
    w.into_string()
}

/// The MODELLED pursuit stretch stand-in for a model: globe radius and LR/MR path
/// lengths (belly plus tendon, the EOM path the pursuit experiment splits) from the model
/// file, default protocol and segment weights.
///
/// # Errors
/// As [`modelled_standin`].
pub fn pursuit_standin(spec: &ModelSpec, protocol: &PursuitProtocol) -> Result<ModelledStretch> {
    let mut s = modelled_standin(
        protocol,
        MM.to_si(spec.globe.radius_mm.value),
        MM.to_si(path_length_mm(spec, MuscleName::LR)),
        MM.to_si(path_length_mm(spec, MuscleName::MR)),
        &SegmentWeights::default(),
    )?;
    s.banner.push(format!(
        "model: `{}` ({})",
        spec.meta.name,
        spec.path.display()
    ));
    Ok(s)
}

/// A muscle's path length in the model file, belly and tendon \[mm\].
fn path_length_mm(spec: &ModelSpec, m: MuscleName) -> f64 {
    let muscle = spec.muscle.get(m);
    muscle.belly_length_mm.value + muscle.tendon_length_mm.value
}

/// Columns of a desired saccade trace file (`datasets/sylvestre_cullen1999/`).
pub const SACCADE_TRACE_COLUMNS: [&str; 8] = [
    "t_s",
    "h_deg",
    "h_vel_deg_s",
    "v_deg",
    "v_vel_deg_s",
    "torsion_deg",
    "fr_spikes_s",
    "status",
];

/// Parameters of a desired saccade trace.
#[derive(Debug, Clone, PartialEq)]
pub struct SaccadeTraceSpec {
    /// The Dai et al. (2016) waveform (amplitude, η, c, start position).
    pub waveform: DaiSaccade,
    /// Elevation held during the saccade \[deg\].
    pub elevation_deg: f64,
    /// Onset/offset velocity threshold \[deg/s\].
    pub threshold_deg_s: f64,
    /// First sample relative to onset \[ms\].
    pub t_start_ms: f64,
    /// Last sample relative to onset \[ms\].
    pub t_end_ms: f64,
    /// Sample interval \[ms\].
    pub dt_ms: f64,
    /// Abducens firing-rate model evaluated along the trace.
    pub abn: AbnModel,
}

/// The MODELLED desired saccade trace as CSV text: time from onset, horizontal position
/// and velocity, the fixed elevation, zero torsion, the first-order ABN firing rate.
///
/// # Errors
/// As [`DaiSaccade::trace`].
pub fn saccade_trace_csv(spec: &SaccadeTraceSpec) -> Result<String> {
    let w = &spec.waveform;
    let range = crate::experiment::OCULOMOTOR_RANGE_DEG;
    for (field, gaze) in [
        ("amplitude_deg", w.start_deg + w.amplitude_deg),
        ("elevation_deg", spec.elevation_deg),
    ] {
        if !(gaze.is_finite() && gaze.abs() <= range) {
            return Err(SimError::invalid(
                "<generate saccade>",
                field,
                format!(
                    "the saccade reaches {gaze:?} deg, outside the +/-{range} deg oculomotor range"
                ),
            ));
        }
    }
    let samples = w.trace(
        spec.threshold_deg_s,
        spec.t_start_ms,
        spec.t_end_ms,
        spec.dt_ms,
    )?;
    // the trace must be one a saccade experiment accepts (`load_desired`): a slow
    // waveform (small eta) does not fit the window, and the trace then started
    // mid-movement and ended short of its amplitude, under a banner giving that amplitude
    use crate::experiment::saccade::{AMPLITUDE_TOLERANCE_REL, START_TOLERANCE_DEG};
    if let (Some(first), Some(last)) = (samples.first(), samples.last()) {
        let moved = last.position_deg - first.position_deg;
        let start_off = first.position_deg - w.start_deg;
        if (moved - w.amplitude_deg).abs() > AMPLITUDE_TOLERANCE_REL * w.amplitude_deg.abs()
            || start_off.abs() > START_TOLERANCE_DEG
        {
            let r = crate::table::readable;
            return Err(SimError::invalid(
                "<generate saccade>",
                "amplitude_deg, eta_deg_s, c_deg",
                format!(
                    "the waveform does not fit the {} to {} ms window: the trace starts {} deg \
                     from its start at {} deg/s and moves {} deg of the {} deg amplitude, \
                     still at {} deg/s at its end (a saccade experiment accepts a trace within \
                     {START_TOLERANCE_DEG} deg of its start and {} % of its amplitude); a \
                     larger eta_deg_s makes it faster",
                    spec.t_start_ms,
                    spec.t_end_ms,
                    r(start_off),
                    r(first.velocity_deg_s),
                    r(moved),
                    w.amplitude_deg,
                    r(last.velocity_deg_s),
                    AMPLITUDE_TOLERANCE_REL * 100.0
                ),
            ));
        }
    }
    let banner = [
        format!(
            "MODELLED desired trace: a {} deg abduction saccade at {} deg elevation, a stand-in for the private monkey traces of Sylvestre & Cullen (1999) used by Wei et al. (2010)",
            w.amplitude_deg, spec.elevation_deg
        ),
        format!(
            "waveform: Dai et al. (2016) s(t) = c f(eta (t - t0)/c) - c f(eta (t - t0 - tau)/c) + s0, tau = A/eta, f(x) = x + exp(-2x)/4 (x >= 0), exp(2x)/4 (x < 0); A = {} deg, eta = {} deg/s, c = {} deg, s0 = {} deg",
            w.amplitude_deg, w.eta_deg_s, w.c_deg, w.start_deg
        ),
        format!(
            "t_s = 0 at the {} deg/s onset crossing; vertical fixed, torsion 0 (Listing); grid {} ms from {} to {} ms",
            spec.threshold_deg_s, spec.dt_ms, spec.t_start_ms, spec.t_end_ms
        ),
        format!(
            "fr_spikes_s = max(0, b + k E + r dE/dt), b = {}, k = {}, r = {} (TEXT, Wei 2010 s3.2; units ASSUMED)",
            spec.abn.b, spec.abn.k, spec.abn.r
        ),
        "sources (datasets/sources.csv): DAI2016 and DAI2016CODE (the waveform; eta and c are \
         the defaults of the authors' code), SC1999 (the firing-rate model's form), WEI2010 \
         (b, k, r and the 20 deg elevation)"
            .to_string(),
        "generator: sim generate saccade (sim::generate::saccade_trace_csv)".to_string(),
    ];
    let banner: Vec<&str> = banner.iter().map(String::as_str).collect();
    let mut out = CsvText::new(&banner, &SACCADE_TRACE_COLUMNS);
    for s in &samples {
        out.row(&[
            fixed(s.t_ms * 1e-3, 3),
            fixed(s.position_deg, 6),
            fixed(s.velocity_deg_s, 4),
            fixed(spec.elevation_deg, 1),
            "0.0".to_string(),
            "0.0".to_string(),
            fixed(spec.abn.rate(s.position_deg, s.velocity_deg_s), 3),
            "MODELLED".to_string(),
        ]);
    }
    Ok(out.into_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stand-in's segments are thirds of belly and tendon, as the simulation's
    /// (`segment_path = "belly_and_tendon"`): an LR middle segment, its share of the path
    /// change, over a third of 37.5 + 7.71 mm (it was a third of the belly alone).
    #[test]
    fn standin_segments_are_thirds_of_belly_and_tendon() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../datasets/orbit/human_right.toml");
        let spec = ModelSpec::load(&path).unwrap();
        let lr = spec.muscle.get(MuscleName::LR);
        let (belly, tendon) = (lr.belly_length_mm.value, lr.tendon_length_mm.value);
        assert!(tendon > 1.0, "the test needs a tendon: {tendon} mm");
        let p = PursuitProtocol::default();
        let s = pursuit_standin(&spec, &p).unwrap();
        let frames = p.frame_times_s();
        let last = *frames.last().unwrap();
        let row = s
            .table
            .rows()
            .iter()
            .find(|r| {
                r.muscle == crate::stretch::HorizontalRectus::Lr
                    && r.segment == crate::stretch::Segment::Middle
                    && r.frame == frames.len()
            })
            .copied()
            .unwrap();
        let dl_mm = spec.globe.radius_mm.value
            * (p.position_deg(frames[0]) - p.position_deg(last)).to_radians();
        let w = crate::stretch::SegmentWeights::default().middle;
        let want = 1.0 + w * dl_mm / ((belly + tendon) / 3.0);
        assert!(
            (row.mean - want).abs() < 1e-12,
            "{} against {want}",
            row.mean
        );
    }

    #[test]
    fn fixed_has_no_negative_zero() {
        assert_eq!(fixed(-0.0000001, 3), "0.000");
        assert_eq!(fixed(-0.0015, 3), "-0.002");
        assert_eq!(fixed(2.5, 1), "2.5");
    }
}
