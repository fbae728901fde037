//! The Rust saccade generator reproduces the shared reference traces.
//!
//! Invariant: `DaiSaccade` + `AbnModel` regenerate `saccade_desired_{10,20,30}.csv` (copies
//! in `tests/fixtures/reference/`, produced by `generate_reference.py`) at every row. A
//! wrong shape function, a wrong onset convention or a wrong ABN coefficient breaks it.
//!
//! Two comparisons per file:
//! 1. *Waveform*: the Rust model evaluated at the Python onset (its 1e-5 s scan, repeated
//!    here) must match the file to its printing precision (4, 3 and 2 decimals).
//! 2. *Generator*: `DaiSaccade::trace`, whose onset is bisected to 1e-12 s, differs from
//!    the file by the onset shift δ = t_on(scan) − t_on(bisection), 0 ≤ δ < 1e-5 s, i.e. by
//!    at most v_peak·δ in position and (η²/c)·δ in velocity (η²/c = 6e4 deg/s², the largest
//!    |acceleration| of the Dai waveform), plus the rounding. The tolerances below are the
//!    bounds from the *measured* δ of each amplitude; the measured maxima are printed
//!    (run with `--nocapture`). Measured for A = 10 / 20 / 30 deg: δ = 8.62e-6 / 3.88e-6 /
//!    2.4e-8 s; max |diff| position 4.21e-3 / 2.29e-3 / 6.4e-5 deg, velocity 0.497 / 0.226 /
//!    0.002 deg/s, firing rate 0.210 / 0.096 / 0.005 spikes/s. So a flat 2e-3 deg position
//!    tolerance would be too tight for A = 10 and 20 deg: the difference is the Python
//!    scan's onset error, not a waveform difference (comparison 1 shows the waveform is
//!    identical to printing precision).

use std::path::PathBuf;

use sim::firing_rate::AbnModel;
use sim::table::Table;
use sim::waveform::{DaiSaccade, SACCADE_THRESHOLD_DEG_S};

const COLUMNS: [&str; 10] = [
    "t_ms",
    "h_pos_deg",
    "h_vel_deg_s",
    "v_pos_deg",
    "v_vel_deg_s",
    "torsion_deg",
    "in_saccade",
    "abn_fr_first_order_sp_s",
    "status",
    "source_id",
];

// printing precision of the reference files: half a unit in the last decimal (+ slack)
const ROUND_POS_DEG: f64 = 0.5e-4 + 1e-7;
const ROUND_VEL_DEG_S: f64 = 0.5e-3 + 1e-7;
const ROUND_FR_SP_S: f64 = 0.5e-2 + 1e-7;

fn fixture(amplitude: u32) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/reference")
        .join(format!("saccade_desired_{amplitude}.csv"))
}

// the Python reference's onset: scan from -0.2 s in 1e-5 s steps, first sample >= threshold
fn python_scan_onset_s(s: &DaiSaccade, threshold: f64) -> f64 {
    let dt = 1e-5;
    let mut t: f64 = -0.2;
    let mut prev = s.velocity_deg_s(t);
    while t < 0.4 {
        t += dt;
        let v = s.velocity_deg_s(t);
        if prev < threshold && threshold <= v {
            return t;
        }
        prev = v;
    }
    panic!("no onset found by the scan");
}

struct Reference {
    t_ms: Vec<f64>,
    pos: Vec<f64>,
    vel: Vec<f64>,
    fr: Vec<f64>,
    in_saccade: Vec<usize>,
}

fn load(amplitude: u32) -> Reference {
    let t = Table::read(&fixture(amplitude), &COLUMNS, &[]).unwrap();
    assert_eq!(t.len(), 301, "−50 … 250 ms at 1 ms");
    let col = |c: &str| {
        (0..t.len())
            .map(|i| t.f64(i, c).unwrap())
            .collect::<Vec<_>>()
    };
    for i in 0..t.len() {
        assert_eq!(t.str(i, "status").unwrap(), "MODELLED");
    }
    Reference {
        t_ms: col("t_ms"),
        pos: col("h_pos_deg"),
        vel: col("h_vel_deg_s"),
        fr: col("abn_fr_first_order_sp_s"),
        in_saccade: (0..t.len())
            .map(|i| t.usize(i, "in_saccade").unwrap())
            .collect(),
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn waveform_at_the_python_onset_matches_to_printing_precision() {
    let abn = AbnModel::WEI2010;
    for a in [10, 20, 30] {
        let r = load(a);
        let s = DaiSaccade::with_defaults(f64::from(a)).unwrap();
        let on = python_scan_onset_s(&s, SACCADE_THRESHOLD_DEG_S);
        let (mut d_pos, mut d_vel, mut d_fr) = (0.0_f64, 0.0_f64, 0.0_f64);
        for i in 0..r.t_ms.len() {
            let t = on + r.t_ms[i] / 1000.0;
            let (p, v) = (s.position_deg(t), s.velocity_deg_s(t));
            let row = format!("A = {a}, row {}, t = {} ms", i + 1, r.t_ms[i]);
            assert!(
                (p - r.pos[i]).abs() <= ROUND_POS_DEG,
                "{row}: pos {p} vs {}",
                r.pos[i]
            );
            assert!(
                (v - r.vel[i]).abs() <= ROUND_VEL_DEG_S,
                "{row}: vel {v} vs {}",
                r.vel[i]
            );
            let fr = abn.rate(p, v);
            d_pos = d_pos.max((p - r.pos[i]).abs());
            d_vel = d_vel.max((v - r.vel[i]).abs());
            d_fr = d_fr.max((fr - r.fr[i]).abs());
            assert!(
                (fr - r.fr[i]).abs() <= ROUND_FR_SP_S,
                "{row}: fr {fr} vs {}",
                r.fr[i]
            );
            assert_eq!(
                r.in_saccade[i],
                usize::from(v >= SACCADE_THRESHOLD_DEG_S),
                "{row}"
            );
        }
        println!(
            "A = {a} deg at the Python onset: max |diff| pos {d_pos:.2e} deg, \
             vel {d_vel:.2e} deg/s, fr {d_fr:.2e} sp/s"
        );
    }
}

#[test]
fn generator_trace_reproduces_the_reference_within_the_onset_shift() {
    let abn = AbnModel::WEI2010;
    // velocity of the Dai waveform changes at most eta^2 / c per second
    let max_accel_deg_s2 = 600.0_f64 * 600.0 / 6.0;
    for a in [10, 20, 30] {
        let r = load(a);
        let s = DaiSaccade::with_defaults(f64::from(a)).unwrap();
        let tr = s.trace(SACCADE_THRESHOLD_DEG_S, -50.0, 250.0, 1.0).unwrap();
        assert_eq!(tr.len(), r.t_ms.len());
        for (p, t) in tr.iter().zip(&r.t_ms) {
            assert_eq!(p.t_ms, *t);
        }
        let pos: Vec<f64> = tr.iter().map(|p| p.position_deg).collect();
        let vel: Vec<f64> = tr.iter().map(|p| p.velocity_deg_s).collect();
        let fr: Vec<f64> = tr
            .iter()
            .map(|p| abn.rate(p.position_deg, p.velocity_deg_s))
            .collect();

        // the onset shift between the Python scan and the bisection
        let delta_s = python_scan_onset_s(&s, SACCADE_THRESHOLD_DEG_S)
            - s.onset_time_s(SACCADE_THRESHOLD_DEG_S).unwrap();
        assert!((0.0..1e-5 + 1e-12).contains(&delta_s), "delta = {delta_s}");
        let tol_pos = s.peak_velocity_deg_s() * delta_s + ROUND_POS_DEG;
        let tol_vel = max_accel_deg_s2 * delta_s + ROUND_VEL_DEG_S;
        let tol_fr = abn.k * tol_pos + abn.r * tol_vel + ROUND_FR_SP_S;

        let (d_pos, d_vel, d_fr) = (
            max_abs_diff(&pos, &r.pos),
            max_abs_diff(&vel, &r.vel),
            max_abs_diff(&fr, &r.fr),
        );
        println!(
            "A = {a} deg: onset shift {:.3e} s; max |diff| pos {d_pos:.2e} deg (tol {tol_pos:.2e}), \
             vel {d_vel:.3} deg/s (tol {tol_vel:.3}), fr {d_fr:.3} sp/s (tol {tol_fr:.3})",
            delta_s
        );
        for i in 0..pos.len() {
            let row = format!("A = {a}, row {}, t = {} ms", i + 1, r.t_ms[i]);
            assert!(
                (pos[i] - r.pos[i]).abs() <= tol_pos,
                "{row}: pos {} vs {}",
                pos[i],
                r.pos[i]
            );
            assert!(
                (vel[i] - r.vel[i]).abs() <= tol_vel,
                "{row}: vel {} vs {}",
                vel[i],
                r.vel[i]
            );
            assert!(
                (fr[i] - r.fr[i]).abs() <= tol_fr,
                "{row}: fr {} vs {}",
                fr[i],
                r.fr[i]
            );
        }
        // and the fixed bounds for the worst case delta = 1e-5 s (any amplitude <= 30 deg)
        assert!(d_pos <= 6.1e-3 && d_vel <= 0.61 && d_fr <= 0.3, "A = {a}");
    }
}

#[test]
fn reference_summary_numbers() {
    // generate_reference.md: peak velocity 486 / 579 / 596 deg/s; FR peaks 382 / 448 / 492,
    // settles at 198 / 240 / 282 spikes/s
    let abn = AbnModel::WEI2010;
    for (a, vp, fr_peak, fr_end) in [
        (10.0, 486.0, 382.0, 198.0),
        (20.0, 579.0, 448.0, 240.0),
        (30.0, 596.0, 492.0, 282.0),
    ] {
        let s = DaiSaccade::with_defaults(a).unwrap();
        assert!((s.peak_velocity_deg_s() - vp).abs() < 1.0, "A = {a}");
        let tr = s.trace(SACCADE_THRESHOLD_DEG_S, -50.0, 250.0, 1.0).unwrap();
        let fr: Vec<f64> = tr
            .iter()
            .map(|p| abn.rate(p.position_deg, p.velocity_deg_s))
            .collect();
        let peak = fr.iter().copied().fold(f64::MIN, f64::max);
        assert!((peak - fr_peak).abs() < 1.0, "A = {a}: {peak}");
        assert!((fr[0] - 156.0).abs() < 0.01);
        assert!((fr[300] - fr_end).abs() < 0.01, "A = {a}: {}", fr[300]);
    }
}
