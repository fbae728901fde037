//! Static fixation with the innervation QP (issue #5, partial).
//!
//! Fixation of single gazes and of a ±20° grid, with the paper's reciprocity result.

use std::path::Path;

use sim::experiment::{ExperimentDef, ExperimentKind};
use sim::fixation::fixate;
use sim::model::Model;
use sim::spec::MuscleName;
use sim::state::State;
use sim::workspace::Workspace;

fn setup() -> (Model, ExperimentDef) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let def =
        ExperimentDef::load(&root.join("datasets/experiments/innervation_maps.toml")).unwrap();
    let m = Model::compile(&def.model_spec().unwrap()).unwrap();
    (m, def)
}

/// A 10° and a 20° abduction are reached within 0.2° and held at rest, and the LR
/// activation needed rises with abduction while the MR's falls.
#[test]
fn abduction_fixations_are_reached_and_reciprocal() {
    let (m, def) = setup();
    let mut ws = Workspace::new(&m).unwrap();
    let start = State::primary(&m);
    let mut prev: Option<[f64; 6]> = None;
    for h in [10.0, 20.0] {
        let f = fixate(
            &m,
            &mut ws,
            &def.innervation,
            &start,
            (h, 0.0),
            0.5,
            &[None; 6],
        )
        .unwrap();
        assert!(f.error_deg < 0.2, "{h} deg: error {:.3} deg", f.error_deg);
        assert!(
            f.speed_deg_s < 1.0,
            "{h} deg: still moving at {:.3} deg/s",
            f.speed_deg_s
        );
        if let Some(p) = prev {
            assert!(f.activation[MuscleName::LR.index()] > p[MuscleName::LR.index()]);
            assert!(f.activation[MuscleName::MR.index()] < p[MuscleName::MR.index()]);
        }
        prev = Some(f.activation);
    }
}

/// Reciprocity emerges over ±20° without being imposed (paper Fig. 5): every gaze is
/// held within 0.2°, LR rises with abduction and MR falls, at every elevation.
#[test]
fn reciprocity_over_the_grid() {
    let (m, def) = setup();
    let ExperimentKind::InnervationMaps(maps) = &def.experiment else {
        panic!("not a maps experiment")
    };
    let mut small = maps.clone();
    small.grid.h_deg = vec![-20.0, 0.0, 20.0];
    small.grid.v_deg = vec![-20.0, 0.0, 20.0];
    let points = sim::experiment::maps::run(&m, &def, &small).unwrap();
    for p in &points {
        assert!(
            p.error_deg < 0.2,
            "({}, {}): error {:.2}",
            p.h_deg,
            p.v_deg,
            p.error_deg
        );
    }
    // activation of muscle `i` (MuscleName::ALL order: LR, MR, ...) at a grid gaze
    let a = |i: usize, h: f64, v: f64| {
        points
            .iter()
            .find(|p| p.h_deg == h && p.v_deg == v)
            .unwrap()
            .activation[i]
    };
    for v in [-20.0, 0.0, 20.0] {
        let (lr, mr) = (
            [-20.0, 0.0, 20.0].map(|h| a(0, h, v)),
            [-20.0, 0.0, 20.0].map(|h| a(1, h, v)),
        );
        assert!(
            lr[0] < lr[1] && lr[1] < lr[2],
            "LR at elevation {v}: {lr:?}"
        );
        assert!(
            mr[0] > mr[1] && mr[1] > mr[2],
            "MR at elevation {v}: {mr:?}"
        );
    }
}
