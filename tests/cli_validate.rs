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

/// The SO's reflection angle, which the model does not use, is shown beside the angle
/// its points make, and a geometry outside the file's range is flagged but not refused
/// (the value was accepted unread; the points' own ranges reach 35 to 69 deg).
#[test]
fn validate_compares_the_so_reflection_angle_with_the_geometry() {
    let text = std::fs::read_to_string(root().join("datasets/orbit/human_right.toml")).unwrap();
    let curves = root().join("datasets/curves/force_length.csv");
    let text = text.replacen(
        "curves_file = \"../curves/force_length.csv\"",
        &format!("curves_file = {:?}", curves.to_str().unwrap()),
        1,
    );
    let narrowed = text.replacen(
        "reflection_angle_deg = { value = 54.0, min = 50.0, max = 62.0,",
        "reflection_angle_deg = { value = 58.0, min = 55.0, max = 62.0,",
        1,
    );
    assert_ne!(text, narrowed, "test setup");
    let dir = scratch("reflection");
    for (body, needle) in [
        (
            &text,
            "meet at 52.2 deg; so_trochlea.reflection_angle_deg = 54 deg, within the file's range [50, 62] deg",
        ),
        (
            &narrowed,
            "meet at 52.2 deg; so_trochlea.reflection_angle_deg = 58 deg; OUTSIDE the file's range [55, 62] deg",
        ),
    ] {
        let p = dir.join("m.toml");
        std::fs::write(&p, body).unwrap();
        let (ok, out, err) = sim(&["validate", p.to_str().unwrap()]);
        assert!(ok && out.contains(needle), "{out}{err}");
    }
    std::fs::remove_dir_all(dir).unwrap();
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
    // an inconsistency found while compiling names the file too, not only the strand
    // (the curves file is beside the shipped model: point at it)
    let strong = text
        .replacen(
            "max_isometric_force_gf = { value = 150.0, min = 82.5, max = 255.0",
            "max_isometric_force_gf = { value = 5000.0",
            1,
        )
        .replacen(
            "\"../curves/force_length.csv\"",
            &format!(
                "{:?}",
                root()
                    .join("datasets/curves/force_length.csv")
                    .display()
                    .to_string()
            ),
            1,
        );
    assert_ne!(strong, text, "test setup");
    std::fs::write(&p, strong).unwrap();
    let (ok, _, err) = sim(&["validate", p.to_str().unwrap()]);
    assert!(
        !ok && err.contains("broken.toml: MR orbital layer: cannot carry"),
        "{err}"
    );
    // malformed TOML names the line
    std::fs::write(&p, "[meta\nname = 1").unwrap();
    let (ok, _, err) = sim(&["validate", p.to_str().unwrap()]);
    assert!(
        !ok && err.contains("broken.toml") && err.contains("line"),
        "{err}"
    );
    // a name is one line of text (it goes into CSV banners and report titles)
    std::fs::write(
        &p,
        text.replacen("name = \"human_right\"", "name = \"human\\nright\"", 1),
    )
    .unwrap();
    let (ok, _, err) = sim(&["validate", p.to_str().unwrap()]);
    assert!(
        !ok && err.contains("meta.name") && err.contains("control character"),
        "{err}"
    );
    // path points by their fields, ranges taken out (a far origin was cut into pieces
    // until the memory ran out; a pulley on the origin failed in the spline fit)
    let lr_origin = "origin_mm = { value = [-13.0, -34.0, -1.0], min = [-14.0, -35.0, -2.0], max = [-12.0, -33.0, 1.6],";
    let lr_pulley = "pulley_mm = { value = [10.1, -9.0, -0.3], min = [8.6, -11.7, -1.8], max = [14.5, -4.5, 1.83],";
    let layout = scratch("broken-geometry");
    for sub in ["orbit", "curves"] {
        std::fs::create_dir_all(layout.join(sub)).unwrap();
    }
    std::fs::copy(
        root().join("datasets/curves/force_length.csv"),
        layout.join("curves/force_length.csv"),
    )
    .unwrap();
    let model = layout.join("orbit/geometry.toml");
    refused_each(
        &model,
        &text,
        &[
            (
                lr_origin,
                "origin_mm = { value = [-1e12, -1e12, 0.0],",
                "`muscle.LR.origin_mm.value`: 1.4142e12 mm from the globe centre: more than",
            ),
            (
                lr_pulley,
                "pulley_mm = { value = [-13.0, -34.0, -1.0],",
                "`muscle.LR.pulley_mm.value`: 0.000 mm from the origin",
            ),
            (
                "passive_viscosity_s_per_m = { value = 1.0, min = 0.0, max = 5.0,",
                "passive_viscosity_s_per_m = { value = -1.0,",
                "`force_model.passive_viscosity_s_per_m.value`: -1.0: must be >= 0",
            ),
        ],
    );
    std::fs::remove_dir_all(layout).unwrap();
    // an endless input is refused at the size limit (it was read until memory ran out)
    let (ok, _, err) = sim(&["validate", "/dev/zero"]);
    assert!(
        !ok && err.contains("/dev/zero") && err.contains("MiB limit"),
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
    refused_each(
        &p,
        &text,
        &[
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
            // runs that would not end: more than 1e8 steps in all (they passed validate and
            // then ran for days)
            ("dt_s = 0.001", "dt_s = 1e-12", "more than 1e8"),
            ("max_settle_s = 10.0", "max_settle_s = 1e9", "more than 1e8"),
            // a name goes into CSV banners: a line break there made a data row of the rest
            (
                "name = \"sop\"",
                "name = \"sop\\n1,2\"",
                "control character",
            ),
            // a fit writes the run to predicted/<name>: a path went outside it
            (
                "name = \"sop\"",
                "name = \"../../escape\"",
                "is not a plain name",
            ),
            ("name = \"sop\"", "name = \"..\"", "is not a plain name"),
            // a line separator or a direction override passed as printable
            (
                "name = \"sop\"",
                "name = \"sop\\u2028x\"",
                "invisible formatting character",
            ),
            (
                "name = \"sop\"",
                "name = \"sop\\u202Ex\"",
                "invisible formatting character",
            ),
            // a weight the QP refuses at its first step is refused here
            (
                "w_activation = 1.0e-3",
                "w_activation = 0.0",
                "innervation.w_activation",
            ),
            // values typed in other units ran (a gain of 1e9, a time constant of 5 ms
            // typed as 5.0, whose fixation then failed naming the gain)
            (
                "feedback_gain_per_s = 50.0",
                "feedback_gain_per_s = 1e9",
                "innervation.feedback_gain_per_s`: 1000000000.0 /s: more than 1/dt_s = 1000",
            ),
            (
                "activation_time_constant_s = 0.005",
                "activation_time_constant_s = 5.0",
                "innervation.activation_time_constant_s`: 5.0 s: longer than 1 s",
            ),
            (
                "activation_time_constant_s = 0.005",
                "activation_time_constant_s = 0.005\ndeactivation_time_constant_s = 2.0",
                "innervation.deactivation_time_constant_s`: 2.0 s: longer than 1 s",
            ),
            // a bad override is named as one: the model file alone is fine
            (
                "[experiment]",
                "[model_overrides.globe.radius_mm]\nvalue = -1.0\n\n[experiment]",
                "globe.radius_mm.value`: -1.0: must be > 0 (with the model_overrides of",
            ),
            // an overridden curves file is taken from the model file's folder, said with
            // the overrides (the compile's message did not name them)
            (
                "[experiment]",
                "[model_overrides.force_model]\ncurves_file = \"fl_copy.csv\"\n\n[experiment]",
                "fl_copy.csv does not exist (a relative path is taken from the model file's \
                 folder) (with the model_overrides of",
            ),
            // a comparison the SOP does not make (it was ignored)
            (
                "[experiment]",
                "[compare]\ndata = \"broken.toml\"\nmetrics = [\"mpd_percent\"]\n\n[experiment]",
                "a sop experiment compares with no data",
            ),
        ],
    );
    // both are optional: without them the defaults (0.01 deg/s, 10 s) apply
    let without = without_lines(&text, &["rest_speed_deg_s", "max_settle_s"]);
    std::fs::write(&p, without).unwrap();
    let (ok, out, err) = sim(&["validate", p.to_str().unwrap()]);
    assert!(
        ok && out.contains("|omega| < 0.01 deg/s") && out.contains("1 to 10 s"),
        "{out}{err}"
    );
    let q = dir.join("nomodel.toml");
    std::fs::write(&q, &text).unwrap();
    let (ok, _, err) = sim(&["validate", q.to_str().unwrap()]);
    assert!(
        !ok && err.contains("field `model`") && err.contains("does not exist"),
        "{err}"
    );
    // a directory is named as one (it was said not to exist)
    let at_dir = dir.join("experiments/dirmodel.toml");
    std::fs::write(
        &at_dir,
        text.replacen(
            "model = \"../orbit/human_right.toml\"",
            "model = \"../orbit\"",
            1,
        ),
    )
    .unwrap();
    let (ok, _, err) = sim(&["validate", at_dir.to_str().unwrap()]);
    assert!(
        !ok && err.contains("field `model`") && err.contains("orbit is a directory, not a file"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// `sim validate` reads what `sim run` reads, through the same loaders, so a file the run
/// would refuse is refused by validate with the run's message: the model's curves file,
/// a pursuit's stretch table (a NaN, a missing column) and a saccade's desired trace (an
/// amplitude that disagrees with the experiment). Each broken copy passed validate before
/// (it read the model without its curves, and the data as a loose table), and an I/O
/// error's reason is said once, not twice.
#[test]
fn validate_reads_the_files_the_run_reads() {
    let dir = scratch("validate-inputs");
    for sub in [
        "experiments",
        "orbit",
        "curves",
        "piccirelli2007",
        "sylvestre_cullen1999",
    ] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    for f in [
        "experiments/pursuit.toml",
        "experiments/saccade_10.toml",
        "orbit/human_right.toml",
        "piccirelli2007/stretch.csv",
        "sylvestre_cullen1999/saccade_desired_10.csv",
    ] {
        std::fs::copy(root().join("datasets").join(f), dir.join(f)).unwrap();
    }
    let pursuit = dir.join("experiments/pursuit.toml");
    let saccade = dir.join("experiments/saccade_10.toml");
    let validate = |p: &std::path::Path| sim(&["validate", p.to_str().unwrap()]);

    // the curves file is missing
    let (ok, _, err) = validate(&pursuit);
    assert!(
        !ok && err.contains("force_length.csv")
            && err.contains("human_right.toml: field `force_model.curves_file`"),
        "{err}"
    );
    let reason = "No such file or directory";
    assert_eq!(err.matches(reason).count(), 1, "{err}");
    std::fs::copy(
        root().join("datasets/curves/force_length.csv"),
        dir.join("curves/force_length.csv"),
    )
    .unwrap();
    let (ok, out, err) = validate(&pursuit);
    assert!(ok, "{out}{err}");

    // the stretch table: a NaN ratio, then no status column
    let stretch = dir.join("piccirelli2007/stretch.csv");
    let text = std::fs::read_to_string(&stretch).unwrap();
    let nan: String = text
        .lines()
        .map(|l| match l.strip_prefix("LR,anterior,3,") {
            // t_s, mean, sd, status: the mean becomes NaN
            Some(rest) => {
                let mut cells: Vec<&str> = rest.split(',').collect();
                cells[1] = "NaN";
                format!("LR,anterior,3,{}\n", cells.join(","))
            }
            None => format!("{l}\n"),
        })
        .collect();
    assert!(nan.contains("LR,anterior,3,0.14,NaN,"), "test setup");
    std::fs::write(&stretch, &nan).unwrap();
    let (ok, _, err) = validate(&pursuit);
    assert!(
        !ok && err.contains("stretch.csv") && err.contains("row 3, column `mean`"),
        "{err}"
    );
    let no_status: String = text
        .lines()
        .map(|l| match l.strip_prefix('#') {
            Some(_) => format!("{l}\n"),
            None => format!("{}\n", l.rsplit_once(',').unwrap().0),
        })
        .collect();
    std::fs::write(&stretch, no_status).unwrap();
    let (ok, _, err) = validate(&pursuit);
    assert!(
        !ok && err.contains("stretch.csv") && err.contains("status"),
        "{err}"
    );
    std::fs::write(&stretch, &text).unwrap();

    // the pursuit's own settings against its data and its kind (each ran before, with
    // metrics that silently left the muscle, segment or field out)
    let pursuit_text = std::fs::read_to_string(&pursuit).unwrap();
    refused_each(
        &pursuit,
        &pursuit_text,
        &[
            (
                "amplitude_deg = 20.0",
                "amplitude_deg = 170.0",
                "experiment.amplitude_deg",
            ),
            (
                "segments = [\"anterior\", \"middle\", \"posterior\"]",
                "segments = [\"front\"]",
                "experiment.segments",
            ),
            (
                "muscles = [\"LR\", \"MR\"]",
                "muscles = [\"LR\", \"SR\"]",
                "LR and MR only",
            ),
            (
                "metrics = [\"mpd_percent\", \"rms_sd_residual\"]",
                "metrics = [\"bogus\"]",
                "`bogus` is not a metric",
            ),
            // listed twice (the stretch table had every LR row twice, and no MR rows)
            (
                "muscles = [\"LR\", \"MR\"]",
                "muscles = [\"LR\", \"LR\"]",
                "`experiment.muscles`: LR is listed twice",
            ),
            (
                "metrics = [\"mpd_percent\", \"rms_sd_residual\"]",
                "metrics = [\"mpd_percent\", \"mpd_percent\"]",
                "`mpd_percent` is listed twice",
            ),
            (
                "frame_interval_s = 0.070",
                "frame_interval_s = 0.035",
                "column `t_s`",
            ),
            // frames recorded at step boundaries are reported at the protocol's times
            // (at 9 ms steps frame 2 was recorded at 72 ms and called 70 ms)
            ("dt_s = 0.001", "dt_s = 0.0009", "not a whole number"),
            // above the validated step (a 10 ms pursuit moved an mpd_percent from
            // 0.335 to 0.529 without an error)
            ("dt_s = 0.001", "dt_s = 0.01", "larger than 0.001 s"),
        ],
    );
    let no_mr = without_lines(&text, &["MR,"]);
    std::fs::write(&stretch, no_mr).unwrap();
    let (ok, _, err) = validate(&pursuit);
    assert!(!ok && err.contains("no rows for MR anterior"), "{err}");
    // frame 1 alone is the reference, which is not compared: the segment would drop
    // out of the metrics
    let lr_anterior_ref_only: String = text
        .lines()
        .filter(|l| !l.starts_with("LR,anterior,") || l.starts_with("LR,anterior,1,"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(lr_anterior_ref_only.len() < text.len());
    std::fs::write(&stretch, lr_anterior_ref_only).unwrap();
    let (ok, _, err) = validate(&pursuit);
    assert!(
        !ok && err.contains("only the reference frame 1") && err.contains("LR anterior"),
        "{err}"
    );
    // a row 34 ms from its frame's protocol time (frame 4 at 0.21 s): it was accepted
    // (half an interval was allowed) and compared at 0.21 s
    let shifted = text.replace("LR,anterior,4,0.21,", "LR,anterior,4,0.244,");
    assert_ne!(shifted, text);
    std::fs::write(&stretch, shifted).unwrap();
    let (ok, _, err) = validate(&pursuit);
    assert!(
        !ok && err.contains("column `t_s`") && err.contains("0.244"),
        "{err}"
    );
    std::fs::write(&stretch, &text).unwrap();
    let (ok, out, err) = validate(&pursuit);
    assert!(ok, "{out}{err}");

    // the saccade's trace belongs to another amplitude
    let (ok, out, err) = validate(&saccade);
    assert!(ok, "{out}{err}");
    let exp = std::fs::read_to_string(&saccade).unwrap();
    let wrong = exp.replacen("amplitude_deg = 10.0", "amplitude_deg = 20.0", 1);
    assert_ne!(wrong, exp, "test setup");
    std::fs::write(&saccade, wrong).unwrap();
    let (ok, _, err) = validate(&saccade);
    assert!(
        !ok && err.contains("saccade_desired_10.csv") && err.contains("amplitude_deg = 20"),
        "{err}"
    );
    // every other parameter the experiment states is checked against the trace too
    // (each was ignored by the run: identical metrics whatever it said)
    refused_each(
        &saccade,
        &exp,
        &[
            (
                "eta_deg_s = 600.0",
                "eta_deg_s = 300.0",
                "not the one these parameters generate",
            ),
            (
                "c_deg = 6.0",
                "c_deg = 5.0",
                "not the one these parameters generate",
            ),
            (
                "elevation_deg = 20.0",
                "elevation_deg = 25.0",
                "elevation_deg = 25.0",
            ),
            (
                "start_h_deg = 0.0",
                "start_h_deg = 15.0",
                "start_h_deg = 15.0",
            ),
            ("t_end_ms = 250.0", "t_end_ms = 2500.0", "t_end_ms = 2500.0"),
            (
                "onset_threshold_deg_s = 20.0",
                "onset_threshold_deg_s = 1e6",
                "experiment.onset_threshold_deg_s",
            ),
            (
                "metric_window_ms = [-20.0, 200.0]",
                "metric_window_ms = [-20.0, 5000.0]",
                "reaches outside the trace",
            ),
            // a window without two samples (its RMSEs, of nothing, read -0)
            (
                "metric_window_ms = [-20.0, 200.0]",
                "metric_window_ms = [10.1, 10.4]",
                "shorter than two time steps of dt_s",
            ),
            // the trace's firing rates are those of the experiment's b, k, r (a trace
            // made with k = 4.2 ran under k = 40 unnoticed)
            ("fr_k = 4.2", "fr_k = 40.0", "column `fr_spikes_s`"),
            // the abducens rate drives the LR only (an MR driven by it ran)
            (
                "prescribed = \"LR\"",
                "prescribed = \"MR\"",
                "experiment.prescribed`: MR: the abducens firing rate drives the LR",
            ),
        ],
    );
    // and a saccade beyond the oculomotor range is refused before its trace is read
    refused_each(
        &saccade,
        &exp,
        &[
            (
                "elevation_deg = 20.0",
                "elevation_deg = 89.0",
                "oculomotor range",
            ),
            // a firing rate zero at both ends cannot be scaled (the run failed after
            // its first pass, naming no file)
            (
                "fr_b = 156.0",
                "fr_b = -1000.0",
                "experiment.fr_b, fr_k, fr_r",
            ),
        ],
    );
    // a trace in milliseconds instead of seconds
    let trace = dir.join("sylvestre_cullen1999/saccade_desired_10.csv");
    let text = std::fs::read_to_string(&trace).unwrap();
    // a MODELLED trace changed as `mutated` says is refused with every one of `needles`
    let refused_trace = |mutated: String, needles: &[&str]| {
        assert_ne!(mutated, text, "test setup");
        std::fs::write(&trace, mutated).unwrap();
        let (ok, _, err) = validate(&saccade);
        assert!(!ok && needles.iter().all(|n| err.contains(n)), "{err}");
    };
    let row6 = "-0.045,0.000012,0.0025,20.0,0.0,0.0,156.001,MODELLED";
    // a MODELLED trace's torsion is Listing's, 0 (a 30 deg sample passed, and made the
    // torsional error metric 31 deg)
    refused_trace(
        text.replacen(
            row6,
            "-0.045,0.000012,0.0025,20.0,0.0,30.0,156.001,MODELLED",
            1,
        ),
        &["row 6, column `torsion_deg`", "30.0 in a MODELLED trace"],
    );
    // nor a firing rate other than its samples' (a cell of 999 passed, and so did a
    // halved column: the run computes the rate, so its metrics did not change)
    refused_trace(
        text.replacen(
            row6,
            "-0.045,0.000012,0.0025,20.0,0.0,0.0,999.0,MODELLED",
            1,
        ),
        &["row 6, column `fr_spikes_s`", "999.0 in a MODELLED trace"],
    );
    // a row missing from a MODELLED trace is named where its grid's step changes (it was
    // "300 samples, where ... the trace's 2.000 ms grid has 151")
    let row = text
        .lines()
        .find(|l| l.starts_with("-0.040,"))
        .unwrap()
        .to_string();
    refused_trace(
        text.replacen(&format!("{row}\n"), "", 1),
        &[
            "column `t_s`",
            "steps by 2.000 ms here where the first rows step by 1.000 ms",
        ],
    );
    // whatever its status, a trace stays within the oculomotor range and a plausible
    // speed (a DIGITISED trace skipped every check: a 5000 deg sample drove LR to full
    // activation), and its status is one of the comparison-data vocabulary
    let digitised = text.replace(",MODELLED", ",DIGITISED");
    for (from, to, needle) in [
        (
            "-0.045,0.000012,0.0025,20.0,0.0,0.0,156.001,DIGITISED",
            "-0.045,5000.0,0.0025,20.0,0.0,0.0,156.001,DIGITISED",
            "row 6, column `h_deg`",
        ),
        (
            "-0.045,0.000012,0.0025,20.0,0.0,0.0,156.001,DIGITISED",
            "-0.045,0.000012,1e9,20.0,0.0,0.0,156.001,DIGITISED",
            "row 6, column `h_vel_deg_s`",
        ),
        (
            "-0.045,0.000012,0.0025,20.0,0.0,0.0,156.001,DIGITISED",
            "-0.045,0.000012,0.0025,20.0,0.0,400.0,156.001,DIGITISED",
            "row 6, column `torsion_deg`",
        ),
        (
            "-0.045,0.000012,0.0025,20.0,0.0,0.0,156.001,DIGITISED",
            "-0.045,0.000012,0.0025,20.0,0.0,0.0,-156.0,DIGITISED",
            "row 6, column `fr_spikes_s`",
        ),
        (",DIGITISED", ",WHATEVER", "not a status of comparison data"),
    ] {
        let bad = digitised.replace(from, to);
        assert_ne!(bad, digitised, "test setup: {from}");
        std::fs::write(&trace, bad).unwrap();
        let (ok, _, err) = validate(&saccade);
        assert!(
            !ok && err.contains("saccade_desired_10.csv") && err.contains(needle),
            "{to}: {err}"
        );
    }
    // (the DIGITISED trace itself is taken: no waveform to agree with)
    std::fs::write(&trace, &digitised).unwrap();
    let (ok, out, err) = validate(&saccade);
    assert!(ok, "{out}{err}");
    // and every trace `sim generate saccade` writes passes the speed bound: eta = 3000
    // deg/s peaks at 2433 deg/s, which a 2000 deg/s bound refused
    let (ok, _, err) = sim(&[
        "generate",
        "saccade",
        "--amplitude-deg",
        "10",
        "--eta-deg-s",
        "3000",
        "--out",
        trace.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    std::fs::write(
        &saccade,
        exp.replacen("eta_deg_s = 600.0", "eta_deg_s = 3000.0", 1),
    )
    .unwrap();
    let (ok, out, err) = validate(&saccade);
    assert!(ok, "{out}{err}");
    std::fs::write(&saccade, &exp).unwrap();
    std::fs::write(&trace, &text).unwrap();
    let in_ms: String = text
        .lines()
        .map(|l| match l.split_once(',') {
            Some((t, rest)) if !l.starts_with('#') && t != "t_s" => {
                format!("{:.1},{rest}\n", t.parse::<f64>().unwrap() * 1e3)
            }
            _ => format!("{l}\n"),
        })
        .collect();
    std::fs::write(&trace, in_ms).unwrap();
    std::fs::write(&saccade, &exp).unwrap();
    let (ok, _, err) = validate(&saccade);
    assert!(!ok && err.contains("t_s is in seconds"), "{err}");
    std::fs::write(&trace, text).unwrap();
    let (ok, out, err) = validate(&saccade);
    assert!(ok, "{out}{err}");

    // a model file: its curves file is built as the run builds it (a NaN length passed
    // validate before), and a curve it names must be in that file
    let model = dir.join("orbit/human_right.toml");
    let curves = dir.join("curves/force_length.csv");
    let csv = std::fs::read_to_string(&curves).unwrap();
    let broken = csv.replacen("active_fl_upat,0.600,", "active_fl_upat,NaN,", 1);
    assert_ne!(broken, csv, "test setup");
    std::fs::write(&curves, broken).unwrap();
    let (ok, _, err) = validate(&model);
    assert!(
        !ok && err.contains("force_length.csv") && err.contains("norm_length"),
        "{err}"
    );
    let without_opensim = without_lines(&csv, &["active_fl_opensim_default,"]);
    std::fs::write(&curves, without_opensim).unwrap();
    let spec = std::fs::read_to_string(&model).unwrap();
    let other = spec.replacen(
        "active_curve = \"active_fl_upat\"",
        "active_curve = \"active_fl_opensim_default\"",
        1,
    );
    assert_ne!(other, spec, "test setup");
    std::fs::write(&model, other).unwrap();
    let (ok, _, err) = validate(&model);
    assert!(
        !ok && err.contains("`active_fl_opensim_default`: missing from the file"),
        "{err}"
    );
    std::fs::write(&curves, &csv).unwrap();
    let (ok, out, err) = validate(&model);
    assert!(
        ok && out.contains("active `active_fl_opensim_default`"),
        "{out}{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// The curves a model names are the ones its muscles use: naming the other active
/// curve of the file changes the simulation (the loader took the UPAT curves whatever
/// the model said), and so does a file whose passive curve differs. The file names one
/// passive curve ([`sim::curves::CURVE_NAMES`]), so the test's copy of it has that
/// curve's forces doubled (a test fixture, not data).
#[test]
fn the_named_curves_are_the_ones_simulated() {
    let dir = scratch("named-curves");
    std::fs::create_dir_all(dir.join("orbit")).unwrap();
    let shipped_curves = root().join("datasets/curves/force_length.csv");
    let csv = std::fs::read_to_string(&shipped_curves).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (force, force_g) = (col("norm_force"), col("force_g_LR"));
    let mut doubled_rows = 0;
    let stiffer_csv: String = csv
        .lines()
        .map(|l| {
            if !l.starts_with("passive_fl_upat,") {
                return format!("{l}\n");
            }
            doubled_rows += 1;
            let mut cells: Vec<String> = l.split(',').map(str::to_string).collect();
            let f = 2.0 * cells[force].parse::<f64>().unwrap();
            cells[force] = format!("{f}");
            cells[force_g] = format!("{:.3}", f * sim::curves::FORCE_G_LR_PER_UNIT);
            cells.join(",") + "\n"
        })
        .collect();
    assert!(doubled_rows > 10, "test setup: {doubled_rows} passive rows");
    let stiffer_curves = dir.join("force_length.csv");
    std::fs::write(&stiffer_curves, stiffer_csv).unwrap();
    let model_text =
        std::fs::read_to_string(root().join("datasets/orbit/human_right.toml")).unwrap();
    let with_curves = |file: &std::path::Path| {
        let text = model_text.replacen(
            "curves_file = \"../curves/force_length.csv\"",
            &format!("curves_file = {:?}", file.display().to_string()),
            1,
        );
        assert_ne!(text, model_text, "test setup");
        text
    };
    let spec = with_curves(&shipped_curves);
    let run = |name: &str, text: &str| {
        let model = dir.join(format!("orbit/{name}.toml"));
        std::fs::write(&model, text).unwrap();
        let out = dir.join(name);
        let (ok, o, e) = sim(&[
            "simulate",
            "--model",
            model.to_str().unwrap(),
            "--activations",
            "primary",
            "--duration",
            "0.05",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{o}{e}");
        std::fs::read_to_string(out.join("trajectory.csv")).unwrap()
    };
    let upat = run("upat", &spec);
    let other = spec.replacen(
        "active_curve = \"active_fl_upat\"",
        "active_curve = \"active_fl_opensim_default\"",
        1,
    );
    assert_ne!(other, spec, "test setup");
    assert_ne!(run("opensim", &other), upat);
    assert_ne!(run("stiffer", &with_curves(&stiffer_curves)), upat);
    std::fs::remove_dir_all(dir).unwrap();
}

/// For each (from, to, needle): `file` holding `text` with `from` replaced by `to` fails
/// `sim validate` with a message containing `needle`; `file` holds `text` again after.
fn refused_each(file: &std::path::Path, text: &str, cases: &[(&str, &str, &str)]) {
    for (from, to, needle) in cases {
        let wrong = text.replacen(from, to, 1);
        assert_ne!(wrong, text, "test setup: {from}");
        std::fs::write(file, wrong).unwrap();
        let (ok, _, err) = sim(&["validate", file.to_str().unwrap()]);
        assert!(!ok && err.contains(needle), "{to}: {err}");
    }
    std::fs::write(file, text).unwrap();
}

/// `text` without the lines that start with any of `prefixes`.
fn without_lines(text: &str, prefixes: &[&str]) -> String {
    text.lines()
        .filter(|l| !prefixes.iter().any(|p| l.starts_with(p)))
        .map(|l| format!("{l}\n"))
        .collect()
}

/// `--set` changes a model field for the summary (a 1 mm recession of the MR's
/// insertion, back along the globe, turns its pulling direction), says so, and refuses
/// a value outside the field's range, naming it and the `--set`; on an experiment file
/// it changes the experiment's model.
#[test]
fn validate_with_set_summarises_the_changed_model() {
    let row = |out: &str, m: &str| out.lines().find(|l| l.starts_with(m)).unwrap().to_string();
    let (ok, shipped, err) = sim(&["validate", "datasets/orbit/human_right.toml"]);
    assert!(ok, "{err}");
    let set = "muscle.MR.insertion_mm=[-8.2, 8.6, 0.0]";
    // `sim validate <file> --set <set>`
    let validate_set = |file: &str, set: &str| sim(&["validate", file, "--set", set]);
    let model = "datasets/orbit/human_right.toml";
    let (ok, changed, err) = validate_set(model, set);
    assert!(ok, "{err}");
    assert_ne!(row(&changed, "MR"), row(&shipped, "MR"));
    assert_eq!(row(&changed, "LR"), row(&shipped, "LR"));
    assert!(
        changed.contains(&format!("model changed by --set {set}")),
        "{changed}"
    );
    let (ok, _, err) = validate_set(model, "muscle.MR.insertion_mm=[0.0, 8.6, 0.0]");
    assert!(
        !ok && err.contains("field `muscle.MR.insertion_mm.value`: component 0 = 0.0 is above max")
            && err.contains("(set with --set muscle.MR.insertion_mm=[0.0, 8.6, 0.0])")
            && !err.contains("model_overrides"),
        "{err}"
    );
    // an error of building the changed model, which names no field, says it was changed
    let (ok, _, err) = validate_set(model, "muscle.LR.factors.fl_active_force=50");
    assert!(
        !ok && err.contains("the model changed by --set muscle.LR.factors.fl_active_force=50: ")
            && err.contains("cannot carry the primary tension"),
        "{err}"
    );
    let (ok, out, err) = validate_set(
        "datasets/experiments/sop.toml",
        "orbital_tissue.k_cubic_gf_mm_per_deg3=0",
    );
    assert!(
        ok && out.contains("model changed by --set orbital_tissue.k_cubic_gf_mm_per_deg3=0"),
        "{out}{err}"
    );
}
