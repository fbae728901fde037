//! End-to-end: `sim validate` on the shipped model and experiment files, and on broken
//! copies (issue #2). Runs the real binary.

mod common;
use common::{root, run_sim as sim, scratch};

#[test]
fn validate_default_model_prints_summary() {
    let (ok, out, err) = sim(&["validate", "datasets/orbit/human_right.toml"]);
    assert!(ok, "stdout:\n{out}\nstderr:\n{err}");
    for m in ["LR", "MR", "SR", "IR", "SO", "IO"] {
        assert!(
            out.lines().any(|l| l.starts_with(m)),
            "no row for {m}:\n{out}"
        );
    }
    let lr = out.lines().find(|l| l.starts_with("LR")).unwrap();
    assert!(lr.ends_with("abducts"), "{lr}");
    assert!(
        out.contains("status MODELLED"),
        "curves status missing:\n{out}"
    );
}

#[test]
fn validate_broken_model_names_the_field_and_fails() {
    let text = std::fs::read_to_string(root().join("datasets/orbit/human_right.toml")).unwrap();
    let broken = text.replacen(
        "tendon_youngs_modulus_mpa = { value = 500.0",
        "tendon_youngs_modulus_mpa = { value = -500.0",
        1,
    );
    assert_ne!(text, broken, "test setup");
    let dir = scratch("broken-model");
    let p = dir.join("broken.toml");
    std::fs::write(&p, broken).unwrap();
    let (ok, out, err) = sim(&["validate", p.to_str().unwrap()]);
    assert!(!ok, "a broken model must fail:\n{out}");
    assert!(
        err.contains("broken.toml") && err.contains("materials.tendon_youngs_modulus_mpa"),
        "{err}"
    );
    // malformed TOML names the line
    std::fs::write(&p, "[meta\nname = 1").unwrap();
    let (ok, _, err) = sim(&["validate", p.to_str().unwrap()]);
    assert!(
        !ok && err.contains("broken.toml") && err.contains("line"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn validate_every_shipped_experiment() {
    let dir = root().join("datasets/experiments");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let (ok, out, err) = sim(&["validate", p.to_str().unwrap()]);
            assert!(ok, "{}:\n{out}\n{err}", p.display());
            assert!(out.contains("experiment `"), "{out}");
            n += 1;
        }
    }
    assert_eq!(
        n, 7,
        "pursuit, pursuit_active_pulley, saccade_10/20/30, sop, innervation_maps"
    );
    // the pursuit data are a MODELLED stand-in and validate says so
    let (_, out, _) = sim(&["validate", "datasets/experiments/pursuit.toml"]);
    assert!(out.contains("MODELLED stand-in"), "{out}");
    // an experiment's model hypothesis is shown with the model it changes
    let (_, out, _) = sim(&[
        "validate",
        "datasets/experiments/pursuit_active_pulley.toml",
    ]);
    assert!(
        out.contains("model overrides") && out.contains("orbital_layer_inserts_on_pulley = true"),
        "{out}"
    );
}

#[test]
fn validate_broken_experiment_names_the_field() {
    // a scratch copy of the datasets layout keeps the relative model path valid
    let dir = scratch("broken-exp");
    for sub in ["experiments", "orbit", "curves"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    for f in ["orbit/human_right.toml", "curves/force_length.csv"] {
        std::fs::copy(root().join("datasets").join(f), dir.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(root().join("datasets/experiments/sop.toml")).unwrap();
    let p = dir.join("experiments/broken.toml");
    std::fs::write(&p, text.replacen("dt_s = 0.001", "dt_s = -0.001", 1)).unwrap();
    let (ok, _, err) = sim(&["validate", p.to_str().unwrap()]);
    std::fs::write(&p, text.replacen("palsied = \"SO\"", "palsied = \"XO\"", 1)).unwrap();
    let (ok2, _, err2) = sim(&["validate", p.to_str().unwrap()]);
    assert!(!ok && err.contains("dt_s"), "{err}");
    assert!(!ok2 && err2.contains("XO"), "{err2}");
    // the palsy run's rest criterion: a negative speed, and a cap below the minimum
    for (from, to, field) in [
        (
            "rest_speed_deg_s = 0.01",
            "rest_speed_deg_s = -0.01",
            "experiment.rest_speed_deg_s",
        ),
        (
            "max_settle_s = 10.0",
            "max_settle_s = 0.5",
            "experiment.max_settle_s",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        let (ok, _, err) = sim(&["validate", p.to_str().unwrap()]);
        assert!(!ok && err.contains(field), "{to}: {err}");
    }
    // both are optional: without them the defaults (0.01 deg/s, 10 s) apply
    let without: String = text
        .lines()
        .filter(|l| !l.starts_with("rest_speed_deg_s") && !l.starts_with("max_settle_s"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&p, without).unwrap();
    let (ok, out, err) = sim(&["validate", p.to_str().unwrap()]);
    assert!(
        ok && out.contains("|omega| < 0.01 deg/s") && out.contains("1 to 10 s"),
        "{out}{err}"
    );
    let q = dir.join("nomodel.toml");
    std::fs::write(&q, text).unwrap();
    let (ok, _, err) = sim(&["validate", q.to_str().unwrap()]);
    assert!(
        !ok && err.contains("field `model`") && err.contains("does not exist"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
