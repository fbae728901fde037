//! Full-resolution reproduction of the paper's static experiments (issue #5): the shipped
//! `sop.toml` (5 × 5 gazes over ±20°) and `innervation_maps.toml` (±30° in 5° steps) run
//! exactly as `sim run` runs them, checked for the qualitative results the paper and the
//! clinical literature report. They take seconds (about 5 s and 8 s in release), so they
//! are ordinary tests; `experiments.rs` has the reduced-resolution versions.

use std::path::Path;

use sim::experiment::{ExperimentDef, ExperimentKind, maps, runner, sop};
use sim::spec::MuscleName;

fn load(name: &str) -> ExperimentDef {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/experiments");
    ExperimentDef::load(&dir.join(name)).unwrap()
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
/// iso-lines). Gazes beyond ±20° may be out of reach (reported, not asserted).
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
