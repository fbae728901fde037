//! End-to-end tests of `report` (issue #7) on run directories produced by the real
//! runners and the real fitter at reduced resolution.

use std::path::{Path, PathBuf};
use std::process::Command;

use sim::experiment::{ExperimentDef, ExperimentKind, runner};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("report-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Something of the report's name that is not a report (a file, a folder of other
/// files) is left as it is and refused by name: it was replaced, and a user's folder
/// deleted. A report's own folder is replaced whole.
#[test]
fn a_report_folder_that_is_not_a_report_is_left_alone() {
    let dir = scratch("not-a-report");
    let out = dir.join("sop");
    run_experiment("sop.toml", &out, Some((vec![10.0], vec![0.0])));
    let target = out.join("report");
    std::fs::write(&target, "my notes").unwrap();
    let (ok, log) = report(&out);
    assert!(!ok && log.contains("is not a report's folder"), "{log}");
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "my notes");
    std::fs::remove_file(&target).unwrap();
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("keep.txt"), "mine").unwrap();
    let (ok, log) = report(&out);
    assert!(!ok && log.contains("is not a report's folder"), "{log}");
    assert_eq!(
        std::fs::read_to_string(target.join("keep.txt")).unwrap(),
        "mine"
    );
    std::fs::remove_dir_all(&target).unwrap();
    // a report's own folder is replaced, again and again
    for _ in 0..2 {
        let (ok, log) = report(&out);
        assert!(ok && target.join("index.html").is_file(), "{log}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Runs a shipped experiment (optionally on a smaller grid) into `out`.
fn run_experiment(name: &str, out: &Path, grid: Option<(Vec<f64>, Vec<f64>)>) {
    let mut def = ExperimentDef::load(&root().join("datasets/experiments").join(name)).unwrap();
    if let Some((h, v)) = grid {
        match &mut def.experiment {
            ExperimentKind::Sop(s) => (s.grid.h_deg, s.grid.v_deg) = (h, v),
            ExperimentKind::InnervationMaps(m) => (m.grid.h_deg, m.grid.v_deg) = (h, v),
            _ => panic!("{name} has no grid"),
        }
    }
    let model = runner::compile_model(&def).unwrap();
    let output = runner::run(&model, &def).unwrap();
    runner::write(out, &def, &output, 0.0).unwrap();
}

fn report(dir: &Path) -> (bool, String) {
    outcome(Command::new(env!("CARGO_BIN_EXE_report")).arg(dir))
}

/// Runs `cmd` from the workspace root: whether it succeeded, and its stdout then stderr.
fn outcome(cmd: &mut Command) -> (bool, String) {
    let out = cmd.current_dir(root()).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr),
    )
}

/// Every PNG listed decodes with the stated size and is not blank; every SVG parses as
/// XML; every `src`/`href` of the page names an existing file. Returns the page.
fn check_report(dir: &Path) -> String {
    let rep = dir.join("report");
    let list: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("figures.json")).unwrap()).unwrap();
    let figs = list.as_array().unwrap();
    assert!(!figs.is_empty());
    for f in figs {
        let png = rep.join(f["png"].as_str().unwrap());
        let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
        assert_eq!(
            (u64::from(img.width()), u64::from(img.height())),
            (f["width"].as_u64().unwrap(), f["height"].as_u64().unwrap()),
            "{}",
            png.display()
        );
        let rgb = img.to_rgb8();
        let inked = rgb.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(
            inked * 50 > rgb.len() / 3,
            "{} is nearly blank",
            png.display()
        );
        let svg = rep.join(f["svg"].as_str().unwrap());
        let text = std::fs::read_to_string(&svg).unwrap();
        let doc = roxmltree::Document::parse(&text)
            .unwrap_or_else(|e| panic!("{} is not XML: {e}", svg.display()));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        // text is drawn as text, every element in the figures' font family
        let texts: Vec<_> = doc
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .collect();
        assert!(!texts.is_empty(), "{} has no text", svg.display());
        assert!(
            texts
                .iter()
                .all(|t| t.attribute("font-family") == Some("sans-serif")),
            "{}: a text element without the figures' font family",
            svg.display()
        );
    }
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    for attr in ["src=\"", "href=\""] {
        for part in html.split(attr).skip(1) {
            let target = &part[..part.find('"').unwrap()];
            assert!(!target.contains("://"), "external reference {target}");
            assert!(
                rep.join(target).is_file(),
                "{target} referenced but missing"
            );
        }
    }
    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"));
    html
}

/// The four experiment kinds render with their figure, their metric table beside the
/// paper's values, a MODELLED data banner exactly where the data are MODELLED, and the
/// MODELLED force–length curves said in every section, in its provenance table, and
/// under and after every figure.
#[test]
fn experiment_reports_have_valid_figures_tables_and_banners() {
    let dir = scratch("exp");
    let runs = [
        ("pursuit.toml", "pursuit", None),
        ("pursuit_active_pulley.toml", "pursuit_ap", None),
        ("saccade_10.toml", "saccade_10", None),
        ("sop.toml", "sop", Some((vec![-10.0, 10.0], vec![-10.0]))),
        (
            "innervation_maps.toml",
            "maps",
            Some((vec![-10.0, 0.0, 10.0], vec![-10.0, 0.0, 10.0])),
        ),
        // (0, 0) held; (-30, 0) and (0, 30) off gaze; (-30, 30) fails: the SO tendon's
        // slide uses up its proximal part (datasets/experiments/README.md)
        (
            "innervation_maps.toml",
            "maps_edge",
            Some((vec![-30.0, 0.0], vec![0.0, 30.0])),
        ),
    ];
    for (file, name, grid) in runs {
        let out = dir.join(name);
        run_experiment(file, &out, grid);
        let (ok, log) = report(&out);
        assert!(ok, "{name}: {log}");
        let html = check_report(&out);
        let banner = html.contains("class=\"banner\">MODELLED data:");
        assert!(
            html.contains("class=\"banner\">MODELLED input: the model's force–length curves")
                && html.contains("curves status</th><td>MODELLED"),
            "{name}: {html}"
        );
        let figs: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("report/figures.json")).unwrap(),
        )
        .unwrap();
        for f in figs.as_array().unwrap() {
            let svg = std::fs::read_to_string(out.join("report").join(f["svg"].as_str().unwrap()))
                .unwrap();
            let stamp = if banner {
                "Inputs: data MODELLED; force–length curves MODELLED"
            } else {
                "Inputs: force–length curves MODELLED"
            };
            assert!(svg.contains(stamp), "{name}: {} lacks {stamp:?}", f["svg"]);
            assert!(
                html.contains(&format!("{stamp} (MODELLED:")),
                "{name}: caption"
            );
        }
        match name {
            "pursuit" => {
                assert!(banner);
                assert!(
                    html.contains("Table 2") && html.contains("9.50"),
                    "paper's LR middle MPD"
                );
                assert!(html.contains("pursuit_strain.png"));
                assert!(html.contains("model overrides</th><td>none"));
                // which path the segments split is said
                assert!(
                    html.contains("Segments: equal thirds in primary position of the belly and tendon, origin to insertion"),
                    "segment path"
                );
                // the departures from the horizontal plane and from Listing's law are
                // shown, as numbers from the run
                let m: serde_json::Value = serde_json::from_str(
                    &std::fs::read_to_string(out.join("metrics.json")).unwrap(),
                )
                .unwrap();
                for (label, key) in [
                    ("largest vertical error: ", "max_vertical_error_deg"),
                    ("Listing torsion: ", "max_listing_torsion_deg"),
                ] {
                    let v = m[key].as_f64().unwrap();
                    let shown = if v < 5e-4 {
                        format!("{v:.5e}")
                    } else {
                        format!("{v:.3}")
                    };
                    assert!(
                        html.contains(&format!("{label}{shown} deg")),
                        "{key} {shown}: {html}"
                    );
                }
            }
            "pursuit_ap" => {
                // the model hypothesis is part of the provenance
                assert!(banner);
                assert!(
                    html.contains("model overrides</th><td>")
                        && html.contains("orbital_layer_inserts_on_pulley&quot;:true"),
                    "{html}"
                );
            }
            "saccade_10" => {
                assert!(banner);
                assert!(
                    html.contains("Table 3") && html.contains("34.31"),
                    "paper's velocity RMSE"
                );
            }
            "sop" => {
                assert!(!banner, "SOP has no MODELLED data");
                assert!(html.contains("2.50"), "paper's vertical SOP difference");
                assert!(html.contains("sop_deviation.png"));
            }
            "maps" => {
                assert!(!banner);
                assert!(html.contains("maps_maps.png"));
                assert!(
                    html.contains("<tr><td>9</td><td>9</td><td>0</td><td>0</td><td>0</td>"),
                    "{html}"
                );
                assert!(!html.contains("whose fixation failed"));
            }
            _ => {
                assert!(html.contains("maps_edge_maps.png"));
                // the experiment's own name heads its section, and the folder is said
                // (the folder's name was shown as the experiment's)
                assert!(
                    html.contains(
                        "<h2>Experiment <code>innervation_maps</code> (innervation_maps, in \
                         folder <code>maps_edge</code>)</h2>"
                    ),
                    "{html}"
                );
                // 4 points: 1 held, 3 not (failed_points): 2 off gaze, 1 failed, and the
                // failure named
                assert!(
                    html.contains("<tr><td>4</td><td>1</td><td>3</td><td>2</td><td>1</td>"),
                    "{html}"
                );
                assert!(
                    html.contains("whose fixation failed")
                        && html.contains("<li>(-30, 30): step ")
                        && html.contains("SO trochlea: tendon slide"),
                    "{html}"
                );
            }
        }
        assert!(!html.contains("Not drawn"), "{name}: {html}");
        // every section says how far the pulleys went against the model's limits (not
        // enforced), with a banner only where one left them
        assert!(
            html.contains("Pulley travel along each axis from primary position")
                && html.contains(" mm [-6.0, 6.0]"),
            "{name}: {html}"
        );
        assert!(!html.contains("banner\">Pulley travel"), "{name}: {html}");
        if name == "maps" {
            let path = out.join("metrics.json");
            let mut m: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            m["pulleys_beyond_travel"] = serde_json::json!(["LR"]);
            std::fs::write(&path, m.to_string()).unwrap();
            let (ok, log) = report(&out);
            assert!(ok, "{log}");
            let html = std::fs::read_to_string(out.join("report/index.html")).unwrap();
            assert!(
                html.contains("banner\">Pulley travel: the LR pulley went beyond"),
                "{html}"
            );
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// A damaged table (a short row, a line of blanks, or no rows after its header) is refused, naming the
/// file and line, and not drawn (polars read the missing cells as NaN and the figure was
/// drawn); a report that could draw nothing leaves no report folder. Comparing runs with
/// no score in common says so (it said "no regression"), and a tolerance that is not a
/// finite number >= 0 is refused (NaN hid every regression).
#[test]
fn damaged_tables_and_empty_comparisons_are_said() {
    let dir = scratch("damaged");
    let maps = dir.join("maps");
    run_experiment(
        "innervation_maps.toml",
        &maps,
        Some((vec![-10.0, 10.0], vec![0.0])),
    );
    let table = maps.join("maps.csv");
    let text = std::fs::read_to_string(&table).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let last = lines.len();
    let short_row: String = lines[..last - 1]
        .iter()
        .map(|l| format!("{l}\n"))
        .chain(std::iter::once(format!(
            "{}\n",
            lines[last - 1]
                .splitn(4, ',')
                .take(3)
                .collect::<Vec<_>>()
                .join(",")
        )))
        .collect();
    let header_only: String = lines
        .iter()
        .take_while(|l| l.starts_with('#'))
        .chain(lines.iter().find(|l| !l.starts_with('#')))
        .map(|l| format!("{l}\n"))
        .collect();
    // a line of blanks between two rows (polars read it as a row of NaN)
    let blank_line: String = lines[..last - 1]
        .iter()
        .chain(std::iter::once(&"   "))
        .chain(std::iter::once(&lines[last - 1]))
        .map(|l| format!("{l}\n"))
        .collect();
    // a cell that is not a number, or an explicit NaN or infinity, in the LR column of
    // the last row (the cast read them as NaN and the figure was drawn from them)
    let with_lr = |cell: &str| -> String {
        let mut row: Vec<&str> = lines[last - 1].split(',').collect();
        row[2] = cell;
        lines[..last - 1]
            .iter()
            .map(|l| format!("{l}\n"))
            .chain(std::iter::once(format!("{}\n", row.join(","))))
            .collect()
    };
    let rows = lines.iter().filter(|l| !l.starts_with('#')).count() - 1;
    let bad_cell = |cell: &str| (with_lr(cell), format!("row {rows}, column `LR`: `{cell}`"));
    for (damaged, needle) in [
        (short_row, format!("line {last} has 3 cells")),
        (header_only, "has a header and no rows".to_string()),
        (blank_line, "a line of blanks".to_string()),
        bad_cell("abc"),
        bad_cell("NaN"),
        bad_cell("inf"),
    ] {
        std::fs::write(&table, damaged).unwrap();
        let (ok, log) = report(&maps);
        assert!(
            !ok && log.contains("maps.csv") && log.contains(&needle),
            "{log}"
        );
        assert!(
            !maps.join("report").exists(),
            "an empty report folder was left"
        );
    }
    std::fs::write(&table, &text).unwrap();
    // a metric that is there but not a number is said, not only shown as n/a
    let metrics_path = maps.join("metrics.json");
    let metrics_text = std::fs::read_to_string(&metrics_path).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&metrics_text).unwrap();
    m["max_fixation_error_deg"] = serde_json::json!("abc");
    std::fs::write(&metrics_path, m.to_string()).unwrap();
    let (ok, log) = report(&maps);
    assert!(
        ok && log.contains("`/max_fixation_error_deg` is \"abc\", not a number"),
        "{log}"
    );
    // and one below 0, which none of the shown numbers can be (it was shown as a score)
    m["max_fixation_error_deg"] = serde_json::json!(-5.0);
    std::fs::write(&metrics_path, m.to_string()).unwrap();
    std::fs::remove_dir_all(maps.join("report")).unwrap();
    let (ok, log) = report(&maps);
    assert!(
        ok && log.contains("`/max_fixation_error_deg` is -5.0, below 0"),
        "{log}"
    );
    std::fs::write(&metrics_path, metrics_text).unwrap();
    std::fs::remove_dir_all(maps.join("report")).unwrap();

    let sop = dir.join("sop");
    run_experiment("sop.toml", &sop, Some((vec![-10.0, 10.0], vec![-10.0])));
    let compare = |tolerance: &str| {
        outcome(Command::new(env!("CARGO_BIN_EXE_report")).arg(&sop).args([
            "--compare-with",
            maps.to_str().unwrap(),
            "--tolerance",
            tolerance,
        ]))
    };
    // (another kind of run: not compared, though both might share a score's name)
    let (ok, log) = compare("0.05");
    assert!(
        ok && log.contains("nothing compared: a sop run against an innervation_maps run")
            && !log.contains("no regression"),
        "{log}"
    );
    for bad in ["nan", "inf"] {
        let (ok, log) = compare(bad);
        assert!(!ok && log.contains("--tolerance"), "{bad}: {log}");
    }
    // a previous score below zero is a damaged file, not a score to beat; from a
    // previous 0 the relative change is undefined (it printed +0.0 % beside REGRESSION)
    let previous = dir.join("maps-previous");
    std::fs::create_dir_all(&previous).unwrap();
    for f in ["maps.csv", "metrics.json"] {
        std::fs::copy(maps.join(f), previous.join(f)).unwrap();
    }
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(maps.join("metrics.json")).unwrap()).unwrap();
    let now = metrics["max_fixation_error_deg"].as_f64().unwrap();
    assert!(now > 0.0, "test setup: {now}");
    for (score, needle) in [
        (-1.0, "score `max_fixation_error_deg` = -1.0"),
        (0.0, "previous 0, relative change undefined"),
    ] {
        let mut m = metrics.clone();
        m["max_fixation_error_deg"] = serde_json::json!(score);
        std::fs::write(previous.join("metrics.json"), m.to_string()).unwrap();
        let line = match report::compare(&maps, Some(&previous), 0.05) {
            Ok(c) => {
                assert_eq!(c.regressions.len(), 1, "{}", c.line);
                c.line
            }
            Err(e) => e.to_string(),
        };
        assert!(line.contains(needle), "{score}: {line}");
    }
    // another experiment of the kind is not compared (a 30 deg saccade was a regression
    // of a 10 deg one), and a small tolerance is printed as given (0.1 % as "0 %")
    let mut m = metrics.clone();
    m["name"] = serde_json::json!("other_maps");
    std::fs::write(previous.join("metrics.json"), m.to_string()).unwrap();
    let c = report::compare(&maps, Some(&previous), 0.05).unwrap();
    assert!(
        c.regressions.is_empty()
            && c.line.contains(
                "nothing compared: the two innervation_maps runs are of other experiments \
                 (innervation_maps against other_maps)"
            ),
        "{}",
        c.line
    );
    // nor is a run of another model (`sim run --set`, or an experiment's own
    // model_overrides): a sensitivity run was a regression of the shipped one
    let mut m = metrics.clone();
    m["model_overrides"] =
        serde_json::json!({"orbital_tissue": {"k_cubic_gf_mm_per_deg3": {"value": 0.0}}});
    m["max_fixation_error_deg"] = serde_json::json!(now / 10.0);
    std::fs::write(previous.join("metrics.json"), m.to_string()).unwrap();
    let c = report::compare(&maps, Some(&previous), 0.05).unwrap();
    assert!(
        c.regressions.is_empty()
            && c.line.contains(
                "nothing compared: the two innervation_maps runs ran other models \
                 (model_overrides none against {\"orbital_tissue\""
            ),
        "{}",
        c.line
    );
    std::fs::write(previous.join("metrics.json"), metrics.to_string()).unwrap();
    let c = report::compare(&maps, Some(&previous), 0.001).unwrap();
    assert!(c.line.contains("no regression beyond 0.1 %"), "{}", c.line);
    // the same model set as an integer and as a float is the same model: compared
    let overrides = |x: serde_json::Value| {
        let mut m = metrics.clone();
        m["model_overrides"] =
            serde_json::json!({"orbital_tissue": {"k_cubic_gf_mm_per_deg3": {"value": x}}});
        m["model_set"] = serde_json::json!([format!("orbital_tissue.k_cubic_gf_mm_per_deg3={x}")]);
        m.to_string()
    };
    let now_text = std::fs::read_to_string(maps.join("metrics.json")).unwrap();
    std::fs::write(maps.join("metrics.json"), overrides(serde_json::json!(0))).unwrap();
    std::fs::write(
        previous.join("metrics.json"),
        overrides(serde_json::json!(0.0)),
    )
    .unwrap();
    let c = report::compare(&maps, Some(&previous), 0.001).unwrap();
    assert!(c.line.contains("no regression beyond 0.1 %"), "{}", c.line);
    // and the report of a run whose model --set changed says so
    let _ = std::fs::remove_dir_all(maps.join("report"));
    let (ok, log) = report(&maps);
    assert!(ok, "{log}");
    let html = std::fs::read_to_string(maps.join("report/index.html")).unwrap();
    assert!(
        html.contains(
            "<th>model changed on the command line</th><td>--set \
             orbital_tissue.k_cubic_gf_mm_per_deg3=0</td>"
        ),
        "{html}"
    );
    std::fs::write(maps.join("metrics.json"), now_text).unwrap();
    std::fs::remove_dir_all(dir).unwrap();
}

/// A SOP gaze whose palsy run did not come to rest (its status in `sop.csv`) is drawn in
/// vermillion and labelled, the others in blue: the figure of a run whose every gaze is
/// at rest has no vermillion pixel, the same run with one row marked not at rest has.
#[test]
fn sop_figure_marks_a_gaze_not_at_rest() {
    let dir = scratch("sop-rest");
    let out = dir.join("sop");
    run_experiment("sop.toml", &out, Some((vec![-10.0, 10.0], vec![-10.0])));
    let vermillion = |dir: &Path| {
        let (ok, log) = report(dir);
        assert!(ok, "{log}");
        let png = dir.join("report/sop_deviation.png");
        let img = image::open(&png).unwrap().to_rgb8();
        img.pixels().filter(|p| p.0 == [213, 94, 0]).count()
    };
    assert_eq!(vermillion(&out), 0);
    let csv = out.join("sop.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.matches(",ok\n").count(), 2, "{text}");
    let marked = text.replacen(
        ",ok\n",
        ",not at rest: 0.0200 deg/s after 10.000 s (max_settle_s)\n",
        1,
    );
    std::fs::write(&csv, marked).unwrap();
    let n = vermillion(&out);
    assert!(n > 100, "{n} vermillion pixels");
    let svg = || std::fs::read_to_string(out.join("report/sop_deviation.svg")).unwrap();
    let label = |svg: &str, text: &str| svg.contains(&format!(">\n{text}\n</text>"));
    assert!(label(&svg(), "not at rest"), "{}", svg());
    // a gaze the fixation did not reach is labelled so, not "not at rest" (every status
    // but `ok` was)
    let off = text.replacen(
        ",ok\n",
        ",off gaze: 3.000 deg from it before the palsy\n",
        1,
    );
    std::fs::write(&csv, off).unwrap();
    assert!(vermillion(&out) > 100);
    assert!(
        label(&svg(), "off gaze") && !label(&svg(), "not at rest"),
        "{}",
        svg()
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// A run on a model a fit wrote says so (it said only that its curves were MODELLED):
/// `model_fitted` in its metrics lists the fitted field with its FITTED source, the page
/// has a FITTED banner, every figure's footer names the fitted model, and `sim validate`
/// of the model says it is fitted. A run on the shipped model lists none.
#[test]
fn a_run_on_a_fitted_model_says_so() {
    let dir = scratch("fitted-run");
    let fitted_model = tiny_fit(&dir).join("model.toml");
    let run_on = |model: Option<&Path>, out: &Path| {
        let mut def =
            ExperimentDef::load(&root().join("datasets/experiments/innervation_maps.toml"))
                .unwrap();
        let ExperimentKind::InnervationMaps(m) = &mut def.experiment else {
            panic!("the maps experiment")
        };
        (m.grid.h_deg, m.grid.v_deg) = (vec![0.0], vec![0.0]);
        if let Some(model) = model {
            def.model = model.canonicalize().unwrap().display().to_string();
        }
        let model = runner::compile_model(&def).unwrap();
        let output = runner::run(&model, &def).unwrap();
        runner::write(out, &def, &output, 0.0).unwrap();
        serde_json::from_str::<serde_json::Value>(
            &std::fs::read_to_string(out.join("metrics.json")).unwrap(),
        )
        .unwrap()
    };
    let shipped = run_on(None, &dir.join("shipped"));
    assert_eq!(shipped["model_fitted"], serde_json::json!([]));
    let out = dir.join("fitted");
    let m = run_on(Some(&fitted_model), &out);
    let fitted = m["model_fitted"].as_array().unwrap();
    assert!(
        fitted.len() == 1
            && fitted[0]["field"] == "ir_io_coupling.stiffness_gf_per_mm"
            && fitted[0]["source"]
                .as_str()
                .unwrap()
                .starts_with("FITTED; coupling_stiffness by"),
        "{m}"
    );
    // and so does its table, read on its own
    let inputs_line = |dir: &Path| {
        std::fs::read_to_string(dir.join("maps.csv"))
            .unwrap()
            .lines()
            .find(|l| l.starts_with("# inputs: "))
            .unwrap()
            .to_string()
    };
    assert!(
        inputs_line(&out).contains("(MODELLED); model FITTED (1 field(s) set by a fit"),
        "{}",
        inputs_line(&out)
    );
    assert!(!inputs_line(&dir.join("shipped")).contains("FITTED"));
    let (ok, log) = report(&out);
    assert!(ok, "{log}");
    let html = check_report(&out);
    assert!(
        html.contains(
            "FITTED model: 1 of its values were set by a fit (ir_io_coupling.stiffness_gf_per_mm)"
        ),
        "{html}"
    );
    let svg = std::fs::read_to_string(out.join("report/fitted_maps.svg")).unwrap();
    assert!(svg.contains("model FITTED"), "{svg}");
    // (what sim validate says of the fitted model, and of an experiment on it)
    const FITTED_SAID: &str =
        "FITTED model: 1 field(s) set by a fit (ir_io_coupling.stiffness_gf_per_mm)";
    let said =
        sim::validate::model_summary(&sim::spec::ModelSpec::load(&fitted_model).unwrap()).unwrap();
    assert!(said.contains(FITTED_SAID), "{said}");
    // and so does `sim validate` of an experiment on it (it said only the model's path)
    let mut def =
        ExperimentDef::load(&root().join("datasets/experiments/innervation_maps.toml")).unwrap();
    def.model = fitted_model.canonicalize().unwrap().display().to_string();
    let said = sim::validate::experiment_summary(
        &def,
        &sim::spec::ModelSpec::load(&fitted_model).unwrap(),
    )
    .unwrap();
    assert!(said.contains(FITTED_SAID), "{said}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// A fit whose start ran no iteration (Nelder–Mead, whose simplex spends a budget of 3)
/// is reported without a failure: its trace has no rows, which the page says (it was
/// shown in the red box as "a header and no rows"), and its evaluations are the solver's
/// (it said 4 beside "budget 3 reached after 3").
#[test]
fn a_fit_of_no_iteration_is_reported_as_such() {
    let dir = scratch("no-iteration");
    let out = tiny_fit_with(&dir, Some(fit::config::SolverKind::NelderMead));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    assert_eq!(
        (r["iterations"].as_u64(), r["evaluations"].as_u64()),
        (Some(0), Some(3)),
        "{r}"
    );
    let (ok, log) = report(&out);
    assert!(ok, "{log}");
    let html = check_report(&out);
    assert!(
        html.contains("No start ran an iteration") && !html.contains("Not drawn"),
        "{html}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

fn tiny_fit(dir: &Path) -> PathBuf {
    tiny_fit_with(dir, None)
}

/// A coupling fit of 3 evaluations into `dir/fit`, with `solver` instead of the config's.
fn tiny_fit_with(dir: &Path, solver: Option<fit::config::SolverKind>) -> PathBuf {
    let out = dir.join("fit");
    let opts = fit::run::RunOptions {
        config: root().join("datasets/fit/coupling.toml"),
        out: out.clone(),
        threads: 2,
        starts: 1,
        seed: 1,
        max_evals: Some(3),
        solver,
        quiet: true,
        resume: false,
        command_line: format!("report test: fit --target coupling --max-evals 3 ({solver:?})"),
        max_wall_s: None,
    };
    fit::run::run(&opts).unwrap();
    out
}

/// A fit directory renders its parameter table, convergence plot and correlation map;
/// deleting a file it needs is reported on the page while the rest still renders.
#[test]
fn fit_report_renders_and_survives_a_missing_file() {
    let dir = scratch("fit");
    let out = tiny_fit(&dir);
    let (ok, log) = report(&out);
    assert!(ok, "{log}");
    let html = check_report(&out);
    assert!(html.contains("Fitted parameters") && html.contains("coupling_stiffness"));
    for f in [
        "fit_cost",
        "fit_correlation",
        "fit_parameters",
        "fit_residuals",
    ] {
        assert!(html.contains(&format!("{f}.png")), "{f} missing");
    }
    assert!(html.contains("fnv1a64:"), "provenance hashes");
    assert!(html.contains("model overrides</th><td>none"));
    assert!(!html.contains("resumed with"), "{html}");
    // the coupling target has no data file; its MODELLED curves are said, on the page
    // and in every figure
    assert!(
        html.contains("force–length curves status</th><td>MODELLED")
            && html.contains("class=\"banner\">MODELLED input:")
            && !html.contains("class=\"banner\">MODELLED data:"),
        "{html}"
    );
    for f in [
        "fit_cost",
        "fit_correlation",
        "fit_parameters",
        "fit_residuals",
    ] {
        let svg = std::fs::read_to_string(out.join("report").join(format!("{f}.svg"))).unwrap();
        assert!(svg.contains("Inputs: force–length curves MODELLED"), "{f}");
    }
    // the coupling target has no experiment curves: said, and not as a failure (it
    // was listed under "Not drawn" as "predicted has no experiment folders")
    assert!(html.contains("simulates no experiment"), "{html}");
    assert!(!html.contains("Not drawn"), "{html}");

    // a resumed run's command is the one that started it, then each resume's
    let manifest_path = out.join("manifest.json");
    let manifest_text = std::fs::read_to_string(&manifest_path).unwrap();
    let mut manifest: serde_json::Value = serde_json::from_str(&manifest_text).unwrap();
    let started = manifest["command_line"].as_str().unwrap().to_string();
    manifest["resumes"] = serde_json::json!(["fit --resume A", "fit --resume B"]);
    std::fs::write(&manifest_path, manifest.to_string()).unwrap();
    std::fs::remove_dir_all(out.join("report")).unwrap();
    let (ok, log) = report(&out);
    assert!(ok, "{log}");
    let html = check_report(&out);
    assert!(
        html.contains(&format!(
            "command</th><td>{started}; resumed with: fit --resume A; fit --resume B</td>"
        )),
        "{html}"
    );
    std::fs::write(&manifest_path, manifest_text).unwrap();

    std::fs::remove_file(out.join("trace.csv")).unwrap();
    std::fs::remove_dir_all(out.join("report")).unwrap();
    let (ok, log) = report(&out);
    assert!(ok, "{log}");
    assert!(
        log.contains("trace.csv"),
        "the message names the missing file: {log}"
    );
    let html = check_report(&out);
    assert!(html.contains("trace.csv does not exist"));
    assert!(html.contains("fit_correlation.png") && html.contains("fit_residuals.png"));
    assert!(!html.contains("fit_cost.png") && !html.contains("fit_parameters.png"));

    // every listed experiment folder that is missing is named (only the first was), and
    // a listed name that is not a folder of predicted/ is not followed
    let result_path = out.join("result.json");
    let mut result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&result_path).unwrap()).unwrap();
    result["predicted_experiments"] = serde_json::json!(["gone_a", "gone_b", "../.."]);
    std::fs::write(&result_path, result.to_string()).unwrap();
    std::fs::remove_dir_all(out.join("report")).unwrap();
    let (ok, log) = report(&out);
    assert!(ok, "{log}");
    assert!(
        log.contains("gone_a is missing")
            && log.contains("gone_b is missing")
            && log.contains("which is not a folder of"),
        "{log}"
    );

    // a mistyped path is said to be missing, and nothing is created there
    let missing = dir.join("nothing-here");
    let (ok, log) = report(&missing);
    assert!(
        !ok && log.contains("nothing-here: no such directory"),
        "{log}"
    );
    assert!(!missing.exists(), "report created {}", missing.display());
    // a directory that is not a run directory at all: refused, no report folder left
    let empty = dir.join("empty");
    std::fs::create_dir(&empty).unwrap();
    let (ok, log) = report(&empty);
    assert!(!ok && log.contains("neither"), "{log}");
    assert!(
        !empty.join("report").exists(),
        "an empty report folder was left"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// Headless Chromium renders the page to a screenshot that is not blank. `.ci/run`
/// installs Debian's chromium and sets REPORT_REQUIRE_BROWSER=1; elsewhere the test is
/// skipped (with a message) when no browser is installed.
#[test]
fn browser_renders_the_page() {
    let browser = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .into_iter()
        .map(PathBuf::from)
        .find(|p| p.is_file());
    let Some(browser) = browser else {
        assert!(
            std::env::var("REPORT_REQUIRE_BROWSER").is_err(),
            "REPORT_REQUIRE_BROWSER is set but chromium is not installed"
        );
        eprintln!("skipped: no chromium (apt-get install chromium; .ci/run does)");
        return;
    };
    let dir = scratch("browser");
    let out = dir.join("sop");
    run_experiment("sop.toml", &out, Some((vec![0.0], vec![-10.0])));
    let (ok, log) = report(&out);
    assert!(ok, "{log}");
    let shot = dir.join("shot.png");
    let status = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1200,1600",
        ])
        .arg(format!("--user-data-dir={}", dir.join("profile").display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!(
            "file://{}",
            out.join("report/index.html")
                .canonicalize()
                .unwrap()
                .display()
        ))
        .output()
        .unwrap();
    assert!(
        shot.is_file(),
        "no screenshot: {}",
        String::from_utf8_lossy(&status.stderr)
    );
    let img = image::open(&shot).unwrap().to_rgb8();
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    let mut colours: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(
        inked * 20 > img.len() / 3,
        "screenshot nearly blank ({inked} inked pixels)"
    );
    assert!(
        colours.len() > 50,
        "screenshot has only {} colours",
        colours.len()
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// `scripts/nightly` (on a small target): a dated run directory with its report, a
/// one-line summary comparing with the previous night, a flagged regression when the
/// previous night was better, and a non-zero exit when a stage fails.
#[test]
fn nightly_script_compares_with_the_previous_night() {
    let bin = Path::new(env!("CARGO_BIN_EXE_report"))
        .parent()
        .unwrap()
        .to_path_buf();
    if !bin.join("fit").is_file() {
        // `cargo nextest run --workspace` (the README's command) builds every binary
        eprintln!("skipped: no fit binary beside report in {}", bin.display());
        return;
    }
    // (a folder with a space: the previous night was looked for in the words of `ls`,
    // and never found)
    let top = scratch("nightly");
    let dir = top.join("with space");
    let night = |day: &str, target: &str| {
        let out = Command::new("bash")
            .arg(root().join("scripts/nightly"))
            .env("NIGHTLY_DIR", &dir)
            .env("NIGHTLY_TARGET", target)
            .env("NIGHTLY_MAX_EVALS", "3")
            .env("NIGHTLY_DATE", day)
            .env("NIGHTLY_BIN_DIR", &bin)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).trim().to_string(),
        )
    };
    let (code, line) = night("2026-01-01", "coupling");
    assert_eq!(code, Some(0), "{line}");
    assert!(
        line.starts_with("nightly 2026-01-01:") && line.contains("no previous run"),
        "{line}"
    );
    assert!(dir.join("2026-01-01/report/index.html").is_file());

    let (code, line) = night("2026-01-02", "coupling");
    assert_eq!(code, Some(0), "{line}");
    assert!(line.contains("vs") && line.contains("2026-01-01"), "{line}");
    assert!(line.contains("no regression"), "{line}");
    assert_eq!(line.lines().count(), 1);

    // make the previous night look better: tonight's unchanged cost is then a regression
    let prev = dir.join("2026-01-02/result.json");
    let mut r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&prev).unwrap()).unwrap();
    let cost = r["cost"].as_f64().unwrap();
    r["cost"] = serde_json::json!(cost * 0.5);
    std::fs::write(&prev, r.to_string()).unwrap();
    let (code, line) = night("2026-01-03", "coupling");
    assert_eq!(code, Some(0), "{line}");
    assert!(
        line.contains("REGRESSION") && line.contains("cost"),
        "{line}"
    );

    // a failing stage: an unknown target makes the fit fail
    let (code, line) = night("2026-01-04", "no-such-target");
    assert_eq!(code, Some(2), "{line}");
    assert!(line.contains("FAILED at fit"), "{line}");
    // a tolerance the report would refuse is refused before the fit runs (it failed
    // after the fit, whose result then became the next night's previous one), and so is
    // a date that is not a plain folder name (the run directory is removed before the
    // fit: NIGHTLY_DATE=/ removed every night)
    for (tolerance, day, said) in [
        ("abc", "2026-01-05", "NIGHTLY_TOLERANCE=abc"),
        ("1e400", "2026-01-05", "NIGHTLY_TOLERANCE=1e400"),
        ("0.05", "/", "NIGHTLY_DATE=/ is not a plain folder name"),
        ("0.05", "../elsewhere", "NIGHTLY_DATE=../elsewhere is not"),
        ("0.05", "..", "NIGHTLY_DATE=.. is not"),
    ] {
        let out = Command::new("bash")
            .arg(root().join("scripts/nightly"))
            .env("NIGHTLY_DIR", &dir)
            .env("NIGHTLY_TOLERANCE", tolerance)
            .env("NIGHTLY_DATE", day)
            .env("NIGHTLY_BIN_DIR", &bin)
            .output()
            .unwrap();
        let line = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(3), "{line}");
        assert!(line.contains(said), "{line}");
    }
    assert!(!dir.join("2026-01-05").exists(), "the fit ran");
    assert!(
        dir.join("2026-01-01/result.json").is_file(),
        "a night was removed"
    );
    // a night run again compares with the night before it, not the newest folder (it
    // compared with the next night), and a folder of another name is not a night
    let other = dir.join("manual-test");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::copy(
        dir.join("2026-01-03/result.json"),
        other.join("result.json"),
    )
    .unwrap();
    let (code, line) = night("2026-01-02", "coupling");
    assert_eq!(code, Some(0), "{line}");
    assert!(
        line.contains("2026-01-01") && !line.contains("2026-01-03") && !line.contains("manual"),
        "{line}"
    );
    std::fs::remove_dir_all(top).unwrap();
}

/// A copy of the run files of `run` (not its report) in `out`, with `file` cut after its
/// first `lines` lines (as `head -n`) and, if `forget_experiment`, `metrics.json` naming
/// an experiment file that is not there (a run reported elsewhere than it was made).
/// `run` copied to `out` with `file` cut to its first `lines` lines; with
/// `forget_experiment` its metrics.json names an experiment file that is gone. The copy's
/// metrics.json has no `table_rows` (as a run before 2026-12-24 wrote it: the checks
/// inferred from the rest of the record) unless `keep_rows`.
fn cut_copy(
    run: &Path,
    out: &Path,
    file: &str,
    lines: usize,
    forget_experiment: bool,
    keep_rows: bool,
) {
    let _ = std::fs::remove_dir_all(out);
    std::fs::create_dir_all(out).unwrap();
    for e in std::fs::read_dir(run).unwrap() {
        let p = e.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, out.join(p.file_name().unwrap())).unwrap();
        }
    }
    let text = std::fs::read_to_string(run.join(file)).unwrap();
    let cut: String = text.lines().take(lines).map(|l| format!("{l}\n")).collect();
    std::fs::write(out.join(file), cut).unwrap();
    let path = out.join("metrics.json");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
        if forget_experiment {
            m["experiment"] = serde_json::json!("/moved/away/experiment.toml");
        }
        if !keep_rows {
            m.as_object_mut().unwrap().remove("table_rows");
        }
        std::fs::write(&path, m.to_string()).unwrap();
    }
}

/// The lines of a file.
fn line_count(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count()
}

/// The data rows of a table: its lines that are not `#` banners, less the header.
fn data_rows(path: &Path, lines: usize) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .take(lines)
        .filter(|l| !l.starts_with('#'))
        .count()
        - 1
}

/// A table cut at a line boundary is well-formed and was drawn from what was left (a
/// pursuit's MR panels empty, exit 0): it is refused, naming the file, what is missing and
/// the record it is checked against, with the experiment file the run names and, when
/// that file is gone, against `metrics.json` alone. The failure is said once. A
/// mistyped or empty `--compare-with` is an error naming it (it was compared as "an
/// unknown run", exit 0), refused before a report is written.
#[test]
fn cut_tables_are_refused_naming_what_is_missing() {
    let dir = scratch("cut");
    let pursuit = dir.join("pursuit");
    run_experiment("pursuit.toml", &pursuit, None);
    let saccade = dir.join("saccade_10");
    run_experiment("saccade_10.toml", &saccade, None);
    let refused = |out: &Path, needles: &[&str]| {
        let (ok, log) = report(out);
        assert!(!ok, "{log}");
        for n in needles {
            assert!(log.contains(n), "{n:?} not in: {log}");
        }
        // (said once: it was printed as "report: could not draw …" and again in the error)
        assert_eq!(log.matches("nothing could be drawn").count(), 1, "{log}");
        assert!(!log.contains("report: could not draw"), "{log}");
        assert!(!out.join("report").exists(), "a report folder was left");
    };

    let cut = dir.join("pursuit-cut");
    cut_copy(&pursuit, &cut, "stretch.csv", 40, false, false);
    let rows = data_rows(&pursuit.join("stretch.csv"), 40);
    refused(
        &cut,
        &[
            &format!("stretch.csv has {rows} rows where 90 are expected ("),
            "pursuit.toml: 15 frames × 2 muscles × 3 segments): a truncated table",
        ],
    );
    cut_copy(&pursuit, &cut, "stretch.csv", 40, true, false);
    refused(
        &cut,
        &[
            "stretch.csv has no rows of MR anterior, MR middle, MR posterior",
            "the mpd_percent of",
        ],
    );
    // cut inside the last segment: every (muscle, segment) has the same frames
    let all = line_count(&pursuit.join("stretch.csv"));
    cut_copy(&pursuit, &cut, "stretch.csv", all - 1, true, false);
    refused(
        &cut,
        &["stretch.csv: MR posterior has 14 frames where LR anterior has 15"],
    );

    let cut = dir.join("saccade-cut");
    cut_copy(&saccade, &cut, "trace.csv", 100, false, false);
    refused(
        &cut,
        &[
            "trace.csv: `t_s` runs from -0.05 to",
            "where -0.05 to 0.25 is expected (the t_start_ms and t_end_ms of",
            "saccade_10.toml): a truncated table",
        ],
    );
    cut_copy(&saccade, &cut, "trace.csv", 100, true, false);
    refused(
        &cut,
        &[
            "where -0.02 to 0.2 is expected (the metric_window_ms of",
            "): a truncated table",
        ],
    );

    // a run that recorded its tables' rows is held to them: a trace cut after its
    // metric window, with the experiment file gone, which the inferred span lets pass
    let lines = line_count(&saccade.join("trace.csv"));
    cut_copy(&saccade, &cut, "trace.csv", lines - 40, true, true);
    refused(
        &cut,
        &[
            "trace.csv has",
            "are expected (the table_rows of",
            "): a truncated table",
        ],
    );
    cut_copy(
        &pursuit,
        &dir.join("pursuit-cut"),
        "stretch.csv",
        40,
        false,
        true,
    );
    refused(
        &dir.join("pursuit-cut"),
        &[&format!(
            "stretch.csv has {rows} rows where 90 are expected (the table_rows of"
        )],
    );

    // a maps table without its last row: metrics.json's grid_points
    let maps = dir.join("maps");
    run_experiment(
        "innervation_maps.toml",
        &maps,
        Some((vec![-10.0, 10.0], vec![0.0])),
    );
    let lines = line_count(&maps.join("maps.csv"));
    let cut = dir.join("maps-cut");
    cut_copy(&maps, &cut, "maps.csv", lines - 1, false, false);
    refused(
        &cut,
        &[
            "maps.csv has 1 row where 2 are expected (the grid_points of",
            "): a truncated table",
        ],
    );

    // --compare-with a path that is no run: an error naming it, and nothing written
    for (prev, needle) in [
        (dir.join("no-such-run"), "no-such-run: no such directory"),
        (dir.join("empty"), "empty: neither a `sim run` directory"),
    ] {
        if prev.ends_with("empty") {
            std::fs::create_dir_all(&prev).unwrap();
        }
        let (ok, log) = outcome(
            Command::new(env!("CARGO_BIN_EXE_report"))
                .arg(&maps)
                .arg("--compare-with")
                .arg(&prev),
        );
        assert!(
            !ok && log.contains("--compare-with") && log.contains(needle),
            "{log}"
        );
        assert!(!log.contains("nothing compared"), "{log}");
        assert!(!maps.join("report").exists(), "a report was written");
        let err = report::compare(&maps, Some(&prev), 0.05).unwrap_err();
        assert!(format!("{err:#}").contains(needle), "{err:#}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// A fit's `residuals.csv` or `trace.csv` with fewer rows than `result.json` records
/// (its `residual_count`, its starts' trace rows) is refused and listed as not drawn,
/// while the rest of the report is drawn. (The tiny fit has one row of each, so the
/// record is made to claim one more, as a table cut after its first row would read.)
#[test]
fn cut_fit_tables_are_refused_against_the_result() {
    let dir = scratch("fit-cut");
    let fit = tiny_fit(&dir);
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fit.join("result.json")).unwrap()).unwrap();
    let residuals = result["residual_count"].as_u64().unwrap();
    let traced: usize = result["starts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["trace"].as_array().unwrap().len())
        .sum();
    let (ok, log) = report(&fit);
    assert!(ok && !log.contains("could not draw"), "{log}");
    let cut = dir.join("fit-cut");
    let claim_more = |r: &mut serde_json::Value, file: &str| match file {
        "residuals.csv" => r["residual_count"] = serde_json::json!(residuals + 1),
        _ => {
            let trace = r["starts"][0]["trace"].as_array_mut().unwrap();
            let last = trace.last().unwrap().clone();
            trace.push(last);
        }
    };
    for (file, rows, needle) in [
        ("residuals.csv", residuals as usize, "the residual_count of"),
        ("trace.csv", traced, "the trace rows of the starts in"),
    ] {
        let lines = line_count(&fit.join(file));
        cut_copy(&fit, &cut, file, lines, false, false);
        let mut r = result.clone();
        claim_more(&mut r, file);
        std::fs::write(cut.join("result.json"), r.to_string()).unwrap();
        let (ok, log) = report(&cut);
        assert!(ok, "{log}");
        let said = format!(
            "{file} has {rows} {} where {} are expected ({needle}",
            if rows == 1 { "row" } else { "rows" },
            rows + 1
        );
        assert!(log.contains(&said), "{said:?} not in {log}");
        let html = check_report(&cut);
        assert!(html.contains("Not drawn") && html.contains(&said), "{html}");
        assert_eq!(log.matches(&said).count(), 1, "said once: {log}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// The names and bytes of every file under `dir`, sorted.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

/// A figure that cannot be written (here a file size limit, `ulimit -f`, standing for a
/// full disk, which left a truncated `.<stem>.png.tmp.png`, the figures before it and no
/// page, with a Debug dump of plotters' error) fails the report with the file and the I/O
/// error named, leaves a previous complete report exactly as it was and no staging
/// folder or temporary file, and without a previous report leaves none.
#[test]
fn a_report_that_cannot_be_written_leaves_the_previous_one() {
    let dir = scratch("no-space");
    let fit = tiny_fit(&dir);
    let (ok, log) = report(&fit);
    assert!(ok, "{log}");
    let before = snapshot(&fit.join("report"));
    let size = before
        .iter()
        .filter(|(n, _)| n.ends_with(".png"))
        .map(|(_, b)| b.len())
        .max()
        .unwrap();
    // (bash's ulimit -f counts 1024-byte blocks; an ignored SIGXFSZ stays ignored across
    // exec, so the write fails with EFBIG instead of killing the process)
    let blocks = size / 1024 - 1;
    let limited = || {
        outcome(
            Command::new("bash")
                .arg("-c")
                .arg(format!(
                    "trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""
                ))
                .arg(env!("CARGO_BIN_EXE_report"))
                .arg(&fit),
        )
    };
    let leftovers = || -> Vec<String> {
        std::fs::read_dir(&fit)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(".report"))
            .collect()
    };
    let (ok, log) = limited();
    assert!(!ok, "{log}");
    assert!(
        log.contains(&format!("cannot write {}", fit.join("report").display()))
            && log.contains(".png: File too large")
            && log.contains("was not written (its report folder is left as it was)")
            && !log.contains("BackendError")
            && !log.contains("Custom {"),
        "{log}"
    );
    assert!(
        snapshot(&fit.join("report")) == before,
        "the previous report changed"
    );
    assert!(leftovers().is_empty(), "left: {:?}", leftovers());
    std::fs::remove_dir_all(fit.join("report")).unwrap();
    let (ok, log) = limited();
    assert!(!ok, "{log}");
    assert!(!fit.join("report").exists(), "a partial report was left");
    assert!(leftovers().is_empty(), "left: {:?}", leftovers());
    // and without the limit the report replaces nothing but is written whole
    let (ok, log) = report(&fit);
    assert!(ok, "{log}");
    check_report(&fit);
    std::fs::remove_dir_all(dir).unwrap();
}

/// `--compare-with` a run whose `metrics.json` is empty, truncated, `{}` or without its
/// `kind` is an error naming the file, before a report is written (it printed "nothing
/// compared: … against a unknown run" and exited 0); the same damage in the run itself
/// fails the comparison, naming its file. Without `./datasets` in the working directory
/// the paper's values come from the source tree report was built from, which it says
/// once on stderr and the page names; from the source tree it says nothing.
#[test]
fn damaged_records_are_refused_and_the_datasets_used_are_said() {
    let dir = scratch("damaged-record");
    let maps = dir.join("maps");
    run_experiment(
        "innervation_maps.toml",
        &maps,
        Some((vec![-10.0, 10.0], vec![0.0])),
    );
    let text = std::fs::read_to_string(maps.join("metrics.json")).unwrap();
    let mut no_kind: serde_json::Value = serde_json::from_str(&text).unwrap();
    no_kind.as_object_mut().unwrap().remove("kind");
    let previous = dir.join("previous");
    std::fs::create_dir_all(&previous).unwrap();
    std::fs::copy(maps.join("maps.csv"), previous.join("maps.csv")).unwrap();
    let file = previous.join("metrics.json");
    for (damaged, needle) in [
        (String::new(), "is not valid JSON"),
        (text[..text.len() / 2].to_string(), "is not valid JSON"),
        ("{}".to_string(), "no `kind` (text)"),
        (no_kind.to_string(), "no `kind` (text)"),
    ] {
        std::fs::write(&file, &damaged).unwrap();
        let (ok, log) = outcome(
            Command::new(env!("CARGO_BIN_EXE_report"))
                .arg(&maps)
                .arg("--compare-with")
                .arg(&previous),
        );
        assert!(
            !ok && log.contains("--compare-with")
                && log.contains(&file.display().to_string())
                && log.contains(needle),
            "{damaged:?}: {log}"
        );
        assert!(!log.contains("nothing compared"), "{log}");
        assert!(!maps.join("report").exists(), "a report was written");
        // the run itself damaged: the summary fails (its report cannot be drawn, or the
        // comparison names the file)
        let (ok, log) = outcome(
            Command::new(env!("CARGO_BIN_EXE_report"))
                .arg(&previous)
                .arg("--summary"),
        );
        assert!(!ok && !log.contains("0 scores"), "{damaged:?}: {log}");
        let e = format!("{:#}", report::compare(&previous, None, 0.05).unwrap_err());
        assert!(
            e.contains(&file.display().to_string()) && e.contains(needle),
            "{damaged:?}: {e}"
        );
    }
    // a kind no report knows: its report fails naming the file and the kind
    let mut bogus = no_kind.clone();
    bogus["kind"] = "bogus".into();
    std::fs::write(&file, bogus.to_string()).unwrap();
    let (ok, log) = outcome(Command::new(env!("CARGO_BIN_EXE_report")).arg(&previous));
    assert!(
        !ok && log.contains(&format!("{}: unknown kind `bogus`", file.display())),
        "{log}"
    );
    assert!(!previous.join("report").exists(), "a report was written");
    // from a folder without ./datasets: said once, and the page names the file read
    let benchmarks = root()
        .join("datasets/wei2010/benchmarks.csv")
        .canonicalize()
        .unwrap();
    let elsewhere = Command::new(env!("CARGO_BIN_EXE_report"))
        .arg(&maps)
        .current_dir(&dir)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&elsewhere.stderr);
    assert!(elsewhere.status.success(), "{log}");
    assert_eq!(
        log.matches(&format!(
            "no ./datasets here: the paper's values are read from {}",
            benchmarks.display()
        ))
        .count(),
        1,
        "{log}"
    );
    let page = std::fs::read_to_string(maps.join("report/index.html")).unwrap();
    assert!(
        page.contains(&format!("read from <code>{}</code>", benchmarks.display())),
        "the page does not name {}",
        benchmarks.display()
    );
    let (ok, log) = report(&maps);
    assert!(ok && !log.contains("datasets here"), "{log}");
    std::fs::remove_dir_all(dir).unwrap();
}
