//! The paper's experiments (issue #5): pursuit, saccade, SOP and static fixation at
//! reduced resolution, each checked for the qualitative result the paper reports, and the
//! shipped `sop.toml` (5 × 5 gazes over ±20°) and `innervation_maps.toml` (±30° in 5°
//! steps) at full resolution, run exactly as `sim run` runs them (about 6 s and 7 s in
//! release, so ordinary tests).

use std::path::Path;

use sim::experiment::pursuit::PursuitResult;
use sim::experiment::{ExperimentDef, ExperimentKind, maps, pursuit, runner, saccade, sop};
use sim::fixation::fixate;
use sim::frame::{gaze_from_fick, listing_orientation};
use sim::spec::MuscleName;
use sim::state::State;
use sim::track::{hold_activations, orientation_error_deg, steps_for};
use sim::workspace::Workspace;

fn experiments_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/experiments")
}

fn load(name: &str) -> ExperimentDef {
    ExperimentDef::load(&experiments_dir().join(name)).unwrap()
}

/// Runs a shipped pursuit experiment on its own model.
fn run_pursuit(file: &str) -> PursuitResult {
    let def = load(file);
    let ExperimentKind::Pursuit(p) = &def.experiment else {
        panic!("{file} is not a pursuit")
    };
    let model = runner::compile_model(&def).unwrap();
    pursuit::run(&model, &def, p).unwrap()
}

/// The simulated stretch ratio of a segment at the last frame.
fn last_ratio(r: &PursuitResult, m: MuscleName, seg: &str) -> f64 {
    r.samples
        .iter()
        .filter(|s| s.muscle == m && s.segment == seg)
        .max_by_key(|s| s.frame)
        .unwrap()
        .simulated
}

/// The paper's qualitative result (§3.1) at the last frame, for both muscles: the middle
/// segment deforms most, the anterior (more tendinous) least.
fn assert_the_papers_order(r: &PursuitResult, label: &str) {
    for m in [MuscleName::LR, MuscleName::MR] {
        let dev = |seg| (last_ratio(r, m, seg) - 1.0).abs();
        assert!(
            dev("middle") > dev("posterior") && dev("posterior") > dev("anterior"),
            "{label}, {m}: expected middle > posterior > anterior, got {} {} {}",
            dev("middle"),
            dev("posterior"),
            dev("anterior")
        );
    }
}

/// LR segments lengthen and MR segments shorten as the eye moves from abduction to
/// adduction, in the paper's order: the middle deforms most, the anterior least (paper
/// §3.1; with Wei's configuration, both layers in series with the tendon, and the
/// paper's path, belly and tendon to the insertion).
#[test]
fn pursuit_lengthens_lr_and_shortens_mr_most_in_the_middle() {
    let r = run_pursuit("pursuit.toml");
    assert_eq!(r.data_status.as_deref(), Some("MODELLED"));
    assert!(
        r.max_tracking_error_deg < 0.5,
        "{}",
        r.max_tracking_error_deg
    );
    // the eye stays in the horizontal plane and on Listing's law while it tracks
    // (measured 2026-12-24: 7e-5 deg and 1e-4 deg; measured, so not exactly 0)
    for (what, v) in [
        ("vertical error", r.max_vertical_error_deg),
        ("Listing torsion", r.max_listing_torsion_deg),
    ] {
        assert!(v > 0.0 && v < 0.01, "{what} {v} deg");
    }
    let last = |m: MuscleName, seg: &str| last_ratio(&r, m, seg);
    for seg in ["anterior", "middle", "posterior"] {
        assert!(last(MuscleName::LR, seg) > 1.02, "LR {seg} must lengthen");
        assert!(last(MuscleName::MR, seg) < 0.98, "MR {seg} must shorten");
    }
    assert_the_papers_order(&r, "Wei's configuration");
    // frame 1 is the reference; every segment's frame-1 ratio is exactly 1
    assert!(
        r.samples
            .iter()
            .filter(|s| s.frame == 1)
            .all(|s| s.simulated == 1.0)
    );
    // the metric is the paper's: mean over frames 2.. of |S_s - S_e| / S_e * 100
    let mpd = r.mpd_percent();
    let lr_mid: Vec<_> = r
        .samples
        .iter()
        .filter(|s| s.muscle == MuscleName::LR && s.segment == "middle" && s.frame > 1)
        .collect();
    let by_hand = lr_mid
        .iter()
        .map(|s| (s.simulated - s.data.unwrap().0).abs() / s.data.unwrap().0 * 100.0)
        .sum::<f64>()
        / lr_mid.len() as f64;
    assert!((mpd["LR"]["middle"] - by_hand).abs() < 1e-12);
    assert_eq!(r.residuals().len(), 2 * 3 * 14);
}

/// Under the active-pulley hypothesis (`pursuit_active_pulley.toml`: the orbital layer
/// inserts on its pulley, via the experiment's `model_overrides`) the segment order is the
/// paper's too, and the anterior segments deform less than in Wei's configuration (the
/// orbital layer no longer pulls on the tendon). (Until 2026-12-24 the segments covered
/// the belly alone; then only this configuration gave the paper's order, and it fitted
/// the MODELLED data better, which it no longer does.)
#[test]
fn active_pulley_pursuit_strains_the_anterior_segment_least() {
    let r = run_pursuit("pursuit_active_pulley.toml");
    assert_the_papers_order(&r, "active pulley");
    let wei = run_pursuit("pursuit.toml");
    for m in [MuscleName::LR, MuscleName::MR] {
        let dev = |r: &PursuitResult| (last_ratio(r, m, "anterior") - 1.0).abs();
        assert!(
            dev(&r) < dev(&wei),
            "{m}: {} against {}",
            dev(&r),
            dev(&wei)
        );
    }
}

/// `segment_path = "belly"` splits the belly alone, origin to belly–tendon junction:
/// the segments are other material (a third of the belly each), the anterior one
/// deforms more than on the paper's path, and more than the posterior one (the order
/// the model gave before the path became the paper's). A path that is neither is
/// refused by name.
#[test]
fn the_segment_path_is_the_experiments() {
    let path = experiments_dir().join("pursuit.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("segment_path = \"belly_and_tendon\""));
    let run = |text: &str| {
        let def = ExperimentDef::parse(&path, text).unwrap();
        let ExperimentKind::Pursuit(p) = &def.experiment else {
            panic!("not a pursuit")
        };
        let model = runner::compile_model(&def).unwrap();
        pursuit::run(&model, &def, p)
    };
    let paper = run(&text).unwrap();
    let belly = run(&text.replace(
        "segment_path = \"belly_and_tendon\"",
        "segment_path = \"belly\"",
    ))
    .unwrap();
    // (the same eye movement: only the segments differ)
    assert_eq!(paper.max_tracking_error_deg, belly.max_tracking_error_deg);
    for m in [MuscleName::LR, MuscleName::MR] {
        let dev = |r: &PursuitResult, seg| (last_ratio(r, m, seg) - 1.0).abs();
        assert!(dev(&belly, "anterior") > dev(&paper, "anterior"), "{m}");
        assert!(dev(&belly, "anterior") > dev(&belly, "posterior"), "{m}");
    }
    // without the key, the paper's path
    let default = run(&text.replace("segment_path = \"belly_and_tendon\"", "")).unwrap();
    assert_eq!(default.samples, paper.samples);
    let e = ExperimentDef::parse(&path, &text.replace("\"belly_and_tendon\"", "\"tendon\""))
        .and_then(|d| runner::compile_model(&d).map(|_| d))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        e.contains("experiment.segment_path") && e.contains("`tendon`"),
        "{e}"
    );
}

/// `model_overrides` are merged into the model before validation: an unknown key or a bad
/// value is an error naming it, and the override reaches the compiled model.
#[test]
fn model_overrides_are_validated_and_applied() {
    let base =
        std::fs::read_to_string(experiments_dir().join("pursuit_active_pulley.toml")).unwrap();
    let path = experiments_dir().join("pursuit_active_pulley.toml");
    let def = ExperimentDef::parse(&path, &base).unwrap();
    assert!(
        def.model_spec()
            .unwrap()
            .layers
            .orbital_layer_inserts_on_pulley
    );
    // and the compiled model is the active-pulley plant: each rectus's orbital layer
    // joins its pulley point (the spec alone passed with the override left out of the
    // compiled model)
    let joined = |def: &ExperimentDef| {
        let model = sim::experiment::runner::compile_model(def).unwrap();
        ["LR", "MR", "SR", "IR"]
            .iter()
            .filter(|m| {
                let name = format!("{m} orbital layer on pulley");
                model.constraints.iter().any(|c| c.name == name)
            })
            .count()
    };
    assert_eq!(joined(&def), 4);
    let wei = experiments_dir().join("pursuit.toml");
    let wei = ExperimentDef::parse(&wei, &std::fs::read_to_string(&wei).unwrap()).unwrap();
    assert_eq!(joined(&wei), 0);
    let bad = base.replace(
        "orbital_layer_inserts_on_pulley = true",
        "orbital_layer_inserts_on_pully = true",
    );
    let e = ExperimentDef::parse(&path, &bad)
        .unwrap()
        .model_spec()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("orbital_layer_inserts_on_pully") && e.contains("model_overrides"),
        "{e}"
    );
    let bad = base.replace(
        "[model_overrides.layers]",
        "[model_overrides.layers]\norbital_layer_fraction = { value = 1.5 }",
    );
    let e = ExperimentDef::parse(&path, &bad)
        .unwrap()
        .model_spec()
        .unwrap_err()
        .to_string();
    assert!(e.contains("orbital_layer_fraction"), "{e}");
}

/// In the 10° abducting saccade the MR activation drops to its lower bound (zero) after
/// onset, and the computed LR innervation has the pulse–slide–step shape (peak during the
/// movement above the final level, final level above the initial).
#[test]
fn saccade_switches_mr_off_and_lr_has_pulse_slide_step() {
    let def = load("saccade_10.toml");
    let ExperimentKind::Saccade(s) = &def.experiment else {
        panic!("not a saccade")
    };
    let model = runner::compile_model(&def).unwrap();
    let r = saccade::run(&model, &def, s).unwrap();
    assert_eq!(r.desired.status, "MODELLED");
    let lr = |x: &saccade::SaccadeSample| x.activation[MuscleName::LR.index()];
    let mr = |x: &saccade::SaccadeSample| x.activation[MuscleName::MR.index()];
    let initial = lr(&r.qp[0]);
    let last = lr(r.qp.last().unwrap());
    let peak =
        r.qp.iter()
            .filter(|x| x.t_s > 0.0 && x.t_s < 0.06)
            .map(lr)
            .fold(0.0, f64::max);
    assert!(peak > last + 0.1, "pulse {peak} vs step {last}");
    assert!(last > initial + 0.02, "step {last} vs initial {initial}");
    let mr_after_onset =
        r.qp.iter()
            .filter(|x| x.t_s > 0.005 && x.t_s < 0.03)
            .map(mr)
            .fold(0.0, f64::max);
    assert!(
        mr_after_onset < 1e-9,
        "MR must switch off: {mr_after_onset}"
    );
    // run 1's activations rise no faster than first-order activation dynamics allow
    // (τ_a of the experiment file), and the LR pulse is limited by it at onset
    let tau = def.innervation.activation_time_constant_s.unwrap();
    let h = model.opt.h;
    let mut limited = 0;
    for w in r.qp.windows(2) {
        assert!(
            (w[1].t_s - w[0].t_s - h).abs() < 1e-12,
            "one sample per step"
        );
        for i in 0..6 {
            let (a, b) = (w[0].activation[i], w[1].activation[i]);
            let reach = 1.0 - (1.0 - a) * (-h / tau).exp();
            assert!(
                b <= reach + 1e-12,
                "t = {}: muscle {i} {a} -> {b}",
                w[1].t_s
            );
            if b > reach - 1e-12 && b > a + 1e-3 {
                limited += 1;
            }
        }
    }
    assert!(limited > 0, "the rise bound never acted");
    // run 2 follows the scaled firing rate exactly in its prescribed muscle: sample j
    // holds the activation applied over [t_j, t_j+1], and the last sample repeats the
    // last interval's (its own value, the pinned end of the scaling, is never applied)
    let n = r.driven.len();
    assert_eq!(n, r.fr_scaled.len());
    for (j, x) in r.driven.iter().enumerate() {
        assert_eq!(lr(x), r.fr_scaled[j.min(n - 2)], "sample {j} of {n}");
    }
    // and the eye really makes the saccade in the right direction
    let end = r.driven.last().unwrap();
    assert!(end.h_deg > 0.5 * s.amplitude_deg, "{}", end.h_deg);
    let m = r.metrics_of(&r.driven);
    assert!(m.position_rmse_deg.is_finite() && m.position_rmse_deg > 0.0);
}

/// With the SO activation set to zero the eye deviates upward (hypertropia) at every
/// grid point, more in depression than in elevation (paper §3.3). Two gazes.
#[test]
fn sop_is_hypertropic() {
    let mut def = load("sop.toml");
    let ExperimentKind::Sop(s) = &mut def.experiment else {
        panic!("not sop")
    };
    s.grid.h_deg = vec![-10.0];
    s.grid.v_deg = vec![-15.0, 15.0];
    let s = s.clone();
    let model = runner::compile_model(&def).unwrap();
    let points = sop::run(&model, &def, &s).unwrap();
    assert_eq!(points.len(), 2);
    for p in &points {
        assert_eq!(p.status, "ok");
        assert!(
            p.dev_deg[1] > 0.05,
            "({}, {}): {:?}",
            p.h_deg,
            p.v_deg,
            p.dev_deg
        );
    }
    assert!(points[0].dev_deg[1] > points[1].dev_deg[1]);
}

/// The palsy run goes on to rest, not for a fixed time: at 10° abduction and 20°
/// depression, where the palsied eye still moved at 1.8°/s after the 1 s that the runner
/// used to simulate, the run ends at rest (below `rest_speed_deg_s`) after more than
/// `settle_s`, and simulating another second moves the eye by less than 0.01° (measured:
/// 0.004°; after 1 s it moved 0.9° more). With `max_settle_s` too short for rest the gaze
/// is reported as not at rest and left out of the metrics.
#[test]
fn sop_palsy_runs_to_rest() {
    let mut def = load("sop.toml");
    let ExperimentKind::Sop(s) = &mut def.experiment else {
        panic!("not sop")
    };
    s.grid.h_deg = vec![10.0];
    s.grid.v_deg = vec![-20.0];
    let s = s.clone();
    let model = runner::compile_model(&def).unwrap();
    let [p] = &sop::run(&model, &def, &s).unwrap()[..] else {
        panic!("one gaze")
    };
    assert_eq!(p.status, "ok");
    assert!(p.final_speed_deg_s < s.rest_speed_deg_s, "{p:?}");
    assert!(
        p.palsy_s > s.settle_s && p.palsy_s < s.max_settle_s,
        "{p:?}"
    );

    // the same run by hand, then one second more
    let mut ws = Workspace::new(&model).unwrap();
    let fix = fixate(
        &model,
        &mut ws,
        &def.innervation,
        &State::primary(&model),
        (10.0, -20.0),
        s.settle_s,
        &[None; 6],
    )
    .unwrap();
    let mut a = fix.activation;
    a[MuscleName::SO.index()] = 0.0;
    let mut state = fix.state;
    let settled = sim::track::hold_until_rest(
        &model,
        &mut ws,
        &mut state,
        a,
        (s.settle_s, s.max_settle_s),
        s.rest_speed_deg_s,
    )
    .unwrap();
    assert!(settled.at_rest);
    assert_eq!(settled.duration_s, p.palsy_s);
    let rest = state.globe_q;
    hold_activations(
        &model,
        &mut ws,
        &mut state,
        a,
        steps_for(&model, 1.0),
        |_, _| Ok(()),
    )
    .unwrap();
    let drift = rest.angle_to(&state.globe_q).to_degrees();
    assert!(drift < 0.01, "drifted {drift:.4} deg after rest");

    let mut short = s.clone();
    short.settle_s = 0.3;
    short.max_settle_s = 0.3;
    let [p] = &sop::run(&model, &def, &short).unwrap()[..] else {
        panic!("one gaze")
    };
    assert!(p.status.starts_with("not at rest"), "{p:?}");
    let mut short_def = def.clone();
    short_def.experiment = ExperimentKind::Sop(short);
    // a grid none of whose gazes gave a result has no metrics (its means were −0 and
    // its run went on to write them): an error naming the first gaze's failure
    let e = runner::run(&model, &short_def).unwrap_err().to_string();
    assert!(
        e.contains("none of the 1 grid gazes gave a result")
            && e.contains("h = 10°, v = -20°: not at rest"),
        "{e}"
    );
}

/// Static fixation activations hold their gaze within 0.2° for 1 s with the solver
/// switched off.
#[test]
fn fixation_activations_hold_their_gaze_for_one_second() {
    let def = load("sop.toml");
    let model = runner::compile_model(&def).unwrap();
    let mut ws = Workspace::new(&model).unwrap();
    for gaze in [(-20.0, 0.0), (15.0, 15.0), (0.0, -20.0)] {
        let f = fixate(
            &model,
            &mut ws,
            &def.innervation,
            &State::primary(&model),
            gaze,
            1.0,
            &[None; 6],
        )
        .unwrap();
        let desired = listing_orientation(&gaze_from_fick(gaze.0, gaze.1));
        let mut state = f.state.clone();
        let mut worst: f64 = 0.0;
        hold_activations(
            &model,
            &mut ws,
            &mut state,
            f.activation,
            steps_for(&model, 1.0),
            |s, _| {
                worst = worst.max(orientation_error_deg(s, &desired));
                Ok(())
            },
        )
        .unwrap();
        assert!(worst < 0.2, "{gaze:?}: drifted {worst:.3} deg");
    }
}

/// Superior oblique palsy over the whole grid: with SO at zero the eye is hypertropic
/// and excyclotorted at every gaze (SO depresses and intorts), the hypertropia is larger
/// in depression than in elevation in every column and larger in adduction than in
/// abduction on average (the Parks–Bielschowsky pattern; paper §3.3, Fig. 11).
#[test]
fn sop_full_grid_is_hypertropic_and_excyclotorted_everywhere() {
    let def = load("sop.toml");
    let ExperimentKind::Sop(s) = &def.experiment else {
        panic!("not sop")
    };
    let model = runner::compile_model(&def).unwrap();
    let points = sop::run(&model, &def, s).unwrap();
    assert_eq!(points.len(), 25);
    for p in &points {
        let at = format!("({}, {}): {:?}", p.h_deg, p.v_deg, p.dev_deg);
        assert_eq!(p.status, "ok", "{at}");
        assert!(p.dev_deg[1] > 0.0, "not hypertropic at {at}");
        assert!(p.dev_deg[2] > 0.0, "not excyclotorted at {at}");
    }
    let dev_v = |h: f64, v: f64| {
        points
            .iter()
            .find(|p| p.h_deg == h && p.v_deg == v)
            .unwrap()
            .dev_deg[1]
    };
    for &h in &s.grid.h_deg {
        assert!(dev_v(h, -20.0) > dev_v(h, 20.0), "column {h}: depression");
    }
    // abduction is +h for this right eye: adduction is the -20° column
    let column_mean = |h: f64| s.grid.v_deg.iter().map(|&v| dev_v(h, v)).sum::<f64>() / 5.0;
    assert!(column_mean(-20.0) > column_mean(20.0));
}

/// The innervation maps over the shipped ±30° grid: every gaze within ±20° is reached
/// (within 0.2°) and reciprocity emerges without being imposed: at every elevation LR
/// never falls and MR never rises with abduction, each strictly so over its own field,
/// and the activation of the muscle that holds a ±20° horizontal gaze changes with
/// elevation by less than half of its horizontal range (Fig. 5: nearly vertical
/// iso-lines). Gazes beyond ±20° may be out of reach (off gaze, not asserted); the only
/// fixations that fail outright are in elevation and adduction, where the SO tendon's
/// slide through the trochlea uses up its 5.34 mm proximal part
/// (`datasets/experiments/README.md`).
#[test]
fn innervation_maps_full_grid_are_reciprocal() {
    let def = load("innervation_maps.toml");
    let ExperimentKind::InnervationMaps(m) = &def.experiment else {
        panic!("not innervation maps")
    };
    let model = runner::compile_model(&def).unwrap();
    let points = maps::run(&model, &def, m).unwrap();
    assert_eq!(points.len(), m.grid.h_deg.len() * m.grid.v_deg.len());
    let inner = |x: f64| x.abs() <= 20.0;
    let at = |h: f64, v: f64| {
        points
            .iter()
            .find(|p| p.h_deg == h && p.v_deg == v)
            .unwrap()
    };
    for p in points.iter().filter(|p| inner(p.h_deg) && inner(p.v_deg)) {
        assert_eq!(p.status, "ok", "({}, {})", p.h_deg, p.v_deg);
        assert!(
            p.error_deg < 0.2,
            "({}, {}): {}",
            p.h_deg,
            p.v_deg,
            p.error_deg
        );
    }
    for p in points.iter().filter(|p| p.status.starts_with("failed")) {
        assert!(
            p.v_deg >= 25.0 && p.h_deg <= -15.0 && p.status.contains("SO trochlea"),
            "({}, {}): {}",
            p.h_deg,
            p.v_deg,
            p.status
        );
    }
    let (lr, mr) = (MuscleName::LR.index(), MuscleName::MR.index());
    let hs: Vec<f64> = m.grid.h_deg.iter().copied().filter(|&h| inner(h)).collect();
    let vs: Vec<f64> = m.grid.v_deg.iter().copied().filter(|&v| inner(v)).collect();
    for &v in &vs {
        for w in hs.windows(2) {
            let (a, b) = (at(w[0], v).activation, at(w[1], v).activation);
            assert!(
                b[lr] >= a[lr],
                "LR falls from {} to {} at v = {v}",
                w[0],
                w[1]
            );
            assert!(
                b[mr] <= a[mr],
                "MR rises from {} to {} at v = {v}",
                w[0],
                w[1]
            );
            if w[0] >= 0.0 {
                assert!(
                    b[lr] > a[lr],
                    "LR flat in abduction {}..{} at v = {v}",
                    w[0],
                    w[1]
                );
            }
            if w[1] <= 0.0 {
                assert!(
                    b[mr] < a[mr],
                    "MR flat in adduction {}..{} at v = {v}",
                    w[0],
                    w[1]
                );
            }
        }
    }
    for (muscle, h_on, h_off) in [(lr, 20.0, -20.0), (mr, -20.0, 20.0)] {
        let over_v: Vec<f64> = vs.iter().map(|&v| at(h_on, v).activation[muscle]).collect();
        let spread = over_v.iter().copied().fold(f64::MIN, f64::max)
            - over_v.iter().copied().fold(f64::MAX, f64::min);
        let range = at(h_on, 0.0).activation[muscle] - at(h_off, 0.0).activation[muscle];
        assert!(range > 0.1, "{}: range {range}", MuscleName::ALL[muscle]);
        assert!(
            spread < 0.5 * range,
            "{}: vertical spread {spread} against horizontal range {range}",
            MuscleName::ALL[muscle]
        );
    }
}

/// A map none of whose gazes gave a result is an error, not a metrics file whose
/// largest fixation error is 0 (the gaze below diverges at step 202: the SO trochlea
/// slide).
#[test]
fn a_map_with_no_result_is_an_error() {
    let mut def = load("innervation_maps.toml");
    let ExperimentKind::InnervationMaps(m) = &mut def.experiment else {
        panic!("not innervation maps")
    };
    m.grid.h_deg = vec![-30.0];
    m.grid.v_deg = vec![30.0];
    let model = runner::compile_model(&def).unwrap();
    let e = runner::run(&model, &def).unwrap_err().to_string();
    assert!(
        e.contains("none of the 1 grid gazes gave a result")
            && e.contains("h = -30°, v = 30°: failed: step"),
        "{e}"
    );
}

/// A gaze the fixation does not reach within 0.2° is not reported as held: a map point
/// gets the status `off gaze` (it was `ok` at any error: 47 of the shipped map's 162
/// `ok` points were 0.2° to 7.6° off), and a pursuit does not start from a fixation
/// that missed its start gaze (it ran from 0° instead of 20° and reported its metrics).
#[test]
fn a_gaze_not_reached_is_not_reported_as_held() {
    let mut def = load("innervation_maps.toml");
    let ExperimentKind::InnervationMaps(m) = &mut def.experiment else {
        panic!("not innervation maps")
    };
    m.grid.h_deg = vec![10.0];
    m.grid.v_deg = vec![0.0];
    m.settle_s = 0.002;
    let m = m.clone();
    let model = runner::compile_model(&def).unwrap();
    let points = maps::run(&model, &def, &m).unwrap();
    assert!(points[0].error_deg > 0.2, "{:?}", points[0]);
    assert!(points[0].status.starts_with("off gaze"), "{:?}", points[0]);
    let out = runner::run(&model, &def).unwrap();
    assert_eq!(out.metrics["off_gaze_points"], 1);
    assert_eq!(out.metrics["failed_points"], 1);

    let mut def = load("pursuit.toml");
    let ExperimentKind::Pursuit(p) = &mut def.experiment else {
        panic!("not a pursuit")
    };
    p.settle_s = 0.002;
    let p = p.clone();
    let model = runner::compile_model(&def).unwrap();
    let e = pursuit::run(&model, &def, &p).unwrap_err().to_string();
    assert!(
        e.contains("pursuit start") && e.contains("lengthen settle_s"),
        "{e}"
    );
}

/// An innervation QP that cannot be solved (a velocity weight so large that its Hessian
/// is not numerically positive definite) fails naming the step and the time (it said
/// only "box QP: P is not symmetric positive definite").
#[test]
fn an_unsolvable_innervation_qp_names_the_step() {
    let mut def = load("pursuit.toml");
    def.innervation.w_velocity = 1e12;
    let ExperimentKind::Pursuit(p) = &def.experiment else {
        panic!("not a pursuit")
    };
    let p = p.clone();
    let model = runner::compile_model(&def).unwrap();
    let e = pursuit::run(&model, &def, &p).unwrap_err().to_string();
    assert!(
        e.contains("step ") && e.contains("innervation solver"),
        "{e}"
    );
}

/// A run against data read beforehand (a fit's) uses those data, not the file: the
/// shipped pursuit run without data compares with nothing, though its file names
/// `compare.data`; data of another kind are refused, naming `compare.data`.
#[test]
fn a_run_uses_the_data_it_is_given() {
    let def = load("pursuit.toml");
    let model = runner::compile_model(&def).unwrap();
    let data = runner::load_data(&def).unwrap();
    assert_eq!(data.status(), Some("MODELLED"));
    let with = runner::run_with_data(&model, &def, &data).unwrap();
    assert_eq!(with, runner::run(&model, &def).unwrap());
    assert_eq!(with.data_status, "MODELLED");
    let without =
        runner::run_with_data(&model, &def, &runner::ExperimentData::Pursuit(None)).unwrap();
    assert_eq!(without.data_status, "none");
    assert_eq!(without.metrics["mpd_percent"], serde_json::json!({}));
    assert_eq!(with.tables[0].0, without.tables[0].0);
    assert_ne!(with.tables[0].1, without.tables[0].1);
    let e = runner::run_with_data(&model, &def, &runner::ExperimentData::None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("compare.data") && e.contains("pursuit"), "{e}");
}

/// The grid experiments run their gazes side by side (`fixation::per_gaze`): a gaze's
/// result does not depend on the thread that ran it or on what its workspace ran
/// before, so one thread and three give the same points, bit for bit (maps and SOP on a
/// few gazes of their shipped grids, in the grids' order).
#[test]
fn grid_experiments_do_not_depend_on_the_thread_count() {
    // `f` on one thread and on three
    fn on_1_and_3<T: Send>(f: impl Fn() -> T + Sync + Send) -> [T; 2] {
        [1, 3].map(|t| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
                .install(&f)
        })
    }
    let mut def = load("innervation_maps.toml");
    let ExperimentKind::InnervationMaps(m) = &mut def.experiment else {
        panic!("not innervation maps")
    };
    m.grid.h_deg = vec![-10.0, 0.0, 15.0];
    m.grid.v_deg = vec![-10.0, 5.0];
    let m = m.clone();
    let model = runner::compile_model(&def).unwrap();
    let [one, three] = on_1_and_3(|| maps::run(&model, &def, &m).unwrap());
    assert_eq!(one.len(), 6);
    assert!(one.iter().all(|p| p.status == "ok"), "{one:?}");
    assert_eq!(one, three);
    assert_eq!((one[1].h_deg, one[1].v_deg), (0.0, -10.0));

    let mut def = load("sop.toml");
    let ExperimentKind::Sop(s) = &mut def.experiment else {
        panic!("not sop")
    };
    s.grid.h_deg = vec![-20.0, 10.0];
    s.grid.v_deg = vec![0.0, 20.0];
    let s = s.clone();
    let model = runner::compile_model(&def).unwrap();
    let [one, three] = on_1_and_3(|| sop::run(&model, &def, &s).unwrap());
    assert_eq!(one.len(), 4);
    assert!(one.iter().all(|p| p.status == "ok"), "{one:?}");
    assert_eq!(one, three);
}
