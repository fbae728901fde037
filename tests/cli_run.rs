//! End-to-end: `sim run` (issue #5, partial): the innervation-maps runner writes maps.csv
//! and metrics.json; kinds without a runner yet fail with a message saying so.

mod common;
use common::{root, sim};

use sim::table::Table;

#[test]
fn maps_runner_writes_its_table_and_metrics() {
    let dir = std::env::temp_dir().join(format!("sim-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // the shipped definition on a two-point grid, model path made absolute
    let text =
        std::fs::read_to_string(root().join("datasets/experiments/innervation_maps.toml")).unwrap();
    let model = root()
        .join("datasets/orbit/human_right.toml")
        .canonicalize()
        .unwrap();
    let small = text
        .replace(
            "model = \"../orbit/human_right.toml\"",
            &format!("model = {:?}", model.display().to_string()),
        )
        .lines()
        .map(|l| {
            if l.starts_with("h_deg") {
                "h_deg = [0.0, 10.0]".to_string()
            } else if l.starts_with("v_deg") {
                "v_deg = [0.0]".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let exp = dir.join("maps.toml");
    std::fs::write(&exp, small).unwrap();
    let out = dir.join("out");
    let (ok, err) = sim(&["run", exp.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let cols = [
        "h_deg",
        "v_deg",
        "LR",
        "MR",
        "SR",
        "IR",
        "SO",
        "IO",
        "fixation_error_deg",
        "final_speed_deg_s",
        "status",
    ];
    let t = Table::read(&out.join("maps.csv"), &cols, &[]).unwrap();
    assert_eq!(t.len(), 2);
    assert!(
        t.f64(1, "LR").unwrap() > t.f64(0, "LR").unwrap(),
        "LR must rise with abduction"
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    for key in [
        "experiment",
        "model",
        "data_status",
        "code_version",
        "grid_points",
        "max_fixation_error_deg",
    ] {
        assert!(m.get(key).is_some(), "metrics.json lacks {key}");
    }
    // a kind without a runner yet says so
    let (ok, err) = sim(&[
        "run",
        "datasets/experiments/pursuit.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("pursuit") && err.contains("not implemented"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
