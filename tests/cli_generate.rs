//! End-to-end: the shipped MODELLED stand-in files are exactly what `sim generate`
//! produces from the stated formulas (issue #2), and they load through the validating
//! loaders. If a formula, a default or the model changes, this fails until the data
//! are regenerated with the commands in README.md.

mod common;
use common::{root, run_sim, scratch};

use std::path::Path;

use sim::stretch::{HorizontalRectus, Segment, StretchStatus, StretchTable};
use sim::table::Table;

fn run(args: &[&str]) {
    let (ok, _, err) = run_sim(args);
    assert!(ok, "sim {args:?}: {err}");
}

fn same_file(a: &Path, b: &Path) {
    let x = std::fs::read_to_string(a).unwrap();
    let y = std::fs::read_to_string(b).unwrap();
    assert!(
        x == y,
        "{} differs from the regenerated {}; regenerate it (README)",
        a.display(),
        b.display()
    );
}

#[test]
fn pursuit_standin_is_regenerated_exactly() {
    let dir = scratch("pursuit");
    run(&[
        "generate",
        "pursuit",
        "--model",
        "datasets/orbit/human_right.toml",
        "--out-dir",
        dir.to_str().unwrap(),
    ]);
    for f in ["protocol.csv", "stretch.csv"] {
        same_file(
            &root().join("datasets/piccirelli2007").join(f),
            &dir.join(f),
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
    // the shipped table loads, says MODELLED, and has the paper's qualitative shape
    let t = StretchTable::load(&root().join("datasets/piccirelli2007/stretch.csv")).unwrap();
    assert_eq!(t.status(), StretchStatus::Modelled);
    assert_eq!(t.len(), 2 * 3 * 15);
    let last = |m, s| t.series(m, s).last().unwrap().mean;
    assert!(last(HorizontalRectus::Lr, Segment::Middle) > 1.0);
    assert!(last(HorizontalRectus::Mr, Segment::Middle) < 1.0);
    let text = std::fs::read_to_string(root().join("datasets/piccirelli2007/stretch.csv")).unwrap();
    assert!(
        text.starts_with("# MODELLED"),
        "the file must say MODELLED in its first line"
    );
}

#[test]
fn saccade_traces_are_regenerated_exactly() {
    let dir = scratch("saccade");
    for a in ["10", "20", "30"] {
        let name = format!("saccade_desired_{a}.csv");
        let out = dir.join(&name);
        run(&[
            "generate",
            "saccade",
            "--amplitude-deg",
            a,
            "--out",
            out.to_str().unwrap(),
        ]);
        let shipped = root().join("datasets/sylvestre_cullen1999").join(&name);
        same_file(&shipped, &out);
        // the shipped trace ends at the amplitude and is labelled MODELLED on every row
        let t = Table::read(&shipped, &sim::generate::SACCADE_TRACE_COLUMNS, &[]).unwrap();
        assert_eq!(t.len(), 301);
        let end = t.f64(t.len() - 1, "h_deg").unwrap();
        assert!((end - a.parse::<f64>().unwrap()).abs() < 1e-3, "{end}");
        assert_eq!(t.distinct("status").unwrap(), vec!["MODELLED".to_string()]);
    }
    // a saccade outside the +/-45 deg range, or at a NaN elevation, is refused and
    // nothing is written (NaN wrote 302 NaN cells; 1e6 deg a trace that stopped at 142)
    let out = dir.join("bad.csv");
    for args in [
        ["--amplitude-deg", "1e6", "--elevation-deg", "20"],
        ["--amplitude-deg", "10", "--elevation-deg", "nan"],
    ] {
        let mut a = vec!["generate", "saccade", "--out", out.to_str().unwrap()];
        a.extend(args);
        let (ok, _, err) = run_sim(&a);
        assert!(!ok && err.contains("oculomotor range"), "{args:?}: {err}");
        assert!(!out.exists());
    }
    // the waveform's errors name the option (they named a field of `<memory>`), with
    // numbers in readable form (the peak velocity ran to 300 digits)
    for (args, needle) in [
        (
            ["--amplitude-deg", "0", "--c-deg", "1"],
            "--amplitude-deg: expected a finite value > 0",
        ),
        (
            ["--amplitude-deg", "10", "--eta-deg-s", "1e-300"],
            "--eta-deg-s: 1e-300 deg/s is outside [1, 5000] deg/s",
        ),
        (
            ["--amplitude-deg", "10", "--eta-deg-s", "1e300"],
            "--eta-deg-s: 1e300 deg/s is outside",
        ),
        // a saccade too slow to reach the onset threshold
        (
            ["--amplitude-deg", "0.01", "--eta-deg-s", "10"],
            "--eta-deg-s, --c-deg: threshold 20 deg/s is not below the peak velocity",
        ),
        // a saccade too slow for the window: the trace started mid-movement and ended
        // at 11.3 of its 30 deg under a banner saying 30 (a saccade run refused it)
        (
            ["--amplitude-deg", "30", "--eta-deg-s", "50"],
            "--amplitude-deg, --eta-deg-s, --c-deg: the waveform does not fit the -50 to 250 ms \
             window: the trace starts 0.522 deg from its start",
        ),
    ] {
        let mut a = vec!["generate", "saccade", "--out", out.to_str().unwrap()];
        a.extend(args);
        let (ok, _, err) = run_sim(&a);
        assert!(!ok && err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("<memory>") && !out.exists(), "{err}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn import_digitised_writes_a_digitised_table() {
    // six synthetic WebPlotDigitizer exports: constant bands around a line
    let dir = scratch("wpd");
    let mut manifest = String::from("x_unit = \"ms\"\n");
    for m in ["LR", "MR"] {
        for s in ["anterior", "middle", "posterior"] {
            for (part, off) in [("mean", 0.0), ("upper", 0.02), ("lower", -0.02)] {
                let rows: String = (0..=10)
                    .map(|i| format!("{},{}\n", i * 100, 1.0 + off + 0.001 * i as f64))
                    .collect();
                std::fs::write(dir.join(format!("{m}_{s}_{part}.csv")), rows).unwrap();
            }
            manifest.push_str(&format!(
                "[[curve]]\nmuscle = \"{m}\"\nsegment = \"{s}\"\nmean = \"{m}_{s}_mean.csv\"\nupper = \"{m}_{s}_upper.csv\"\nlower = \"{m}_{s}_lower.csv\"\nfigure = \"synthetic\"\n"
            ));
        }
    }
    std::fs::write(dir.join("manifest.toml"), manifest).unwrap();
    let out = dir.join("stretch.csv");
    run(&[
        "import-digitised",
        dir.join("manifest.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let t = StretchTable::load(&out).unwrap();
    assert_eq!(t.status(), StretchStatus::Digitised);
    // an output over one of the inputs is refused, and the input left as it was
    for input in ["LR_middle_mean.csv", "manifest.toml"] {
        let path = dir.join(input);
        let before = std::fs::read(&path).unwrap();
        let (ok, _, err) = run_sim(&[
            "import-digitised",
            dir.join("manifest.toml").to_str().unwrap(),
            "--out",
            path.to_str().unwrap(),
        ]);
        assert!(
            !ok && err.contains("is one of the files this import read"),
            "{err}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), before, "{input}");
    }
    let r = t.get(HorizontalRectus::Lr, Segment::Middle, 3).unwrap();
    assert!(
        (r.mean - (1.0 + 0.001 * 1.4)).abs() < 1e-9 && (r.sd - 0.02).abs() < 1e-9,
        "{r:?}"
    );
    assert!(!std::fs::read_to_string(&out).unwrap().contains("end value"));
    // a curve digitised only to 960 ms: the last frame (980 ms) takes its end value,
    // which the terminal and the table's banner now say (it was silent)
    let short: String = (0..=10)
        .map(|i| format!("{},{}\n", (i * 100).min(960), 1.0 + 0.001 * i as f64))
        .collect();
    std::fs::write(dir.join("LR_anterior_mean.csv"), short).unwrap();
    let (ok, stdout, err) = run_sim(&[
        "import-digitised",
        dir.join("manifest.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let note = "LR_anterior_mean.csv: frame 15 at 0.980 s lies 0.020 s outside";
    assert!(
        err.contains(note) && stdout.contains("1 value from a curve's end"),
        "{stdout}{err}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.lines()
            .any(|l| l.starts_with("# end value: ") && l.contains(note)),
        "{text}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
