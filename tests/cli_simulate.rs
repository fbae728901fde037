//! End-to-end: `sim simulate` on the shipped model (issue #4): files, columns, the
//! physics of a prescribed LR step, and a clear error for a bad activation file.

mod common;
use common::{run_sim, scratch, sim};

use std::path::Path;

use sim::table::Table;

const COLS: [&str; 24] = [
    "t_s",
    "h_fick_deg",
    "v_fick_deg",
    "t_fick_deg",
    "omega_x_deg_s",
    "omega_y_deg_s",
    "omega_z_deg_s",
    "force_LR_gf",
    "force_MR_gf",
    "force_SR_gf",
    "force_IR_gf",
    "force_SO_gf",
    "force_IO_gf",
    "pulley_LR_mm",
    "pulley_MR_mm",
    "pulley_SR_mm",
    "pulley_IR_mm",
    "max_violation_mm",
    "a_LR",
    "a_MR",
    "a_SR",
    "a_IR",
    "a_SO",
    "a_IO",
];

#[test]
fn an_lr_step_abducts_and_the_outputs_are_complete() {
    let dir = scratch("lr");
    // primary activations, then the LR raised to 0.3 at 50 ms
    let (ok, err) = simulate_primary(&dir, &["--duration", "0.01"]);
    assert!(ok, "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let a0: Vec<f64> = summary["primary_activation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let mut csv = String::from("t_s,LR,MR,SR,IR,SO,IO\n");
    let row = |t: f64, lr: f64| {
        format!(
            "{t},{lr},{},{},{},{},{}\n",
            a0[1], a0[2], a0[3], a0[4], a0[5]
        )
    };
    csv.push_str(&row(0.0, a0[0]));
    csv.push_str(&row(0.05, a0[0]));
    csv.push_str(&row(0.051, 0.3));
    let acts = dir.join("acts.csv");
    std::fs::write(&acts, csv).unwrap();
    // (a report/ in a simulate folder is the user's, `report` writes none there: it stays
    // when the run is written over)
    let report = dir.join("report");
    std::fs::create_dir_all(&report).unwrap();
    for f in ["index.html", "figures.json"] {
        std::fs::write(report.join(f), "mine").unwrap();
    }
    let (ok, _, err) = simulate_schedule(&acts, "0.3", "10", &dir);
    assert!(ok, "{err}");
    assert!(report.join("figures.json").is_file(), "{err}");
    std::fs::remove_dir_all(&report).unwrap();
    let t = Table::read(&dir.join("trajectory.csv"), &COLS, &[]).unwrap();
    assert_eq!(t.len(), 30);
    // the table says what it rests on after its banner, as sim run's tables do
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(
        text.lines()
            .nth(1)
            .is_some_and(|l| l.starts_with("# inputs: force-length curves /")
                && l.ends_with("force_length.csv (MODELLED)")),
        "{}",
        &text[..400]
    );
    let last = t.len() - 1;
    assert!(
        t.f64(last, "h_fick_deg").unwrap() > 2.0,
        "LR step did not abduct"
    );
    assert!(t.f64(last, "force_LR_gf").unwrap() > t.f64(0, "force_LR_gf").unwrap() + 5.0);
    // every muscle pulls on the globe (sim::insertion), the antagonist too
    for row in 0..t.len() {
        for col in &COLS[7..13] {
            let f = t.f64(row, col).unwrap();
            assert!(f > 0.0, "row {row}: {col} = {f}");
        }
    }
    // during the movement the SO trochlea row lags by up to ~0.15 mm (issue #4 note)
    assert!(t.f64(last, "max_violation_mm").unwrap() < 0.5);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 300);
    assert!(summary["steps_per_second"].as_f64().unwrap() > 0.0);
    // the curves' status is said, as the experiments' metrics say it
    assert_eq!(summary["curves_status"], "MODELLED");
    // the activations applied over each recorded row's step: the schedule's at the
    // step's start (rows every 10 steps: t = 10 ms, 20 ms, ...; 0.3 from 51 ms on)
    for r in 0..t.len() {
        let start = t.f64(r, "t_s").unwrap() - 1e-3;
        let want = if start >= 0.051 - 1e-12 { 0.3 } else { a0[0] };
        assert!((t.f64(r, "a_LR").unwrap() - want).abs() < 1e-6, "row {r}");
        assert!((t.f64(r, "a_MR").unwrap() - a0[1]).abs() < 1e-6, "row {r}");
    }
    // the largest force over every step bounds the recorded ones, and none is
    // implausible
    let recorded = (0..t.len())
        .map(|r| t.f64(r, "force_LR_gf").unwrap())
        .fold(0.0, f64::max);
    let max_lr = summary["max_force_gf"]["LR"].as_f64().unwrap();
    assert!(
        max_lr >= recorded - 1e-3 && max_lr < 150.0,
        "{max_lr} {recorded}"
    );
    assert_eq!(summary["implausible_forces"], serde_json::json!([]));
    // the pulleys' extremes over every step agree with the recorded column (recorded
    // every 10 steps: within its range), inside the model's limits
    let lr = &summary["pulley_travel_mm"]["LR"];
    let column: Vec<f64> = (0..t.len())
        .map(|r| t.f64(r, "pulley_LR_mm").unwrap())
        .collect();
    let col_min = column.iter().copied().fold(f64::INFINITY, f64::min);
    let col_max = column.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (min, max) = (
        lr["min_mm"].as_f64().unwrap(),
        lr["max_mm"].as_f64().unwrap(),
    );
    // between two recorded rows the pulley moves about as far as from one to the next,
    // so an extreme over every step lies that close outside the column's (and never
    // inside it, beyond the column's 1e-5 mm rounding)
    let reach = column
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max)
        + 1e-5;
    assert!(
        (col_min - reach..=col_min + 1e-5).contains(&min),
        "{lr} {col_min} {reach}"
    );
    assert!(
        (col_max - 1e-5..=col_max + reach).contains(&max),
        "{lr} {col_max} {reach}"
    );
    assert!(
        col_min < -0.1,
        "the LR pulley slides back in abduction: {col_min}"
    );
    assert_eq!(summary["pulleys_beyond_travel"], serde_json::json!([]));
    std::fs::remove_dir_all(dir).unwrap();
}

/// 10 ms of `sim simulate` with an activation file.
fn simulate_short(acts: &Path, out: &Path) -> (bool, String) {
    let (ok, _, err) = simulate_schedule(acts, "0.01", "1", out);
    (ok, err)
}

#[test]
fn a_bad_activation_file_is_named_and_nothing_is_written() {
    let dir = scratch("bad");
    let acts = dir.join("acts.csv");
    std::fs::write(&acts, "t_s,LR,MR,SR,IR,SO\n0,0.1,0.1,0.1,0.1,0.1\n").unwrap();
    let out = dir.join("out");
    let (ok, err) = simulate_short(&acts, &out);
    assert!(
        !ok && err.contains("acts.csv") && err.contains("missing column `IO`"),
        "{err}"
    );
    assert!(!out.join("trajectory.csv").exists());
    std::fs::write(&acts, "t_s,LR,MR,SR,IR,SO,IO\n0,0.1,0.1,0.1,0.1,0.1,1.7\n").unwrap();
    let (ok, err) = simulate_short(&acts, &out);
    assert!(
        !ok && err.contains("row 1, column `IO`") && err.contains("[0, 1]"),
        "{err}"
    );
    // neither `primary` nor a file: the option is named, the I/O reason said once
    let (ok, err) = simulate_short(&dir.join("prmary"), &out);
    assert!(
        !ok && err.contains("--activations") && err.contains("prmary"),
        "{err}"
    );
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    assert!(!out.join("trajectory.csv").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

/// `sim simulate` of the shipped model from its primary activations into `out`, with
/// `args` (the run length) after them: (success, stderr).
fn simulate_primary(out: &Path, args: &[&str]) -> (bool, String) {
    simulate_model_primary(Path::new("datasets/orbit/human_right.toml"), out, args)
}

/// [`simulate_primary`] of the model file `model`.
fn simulate_model_primary(model: &Path, out: &Path, args: &[&str]) -> (bool, String) {
    let mut a = vec![
        "simulate",
        "--model",
        model.to_str().unwrap(),
        "--activations",
        "primary",
        "--out",
        out.to_str().unwrap(),
    ];
    a.extend(args);
    sim(&a)
}

/// `sim simulate` of the shipped model under the schedule `acts` for `duration` s,
/// recording every `every` steps, into `out`: (success, stdout, stderr).
fn simulate_schedule(
    acts: &Path,
    duration: &str,
    every: &str,
    out: &Path,
) -> (bool, String, String) {
    run_sim(&[
        "simulate",
        "--model",
        "datasets/orbit/human_right.toml",
        "--activations",
        acts.to_str().unwrap(),
        "--duration",
        duration,
        "--every",
        every,
        "--out",
        out.to_str().unwrap(),
    ])
}

/// A duration that is not a whole number of steps, a step above 1 ms, more than 10⁸
/// steps, or recording every 0 steps is refused before anything is written (they ran:
/// 0 steps and a header-only table, a run past the duration its summary reported, a
/// 0.5 s step with forces above F_max, or a run that would not end).
#[test]
fn run_lengths_are_whole_bounded_numbers_of_steps() {
    let dir = scratch("lengths");
    let out = dir.join("out");
    for (args, needle) in [
        (
            ["--duration", "1e-9", "--dt", "0.001"],
            "not a whole number of time steps",
        ),
        (
            ["--duration", "0.001", "--dt", "0.0003"],
            "not a whole number of time steps",
        ),
        (["--duration", "1", "--dt", "0.5"], "larger than 0.001 s"),
        // above the validated step the forces were wrong without an error (an SO of
        // F_max 61.5 gf pulled 7239 gf at 5 ms: sim::track::MAX_TIME_STEP_S)
        (
            ["--duration", "0.5", "--dt", "0.005"],
            "larger than 0.001 s",
        ),
        (
            ["--duration", "0.5", "--dt", "0.002"],
            "larger than 0.001 s",
        ),
        (["--duration", "1", "--dt", "0"], "--dt 0: "),
        (["--duration", "1e300", "--dt", "0.001"], "more than 1e8"),
        (["--duration", "1e308", "--dt", "0.001"], "more than 1e8"),
        (["--duration", "0.01", "--every", "0"], "--every 0: "),
    ] {
        let (ok, err) = simulate_primary(&out, &args);
        assert!(!ok && err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}: {} was created", out.display());
    }
    // an --out that is a file is refused before the run (it failed at the end with
    // only "File exists")
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let (ok, err) = simulate_primary(&file, &["--duration", "0.01"]);
    assert!(
        !ok && err.contains("exists and is not a directory"),
        "{err}"
    );
    // an --out that cannot be made is refused before the run (after a whole simulation,
    // at the first write), and a failed run leaves no directory it made
    let (ok, err) = simulate_primary(Path::new("/proc/no-such-dir"), &["--duration", "0.01"]);
    assert!(
        !ok && err.contains("`--out`") && err.contains("cannot create the directory"),
        "{err}"
    );
    let unmade = dir.join("unmade");
    let (ok, _) = simulate_primary(&unmade, &["--duration", "1e300"]);
    assert!(!ok && !unmade.exists());
    // a whole number of steps runs, and ends where its summary says
    let (ok, err) = simulate_primary(&out, &["--duration", "0.0015", "--dt", "0.0005"]);
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let last = csv.lines().last().unwrap();
    assert!(last.starts_with("0.0015,"), "{last}");
    // steps under 0.1 ms keep their times apart (four decimals wrote 0.0001 twice)
    let (ok, err) = simulate_primary(&out, &["--duration", "0.0003", "--dt", "0.00005"]);
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let times: Vec<&str> = csv
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(
        times,
        [
            "0.00005", "0.0001", "0.00015", "0.0002", "0.00025", "0.0003"
        ]
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// An activation file that exists is reported by its own error (a missing column), not
/// as a mistyped `primary`; a path that does not exist gets that hint.
#[test]
fn activation_file_errors_name_the_file() {
    let dir = scratch("acts-errors");
    let acts = dir.join("acts.csv");
    std::fs::write(&acts, "t_s,LR\n0,0.1\n").unwrap();
    let run = |a: &str| {
        sim(&[
            "simulate",
            "--model",
            "datasets/orbit/human_right.toml",
            "--activations",
            a,
            "--duration",
            "0.01",
            "--out",
            dir.join("out").to_str().unwrap(),
        ])
    };
    let (ok, err) = run(acts.to_str().unwrap());
    assert!(
        !ok && err.contains("acts.csv: header: missing column `MR`")
            && !err.contains("is not `primary`"),
        "{err}"
    );
    let (ok, err) = run("primry");
    assert!(!ok && err.contains("`primry` is not `primary`"), "{err}");
    assert!(!dir.join("out").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

/// A model file given to `sim run`, or an experiment file given as `--model`, is named
/// as what it is (it was reported as a file of the other kind with an unknown field),
/// and nothing is written.
#[test]
fn a_file_of_the_other_kind_is_named_as_such() {
    let dir = scratch("kinds");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["run", "datasets/orbit/human_right.toml", "--out", o],
            "is a model file; sim run takes an experiment file",
        ),
        (
            vec![
                "simulate",
                "--model",
                "datasets/experiments/pursuit.toml",
                "--activations",
                "primary",
                "--duration",
                "0.01",
                "--out",
                o,
            ],
            "is an experiment file; --model takes a model file",
        ),
        (
            vec![
                "generate",
                "pursuit",
                "--model",
                "datasets/experiments/pursuit.toml",
                "--out-dir",
                o,
            ],
            "is an experiment file; --model takes a model file",
        ),
    ] {
        let (ok, _, err) = run_sim(&args);
        assert!(!ok && err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}: {} was created", out.display());
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// An `--out` directory holding files but no run is refused, and nothing is written
/// into it (`sim run … --out .` in a data folder wrote a run's tables among the data).
#[test]
fn an_out_directory_of_other_files_is_refused() {
    let dir = scratch("occupied");
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let (ran, run_err) = sim(&[
        "run",
        "datasets/experiments/sop.toml",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (simulated, simulate_err) = simulate_primary(&dir, &["--duration", "0.01"]);
    for (ok, err) in [(ran, run_err), (simulated, simulate_err)] {
        assert!(
            !ok && err.contains("holds files but no run (such as notes.txt)"),
            "{err}"
        );
    }
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["notes.txt"]);
    std::fs::remove_dir_all(dir).unwrap();
}

/// Activations switched between 0 and 1 at every step drive forces the step does not
/// resolve (the LR's reached 87 times its F_max with a smooth-looking eye trace, without
/// a word), and so do switches every second step; the run says so and records the
/// muscle. Switches every fifth step are resolved (the LR's force stays below 90 gf).
#[test]
fn forces_beyond_plausible_are_said() {
    let dir = scratch("flip");
    let run = |name: &str, period_steps: usize| {
        let mut csv = String::from("t_s,LR,MR,SR,IR,SO,IO\n");
        for k in 0..300 {
            let lr = if (k / period_steps).is_multiple_of(2) {
                1.0
            } else {
                0.0
            };
            csv.push_str(&format!("{},{lr},0.1,0.1,0.1,0.1,0.1\n", k as f64 * 1e-3));
        }
        let acts = dir.join(format!("{name}.csv"));
        std::fs::write(&acts, csv).unwrap();
        let out = dir.join(name);
        let (ok, said, err) = simulate_schedule(&acts, "0.3", "50", &out);
        assert!(ok, "{said}{err}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        (err, summary)
    };
    let (err, summary) = run("every_step", 1);
    assert!(
        err.contains("warning: the LR's force reached") && err.contains("times its F_max"),
        "{err}"
    );
    assert_eq!(summary["implausible_forces"], serde_json::json!(["LR"]));
    assert!(summary["max_force_gf"]["LR"].as_f64().unwrap() > 5.0 * 150.0);
    let (_, summary) = run("every_second_step", 2);
    assert_eq!(summary["implausible_forces"], serde_json::json!(["LR"]));
    let (err, summary) = run("every_fifth_step", 5);
    assert!(!err.contains("times its F_max"), "{err}");
    assert_eq!(summary["implausible_forces"], serde_json::json!([]));
    assert!(summary["max_force_gf"]["LR"].as_f64().unwrap() < 150.0);
    std::fs::remove_dir_all(dir).unwrap();
}

/// Every recorded row has its own time, also at a step far under 1 ns (the times were
/// printed to the ns, so a 0.1 ns step printed each one ten times).
#[test]
fn recorded_times_increase_at_any_step() {
    let dir = scratch("tiny-step");
    let out = dir.join("out");
    let (ok, err) = simulate_primary(&out, &["--duration", "2e-9", "--dt", "1e-10"]);
    assert!(ok, "{err}");
    let t = Table::read_any(&out.join("trajectory.csv")).unwrap();
    let times: Vec<f64> = (0..t.len()).map(|r| t.f64(r, "t_s").unwrap()).collect();
    assert_eq!(times.len(), 20, "{times:?}");
    for (k, w) in times.windows(2).enumerate() {
        let step = w[1] - w[0];
        assert!((step - 1e-10).abs() < 1e-13, "row {k}: {times:?}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// A simulation of a fitted model says so, in `summary.json` (`model_fitted`) and in
/// its table's inputs line, as `sim run` does (a test fixture: the shipped model with
/// one field's source marked FITTED, its curves named absolutely).
#[test]
fn a_fitted_model_is_said_to_be_fitted() {
    let dir = scratch("fitted");
    std::fs::create_dir_all(&dir).unwrap();
    let shipped = common::root().join("datasets/orbit/human_right.toml");
    let curves = common::root()
        .join("datasets/curves/force_length.csv")
        .canonicalize()
        .unwrap();
    let text = std::fs::read_to_string(&shipped).unwrap();
    let marked = text
        .replace(
            "curves_file = \"../curves/force_length.csv\"",
            &format!("curves_file = {:?}", curves.display().to_string()),
        )
        .replacen(
            "mass_g = { value = 7.5, min = 6.5, max = 8.5, source = \"",
            "mass_g = { value = 7.5, min = 6.5, max = 8.5, source = \"FITTED; a test fixture; base: ",
            1,
        )
        .replacen("[sources]\n", "[sources]\nFITTED = \"a test fixture\"\n", 1);
    assert_ne!(marked, text);
    let model = dir.join("fitted.toml");
    std::fs::write(&model, marked).unwrap();
    let out = dir.join("out");
    let (ok, err) = simulate_model_primary(&model, &out, &["--duration", "0.002"]);
    assert!(ok, "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let fitted = summary["model_fitted"].as_array().unwrap();
    assert!(
        fitted.len() == 1 && fitted[0]["field"] == "globe.mass_g",
        "{summary}"
    );
    let table = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(
        table
            .lines()
            .nth(1)
            .is_some_and(|l| l.ends_with("(MODELLED); model FITTED (1 field(s) set by a fit; their sources in the model file say against what data)")),
        "{}",
        &table[..600]
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// `--set` changes the simulated model (a stronger LR, at its activation floor a0 in
/// primary position, is balanced by more MR activation) and the run records it: summary.json `model_set` and the table's inputs
/// line; the shipped value set again changes nothing but the record.
#[test]
fn simulate_with_set_records_the_changed_model() {
    let dir = scratch("simulate-set");
    let summary = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let rows = |d: &Path| -> Vec<String> {
        let t = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
        t.lines().skip(2).map(str::to_string).collect()
    };
    let run = |name: &str, set: &[&str]| {
        let out = dir.join(name);
        let mut args = vec!["--duration", "0.002"];
        for s in set {
            args.extend(["--set", s]);
        }
        let (ok, err) = simulate_primary(&out, &args);
        assert!(ok, "{err}");
        out
    };
    let plain = run("plain", &[]);
    assert_eq!(summary(&plain)["model_set"], serde_json::json!([]));
    let stronger = "muscle.LR.max_isometric_force_gf=200";
    let changed = run("stronger", &[stronger]);
    let mr = |d: &Path| summary(d)["primary_activation"][1].as_f64().unwrap();
    assert!(
        mr(&changed) > 1.2 * mr(&plain),
        "{} against {}",
        mr(&changed),
        mr(&plain)
    );
    assert_eq!(
        summary(&changed)["model_set"],
        serde_json::json!([stronger])
    );
    let text = std::fs::read_to_string(changed.join("trajectory.csv")).unwrap();
    assert!(
        text.lines()
            .nth(1)
            .unwrap()
            .ends_with(&format!("; model changed by --set {stronger}")),
        "{text}"
    );
    let same = run("same", &["muscle.LR.max_isometric_force_gf=150.0"]);
    assert_eq!(rows(&same), rows(&plain));
    std::fs::remove_dir_all(dir).unwrap();
}
