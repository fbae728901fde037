//! Comparison figures and one self-contained HTML page for a run directory (DESIGN §8,
//! issue #7).
//!
//! `report <run dir>` reads what `sim run` or `fit` wrote and writes
//! `<run dir>/report/index.html` with its figures beside it (PNG shown, SVG linked), plus
//! `figures.json` (file, width, height of every PNG). The page needs no network, server or
//! JavaScript.
//!
//! - A `sim run` directory (`metrics.json`): the experiment's figure and metric table,
//!   side by side with the paper's published values where the paper has them
//!   (`datasets/wei2010/benchmarks.csv`, labelled as the paper's). `datasets/` is
//!   `./datasets` when the working directory has one; otherwise it is the source tree's
//!   that `report` was built from (so that `cargo test`, run in the crate's folder, and a
//!   report run from elsewhere find it), which `report` says once on stderr and the page
//!   names (the absolute path of the file the paper's values were read from).
//! - A `fit` directory (`result.json`, `manifest.json`): fitted parameters with units,
//!   intervals and flags, the convergence plot, the parameter trajectories (each with its
//!   unit and, dashed, the bounds in view, so a parameter that ends on a bound shows it),
//!   the correlation heat map, then every experiment under `predicted/` as above.
//!
//! Every section whose data are MODELLED carries a visible banner saying so, and the
//! figure captions repeat the data status; so does a strip under every figure, wrapped to
//! its width, so that the image says it wherever it is shown. A missing or unreadable
//! file is reported in the page's "Not drawn" list (and on stderr, once) and the rest is
//! still rendered; when nothing at all can be drawn, `report` fails with one error that
//! lists why.
//!
//! Every experiment section ends with how far each rectus pulley slid along its axis
//! against the model's `pulley_travel_mm` (which the plant does not enforce:
//! `sim::pulley_travel`), with a banner when a pulley left its range.
//!
//! Every table is checked against what the record written with it implies before it is
//! drawn ([`expectation`]): a table cut at a line boundary is well-formed, and was drawn
//! from what was left. A pursuit's `stretch.csv` must have `n_frames` × muscles × segments
//! rows of the experiment file `metrics.json` names (while that file has the recorded
//! hash) and, in any case, rows of every segment of `mpd_percent` and the same frames in
//! every segment; a saccade's `trace.csv` must step by `dt_s` from the experiment's
//! `t_start_ms` to its `t_end_ms` (without the file, over its `metric_window_ms`); a
//! maps run's table must have `grid_points` rows, a SOP run's its held and failed gazes,
//! a fit's `trace.csv` its starts' trace rows and `residuals.csv` its `residual_count`
//! (`result.json`). A table that fails is not drawn, and the message names the file, what
//! is missing and where the expectation comes from.
//!
//! The report is written into a staging folder beside `report/` (`.report-new-<pid>`),
//! which replaces `report/` when the page and every figure are written ([`render`]). A
//! figure or page that cannot be written (a full disk) fails the whole report with the
//! file and the I/O error named: no half-written or temporary file and no partial
//! `report/` is left, and a previous complete `report/` stays as it was. What a report
//! killed part-way left behind is cleared by the next one (`clear_killed_reports`).
//! `report/` is the report's own and is replaced whole, files added to it included; a
//! `report` that is not a report's folder (a file, a folder without the `index.html` and
//! `figures.json` a report writes) is refused and left as it is.
//!
//! [`compare`] turns two run directories into the one-line regression check of the nightly
//! job (`scripts/nightly`): every score is lower-is-better (fit cost, RMSEs, MPDs) and a
//! score regresses when it is worse than the previous run's by more than the tolerance.
//! The previous run must be a run directory whose record reads: a missing or empty
//! `--compare-with` is an error naming the path, and one whose `metrics.json` (or a fit's
//! `result.json`) is truncated, empty, `{}`, without its `kind` (`target`) or with a score
//! that is not a number is an error naming the file, refused before anything is written
//! (they were compared as "an unknown run" and the check passed); a damaged record of the
//! run itself fails the comparison the same way. Only runs whose records read are compared
//! by kind: runs of different kinds or fit targets give "nothing compared: a sop run
//! against an innervation_maps run" (exit 0), as do pursuits whose segments split other
//! paths (`segment_path`) and runs without a score in common,
//! saying why; a run without scores (a SOP run records none the comparison reads) says
//! "no scores". The nightly job passes `--compare-with` only when there is a previous
//! night, and `--summary` on the first; it prints the line as it is.
//!
//! Tables are read with polars ([`data`]); figures are drawn with plotters using a font
//! compiled into the binary ([`figures`]); iso-lines come from [`contour`].
#![warn(missing_docs)]

pub mod contour;
pub mod data;
pub mod expectation;
pub mod figures;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use serde_json::Value;
use sim::provenance::RunDir;

use data::{Frame, read_json};
use expectation::Expectation;
use figures::Figure;

/// What a render produced.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// The page.
    pub index: PathBuf,
    /// Figures written (PNG + SVG each).
    pub figures: Vec<Figure>,
    /// What could not be drawn, and why.
    pub problems: Vec<String>,
}

/// HTML-escapes text.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The `datasets/` folder the paper's values are read from: `./datasets` when the
/// working directory has one, otherwise the source tree's that this binary was built
/// from (an absolute path compiled in, so that `cargo test`, whose working directory is
/// the crate's, and a report run from another folder still find them). The second is
/// said once on stderr by `report` ([`datasets_note`]) and on the page, where the
/// paper's values are named with the file they come from.
fn datasets_dir() -> PathBuf {
    sim::provenance::datasets_dir()
}

/// What `report` says on stderr when there is no `./datasets` in the working directory:
/// which `datasets/` folder it reads instead (the source tree's it was built from); `None`
/// when `./datasets` is used.
pub fn datasets_note() -> Option<String> {
    sim::provenance::datasets_fallback().map(|d| {
        format!(
            "no ./datasets here: the paper's values are read from {} (the source tree \
             report was built from)",
            d.join("wei2010/benchmarks.csv").display()
        )
    })
}

/// The paper's published values: (table, condition, metric) → (value, unit).
struct Paper(Vec<(String, String, String, f64, String)>);

impl Paper {
    fn load() -> Result<Paper> {
        let f = Frame::read(&datasets_dir().join("wei2010/benchmarks.csv"))?;
        let (t, c, m, v, u) = (
            f.strs("table")?,
            f.strs("condition")?,
            f.strs("metric")?,
            f.f64s("value")?,
            f.strs("unit")?,
        );
        Ok(Paper(
            (0..f.len())
                .map(|i| (t[i].clone(), c[i].clone(), m[i].clone(), v[i], u[i].clone()))
                .collect(),
        ))
    }

    fn get(&self, table: &str, condition: &str, metric_starts: &str) -> Option<(f64, String)> {
        self.0
            .iter()
            .find(|r| r.0 == table && r.1 == condition && r.2.starts_with(metric_starts))
            .map(|r| (r.3, r.4.clone()))
    }
}

struct Page {
    html: String,
    figures: Vec<Figure>,
    problems: Vec<String>,
    /// The folder the figures are drawn into (the staging folder of [`render`]).
    out: PathBuf,
    /// The report folder `out` becomes, for messages.
    target: PathBuf,
    paper: Option<Paper>,
    /// The statuses of the current section's inputs, written under each of its figures
    /// and after their captions ([`stamp`]).
    stamp: String,
    /// The first figure that could not be written (a full disk): the report is then not
    /// written at all, where a figure that cannot be drawn is listed and the rest drawn.
    fatal: Option<anyhow::Error>,
}

/// Reads the table at `path` and checks it against what its run's record implies
/// ([`expectation`]).
fn read_checked(path: &Path, expect: &Expectation) -> Result<Frame> {
    let t = Frame::read(path)?;
    expect.check(&t)?;
    Ok(t)
}

/// The unit and bounds of each parameter of a fit's `result.json` that has a name
/// (a missing unit reads as empty, a missing bound as NaN, which draws no line).
fn param_infos(params: &[Value]) -> Vec<figures::ParamInfo> {
    params
        .iter()
        .filter_map(|p| {
            Some(figures::ParamInfo {
                name: p["name"].as_str()?.to_string(),
                unit: p["unit"].as_str().unwrap_or("").to_string(),
                lower: p["lower"].as_f64().unwrap_or(f64::NAN),
                upper: p["upper"].as_f64().unwrap_or(f64::NAN),
            })
        })
        .collect()
}

/// One line naming the statuses of a section's inputs, for its figures: the comparison
/// data (`none`: no data) and the force–length curves; empty if neither is known.
fn stamp(data: &str, curves: &str) -> String {
    let parts: Vec<String> = [("data", data), ("force–length curves", curves)]
        .into_iter()
        .filter(|(_, s)| !s.is_empty() && *s != "none")
        .map(|(what, s)| format!("{what} {s}"))
        .collect();
    if parts.is_empty() {
        return String::new();
    }
    let mut line = format!("Inputs: {}", parts.join("; "));
    if is_modelled(&line) {
        line.push_str(" (MODELLED: from stated formulas or a published model, not measurements)");
    }
    line
}

/// The figures' footer part of a model a fit wrote: "model FITTED (against MODELLED
/// data)", or `None` for a model no fit wrote.
fn fitted_stamp(fitted: &Value) -> Option<String> {
    let (_, modelled) = fitted_model(fitted)?;
    Some(if modelled {
        "model FITTED against MODELLED data".to_string()
    } else {
        "model FITTED".to_string()
    })
}

/// A run record's `model_fitted`: the fitted fields' names, and whether any was fitted
/// against MODELLED data; `None` for a model no fit wrote.
fn fitted_model(fitted: &Value) -> Option<(Vec<&str>, bool)> {
    let fields = fitted.as_array().filter(|a| !a.is_empty())?;
    let names = fields.iter().filter_map(|f| f["field"].as_str()).collect();
    let modelled = fields
        .iter()
        .filter_map(|f| f["source"].as_str())
        .any(is_modelled);
    Some((names, modelled))
}

/// How many failed gazes a maps section lists by name.
const MAX_LISTED_FAILURES: usize = 20;

/// `(h, v): reason` of each gaze of a maps table whose fixation failed (status
/// `failed: …`); none for a table without the columns.
fn failed_gazes(t: &Frame) -> Vec<String> {
    let (Ok(h), Ok(v), Ok(status)) = (t.f64s("h_deg"), t.f64s("v_deg"), t.strs("status")) else {
        return Vec::new();
    };
    h.iter()
        .zip(&v)
        .zip(&status)
        .filter_map(|((h, v), s)| {
            s.strip_prefix("failed: ")
                .map(|why| format!("({h}, {v}): {why}"))
        })
        .collect()
}

/// The rows of a saccade section's Table 3 comparison: metric key, label, the paper's
/// name of the metric (empty: not in Table 3; the page left out the vertical RMSE and
/// the end error, whose warning `sim run` gives).
const SACCADE_ROWS: [(&str, &str, &str); 6] = [
    ("position_rmse_deg", "position RMSE [deg]", "position RMSE"),
    (
        "velocity_rmse_deg_s",
        "velocity RMSE [deg/s]",
        "velocity RMSE",
    ),
    (
        "peak_velocity_diff_deg_s",
        "peak velocity difference [deg/s]",
        "max velocity difference",
    ),
    (
        "max_torsion_error_deg",
        "max torsional error [deg]",
        "max torsional error",
    ),
    ("vertical_rmse_deg", "vertical position RMSE [deg]", ""),
    (
        "end_error_deg",
        "position error at the window's end [deg]",
        "",
    ),
];

/// The JSON pointers of the numbers the report shows from a `metrics.json` of `kind`.
fn shown_numbers(kind: &str) -> Vec<String> {
    match kind {
        "pursuit" => ["LR", "MR"]
            .iter()
            .flat_map(|m| {
                ["anterior", "middle", "posterior"]
                    .iter()
                    .map(move |s| format!("/mpd_percent/{m}/{s}"))
            })
            .chain(
                [
                    "/rms_sd_residual",
                    "/max_tracking_error_deg",
                    "/max_vertical_error_deg",
                    "/max_listing_torsion_deg",
                ]
                .map(String::from),
            )
            .collect(),
        "saccade" => SACCADE_ROWS
            .iter()
            .flat_map(|(k, ..)| [format!("/{k}"), format!("/qp/{k}")])
            .chain(["/amplitude_deg".into()])
            .collect(),
        "sop" => [
            "/mean_abs_dev_deg/h",
            "/mean_abs_dev_deg/v",
            "/mean_abs_dev_deg/t",
            "/failed_points",
        ]
        .map(String::from)
        .to_vec(),
        "innervation_maps" => [
            "/grid_points",
            "/failed_points",
            "/off_gaze_points",
            "/max_fixation_error_deg",
        ]
        .map(String::from)
        .to_vec(),
        _ => Vec::new(),
    }
}

/// A JSON number with `digits` decimals, or in scientific notation (six significant
/// digits) when it is 1e9 or more in magnitude, or nonzero but too small to show a digit
/// (a confidence bound of 6e152 had printed as 153 digits, one of 4e-147 as 0.0000);
/// `n/a` for anything else.
fn num(v: &Value, digits: usize) -> String {
    v.as_f64().map_or_else(
        || "n/a".into(),
        |x| {
            let smallest_shown = 0.5 * 10f64.powi(-i32::try_from(digits).unwrap_or(i32::MAX));
            if x.is_finite() && x != 0.0 && (x.abs() >= 1e9 || x.abs() < smallest_shown) {
                format!("{x:.5e}")
            } else {
                format!("{x:.digits$}")
            }
        },
    )
}

/// A poorly determined direction of a fit (`[{component, parameter}, …]`: the fit lists
/// its three largest components above 0.2 in magnitude) as a signed combination, e.g.
/// `+0.9737 pulley_ap_offset.LR +0.2109 fl_passive_force_scale`; the JSON itself if it
/// is not of that shape.
fn direction(v: &Value) -> String {
    let terms: Option<Vec<String>> = v.as_array().and_then(|parts| {
        parts
            .iter()
            .map(|p| {
                let c = p["component"].as_f64()?;
                let name = p["parameter"].as_str()?;
                Some(format!("{c:+.4} {name}"))
            })
            .collect()
    });
    match terms {
        Some(t) if t.is_empty() => "(no component above 0.2)".to_string(),
        Some(t) => t.join(" "),
        None => v.to_string(),
    }
}

fn is_modelled(status: &str) -> bool {
    status.contains("MODELLED")
}

impl Page {
    fn problem(&mut self, what: &str, e: &anyhow::Error) {
        // (said once: the binary prints the problems of a report it wrote, and an error
        // that nothing could be drawn lists them)
        self.problems.push(format!("{what}: {e:#}"));
    }

    /// That `path` (a file of the staging folder) could not be written, named as the
    /// file of the report folder it was to become.
    fn write_error(&self, path: &Path, error: &dyn std::fmt::Display) -> anyhow::Error {
        let file = match (path.strip_prefix(&self.out), path.file_name()) {
            (Ok(rel), _) => self.target.join(rel),
            (Err(_), Some(name)) => self.target.join(name),
            (Err(_), None) => path.to_path_buf(),
        };
        anyhow!("cannot write {}: {error}", file.display())
    }

    fn banner(&mut self, status: &str) {
        if is_modelled(status) {
            self.html.push_str(
                "<div class=\"banner\">MODELLED data: the comparison data of this section are a stand-in generated from stated formulas (see the data folder's README), not measurements. Agreement with them says nothing about real eyes.</div>\n",
            );
        }
    }

    /// The banner of a model a fit wrote (`model_fitted` in the run's metrics): its
    /// fitted fields, and whether the fit's data were MODELLED (a run on a model fitted
    /// to the stand-in said only that its curves were).
    fn fitted_banner(&mut self, fitted: &Value) {
        let Some((names, modelled)) = fitted_model(fitted) else {
            return;
        };
        let _ = writeln!(
            self.html,
            "<div class=\"banner\">FITTED model: {} of its values were set by a fit ({}){}.</div>",
            names.len(),
            esc(&names.join(", ")),
            if modelled {
                "; the fit's data were MODELLED, so these values show the machinery working, not facts about eyes"
            } else {
                "; each value's source in the model file names the fit and its data"
            }
        );
    }

    /// The banner of a model input that is MODELLED: the force–length curves.
    fn curves_banner(&mut self, curves_status: &str) {
        if is_modelled(curves_status) {
            self.html.push_str(
                "<div class=\"banner\">MODELLED input: the model's force–length curves are a published parametric model's output (see the curves file's README, <code>datasets/curves/README.md</code> for the shipped ones), not measurements of extraocular muscle; every result of this section depends on them.</div>\n",
            );
        }
    }

    fn figure(&mut self, fig: Result<Figure>, what: &str) {
        match fig {
            Ok(f) => {
                let _ = writeln!(
                    self.html,
                    "<figure><img src=\"{s}.png\" width=\"{w}\" alt=\"{c}\"><figcaption>{c} <a href=\"{s}.svg\">SVG</a></figcaption></figure>",
                    s = esc(&f.stem),
                    w = f.size.0.min(1100),
                    c = esc(&f.caption)
                );
                self.figures.push(f);
            }
            Err(e) => match e.downcast::<figures::WriteError>() {
                Ok(w) => {
                    let e = self.write_error(&w.path, &w.error);
                    self.fatal.get_or_insert(e);
                }
                Err(e) => self.problem(what, &e),
            },
        }
    }

    fn provenance(&mut self, rows: &[(&str, String)], hashes: Option<&Value>) {
        self.html.push_str("<table class=\"stamp\">\n");
        for (k, v) in rows {
            let _ = writeln!(self.html, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v));
        }
        if let Some(h) = hashes.and_then(Value::as_object) {
            for (file, hash) in h {
                let _ = writeln!(
                    self.html,
                    "<tr><th>hash</th><td><code>{}</code> {}</td></tr>",
                    esc(hash.as_str().unwrap_or("?")),
                    esc(file)
                );
            }
        }
        self.html.push_str("</table>\n");
    }

    /// One experiment directory (`sim run` output or `predicted/<name>`).
    fn experiment(&mut self, dir: &Path, name: &str) {
        let metrics = match read_json(&dir.join("metrics.json")) {
            Ok(m) => m,
            Err(e) => {
                self.problem(&format!("experiment `{name}`"), &e);
                return;
            }
        };
        let kind = metrics["kind"].as_str().unwrap_or("?").to_string();
        let status = metrics["data_status"]
            .as_str()
            .unwrap_or("none")
            .to_string();
        // the experiment's own name (the folder's, sop_t4, was shown for an experiment
        // named sop), and the folder where it is another
        let recorded = metrics["name"].as_str().unwrap_or(name);
        let folder = if recorded == name {
            String::new()
        } else {
            format!(", in folder <code>{}</code>", esc(name))
        };
        let _ = writeln!(
            self.html,
            "<section id=\"{id}\"><h2>Experiment <code>{n}</code> ({k}{folder})</h2>",
            id = esc(name),
            n = esc(recorded),
            k = esc(&kind)
        );
        let curves_status = metrics["curves_status"]
            .as_str()
            .unwrap_or("not recorded")
            .to_string();
        self.stamp = stamp(&status, &curves_status);
        // (and every figure's footer names a model fitted to MODELLED data)
        if let Some(fitted) = fitted_stamp(&metrics["model_fitted"]) {
            self.stamp = if self.stamp.is_empty() {
                format!("Inputs: {fitted}")
            } else {
                format!("{}; {fitted}", self.stamp)
            };
        }
        self.banner(&status);
        self.curves_banner(&curves_status);
        self.fitted_banner(&metrics["model_fitted"]);
        self.provenance(
            &[
                (
                    "experiment file",
                    metrics["experiment"].as_str().unwrap_or("?").into(),
                ),
                (
                    "model",
                    match metrics.get("fitted_parameters").and_then(Value::as_object) {
                        // the predicted curves of a fit: the model file at the optimum
                        Some(theta) => format!(
                            "{} at the fitted parameters {}",
                            metrics["model"].as_str().unwrap_or("?"),
                            theta
                                .iter()
                                .map(|(k, v)| format!("{k} = {v}"))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                        None => metrics["model"].as_str().unwrap_or("?").into(),
                    },
                ),
                overrides_row(&metrics),
                set_row(&metrics),
                ("data", metrics["data"].as_str().unwrap_or("none").into()),
                ("data status", status.clone()),
                (
                    "force–length curves",
                    metrics["curves"].as_str().unwrap_or("not recorded").into(),
                ),
                ("curves status", curves_status.clone()),
                (
                    "run date",
                    metrics["date"].as_str().unwrap_or("not recorded").into(),
                ),
                (
                    "code version",
                    metrics["code_version"].as_str().unwrap_or("?").into(),
                ),
            ],
            metrics.get("file_hashes"),
        );
        // the numbers each kind's section shows: one that is there but not a number is
        // said (it was shown as n/a without a word; an absent one is n/a as before), and
        // so is one below 0, which none of them can be (errors, differences of sizes,
        // counts, an amplitude: an MPD of -5 was shown as a score)
        for pointer in shown_numbers(&kind) {
            let Some(v) = metrics.pointer(&pointer) else {
                continue;
            };
            let why = match v.as_f64() {
                _ if v.is_null() => continue,
                None => "not a number (shown as n/a)",
                Some(x) if x < 0.0 => "below 0, which it cannot be (a damaged metrics.json)",
                Some(_) => continue,
            };
            self.problem(
                &format!("experiment `{name}`"),
                &anyhow!(
                    "{}: `{pointer}` is {v}, {why}",
                    dir.join("metrics.json").display()
                ),
            );
        }
        // what the table must hold, from this record (a table cut at a line boundary
        // reads as a complete one)
        let expect = expectation::of_experiment(dir, &kind, &metrics);
        match kind.as_str() {
            "pursuit" => self.pursuit(dir, name, &metrics, &status, &expect),
            "saccade" => self.saccade(dir, name, &metrics, &status, &expect),
            "sop" => self.sop(dir, name, &metrics, &expect),
            "innervation_maps" => self.maps(dir, name, &metrics, &expect),
            other => self.problem(
                &format!("experiment `{name}`"),
                &anyhow!(
                    "{}: unknown kind `{other}`",
                    dir.join("metrics.json").display()
                ),
            ),
        }
        self.pulley_travel(&metrics);
        self.html.push_str("</section>\n");
    }

    /// The pulleys' extremes against the model's travel limits, which the plant does not
    /// enforce (`pulley_travel_mm`, `pulleys_beyond_travel` of `metrics.json`; a run
    /// before 2026-12-24 recorded none, and nothing is said then). A pulley beyond its
    /// limits gets a banner.
    fn pulley_travel(&mut self, m: &Value) {
        let Some(travel) = m["pulley_travel_mm"].as_object() else {
            return;
        };
        let beyond: Vec<&str> = m["pulleys_beyond_travel"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        if !beyond.is_empty() {
            let _ = writeln!(
                self.html,
                "<div class=\"banner\">Pulley travel: the {} pulley{} went beyond the model's <code>pulley_travel_mm</code>, which the plant does not enforce; this section's results rest on pulley positions the model's own data call implausible.</div>",
                esc(&beyond.join(", ")),
                if beyond.len() == 1 { "" } else { "s" }
            );
        }
        self.html.push_str(
            "<p>Pulley travel along each axis from primary position (not enforced; the model's limits in brackets): ",
        );
        let parts: Vec<String> = travel
            .iter()
            .map(|(muscle, t)| {
                let limits = &t["limits_mm"];
                format!(
                    "{} {} to {} mm [{}, {}]",
                    esc(muscle),
                    num(&t["min_mm"], 2),
                    num(&t["max_mm"], 2),
                    num(&limits[0], 1),
                    num(&limits[1], 1)
                )
            })
            .collect();
        let _ = writeln!(self.html, "{}.</p>", parts.join("; "));
    }

    fn pursuit(&mut self, dir: &Path, name: &str, m: &Value, status: &str, expect: &Expectation) {
        let fig = read_checked(&dir.join("stretch.csv"), expect).and_then(|t| {
            figures::pursuit(
                &self.out,
                &format!("{name}_strain"),
                &self.stamp,
                &t,
                status,
            )
        });
        self.figure(fig, &format!("pursuit strain of `{name}`"));
        self.html.push_str(
            "<h3>Mean percentage difference |S<sub>s</sub> − S<sub>e</sub>| / S<sub>e</sub> · 100 (Table 2)</h3>\n<table><tr><th>muscle</th><th>segment</th><th>this run [%]</th><th>Wei 2010 Table 2 (the paper's, against the real data) [%]</th></tr>\n",
        );
        for muscle in ["LR", "MR"] {
            for seg in ["anterior", "middle", "posterior"] {
                let paper = self
                    .paper
                    .as_ref()
                    .and_then(|p| p.get("Table2", &format!("{muscle} {seg}"), "mean percentage"))
                    .map_or("n/a".into(), |v| format!("{:.2}", v.0));
                let _ = writeln!(
                    self.html,
                    "<tr><td>{muscle}</td><td>{seg}</td><td>{}</td><td>{paper}</td></tr>",
                    num(&m["mpd_percent"][muscle][seg], 2)
                );
            }
        }
        // the path the segments split (a run before 2026-12-24 recorded none: it split
        // the belly alone)
        let path = match m["segment_path"].as_str() {
            Some("belly_and_tendon") => {
                "belly and tendon, origin to insertion (the paper's EOM path)".to_string()
            }
            Some("belly") => "belly alone, origin to belly–tendon junction".to_string(),
            Some(other) => format!("path <code>{}</code>", esc(other)),
            None => "belly alone (not recorded: a run before 2026-12-24)".to_string(),
        };
        let _ = writeln!(
            self.html,
            "</table>\n<p>Segments: equal thirds in primary position of the {path}. RMS of the SD-normalised residuals: {}; largest horizontal tracking error: {} deg; largest vertical error: {} deg and Listing torsion: {} deg (the target keeps 0 elevation, and the innervation solver tracks Listing's law; n/a: a run made before they were recorded). This run is compared with <b>{}</b> data; the paper's column is compared with the MRI data of Piccirelli et al. (2007).</p>",
            num(&m["rms_sd_residual"], 3),
            num(&m["max_tracking_error_deg"], 3),
            num(&m["max_vertical_error_deg"], 3),
            num(&m["max_listing_torsion_deg"], 3),
            esc(status)
        );
    }

    fn saccade(&mut self, dir: &Path, name: &str, m: &Value, status: &str, expect: &Expectation) {
        let prescribed = m["prescribed"]
            .as_str()
            .ok_or_else(|| anyhow!("metrics.json has no `prescribed` muscle"));
        let fig = prescribed.and_then(|p| {
            let t = read_checked(&dir.join("trace.csv"), expect)?;
            figures::saccade(
                &self.out,
                &format!("{name}_trace"),
                &self.stamp,
                &t,
                name,
                status,
                p,
            )
        });
        self.figure(fig, &format!("saccade trace of `{name}`"));
        let amp = m["amplitude_deg"].as_f64().unwrap_or(f64::NAN);
        let condition = format!("{amp:.0} deg abduction saccade in 20 deg elevation");
        let _ = writeln!(
            self.html,
            "<h3>Saccade errors over {} ms (Table 3)</h3>\n<table><tr><th>metric</th><th>this run, run 2</th><th>run 1 (QP only)</th><th>Wei 2010 Table 3 (the paper's, against monkey data)</th></tr>",
            esc(&m["metric_window_ms"].to_string())
        );
        for (key, label, paper_metric) in SACCADE_ROWS {
            let paper = if paper_metric.is_empty() {
                "not in Table 3".to_string()
            } else {
                self.paper
                    .as_ref()
                    .and_then(|p| p.get("Table3", &condition, paper_metric))
                    .map_or("n/a".into(), |v| format!("{:.2}", v.0))
            };
            let _ = writeln!(
                self.html,
                "<tr><td>{label}</td><td>{}</td><td>{}</td><td>{paper}</td></tr>",
                num(&m[key], 3),
                num(&m["qp"][key], 3)
            );
        }
        let _ = writeln!(
            self.html,
            "</table>\n<p>The desired trace of this run is <b>{}</b>.</p>",
            esc(status)
        );
    }

    fn sop(&mut self, dir: &Path, name: &str, m: &Value, expect: &Expectation) {
        let fig = read_checked(&dir.join("sop.csv"), expect)
            .and_then(|t| figures::sop(&self.out, &format!("{name}_deviation"), &self.stamp, &t));
        self.figure(fig, &format!("SOP deviations of `{name}`"));
        let paper = |metric: &str| {
            self.paper
                .as_ref()
                .and_then(|p| p.get("Sec3.3", "SOP vs monkey", metric))
                .map_or("n/a".into(), |v| format!("{:.2}", v.0))
        };
        let (ph, pv) = (
            paper("mean absolute difference horizontal"),
            paper("mean absolute difference vertical"),
        );
        let _ = writeln!(
            self.html,
            "<h3>Mean absolute deviation after the palsy</h3>\n<table><tr><th></th><th>horizontal [deg]</th><th>vertical [deg]</th><th>torsional [deg]</th></tr>\n<tr><td>this run: mean |deviation|</td><td>{}</td><td>{}</td><td>{}</td></tr>\n<tr><td>Wei 2010 §3.3 (the paper's): mean |simulation − monkey|</td><td>{ph}</td><td>{pv}</td><td>n/a</td></tr></table>\n<p>The two rows measure different things: the paper compares its simulated deviations with monkey data (Shan et al. 2007), which are not public; this run reports the deviations themselves. Failed grid points: {}.</p>",
            num(&m["mean_abs_dev_deg"]["h"], 2),
            num(&m["mean_abs_dev_deg"]["v"], 2),
            num(&m["mean_abs_dev_deg"]["t"], 2),
            num(&m["failed_points"], 0)
        );
    }

    fn maps(&mut self, dir: &Path, name: &str, m: &Value, expect: &Expectation) {
        let (fig, failed) = match read_checked(&dir.join("maps.csv"), expect) {
            Ok(t) => (
                figures::maps(&self.out, &format!("{name}_maps"), &self.stamp, &t),
                failed_gazes(&t),
            ),
            Err(e) => (Err(e), Vec::new()),
        };
        self.figure(fig, &format!("innervation maps of `{name}`"));
        // failed_points counts every gaze not `ok`; off_gaze_points those of them that
        // fixated, but farther than 0.2° from the gaze
        let count = |k: &str| m[k].as_u64();
        let (all, not_ok, off) = (
            count("grid_points"),
            count("failed_points"),
            count("off_gaze_points"),
        );
        let cell = |x: Option<u64>| x.map_or_else(|| "n/a".into(), |x| x.to_string());
        let _ = writeln!(
            self.html,
            "<table><tr><th>grid points</th><th>held (within 0.2°)</th><th>not held (<code>failed_points</code>)</th><th>of them off gaze (fixated farther off)</th><th>of them fixation failed</th><th>largest fixation error [deg]</th></tr><tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr></table>",
            cell(all),
            cell(all.zip(not_ok).map(|(a, n)| a.saturating_sub(n))),
            cell(not_ok),
            cell(off),
            cell(not_ok.zip(off).map(|(n, o)| n.saturating_sub(o))),
            num(&m["max_fixation_error_deg"], 4)
        );
        if !failed.is_empty() {
            let _ = writeln!(
                self.html,
                "<p>Gazes whose fixation failed (h, v in degrees; the simulator's error):</p>\n<ul>"
            );
            for f in failed.iter().take(MAX_LISTED_FAILURES) {
                let _ = writeln!(self.html, "<li>{}</li>", esc(f));
            }
            if failed.len() > MAX_LISTED_FAILURES {
                let _ = writeln!(
                    self.html,
                    "<li>and {} more (<code>maps.csv</code>, column <code>status</code>)</li>",
                    failed.len() - MAX_LISTED_FAILURES
                );
            }
            let _ = writeln!(self.html, "</ul>");
        }
    }

    /// A fit run directory.
    fn fit(&mut self, dir: &Path) {
        let result = match read_json(&dir.join("result.json")) {
            Ok(r) => r,
            Err(e) => {
                self.problem("fit result", &e);
                return;
            }
        };
        let manifest = read_json(&dir.join("manifest.json")).unwrap_or_else(|e| {
            self.problem("fit manifest", &e);
            Value::Null
        });
        let statuses: Vec<String> = manifest["data_status"]
            .as_object()
            .map(|o| {
                o.iter()
                    .map(|(k, v)| format!("{} ({k})", v.as_str().unwrap_or("?")))
                    .collect()
            })
            .unwrap_or_default();
        // (a fit of no data file, the coupling target's, says so: the cell was empty)
        let status = if statuses.is_empty() {
            "none (no data file)".to_string()
        } else {
            statuses.join("; ")
        };
        // (the figures name each distinct status once)
        let distinct = sim::provenance::join_distinct(
            manifest["data_status"]
                .as_object()
                .into_iter()
                .flat_map(|o| o.values().filter_map(Value::as_str)),
        );
        let curves_status = manifest["curves_status"]
            .as_str()
            .unwrap_or("not recorded")
            .to_string();
        self.stamp = stamp(&distinct, &curves_status);
        let _ = writeln!(
            self.html,
            "<section id=\"fit\"><h2>Fit <code>--target {}</code></h2>",
            esc(result["target"].as_str().unwrap_or("?"))
        );
        self.banner(&status);
        self.curves_banner(&curves_status);
        // (a resumed run's manifest keeps the command that started it; each resume's
        // follows in `resumes`)
        let resumes: Vec<&str> = manifest["resumes"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let command = match resumes.as_slice() {
            [] => manifest["command_line"].as_str().unwrap_or("?").to_string(),
            r => format!(
                "{}; resumed with: {}",
                manifest["command_line"].as_str().unwrap_or("?"),
                r.join("; ")
            ),
        };
        self.provenance(
            &[
                ("command", command),
                ("config", manifest["config"].as_str().unwrap_or("?").into()),
                overrides_row(&manifest),
                ("data status", status.clone()),
                ("force–length curves status", curves_status.clone()),
                (
                    "code version",
                    manifest["code_version"].as_str().unwrap_or("?").into(),
                ),
                (
                    "threads / starts / seed",
                    format!(
                        "{} / {} / {}",
                        manifest["threads"], manifest["starts"], manifest["seed"]
                    ),
                ),
            ],
            manifest.get("file_hashes"),
        );
        let _ = writeln!(
            self.html,
            "<p>Cost ½‖r‖²: {} at the start, {} at the end; {} iterations, {} evaluations ({} failed); stopped: {}.</p>",
            num(&result["cost_start"], 4),
            num(&result["cost"], 4),
            num(&result["iterations"], 0),
            num(&result["evaluations"], 0),
            num(&result["failed_evaluations"], 0),
            esc(result["termination"].as_str().unwrap_or("?"))
        );
        self.html.push_str("<h3>Fitted parameters</h3>\n<table><tr><th>parameter</th><th>value</th><th>unit</th><th>standard error</th><th>95 % interval</th><th>bounds</th><th>flags</th></tr>\n");
        let params = result["parameters"].as_array().cloned().unwrap_or_default();
        let mut names = Vec::new();
        for p in &params {
            names.push(p["name"].as_str().unwrap_or("?").to_string());
            let flags: Vec<&str> = p["flags"]
                .as_array()
                .map(|f| f.iter().filter_map(Value::as_str).collect())
                .unwrap_or_default();
            let _ = writeln!(
                self.html,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>[{}, {}]</td><td>[{}, {}]</td><td class=\"flags\">{}</td></tr>",
                esc(p["name"].as_str().unwrap_or("?")),
                num(&p["value"], 4),
                esc(p["unit"].as_str().unwrap_or("")),
                num(&p["standard_error"], 4),
                num(&p["ci95"][0], 4),
                num(&p["ci95"][1], 4),
                num(&p["lower"], 4),
                num(&p["upper"], 4),
                esc(&flags.join("; "))
            );
        }
        self.html.push_str("</table>\n");
        if let Some(weak) = result["identifiability"]["poorly_determined_directions"].as_array() {
            if weak.is_empty() {
                self.html.push_str(
                    "<p>No poorly determined direction (every JᵀJ eigenvalue ≥ 1).</p>\n",
                );
            } else {
                self.html
                    .push_str("<p>Poorly determined directions (JᵀJ eigenvalue < 1; their largest components, at most three, above 0.2 in magnitude):</p><ul>\n");
                for w in weak {
                    let _ = writeln!(
                        self.html,
                        "<li>eigenvalue {}: {}</li>",
                        num(&w["eigenvalue"], 4),
                        esc(&direction(&w["direction"]))
                    );
                }
                self.html.push_str("</ul>\n");
            }
        }
        // a fit whose starts ran no iteration (a budget spent by the solver's set-up, a
        // Nelder–Mead simplex) has a trace of no rows: said, not drawn as a failure
        let iterations: u64 = result["starts"]
            .as_array()
            .map(|a| a.iter().filter_map(|s| s["iterations"].as_u64()).sum())
            .unwrap_or(1);
        if iterations == 0 {
            let _ = writeln!(
                self.html,
                "<p>No start ran an iteration (the evaluation budget was spent by the solver's \
                 set-up): there is no convergence to draw.</p>"
            );
        }
        match read_checked(
            &dir.join("trace.csv"),
            &expectation::of_fit_trace(dir, &result),
        ) {
            _ if iterations == 0 => {}
            Ok(trace) => {
                let fig = figures::fit_cost(&self.out, "fit_cost", &self.stamp, &trace);
                self.figure(fig, "fit convergence");
                let fig = figures::fit_params(
                    &self.out,
                    "fit_parameters",
                    &self.stamp,
                    &trace,
                    &param_infos(&params),
                );
                self.figure(fig, "parameter trajectories");
            }
            Err(e) => self.problem("fit convergence and parameter trajectories", &e),
        }
        let fig = read_checked(
            &dir.join("residuals.csv"),
            &expectation::of_fit_residuals(dir, &result),
        )
        .and_then(|t| figures::fit_residuals(&self.out, "fit_residuals", &self.stamp, &t));
        self.figure(fig, "residuals at the optimum");
        let corr: Vec<Vec<f64>> = result["correlation"]
            .as_array()
            .map(|rows| {
                rows.iter()
                    .map(|r| {
                        r.as_array()
                            .map(|c| c.iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect())
                            .unwrap_or_default()
                    })
                    .collect()
            })
            .unwrap_or_default();
        if corr.len() == names.len() && !names.is_empty() {
            let fig =
                figures::correlation(&self.out, "fit_correlation", &self.stamp, &names, &corr);
            self.figure(fig, "parameter correlations");
        } else {
            self.problem(
                "parameter correlations",
                &anyhow!("result.json has no correlation matrix matching its parameters"),
            );
        }
        self.html.push_str("</section>\n");
        // the experiments at the optimum: the folders result.json lists (older results
        // without the list: whatever folders there are)
        let predicted = dir.join("predicted");
        let listed: Option<Vec<String>> = result["predicted_experiments"].as_array().map(|a| {
            a.iter()
                .filter_map(|v| v.as_str().map(str::to_string))
                .collect()
        });
        let mut subdirs: Vec<PathBuf> = match &listed {
            // (a listed name that is not an experiment's name was not written by a fit,
            // and is not followed out of predicted/)
            Some(names) => names
                .iter()
                .filter(|n| match sim::spec::dir_name_problem(n) {
                    Some(why) => {
                        self.problem(
                            "predicted curves",
                            &anyhow!(
                                "result.json lists {n:?}, which is not a folder of {}: {why}",
                                predicted.display()
                            ),
                        );
                        false
                    }
                    None => true,
                })
                .map(|n| predicted.join(n))
                .collect(),
            None => predicted_dirs(dir),
        };
        subdirs.sort();
        if listed.as_ref().is_some_and(Vec::is_empty) {
            self.html.push_str(
                "<p>This fit's target simulates no experiment: there are no predicted curves.</p>\n",
            );
        } else if subdirs.is_empty() {
            self.problem(
                "predicted curves",
                &anyhow!("{} has no experiment folders", predicted.display()),
            );
        }
        // (every listed folder that is missing is named, not only the first)
        for missing in subdirs.iter().filter(|d| !d.is_dir()) {
            self.problem(
                "predicted curves",
                &anyhow!("{} is missing (result.json lists it)", missing.display()),
            );
        }
        subdirs.retain(|d| d.is_dir());
        for d in subdirs {
            let name = d
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            self.experiment(&d, &name);
        }
    }
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Verdana,sans-serif;max-width:1150px;margin:2em auto;color:#1e1e1e;line-height:1.4}
h1{font-size:1.6em}h2{border-bottom:2px solid #0072b2;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.8em 0}td,th{border:1px solid #bbb;padding:.25em .6em;text-align:left}
th{background:#eef4f8}.stamp th{background:#f4f4f4;font-weight:normal;color:#555}
.banner{background:#fff3cd;border:2px solid #e69f00;padding:.6em 1em;margin:1em 0;font-weight:bold}
figure{margin:1em 0}img{max-width:100%;height:auto;border:1px solid #ddd}figcaption{font-size:.9em;color:#444}
.flags{color:#d55e00}.problems{background:#fde2e2;border:1px solid #d55e00;padding:.5em 1em}";

/// What `dir` holds, if it is a run directory `report` reads: a `sim run` or a `fit`
/// directory.
///
/// # Errors
/// Naming `dir`, if it does not exist, is not a directory, or is neither.
fn held_run(dir: &Path) -> Result<RunDir> {
    if !dir.is_dir() {
        return Err(anyhow!(
            "{}: {}",
            dir.display(),
            if dir.exists() {
                "not a directory"
            } else {
                "no such directory"
            }
        ));
    }
    match sim::provenance::run_dir(dir) {
        Some(held @ (RunDir::Fit { .. } | RunDir::Experiment { .. })) => Ok(held),
        _ => Err(anyhow!(
            "{}: neither a `sim run` directory (metrics.json) nor a `fit` directory (result.json, manifest.json)",
            dir.display()
        )),
    }
}

/// Checks that `dir` is a run directory [`compare`] can compare with (a `sim run` or a
/// `fit` directory whose record and scores read: [`scores`]), so that a mistyped or
/// damaged `--compare-with` is refused before anything is written.
///
/// # Errors
/// Naming `dir`, if it does not exist, is not a directory, or is neither; naming the
/// file, if its record (`metrics.json` of a `sim run`, `result.json` of a fit) is
/// missing, not JSON, without its `kind` or `target`, or has a damaged score.
pub fn check_run_dir(dir: &Path) -> Result<()> {
    run_kind(dir)?;
    scores(dir)?;
    Ok(())
}

/// Renders `run_dir` into `run_dir/report`.
///
/// Everything is written into a staging folder beside it (`.report-new-<pid>`), which
/// replaces `report/` only when the page and every figure are written: a report that
/// fails (nothing could be drawn, a figure or the page could not be written) leaves the
/// previous `report/` as it was, or none, and no staging folder or temporary file.
///
/// # Errors
/// If `run_dir` does not exist or is neither a `sim run` nor a `fit` directory (then
/// nothing is created: a mistyped path leaves no folder behind), nothing at all could be
/// drawn, or a file of the report could not be written (naming it and the I/O error).
pub fn render(run_dir: &Path) -> Result<Rendered> {
    let is_fit = matches!(held_run(run_dir)?, RunDir::Fit { .. });
    let out = run_dir.join("report");
    // `report/` is the report's own and is replaced whole; something else of that name
    // is not removed (a file named `report` was replaced, a user's folder deleted)
    if let Ok(meta) = std::fs::symlink_metadata(&out)
        && !(meta.is_dir()
            && out.join("index.html").is_file()
            && out.join("figures.json").is_file())
    {
        return Err(anyhow!(
            "{} is not a report's folder (a report writes index.html and figures.json \
             there, and replaces the folder whole): move it away, then run the report again",
            out.display()
        ));
    }
    // what reports killed part-way left
    clear_killed_reports(run_dir, &out);
    // held until the report is in place, so that a report started meanwhile leaves this
    // one's folders alone
    let running = RunningReport::start(run_dir)?;
    let staging = run_dir.join(format!("{STAGING_PREFIX}{}", std::process::id()));
    // (with the lock held, a folder of this name can only be a killed report's of the
    // same process id, e.g. one of before the lock files)
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging)
        .map_err(|e| anyhow!("cannot create {}: {e}", staging.display()))?;
    let result = render_into(run_dir, is_fit, &staging).and_then(|page| {
        replace_dir(&staging, &out)?;
        Ok(page)
    });
    let _ = std::fs::remove_dir_all(&staging);
    drop(running);
    let page = result?;
    Ok(Rendered {
        index: out.join("index.html"),
        figures: page.figures,
        problems: page.problems,
    })
}

/// A report's staging folder: this, then its process id.
const STAGING_PREFIX: &str = ".report-new-";
/// A previous report moved aside by [`replace_dir`]: this, then the process id.
const MOVED_ASIDE_PREFIX: &str = ".report-old-";
/// The file a running report holds locked ([`RunningReport`]): this, then the process id.
const LOCK_PREFIX: &str = ".report-lock-";

/// The lock file `.report-lock-<pid>` of a running report, held with an exclusive lock
/// (`File::lock`, flock on Unix) from before the report's staging folder exists until
/// the report is in place. The lock ends with the process however it ends, so a killed
/// report's folders are told from a running one's by whether its lock file can be
/// locked ([`clear_killed_reports`]), on this host or another sharing the run directory,
/// in whatever process namespace. Dropping it removes the file.
struct RunningReport {
    path: PathBuf,
    _file: std::fs::File,
}

impl RunningReport {
    fn start(run_dir: &Path) -> Result<RunningReport> {
        let path = run_dir.join(format!("{LOCK_PREFIX}{}", std::process::id()));
        let file = std::fs::File::create(&path)
            .and_then(|f| f.lock().map(|()| f))
            .map_err(|e| anyhow!("cannot create and lock {}: {e}", path.display()))?;
        Ok(RunningReport { path, _file: file })
    }
}

impl Drop for RunningReport {
    fn drop(&mut self) {
        // (removed while still locked; the lock ends when the file closes after this)
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Which of a report's leftovers a name is, and its process id: `.report-new-<pid>`,
/// `.report-old-<pid>` or `.report-lock-<pid>` with the id written as `render` writes it
/// (digits only, no sign or leading zero); `None` for any other name.
fn leftover(name: &str) -> Option<(Leftover, u32)> {
    let (kind, id) = [
        (Leftover::Staging, STAGING_PREFIX),
        (Leftover::MovedAside, MOVED_ASIDE_PREFIX),
        (Leftover::Lock, LOCK_PREFIX),
    ]
    .into_iter()
    .find_map(|(kind, prefix)| Some((kind, name.strip_prefix(prefix)?)))?;
    let pid: u32 = id.parse().ok()?;
    (pid.to_string() == id).then_some((kind, pid))
}

/// The three kinds of file a report leaves while it runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Leftover {
    Staging,
    MovedAside,
    Lock,
}

/// What reports killed part-way left in `run_dir`: a staging folder `.report-new-<pid>`
/// and a lock file `.report-lock-<pid>` are removed; a previous report moved aside as
/// `.report-old-<pid>` is put back as `report` (`out`) when that is missing (the kill
/// came between the two renames of [`replace_dir`]; of several, the newest by
/// modification time) and removed otherwise.
///
/// A process id's leftovers count as a killed report's when its lock file can be locked
/// ([`RunningReport`], [`report_killed`]). Only the names a report makes are touched,
/// and a staging name only when it is a folder, a lock name only when it is a file.
fn clear_killed_reports(run_dir: &Path, out: &Path) {
    let Ok(entries) = std::fs::read_dir(run_dir) else {
        return;
    };
    let mut found: Vec<(u32, Leftover, PathBuf)> = entries
        .filter_map(|e| {
            let path = e.ok()?.path();
            let (kind, pid) = leftover(path.file_name()?.to_str()?)?;
            Some((pid, kind, path))
        })
        .collect();
    found.sort();
    let mut killed: Vec<u32> = found.iter().map(|f| f.0).collect();
    killed.dedup();
    killed.retain(|&pid| report_killed(run_dir, pid));
    let meta = |p: &Path| std::fs::symlink_metadata(p).ok();
    let mut moved_aside = Vec::new();
    for (pid, kind, path) in found {
        if !killed.contains(&pid) {
            continue;
        }
        match kind {
            Leftover::Staging if meta(&path).is_some_and(|m| m.is_dir()) => {
                let _ = std::fs::remove_dir_all(&path);
            }
            Leftover::Lock if meta(&path).is_some_and(|m| m.is_file()) => {
                let _ = std::fs::remove_file(&path);
            }
            Leftover::MovedAside => moved_aside.push(path),
            _ => {}
        }
    }
    // the newest first (one whose time cannot be read last)
    moved_aside.sort_by_key(|p| std::cmp::Reverse(meta(p).and_then(|m| m.modified().ok())));
    let mut restore = meta(out).is_none();
    for path in moved_aside {
        if restore && std::fs::rename(&path, out).is_ok() {
            restore = false;
            continue;
        }
        remove_moved_aside(&path);
    }
}

/// Removes a previous report moved aside: a folder with what it holds, a file or a link
/// (not followed) as a file.
fn remove_moved_aside(path: &Path) {
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.is_dir()) {
        let _ = std::fs::remove_dir_all(path);
    } else {
        let _ = std::fs::remove_file(path);
    }
}

/// Whether the report of process `pid` in `run_dir` was killed: its lock file can be
/// locked. Without a lock file (left by a report of before 2026-12-24, which made none,
/// or by one killed before it made its lock): when `pid` is this process's own (which
/// runs no report yet when `render` calls this) or `/proc` says the process is gone
/// ([`process_gone`]); never where there is no `/proc`.
///
/// (Two reports of the same process id at once, possible only across hosts or process
/// namespaces, take turns on the lock file; a third report that looks in while the
/// second waits on the first's removed file sees no lock for that id.)
fn report_killed(run_dir: &Path, pid: u32) -> bool {
    match std::fs::File::open(run_dir.join(format!("{LOCK_PREFIX}{pid}"))) {
        // (the lock taken here ends when the file closes at the end of this arm)
        Ok(file) => file.try_lock().is_ok(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            pid == std::process::id() || process_gone(pid)
        }
        Err(_) => false,
    }
}

/// Whether process `pid` is known to have ended: `/proc/<pid>` is missing where `/proc`
/// lists processes (Linux); `false` where that cannot be told.
fn process_gone(pid: u32) -> bool {
    let proc = Path::new("/proc");
    proc.join("self").exists() && !proc.join(pid.to_string()).exists()
}

/// Moves the complete folder `new` to `target`, replacing what was there (a previous
/// report is moved aside first and removed after; if the move fails it is put back).
fn replace_dir(new: &Path, target: &Path) -> Result<()> {
    let old = target.with_file_name(format!("{MOVED_ASIDE_PREFIX}{}", std::process::id()));
    let had_old = target.exists();
    if had_old {
        let _ = std::fs::remove_dir_all(&old);
        std::fs::rename(target, &old).map_err(|e| {
            anyhow!(
                "cannot move the previous {} aside to replace it: {e}",
                target.display()
            )
        })?;
    }
    if let Err(e) = std::fs::rename(new, target) {
        if had_old {
            let _ = std::fs::rename(&old, target);
        }
        return Err(anyhow!(
            "cannot move the new report into {}: {e}",
            target.display()
        ));
    }
    if had_old {
        remove_moved_aside(&old);
    }
    Ok(())
}

/// Draws every figure of `run_dir` and writes the page and `figures.json` into
/// `staging`; returns the page.
fn render_into(run_dir: &Path, is_fit: bool, staging: &Path) -> Result<Page> {
    let mut page = Page {
        html: String::new(),
        figures: Vec::new(),
        problems: Vec::new(),
        out: staging.to_path_buf(),
        target: run_dir.join("report"),
        paper: None,
        stamp: String::new(),
        fatal: None,
    };
    match Paper::load() {
        Ok(p) => page.paper = Some(p),
        Err(e) => page.problem("the paper's values (columns marked n/a)", &e),
    }
    // (the file the paper's values come from, absolute: without ./datasets they are the
    // source tree's, which the page says rather than a path relative to nowhere)
    let benchmarks = datasets_dir().join("wei2010/benchmarks.csv");
    let benchmarks = benchmarks.canonicalize().unwrap_or(benchmarks);
    let title = if is_fit {
        page.fit(run_dir);
        "Fit report"
    } else {
        let name = run_dir
            .file_name()
            .map_or("run".into(), |n| n.to_string_lossy().into_owned());
        page.experiment(run_dir, &name);
        "Experiment report"
    };
    if let Some(e) = page.fatal.take() {
        return Err(e.context(format!(
            "the report of {} was not written (its report folder is left as it was)",
            run_dir.display()
        )));
    }
    if page.figures.is_empty() {
        return Err(anyhow!(
            "nothing could be drawn from {}: {}",
            run_dir.display(),
            page.problems.join("; ")
        ));
    }
    let mut html = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}: {dir}</title><style>{STYLE}</style></head><body>\n<h1>{title}: <code>{dir}</code></h1>\n<p>Generated {date} by <code>report</code> {version}. Coordinates: right eye, Fick angles, abduction, elevation and extorsion positive. Values attributed to Wei 2010 are quoted from the paper's text (read from <code>{benchmarks}</code>) and were obtained against data this project does not have.</p>\n",
        dir = esc(&run_dir.display().to_string()),
        benchmarks = esc(&benchmarks.display().to_string()),
        date = sim::provenance::utc_now(),
        version = env!("CARGO_PKG_VERSION"),
    );
    if !page.problems.is_empty() {
        html.push_str("<div class=\"problems\"><h2>Not drawn</h2><ul>\n");
        for p in &page.problems {
            let _ = writeln!(html, "<li>{}</li>", esc(p));
        }
        html.push_str("</ul></div>\n");
    }
    html.push_str(&page.html);
    html.push_str("</body></html>\n");
    let list: Vec<Value> = page
        .figures
        .iter()
        .map(|f| serde_json::json!({"png": format!("{}.png", f.stem), "svg": format!("{}.svg", f.stem), "width": f.size.0, "height": f.size.1}))
        .collect();
    let list = serde_json::to_string_pretty(&list)?;
    sim::table::write_all_atomic(&[
        (&staging.join("index.html"), html.as_bytes()),
        (&staging.join("figures.json"), list.as_bytes()),
    ])
    .map_err(|e| {
        let e = match e {
            sim::error::SimError::Io { path, error } => page.write_error(&path, &error),
            other => anyhow!(other),
        };
        e.context(format!(
            "the report of {} was not written (its report folder is left as it was)",
            run_dir.display()
        ))
    })?;
    Ok(page)
}

/// What a run directory holds, for comparisons: a fit of its target, or a run of its
/// experiment kind; runs of one kind compare, whatever their experiments' names.
#[derive(Debug, Clone, PartialEq, Eq)]
struct RunKind {
    /// The noun, singular (`pursuit run`, `fit of target all`).
    one: String,
    /// The noun, plural (`pursuit runs`, `fits of target all`).
    many: String,
    /// A pursuit's `segment_path`, or those of the pursuits a fit predicted (a run
    /// before 2026-12-24 recorded none: it split the belly alone): runs whose segments
    /// are other material do not compare.
    segment_path: Option<String>,
    /// A `sim run`'s experiment `name` (none for a fit): runs of other experiments of one
    /// kind (saccade_30 against saccade_10) do not compare.
    experiment: Option<String>,
    /// The `model_overrides` of a `sim run`'s metrics (the experiment file's and `sim run
    /// --set`'s) or of a fit's manifest (its config's), as JSON text, none without: runs
    /// of other models (a sensitivity run against the shipped one) do not compare.
    overrides: Option<String>,
}

/// The experiment folders under a fit's `predicted/`, in name order (none without one).
fn predicted_dirs(run_dir: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(run_dir.join("predicted"))
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    dirs.sort();
    dirs
}

/// The `segment_path` a pursuit's `metrics.json` (at `path`) records: `belly` where it
/// records none (a run before 2026-12-24); `None` for other kinds.
///
/// # Errors
/// Naming the file, for a `segment_path` that is not text.
fn segment_path_of(m: &Value, path: &Path) -> Result<Option<String>> {
    if m["kind"].as_str() != Some("pursuit") {
        return Ok(None);
    }
    match m.get("segment_path") {
        None => Ok(Some("belly".into())),
        Some(Value::String(s)) => Ok(Some(s.clone())),
        Some(v) => Err(anyhow!(
            "{}: `segment_path` is {v}, not text (a damaged metrics.json)",
            path.display()
        )),
    }
}

impl RunKind {
    /// The singular noun with its article: `a pursuit run`, `an innervation_maps run`.
    fn with_article(&self) -> String {
        let vowel = self.one.starts_with(|c: char| "aeiouAEIOU".contains(c));
        format!("{} {}", if vowel { "an" } else { "a" }, self.one)
    }
}

/// The kind of `run_dir`, read from its record: a `sim run`'s `kind` in `metrics.json`, a
/// fit's `target` in `result.json`. A damaged record is an error naming the file (it was
/// compared as "a unknown run": nothing compared, exit 0).
///
/// # Errors
/// As [`held_run`]; naming the file if the record is missing, not JSON, or has no `kind`
/// or `target` text.
fn run_kind(run_dir: &Path) -> Result<RunKind> {
    let text_field = |file: &str, key: &str| -> Result<String> {
        let path = run_dir.join(file);
        let v = read_json(&path)?;
        v[key]
            .as_str()
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .ok_or_else(|| {
                anyhow!(
                    "{}: no `{key}` (text): a damaged or truncated {file}",
                    path.display()
                )
            })
    };
    match held_run(run_dir)? {
        RunDir::Fit { .. } => {
            if !run_dir.join("result.json").is_file() {
                return Err(anyhow!(
                    "{}: a fit without result.json (not finished: resume it with `fit \
                     --resume`), no scores to compare",
                    run_dir.display()
                ));
            }
            let t = text_field("result.json", "target")?;
            // the segment paths of the pursuits it predicted, by experiment
            let mut paths = Vec::new();
            for d in predicted_dirs(run_dir) {
                let file = d.join("metrics.json");
                if let Some(p) = segment_path_of(&read_json(&file)?, &file)? {
                    let name = d.file_name().unwrap_or_default().to_string_lossy();
                    paths.push(format!("{name}: {p}"));
                }
            }
            // (a manifest that cannot be read leaves the overrides unknown, compared as
            // none: the scores come from result.json, which must read)
            let manifest = read_json(&run_dir.join("manifest.json")).unwrap_or_default();
            Ok(RunKind {
                one: format!("fit of target {t}"),
                many: format!("fits of target {t}"),
                segment_path: (!paths.is_empty()).then(|| paths.join(", ")),
                experiment: None,
                overrides: overrides_of(&manifest),
            })
        }
        _ => {
            let k = text_field("metrics.json", "kind")?;
            let file = run_dir.join("metrics.json");
            let record = read_json(&file)?;
            let segment_path = segment_path_of(&record, &file)?;
            Ok(RunKind {
                one: format!("{k} run"),
                many: format!("{k} runs"),
                segment_path,
                experiment: record["name"].as_str().map(str::to_string),
                overrides: overrides_of(&record),
            })
        }
    }
}

/// A record's `model_overrides` as JSON text (keys in order, and every number as a
/// float, so that equal tables give equal text: `--set x=4` and `x=4.0` set the same
/// model), none when it has none.
fn overrides_of(record: &Value) -> Option<String> {
    fn floats(v: &Value) -> Value {
        match v {
            Value::Number(n) => n.as_f64().map_or(Value::Null, |x| serde_json::json!(x)),
            Value::Array(a) => Value::Array(a.iter().map(floats).collect()),
            Value::Object(o) => {
                Value::Object(o.iter().map(|(k, v)| (k.clone(), floats(v))).collect())
            }
            v => v.clone(),
        }
    }
    record
        .get("model_overrides")
        .filter(|v| !v.is_null())
        .map(|v| floats(v).to_string())
}

/// Lower-is-better numbers of a run directory, by name: a fit's `cost`, and every error
/// metric of its experiments (or of a `sim run` directory's `metrics.json`).
pub fn scores(run_dir: &Path) -> Result<Vec<(String, f64)>> {
    // (every metric an experiment's `compare.metrics` may name is one of these, so that
    // the list selects among the scores and cannot name one this comparison drops)
    const ERRORS: [&str; 10] = [
        "position_rmse_deg",
        "velocity_rmse_deg_s",
        "peak_velocity_diff_deg_s",
        "max_torsion_error_deg",
        "rms_sd_residual",
        "max_fixation_error_deg",
        "vertical_rmse_deg",
        "max_tracking_error_deg",
        "max_vertical_error_deg",
        "max_listing_torsion_deg",
    ];
    // (scores compared only when the experiment lists them)
    const LISTED_ONLY: [&str; 2] = ["max_vertical_error_deg", "max_listing_torsion_deg"];
    let mut out = Vec::new();
    // (a score that is there but not a number is damage, not a score left out: it was
    // dropped, and the comparison went on without it; null is a metric not measured)
    let mut from_metrics = |prefix: &str, m: &Value, path: &Path| -> Result<()> {
        let first = out.len();
        let damaged = |key: &str, v: &Value| {
            anyhow!(
                "{}: `{key}` is {v}, not a number (a damaged metrics.json)",
                path.display()
            )
        };
        // (every run of these kinds records these, null when not measured: a record
        // without them is cut or damaged, and its scores would be compared as none)
        let required: &[&str] = match m["kind"].as_str() {
            Some("pursuit") => &["rms_sd_residual", "mpd_percent"],
            Some("saccade") => &ERRORS[..4],
            Some("innervation_maps") => &["max_fixation_error_deg"],
            _ => &[],
        };
        if let Some(k) = required.iter().find(|k| m.get(**k).is_none()) {
            return Err(anyhow!(
                "{}: no `{k}`, which every {} run records (a damaged or truncated \
                 metrics.json)",
                path.display(),
                m["kind"].as_str().unwrap_or_default()
            ));
        }
        // (a record without the list is compared by every score but the pursuit's
        // departures from the horizontal plane and Listing's law: about 1e-4 deg,
        // rounding-level numbers whose relative changes would read as regressions)
        let unlisted = m.get("compare_metrics").is_none();
        for k in ERRORS {
            if unlisted && LISTED_ONLY.contains(&k) {
                continue;
            }
            match &m[k] {
                Value::Null => {}
                v => out.push((
                    format!("{prefix}{k}"),
                    v.as_f64().ok_or_else(|| damaged(k, v))?,
                )),
            }
        }
        match &m["mpd_percent"] {
            Value::Null => {}
            Value::Object(mpd) => {
                for (muscle, segs) in mpd {
                    let segs = segs
                        .as_object()
                        .ok_or_else(|| damaged(&format!("mpd_percent.{muscle}"), segs))?;
                    for (seg, v) in segs {
                        let key = format!("mpd_percent.{muscle}.{seg}");
                        if !v.is_null() {
                            let x = v.as_f64().ok_or_else(|| damaged(&key, v))?;
                            out.push((format!("{prefix}{key}"), x));
                        }
                    }
                }
            }
            v => return Err(damaged("mpd_percent", v)),
        }
        // the experiment's `compare.metrics`, where it recorded them: only those are
        // compared (the list was checked and then ignored)
        if let Some(listed) = m.get("compare_metrics") {
            let listed: Vec<&str> = listed
                .as_array()
                .and_then(|a| a.iter().map(Value::as_str).collect())
                .ok_or_else(|| {
                    anyhow!(
                        "{}: `compare_metrics` is {listed}, not a list of metric names (a \
                         damaged metrics.json)",
                        path.display()
                    )
                })?;
            if let Some(unknown) = listed
                .iter()
                .find(|l| !(ERRORS.contains(l) || **l == "mpd_percent"))
            {
                return Err(anyhow!(
                    "{}: `compare_metrics` names `{unknown}`, which is not a score this \
                     comparison reads ({}, mpd_percent)",
                    path.display(),
                    ERRORS.join(", ")
                ));
            }
            let scores = out.split_off(first);
            out.extend(scores.into_iter().filter(|(k, _)| {
                let metric = k[prefix.len()..].split('.').next().unwrap_or_default();
                listed.contains(&metric)
            }));
        }
        Ok(())
    };
    if run_dir.join("result.json").is_file() {
        let r = read_json(&run_dir.join("result.json"))?;
        let cost = r["cost"]
            .as_f64()
            .ok_or_else(|| anyhow!("{}: result.json has no cost", run_dir.display()))?;
        // every experiment the fit predicted (a damaged one is an error: its scores were
        // left out of the comparison without a word)
        for d in predicted_dirs(run_dir) {
            let path = d.join("metrics.json");
            let name = d.file_name().map(|n| n.to_string_lossy().into_owned());
            from_metrics(
                &format!("{}.", name.unwrap_or_default()),
                &read_json(&path)?,
                &path,
            )?;
        }
        out.insert(0, ("cost".to_string(), cost));
    } else {
        let path = run_dir.join("metrics.json");
        from_metrics("", &read_json(&path)?, &path)?;
    }
    // every score is an error or a cost: finite and >= 0 (a previous cost of -1 was taken
    // as a score to beat)
    if let Some((k, v)) = out.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        return Err(anyhow!(
            "{}: score `{k}` = {v:?}: an error or a cost is finite and >= 0 (a damaged \
             metrics.json or result.json)",
            run_dir.display()
        ));
    }
    Ok(out)
}

/// A relative tolerance as a percentage, without trailing zeros and never rounded to
/// 0 (0.001 printed as "beyond 0 %"): 5, 0.1, 0.0001, 1e-9.
fn percent(tolerance: f64) -> String {
    let p = tolerance * 100.0;
    if p == 0.0 || (5e-5..1e6).contains(&p) {
        let t = format!("{p:.4}");
        let t = t.trim_end_matches('0').trim_end_matches('.');
        t.to_string()
    } else {
        // (to four significant digits: 1e-9 · 100 is 1.0000000000000001e-7)
        let e = format!("{p:.3e}");
        let (mantissa, exponent) = e.split_once('e').unwrap_or((&e, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        format!("{mantissa}e{exponent}")
    }
}

/// A one-line comparison of a run with a previous one.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The line to print.
    pub line: String,
    /// The scores that got worse by more than the tolerance: (name, previous, now).
    pub regressions: Vec<(String, f64, f64)>,
}

/// Compares the scores of `run_dir` with those of `previous`: a score regresses when it
/// exceeds the previous value by more than `tolerance` (relative) — all scores are
/// lower-is-better.
///
/// Both runs' records are read before anything is compared: a `sim run`'s
/// `metrics.json` must be JSON with its `kind`, a fit's `result.json` JSON with its
/// `target` and `cost`, and every score a number. Only then are the kinds compared: runs
/// of another kind or target are not compared (the line says "nothing compared: a sop
/// run against an innervation_maps run"), nor are pursuits whose segments split other
/// paths (`segment_path`; a record without one split the belly alone), nor runs of
/// other models (other `model_overrides`: an experiment file's, `sim run --set`'s, a fit
/// config's), nor runs without a score in common (the line says why). A run whose record has no score the comparison reads (a SOP run
/// records deviations, not errors) says "no scores".
///
/// # Errors
/// If `previous` is not a run directory (missing, empty, mistyped: a regression check
/// against it would pass silently), the record of either run is missing, truncated,
/// empty, `{}` or without its `kind` or `target` (naming the file: it was compared as
/// "a unknown run", exit 0), a score is damaged, or `tolerance` is not finite and >= 0.
pub fn compare(run_dir: &Path, previous: Option<&Path>, tolerance: f64) -> Result<Comparison> {
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        return Err(anyhow!(
            "tolerance {tolerance:?}: expected a finite relative worsening >= 0"
        ));
    }
    // both records are read, and must read, before their kinds are compared (a damaged
    // one's error names its file)
    if let Some(prev) = previous {
        held_run(prev).map_err(|e| e.context("the run to compare with"))?;
    }
    let before = previous
        .map(|prev| -> Result<_> { Ok((prev, run_kind(prev)?, scores(prev)?)) })
        .transpose()?;
    let kind_now = run_kind(run_dir)?;
    let now = scores(run_dir)?;
    let head = match now.first() {
        Some((k, v)) => format!("{k} {v:.6}"),
        None => format!(
            "no scores ({} records no cost, RMSE, MPD or fixation error)",
            kind_now.with_article()
        ),
    };
    let Some((prev_dir, kind_before, before)) = before else {
        let count = if now.is_empty() {
            String::new()
        } else {
            format!("; {}", scores_count(now.len()))
        };
        return Ok(Comparison {
            line: format!(
                "{}: {head}{count}; no previous run to compare with",
                run_dir.display()
            ),
            regressions: Vec::new(),
        });
    };
    let pair = format!("{} vs {}", run_dir.display(), prev_dir.display());
    // pursuits whose segments split different paths share the MPD names without
    // measuring the same material
    if kind_now.one == kind_before.one && kind_now.segment_path != kind_before.segment_path {
        let path = |k: &RunKind| k.segment_path.clone().unwrap_or_default();
        return Ok(Comparison {
            line: format!(
                "{pair}: nothing compared: the two {} split their pursuit segments on other \
                 paths ({} against {}; a run before 2026-12-24 split the belly alone)",
                kind_now.many,
                path(&kind_now),
                path(&kind_before)
            ),
            regressions: Vec::new(),
        });
    }
    // runs of other experiments of one kind share score names without measuring the
    // same movement (a 30 deg saccade was a regression of a 10 deg one)
    if kind_now.one == kind_before.one && kind_now.experiment != kind_before.experiment {
        let name = |k: &RunKind| k.experiment.clone().unwrap_or_else(|| "?".into());
        return Ok(Comparison {
            line: format!(
                "{pair}: nothing compared: the two {} are of other experiments ({} against {})",
                kind_now.many,
                name(&kind_now),
                name(&kind_before)
            ),
            regressions: Vec::new(),
        });
    }
    // runs of other models (other model_overrides: an experiment file's, `sim run --set`'s,
    // a fit config's) share score names without simulating the same plant
    if kind_now.one == kind_before.one && kind_now.overrides != kind_before.overrides {
        let o = |k: &RunKind| k.overrides.clone().unwrap_or_else(|| "none".into());
        return Ok(Comparison {
            line: format!(
                "{pair}: nothing compared: the two {} ran other models (model_overrides {} \
                 against {})",
                kind_now.many,
                o(&kind_now),
                o(&kind_before)
            ),
            regressions: Vec::new(),
        });
    }
    // runs of different kinds or fit targets share score names (a fit's `cost`) without
    // measuring the same thing: they are not compared
    if kind_now != kind_before {
        return Ok(Comparison {
            line: format!(
                "{pair}: nothing compared: {} against {}",
                kind_now.with_article(),
                kind_before.with_article()
            ),
            regressions: Vec::new(),
        });
    }
    let mut regressions = Vec::new();
    let mut compared = 0;
    for (k, v) in &now {
        if let Some((_, p)) = before.iter().find(|(q, _)| q == k) {
            compared += 1;
            if *v > p + tolerance * p.abs() + 1e-12 {
                regressions.push((k.clone(), *p, *v));
            }
        }
    }
    if compared == 0 {
        // (saying "no regression" would claim a check that was not made)
        let why = match (now.is_empty(), before.is_empty()) {
            (true, true) => format!("neither of the two {} has a score", kind_now.many),
            (true, false) => format!("{} has no scores", run_dir.display()),
            (false, true) => format!("{} has no scores", prev_dir.display()),
            (false, false) => format!("the two {} have no score in common", kind_now.many),
        };
        let head = if now.is_empty() {
            String::new()
        } else {
            format!("{head}; ")
        };
        return Ok(Comparison {
            line: format!("{pair}: {head}nothing compared: {why}"),
            regressions,
        });
    }
    let head = match (
        now.first(),
        before
            .iter()
            .find(|(k, _)| Some(k) == now.first().map(|f| &f.0)),
    ) {
        // (from a previous 0 the relative change is undefined: it printed +0.0 % beside
        // the REGRESSION of any worse value)
        (Some((k, v)), Some((_, p))) if *p == 0.0 => {
            format!("{k} {v:.6} (previous 0, relative change undefined)")
        }
        (Some((k, v)), Some((_, p))) => {
            format!(
                "{k} {v:.6} (previous {p:.6}, {:+.1} %)",
                (v - p) / p.abs() * 100.0
            )
        }
        _ => head,
    };
    let tail = if regressions.is_empty() {
        format!("no regression beyond {} %", percent(tolerance))
    } else {
        format!(
            "REGRESSION beyond {} %: {}",
            percent(tolerance),
            regressions
                .iter()
                .map(|(k, p, v)| format!("{k} {p:.4} -> {v:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    Ok(Comparison {
        line: format!(
            "{pair}: {head}; {} compared; {tail}",
            scores_count(compared)
        ),
        regressions,
    })
}

/// `1 score`, `7 scores`.
fn scores_count(n: usize) -> String {
    format!("{n} score{}", if n == 1 { "" } else { "s" })
}

/// The provenance row of the model fields the command line changed (`--set`, the
/// metrics' `model_set`, which the experiment file does not hold): "none" without.
fn set_row(record: &Value) -> (&'static str, String) {
    let set: Vec<&str> = record["model_set"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let text = if set.is_empty() {
        "none".to_string()
    } else {
        format!("--set {}", set.join(" "))
    };
    ("model changed on the command line", text)
}

/// The provenance row of a run's model hypothesis: the `model_overrides` its metrics or
/// manifest recorded (merged into the model file), or "none".
fn overrides_row(record: &Value) -> (&'static str, String) {
    let text = match record.get("model_overrides") {
        None | Some(Value::Null) => "none".to_string(),
        Some(v) => v.to_string(),
    };
    ("model overrides", text)
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    /// A sim run is compared by the metrics its experiment lists (`compare_metrics`,
    /// from `compare.metrics`, which was checked and then ignored); a run without the
    /// list by all of them, and a damaged list is an error.
    #[test]
    fn scores_follow_the_experiments_compare_metrics() {
        let dir =
            std::env::temp_dir().join(format!("report-compare-metrics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scores_with = |extra: Option<Value>| {
            let mut m = json!({
                "kind": "pursuit",
                "rms_sd_residual": 1.5,
                "mpd_percent": {"LR": {"anterior": 2.0, "middle": 3.0}},
                "max_vertical_error_deg": 7e-5,
                "max_listing_torsion_deg": 1e-4,
            });
            if let Some(x) = extra {
                m["compare_metrics"] = x;
            }
            std::fs::write(dir.join("metrics.json"), m.to_string()).unwrap();
            scores(&dir)
        };
        let names = |s: Vec<(String, f64)>| s.into_iter().map(|(k, _)| k).collect::<Vec<_>>();
        assert_eq!(
            names(scores_with(None).unwrap()),
            [
                "rms_sd_residual",
                "mpd_percent.LR.anterior",
                "mpd_percent.LR.middle"
            ]
        );
        assert_eq!(
            names(scores_with(Some(json!(["rms_sd_residual"]))).unwrap()),
            ["rms_sd_residual"]
        );
        // the departures from the horizontal plane and Listing's law (about 1e-4 deg)
        // only when listed: without a list they were compared as scores
        assert_eq!(
            names(scores_with(Some(json!(["max_listing_torsion_deg"]))).unwrap()),
            ["max_listing_torsion_deg"]
        );
        assert_eq!(
            names(scores_with(Some(json!(["mpd_percent"]))).unwrap()),
            ["mpd_percent.LR.anterior", "mpd_percent.LR.middle"]
        );
        let e = scores_with(Some(json!("rms_sd_residual")))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`compare_metrics`") && e.contains("not a list"),
            "{e}"
        );
        let e = scores_with(Some(json!(["bogus"]))).unwrap_err().to_string();
        assert!(e.contains("names `bogus`"), "{e}");
        // every metric an experiment may list is a score: a pursuit listing only its
        // tracking error compared nothing, a saccade lost its vertical RMSE
        for (kind, metrics) in [
            ("pursuit", &sim::experiment::PURSUIT_COMPARED_METRICS[..]),
            ("saccade", &sim::experiment::SACCADE_COMPARED_METRICS[..]),
        ] {
            for metric in metrics {
                let mut m = json!({
                    "kind": kind, "rms_sd_residual": null, "mpd_percent": null,
                    "position_rmse_deg": null, "velocity_rmse_deg_s": null,
                    "peak_velocity_diff_deg_s": null, "max_torsion_error_deg": null,
                    "compare_metrics": [metric],
                });
                let value = if *metric == "mpd_percent" {
                    json!({"LR": {"middle": 0.5}})
                } else {
                    json!(0.5)
                };
                m[*metric] = value;
                std::fs::write(dir.join("metrics.json"), m.to_string()).unwrap();
                assert_eq!(scores(&dir).unwrap().len(), 1, "{kind} {metric}");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A killed report's staging folder and lock file are removed and the newest report
    /// it had moved aside is put back; a running report's leftovers (its lock file held,
    /// or without one a live process), names a report does not make, a staging name that
    /// is a file, and other files are kept.
    #[test]
    fn a_killed_reports_leftovers_are_cleared() {
        if !Path::new("/proc/self").exists() {
            return; // (no /proc: lock-less leftovers are kept, which the doc says)
        }
        let dir = std::env::temp_dir().join(format!("report-leftovers-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mk = |name: &str| {
            let p = dir.join(name);
            std::fs::create_dir_all(&p).unwrap();
            p
        };
        let file = |name: &str| {
            let p = dir.join(name);
            std::fs::write(&p, "x").unwrap();
            p
        };
        // (pid_max is at most 2^22 on Linux, so these ids never run; 1 always does)
        // lock-less, by /proc: gone and live
        let gone = mk(".report-new-999999999");
        let live = mk(".report-new-1");
        // with a lock file: held (running, whatever /proc says) and free (killed)
        let held = mk(".report-new-999999997");
        let held_lock = file(".report-lock-999999997");
        let lock = std::fs::File::open(&held_lock).unwrap();
        lock.lock().unwrap();
        let freed = mk(".report-new-999999996");
        let freed_lock = file(".report-lock-999999996");
        // names a report does not make, and a staging name that is a file
        let padded = file(".report-new-0999999999");
        let signed = mk(".report-old-+999999995");
        let not_a_folder = file(".report-new-999999994");
        let other = mk(".report-notes");
        // two reports moved aside by killed reports: the newer one is put back
        let older = mk(".report-old-999999990");
        std::fs::write(older.join("index.html"), "older").unwrap();
        let newer = mk(".report-old-999999991");
        std::fs::write(newer.join("index.html"), "newer").unwrap();
        let past = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        std::fs::File::open(&older)
            .unwrap()
            .set_modified(past)
            .unwrap();
        let out = dir.join("report");
        clear_killed_reports(&dir, &out);
        for p in [&gone, &freed, &freed_lock, &older, &newer] {
            assert!(!p.exists(), "{} was left", p.display());
        }
        for p in [
            &live,
            &held,
            &held_lock,
            &padded,
            &signed,
            &not_a_folder,
            &other,
        ] {
            assert!(p.exists(), "{} was removed", p.display());
        }
        assert_eq!(
            std::fs::read_to_string(out.join("index.html")).unwrap(),
            "newer"
        );
        drop(lock);
        // with a report in place, a moved-aside one is removed, not put back; this
        // process's own id counts as killed (a report calls this before it makes anything)
        let own = mk(&format!(".report-old-{}", std::process::id()));
        std::fs::write(out.join("index.html"), "current").unwrap();
        clear_killed_reports(&dir, &out);
        assert!(!own.exists() && !held.exists() && !held_lock.exists());
        assert_eq!(
            std::fs::read_to_string(out.join("index.html")).unwrap(),
            "current"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A running report holds its lock file, so that another report leaves its folders
    /// alone, and removes it when it ends.
    #[test]
    fn a_running_report_holds_its_lock_file() {
        let dir = std::env::temp_dir().join(format!("report-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let running = RunningReport::start(&dir).unwrap();
        let path = dir.join(format!(".report-lock-{}", std::process::id()));
        assert!(path.is_file());
        let other = std::fs::File::open(&path).unwrap();
        assert!(matches!(
            other.try_lock(),
            Err(std::fs::TryLockError::WouldBlock)
        ));
        assert!(!report_killed(&dir, std::process::id()));
        // a staging folder of a held lock's id is left alone, even this process's id (a
        // report of the same id elsewhere: another host or process namespace)
        let staging = dir.join(format!(".report-new-{}", std::process::id()));
        std::fs::create_dir_all(&staging).unwrap();
        clear_killed_reports(&dir, &dir.join("report"));
        assert!(staging.is_dir());
        drop(running);
        assert!(!path.exists());
        // without the lock file, this process's own id runs no report yet
        clear_killed_reports(&dir, &dir.join("report"));
        assert!(!staging.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A scratch folder with a `metrics.json` of `text` (a `sim run` directory as
    /// [`compare`] reads it).
    fn sim_run(parent: &Path, name: &str, text: &str) -> PathBuf {
        let d = parent.join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("metrics.json"), text).unwrap();
        d
    }

    /// A previous (or current) run whose metrics.json is empty, truncated, `{}`, without
    /// its `kind`, without the scores its kind records, or with a score that is not a
    /// number is an error naming the file, before any kind is compared (it printed
    /// "nothing compared: a pursuit run against a unknown run", exit 0); runs of
    /// different kinds still compare as nothing, with an article that reads.
    #[test]
    fn a_damaged_record_is_an_error_before_kinds_are_compared() {
        let dir = std::env::temp_dir().join(format!("report-damaged-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let good = sim_run(
            &dir,
            "good",
            r#"{"kind": "innervation_maps", "name": "m", "max_fixation_error_deg": 0.1}"#,
        );
        let damaged = [
            ("", "is not valid JSON"),
            (
                r#"{"kind": "innervation_maps", "max_fix"#,
                "is not valid JSON",
            ),
            ("{}", "no `kind` (text)"),
            (
                r#"{"name": "m", "max_fixation_error_deg": 0.1}"#,
                "no `kind` (text)",
            ),
            (
                r#"{"kind": "", "max_fixation_error_deg": 0.1}"#,
                "no `kind` (text)",
            ),
            (
                r#"{"kind": "innervation_maps"}"#,
                "no `max_fixation_error_deg`, which every innervation_maps run records",
            ),
            (
                r#"{"kind": "innervation_maps", "max_fixation_error_deg": "abc"}"#,
                "`max_fixation_error_deg` is \"abc\", not a number",
            ),
            (
                r#"{"kind": "pursuit", "rms_sd_residual": 1.0, "mpd_percent": {"LR": 3}}"#,
                "`mpd_percent.LR` is 3, not a number",
            ),
        ];
        for (i, (text, needle)) in damaged.iter().enumerate() {
            let bad = sim_run(&dir, &format!("bad{i}"), text);
            let file = bad.join("metrics.json").display().to_string();
            for (now, before) in [(&good, &bad), (&bad, &good)] {
                let e = format!("{:#}", compare(now, Some(before), 0.05).unwrap_err());
                assert!(e.contains(&file) && e.contains(needle), "case {i}: {e}");
            }
            let e = format!("{:#}", check_run_dir(&bad).unwrap_err());
            assert!(e.contains(&file) && e.contains(needle), "case {i}: {e}");
            assert!(compare(&bad, None, 0.05).is_err(), "case {i}");
        }
        assert!(check_run_dir(&good).is_ok());
        // another kind: nothing compared, exit 0 ("an", not "a unknown")
        let sop = sim_run(
            &dir,
            "sop",
            r#"{"kind": "sop", "name": "s", "mean_abs_dev_deg": {"h": 1.0}}"#,
        );
        let line = compare(&sop, Some(&good), 0.05).unwrap().line;
        assert!(
            line.ends_with(": nothing compared: a sop run against an innervation_maps run"),
            "{line}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The score lines read: a run without scores says so (`--summary` printed
    /// "X: ; 0 scores"), and runs of one kind without a score in common say why ("a
    /// pursuit run runs have no score in common").
    #[test]
    fn score_lines_without_scores_read() {
        let dir = std::env::temp_dir().join(format!("report-lines-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let sop = |name: &str| {
            sim_run(
                &dir,
                name,
                r#"{"kind": "sop", "name": "s", "mean_abs_dev_deg": {"h": 1.0}}"#,
            )
        };
        let (a, b) = (sop("a"), sop("b"));
        let line = compare(&a, None, 0.05).unwrap().line;
        assert_eq!(
            line,
            format!(
                "{}: no scores (a sop run records no cost, RMSE, MPD or fixation error); no \
                 previous run to compare with",
                a.display()
            )
        );
        let line = compare(&a, Some(&b), 0.05).unwrap().line;
        assert!(
            line.ends_with(": nothing compared: neither of the two sop runs has a score"),
            "{line}"
        );
        let pursuit = |name: &str, mpd: &str| {
            sim_run(
                &dir,
                name,
                &format!(r#"{{"kind": "pursuit", "rms_sd_residual": null, "mpd_percent": {mpd}}}"#),
            )
        };
        let lr = pursuit("lr", r#"{"LR": {"anterior": 1.0}}"#);
        let mr = pursuit("mr", r#"{"MR": {"middle": 2.0}}"#);
        let line = compare(&lr, Some(&mr), 0.05).unwrap().line;
        assert!(
            line.ends_with(
                "mpd_percent.LR.anterior 1.000000; nothing compared: the two pursuit runs have \
                 no score in common"
            ),
            "{line}"
        );
        let line = compare(&lr, None, 0.05).unwrap().line;
        assert!(
            line.ends_with(
                ": mpd_percent.LR.anterior 1.000000; 1 score; no previous run to compare with"
            ),
            "{line}"
        );
        // pursuits on other segment paths do not compare (a record without one split the
        // belly alone); on the same one they do
        let on_path = |name: &str, path: &str| {
            sim_run(
                &dir,
                name,
                &format!(
                    r#"{{"kind": "pursuit", "segment_path": "{path}", "rms_sd_residual": null, "mpd_percent": {{"LR": {{"anterior": 1.0}}}}}}"#
                ),
            )
        };
        let paper = on_path("paper-path", "belly_and_tendon");
        let line = compare(&paper, Some(&lr), 0.05).unwrap().line;
        assert!(
            line.ends_with(
                ": nothing compared: the two pursuit runs split their pursuit segments on other \
                 paths (belly_and_tendon against belly; a run before 2026-12-24 split the belly \
                 alone)"
            ),
            "{line}"
        );
        let belly = on_path("belly-path", "belly");
        let line = compare(&belly, Some(&lr), 0.05).unwrap().line;
        assert!(line.contains("no regression"), "{line}");
        // and fits, by the pursuits they predicted (their MPDs are scores too)
        let fit = |name: &str, path: Option<&str>| {
            let d = dir.join(name);
            std::fs::create_dir_all(d.join("predicted/pursuit")).unwrap();
            std::fs::write(d.join("manifest.json"), "{}").unwrap();
            std::fs::write(
                d.join("result.json"),
                r#"{"target": "pursuit", "cost": 1.0}"#,
            )
            .unwrap();
            let mut m = json!({"kind": "pursuit", "rms_sd_residual": null,
                               "mpd_percent": {"LR": {"anterior": 1.0}}});
            if let Some(p) = path {
                m["segment_path"] = p.into();
            }
            std::fs::write(d.join("predicted/pursuit/metrics.json"), m.to_string()).unwrap();
            d
        };
        let (new_fit, old_fit) = (
            fit("fit-new", Some("belly_and_tendon")),
            fit("fit-old", None),
        );
        let line = compare(&new_fit, Some(&old_fit), 0.05).unwrap().line;
        assert!(
            line.ends_with(
                ": nothing compared: the two fits of target pursuit split their pursuit \
                 segments on other paths (pursuit: belly_and_tendon against pursuit: belly; a \
                 run before 2026-12-24 split the belly alone)"
            ),
            "{line}"
        );
        let line = compare(&new_fit, Some(&new_fit), 0.05).unwrap().line;
        assert!(line.contains("no regression"), "{line}");
        // a segment_path that is not text is damage, named
        let bad = on_path("bad-path", "x");
        std::fs::write(
            bad.join("metrics.json"),
            r#"{"kind": "pursuit", "segment_path": 3, "rms_sd_residual": null, "mpd_percent": {}}"#,
        )
        .unwrap();
        let e = compare(&bad, None, 0.05).unwrap_err().to_string();
        assert!(e.contains("`segment_path` is 3, not text"), "{e}");
        let empty = pursuit("empty", "{}");
        let line = compare(&lr, Some(&empty), 0.05).unwrap().line;
        assert!(
            line.ends_with(&format!(
                "nothing compared: {} has no scores",
                empty.display()
            )),
            "{line}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Numbers too large or too small for their decimals go to scientific notation;
    /// ordinary ones, zero and non-numbers print as before.
    /// A tolerance prints as given, not rounded to 0 (0.001 was "beyond 0 %").
    #[test]
    fn tolerances_print_as_given() {
        for (t, p) in [
            (0.05, "5"),
            (0.001, "0.1"),
            (0.0, "0"),
            (1e-6, "0.0001"),
            (1e-9, "1e-7"),
            (2.5, "250"),
        ] {
            assert_eq!(percent(t), p, "{t}");
        }
    }

    #[test]
    fn numbers_print_readably_at_any_magnitude() {
        assert_eq!(num(&json!(5.888054194068112e152), 4), "5.88805e152");
        assert_eq!(num(&json!(3.821296349931851e-147), 4), "3.82130e-147");
        assert_eq!(num(&json!(1234567), 0), "1234567");
        assert_eq!(num(&json!(-2.7), 4), "-2.7000");
        assert_eq!(num(&json!(263611.7137756393), 4), "263611.7138");
        assert_eq!(num(&json!(0.0), 4), "0.0000");
        // (below half the last decimal it would print as zero)
        assert_eq!(num(&json!(0.00004), 4), "4.00000e-5");
        assert_eq!(num(&json!(0.00006), 4), "0.0001");
        assert_eq!(num(&json!(0.004), 2), "4.00000e-3");
        assert_eq!(num(&json!(-1.5e10), 1), "-1.50000e10");
        assert_eq!(num(&json!(58), 0), "58");
        assert_eq!(num(&json!("abc"), 4), "n/a");
        assert_eq!(num(&Value::Null, 2), "n/a");
    }

    /// A direction reads as a signed combination of named parameters; anything else is
    /// shown as its JSON.
    #[test]
    fn directions_read_as_combinations() {
        let d = json!([
            {"component": 0.9737, "parameter": "pulley_ap_offset.LR"},
            {"component": -0.21085588, "parameter": "fl_passive_force_scale"}
        ]);
        assert_eq!(
            direction(&d),
            "+0.9737 pulley_ap_offset.LR -0.2109 fl_passive_force_scale"
        );
        assert_eq!(direction(&json!([])), "(no component above 0.2)");
        assert_eq!(direction(&json!([1, 2])), "[1,2]");
        assert_eq!(direction(&json!("x")), "\"x\"");
    }
}
