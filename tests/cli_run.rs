//! End-to-end: `sim run` (issue #5): each runner writes its tables and metrics.json.

mod common;
use common::{metrics, root, run_sim, sim};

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
                "h_deg = [0.0, 25.0]".to_string()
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
    // `sim run` of this experiment into `out`, with `extra` options: (success, stderr)
    let run_maps = |out: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["run", exp.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend(extra);
        sim(&args)
    };
    let out = dir.join("out");
    let (ok, err) = run_maps(&out, &[]);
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
    let m = metrics(&out);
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
    // the counts and the worst error are the table's (present was all that was checked:
    // a minimum reported as the maximum passed)
    assert_eq!(m["grid_points"], 2, "{m}");
    let worst = (0..t.len())
        .map(|r| t.f64(r, "fixation_error_deg").unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    let recorded = m["max_fixation_error_deg"].as_f64().unwrap();
    // (the table prints the errors to 6 decimals; the two gazes' differ by about 3e-4)
    assert!(
        (recorded - worst).abs() <= 5e-7,
        "{recorded} against {worst}"
    );
    let best = (0..t.len())
        .map(|r| t.f64(r, "fixation_error_deg").unwrap())
        .fold(f64::INFINITY, f64::min);
    assert!(
        worst - best > 2e-6,
        "the test needs gazes whose errors differ: {best}, {worst}"
    );
    // no comparison data, but the MODELLED force–length curves are an input: named,
    // with their rows' status, and hashed with the other inputs
    assert_eq!(m["data_status"], "none", "{m}");
    assert_eq!(m["curves_status"], "MODELLED", "{m}");
    let curves = m["curves"].as_str().unwrap();
    assert!(curves.ends_with("force_length.csv"), "{curves}");

    assert!(
        m["file_hashes"][curves]
            .as_str()
            .is_some_and(|h| h.starts_with("fnv1a64:")),
        "{m}"
    );
    // and the table says so too, read on its own: a comment line after its banner
    // names the curves and their status (maps.csv said nothing of them)
    let text = std::fs::read_to_string(out.join("maps.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].starts_with("# innervation maps"), "{text}");
    // (by absolute path: the table may be read from anywhere)
    let absolute = std::path::Path::new(curves).canonicalize().unwrap();
    assert_eq!(
        lines[1],
        format!(
            "# inputs: force-length curves {} (MODELLED)",
            absolute.display()
        ),
        "{text}"
    );
    assert!(lines[2].starts_with("h_deg,"), "{text}");
    // each table's data rows, by which a reader tells a complete table from a cut one
    assert_eq!(m["table_rows"]["maps.csv"], 2, "{m}");
    // the pulleys' extremes at the end states, within the model's travel limits (the
    // LR pulley slides back in abduction)
    assert_eq!(m["pulleys_beyond_travel"], serde_json::json!([]), "{m}");
    let lr = &m["pulley_travel_mm"]["LR"];
    assert!(lr["min_mm"].as_f64().unwrap() < -0.5, "{lr}");
    assert_eq!(lr["limits_mm"], serde_json::json!([-6.0, 6.0]), "{lr}");
    // a travel limit the run leaves (not enforced) is named in the metrics and warned
    // about (it was required, checked and then ignored: the same table, no word)
    let narrow = dir.join("maps-narrow.toml");
    std::fs::write(
        &narrow,
        format!(
            "{}\n[model_overrides.muscle.LR.pulley_travel_mm]\nvalue = [-0.1, 0.1]\n",
            std::fs::read_to_string(&exp).unwrap()
        ),
    )
    .unwrap();
    let out_narrow = dir.join("out-narrow");
    let (ok, _, err) = run_sim(&[
        "run",
        narrow.to_str().unwrap(),
        "--out",
        out_narrow.to_str().unwrap(),
    ]);
    assert!(
        ok && err.contains("warning: the LR pulley went beyond the model's pulley_travel_mm"),
        "{err}"
    );
    let m_narrow = metrics(&out_narrow);
    assert_eq!(
        m_narrow["pulleys_beyond_travel"],
        serde_json::json!(["LR"]),
        "{m_narrow}"
    );
    // `--set` changes the same field as the experiment file's model_overrides do, with
    // the same numbers, and the run records it (metrics.json, every table, the line)
    let out_set = dir.join("out-set");
    let (ok, said, err) = run_sim(&[
        "run",
        exp.to_str().unwrap(),
        "--out",
        out_set.to_str().unwrap(),
        "--set",
        "muscle.LR.pulley_travel_mm=[-0.1, 0.1]",
    ]);
    assert!(
        ok && said.contains("model changed by --set muscle.LR.pulley_travel_mm=[-0.1, 0.1]"),
        "{said}{err}"
    );
    let m_set = metrics(&out_set);
    assert_eq!(m_set["model_overrides"], m_narrow["model_overrides"]);
    assert_eq!(m_set["pulleys_beyond_travel"], serde_json::json!(["LR"]));
    assert_eq!(
        m_set["model_set"],
        serde_json::json!(["muscle.LR.pulley_travel_mm=[-0.1, 0.1]"])
    );
    let rows = |dir: &std::path::Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("maps.csv")).unwrap();
        text.lines().skip(2).map(str::to_string).collect()
    };
    assert_eq!(rows(&out_set), rows(&out_narrow));
    let set_text = std::fs::read_to_string(out_set.join("maps.csv")).unwrap();
    assert!(
        set_text
            .lines()
            .nth(1)
            .unwrap()
            .ends_with("; model changed by --set muscle.LR.pulley_travel_mm=[-0.1, 0.1]"),
        "{set_text}"
    );
    // a sourced physical field: without the orbital tissue's cubic stiffness the LR
    // holds 25 deg of abduction with less activation (datasets/experiments/README.md)
    let out_cubic = dir.join("out-cubic");
    let (ok, err) = run_maps(
        &out_cubic,
        &["--set", "orbital_tissue.k_cubic_gf_mm_per_deg3=0"],
    );
    assert!(ok, "{err}");
    let lr_25 = |dir: &std::path::Path| {
        let t = Table::read(&dir.join("maps.csv"), &cols, &[]).unwrap();
        t.f64(1, "LR").unwrap()
    };
    assert!(
        lr_25(&out_cubic) < 0.8 * lr_25(&out),
        "{} against {}",
        lr_25(&out_cubic),
        lr_25(&out)
    );
    // a value outside the field's range, a whole table and a malformed assignment are
    // refused by name before anything runs (no output folder)
    // (into new parents too: a refusal removed only the leaf it made)
    let out_bad = dir.join("bad-parent/deeper/out-bad");
    for (set, needle) in [
        (
            "orbital_tissue.k_cubic_gf_mm_per_deg3=-1",
            "field `orbital_tissue.k_cubic_gf_mm_per_deg3.value`: -1.0: must be >= 0 (set \
             with --set orbital_tissue.k_cubic_gf_mm_per_deg3=-1)",
        ),
        (
            "orbital_tissue=0",
            "--set orbital_tissue=0: `orbital_tissue` is a table of the model file",
        ),
        (
            "orbital_tissue.k_cubic_gf_mm_per_deg3",
            "expected FIELD=VALUE",
        ),
        // (a sourced field's range and source are the model file's: a max raised, or an
        // inline table, let any value through the range check)
        (
            "orbital_tissue.k_cubic_gf_mm_per_deg3.max=1",
            "is a sourced field: --set changes its value",
        ),
        (
            "orbital_tissue.k_cubic_gf_mm_per_deg3={value = 1, max = 2}",
            "a table is not a value",
        ),
        // (a second line was parsed as another key and dropped)
        (
            "orbital_tissue.k_cubic_gf_mm_per_deg3=0\njunk = 1",
            "is not a TOML value",
        ),
        (
            "layers.orbital_layer_fraction=half",
            "`half` is not a TOML value",
        ),
    ] {
        let (ok, err) = run_maps(&out_bad, &["--set", set]);
        assert!(!ok && err.contains(needle), "{set}: {err}");
        assert!(!dir.join("bad-parent").exists(), "{set}");
    }
    // the gazes ran side by side on the default 2 threads; one thread writes the same
    // table, and 0 threads is refused by name
    assert_eq!(m["threads"], 2, "{m}");
    let out1 = dir.join("out-1-thread");
    let (ok, err) = run_maps(&out1, &["--threads", "1"]);
    assert!(ok, "{err}");
    assert_eq!(
        std::fs::read(out1.join("maps.csv")).unwrap(),
        std::fs::read(out.join("maps.csv")).unwrap()
    );
    let (ok, err) = sim(&[
        "run",
        exp.to_str().unwrap(),
        "--out",
        dir.join("out-0").to_str().unwrap(),
        "--threads",
        "0",
    ]);
    assert!(!ok && err.contains("--threads"), "{err}");
    // a gaze left unsettled (a 2 ms fixation) is `off gaze` in the table, counted in the
    // metrics and said by the command (it printed only "wrote ...")
    let short = std::fs::read_to_string(&exp)
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("settle_s") {
                "settle_s = 0.002".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&exp, short).unwrap();
    let out2 = dir.join("out-short");
    let (ok, said, err) = run_sim(&[
        "run",
        exp.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(ok && said.contains("grid points not ok"), "{said}{err}");
    let t = Table::read(&out2.join("maps.csv"), &cols, &[]).unwrap();
    assert!(t.str(1, "status").unwrap().starts_with("off gaze"));
    let m = metrics(&out2);
    assert!(m["off_gaze_points"].as_u64().unwrap() >= 1, "{m}");
    // the same run may go to its own directory again, and the earlier run's report is
    // removed (it described the other run); another kind of run may not (it left its
    // files beside the old run's)
    let report = out2.join("report");
    std::fs::create_dir_all(&report).unwrap();
    for f in ["index.html", "figures.json"] {
        std::fs::write(report.join(f), "of the earlier run").unwrap();
    }
    let (ok, said, err) = run_sim(&[
        "run",
        exp.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(ok, "{said}{err}");
    assert!(
        !report.exists() && err.contains("the report of the run written over"),
        "{err}"
    );
    // a report/ that is not a report's (no figures.json) is the user's: left
    std::fs::create_dir_all(&report).unwrap();
    std::fs::write(report.join("index.html"), "mine").unwrap();
    let (ok, said, err) = run_sim(&[
        "run",
        exp.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(ok && !err.contains("written over"), "{said}{err}");
    assert_eq!(
        std::fs::read_to_string(report.join("index.html")).unwrap(),
        "mine"
    );
    std::fs::remove_dir_all(&report).unwrap();
    // a run of it that fails there leaves the earlier run's files, and says they are
    // not its result (the error alone left a folder that looked like one)
    let metrics_before = std::fs::read(out2.join("metrics.json")).unwrap();
    let bad = dir.join("bad_settle.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&exp)
            .unwrap()
            .replacen("settle_s = 0.002", "settle_s = -1.0", 1),
    )
    .unwrap();
    let (ok, _, err) = run_sim(&[
        "run",
        bad.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("settle_s")
            && err.contains("still holds a sim run of innervation_maps from before, unchanged"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(out2.join("metrics.json")).unwrap(),
        metrics_before
    );
    let (ok, _, err) = run_sim(&[
        "simulate",
        "--model",
        "datasets/orbit/human_right.toml",
        "--activations",
        "primary",
        "--duration",
        "0.01",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("holds a sim run of innervation_maps") && !err.contains("note:"),
        "{err}"
    );
    assert!(!out2.join("trajectory.csv").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

/// The shipped pursuit and 10 deg saccade run from the command line and write the tables
/// and metrics keys issue #5 names, with the data status of their MODELLED inputs.
#[test]
fn pursuit_and_saccade_runners_write_their_tables_and_metrics() {
    let dir = std::env::temp_dir().join(format!("sim-run-ps-{}", std::process::id()));
    let read_json = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let out = dir.join("pursuit");
    let (ok, said, err) = run_sim(&[
        "run",
        "datasets/experiments/pursuit.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // the run line names the data's and the curves' status
    assert!(
        said.contains("data status MODELLED, curves MODELLED"),
        "{said}"
    );
    let m = read_json(&out.join("metrics.json"));
    assert_eq!(m["data_status"], "MODELLED");
    // every input by its canonical path, though the run was started with relative ones
    // (a report started in another folder read them from its own), and hashed under it
    for (key, file) in [
        ("experiment", "datasets/experiments/pursuit.toml"),
        ("model", "datasets/orbit/human_right.toml"),
        ("data", "datasets/piccirelli2007/stretch.csv"),
        ("curves", "datasets/curves/force_length.csv"),
    ] {
        let want = root().join(file).canonicalize().unwrap();
        assert_eq!(m[key], want.display().to_string(), "{key}");
        assert!(
            m["file_hashes"][want.to_str().unwrap()].is_string(),
            "{key}: {m}"
        );
    }
    // the path the segments split: the shipped file's, the paper's
    assert_eq!(m["segment_path"], "belly_and_tendon", "{m}");
    // the experiment's compare.metrics, which the regression check compares by
    assert_eq!(
        m["compare_metrics"],
        serde_json::json!(["mpd_percent", "rms_sd_residual"])
    );
    for muscle in ["LR", "MR"] {
        for seg in ["anterior", "middle", "posterior"] {
            let v = m["mpd_percent"][muscle][seg].as_f64();
            assert!(
                v.is_some_and(|v| v.is_finite() && v >= 0.0),
                "{muscle} {seg}"
            );
        }
    }
    let cols = [
        "muscle",
        "segment",
        "frame",
        "t_s",
        "simulated",
        "data_mean",
        "data_sd",
        "data_status",
    ];
    let t = Table::read(
        &out.join("stretch.csv"),
        &cols,
        &["eye_h_deg", "target_h_deg"],
    )
    .unwrap();
    assert_eq!(t.len(), 2 * 3 * 15);
    assert!((0..t.len()).all(|r| t.str(r, "data_status").unwrap() == "MODELLED"));
    assert_inputs_line(&out.join("stretch.csv"));

    let out = dir.join("saccade");
    let (ok, err) = sim(&[
        "run",
        "datasets/experiments/saccade_10.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // it reaches its target: no warning
    assert!(!err.contains("did not reach its target"), "{err}");
    let m = read_json(&out.join("metrics.json"));
    assert_eq!(m["data_status"], "MODELLED");
    assert_eq!(m["amplitude_deg"], 10.0);
    for key in [
        "position_rmse_deg",
        "velocity_rmse_deg_s",
        "peak_velocity_diff_deg_s",
        "max_torsion_error_deg",
    ] {
        assert!(m[key].as_f64().is_some_and(f64::is_finite), "{key}");
    }
    assert_inputs_line(&out.join("trace.csv"));
    let t = Table::read_any(&out.join("trace.csv")).unwrap();
    for c in [
        "t_s",
        "h_desired_deg",
        "h_sim_deg",
        "LR",
        "MR",
        "fr_scaled",
        "torsion_sim_deg",
    ] {
        assert!(t.has_column(c), "trace.csv lacks {c}");
    }
    // one row per step of the file's 0.5 ms over 0.3 s, and the start
    assert_eq!(t.len(), 601);
    // the metrics are the trace's, over the metric window (finite was all that was
    // checked: a velocity RMSE taken against the desired position passed)
    let window = m["metric_window_ms"].as_array().unwrap();
    let (w0, w1) = (
        window[0].as_f64().unwrap() * 1e-3,
        window[1].as_f64().unwrap() * 1e-3,
    );
    let col = |c: &str| -> Vec<f64> {
        (0..t.len())
            .filter(|&r| (w0 - 1e-9..=w1 + 1e-9).contains(&t.f64(r, "t_s").unwrap()))
            .map(|r| t.f64(r, c).unwrap())
            .collect()
    };
    let rms = |a: &[f64], b: &[f64]| {
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
    };
    let peak = |a: &[f64]| a.iter().fold(0.0f64, |p, v| p.max(v.abs()));
    let (h_des, h_sim) = (col("h_desired_deg"), col("h_sim_deg"));
    let (v_des, v_sim) = (col("h_vel_desired_deg_s"), col("h_vel_sim_deg_s"));
    let (t_des, t_sim) = (col("torsion_desired_deg"), col("torsion_sim_deg"));
    let max_torsion = t_des
        .iter()
        .zip(&t_sim)
        .fold(0.0f64, |p, (d, s)| p.max((s - d).abs()));
    // (the trace prints positions to 1e-5 deg and velocities to 1e-3 deg/s)
    for (key, by_hand, tol) in [
        ("position_rmse_deg", rms(&h_sim, &h_des), 1e-4),
        ("velocity_rmse_deg_s", rms(&v_sim, &v_des), 1e-2),
        (
            "peak_velocity_diff_deg_s",
            (peak(&v_sim) - peak(&v_des)).abs(),
            1e-2,
        ),
        ("max_torsion_error_deg", max_torsion, 1e-4),
        (
            "end_error_deg",
            (h_sim[h_sim.len() - 1] - h_des[h_des.len() - 1]).abs(),
            1e-4,
        ),
    ] {
        let recorded = m[key].as_f64().unwrap();
        assert!(
            (recorded - by_hand).abs() <= tol,
            "{key}: {recorded} recorded, {by_hand} from trace.csv"
        );
    }
    // a window that ends while the eye is still on its way: the saccade is said not to
    // have reached its target (a 45 deg one that stopped at 31 deg said nothing)
    let short = dir.join("saccade_short.toml");
    std::fs::write(
        &short,
        std::fs::read_to_string(root().join("datasets/experiments/saccade_10.toml"))
            .unwrap()
            .replace("\"../", &format!("\"{}/datasets/", root().display()))
            .replacen(
                "metric_window_ms = [-20.0, 200.0]",
                "metric_window_ms = [-20.0, 25.0]",
                1,
            ),
    )
    .unwrap();
    let (ok, err) = sim(&[
        "run",
        short.to_str().unwrap(),
        "--out",
        dir.join("short").to_str().unwrap(),
    ]);
    let m = read_json(&dir.join("short/metrics.json"));
    assert!(
        ok && err.contains("did not reach its target")
            && m["end_error_deg"].as_f64().unwrap() > 1.0,
        "{err}{m}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// The table at `path` says, in its second line (after its banner), that it rests on
/// the shipped MODELLED force–length curves, named by absolute path, on a model no fit
/// wrote.
fn assert_inputs_line(path: &std::path::Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let curves = root()
        .join("datasets/curves/force_length.csv")
        .canonicalize()
        .unwrap();
    assert_eq!(
        text.lines().nth(1).unwrap(),
        format!(
            "# inputs: force-length curves {} (MODELLED)",
            curves.display()
        ),
        "{}",
        path.display()
    );
}
