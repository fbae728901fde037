//! One entry point for every experiment kind (`sim run`), and the one writer of its
//! outputs: the tidy tables and `metrics.json` with its provenance stamp.
//!
//! `metrics.json` always holds `experiment`, `kind`, `model`, `data`, `data_status`
//! (MODELLED / DIGITISED / ... from the data file, or `none`), `curves` and
//! `curves_status` (the model's force–length curves file and the status of the rows its
//! two curves take, MODELLED as shipped), `dt_s`, `wall_time_s`, `code_version`, `date`
//! and `file_hashes` (experiment, model, curves, data; every file by its absolute path,
//! [`crate::provenance::absolute`], so that a report started in another folder finds
//! them), `tables` and `table_rows` (each
//! table's data rows, by which a reader tells a cut table) (`sim run` adds the
//! `threads` it ran the grid gazes on), `model_fitted` (the model's fields a fit set,
//! [`ModelSpec::fitted_fields`], each `{field, source}`: empty for a model no fit wrote;
//! a fit's `predicted/` runs carry the fitted model's), `model_overrides` when the
//! experiment file or `sim run --set` changes the model, and `model_set`, the `--set`
//! assignments as given (empty without)
//! ([`ExperimentDef::set_model_fields`](crate::experiment::ExperimentDef::set_model_fields)),
//! then the kind's own keys (issue
//! #5; every table written also carries a comment line after its banner, `# inputs:
//! force-length curves <absolute path> (<status>)`, with `; model FITTED (<n> field(s)
//! ...)` when `model_fitted` is not empty and `; model changed by --set ...` with
//! `model_set`, [`crate::provenance::inputs_line`]):
//! - pursuit: `mpd_percent` {muscle: {segment: %}}, `rms_sd_residual`,
//!   `max_tracking_error_deg` (horizontal), `max_vertical_error_deg` and
//!   `max_listing_torsion_deg` (the largest departures from the target's 0 elevation and
//!   from Listing's law over the movement), `segment_path` (which path the segments split, from the
//!   experiment) (tables: `stretch.csv`);
//! - saccade: `amplitude_deg`, `position_rmse_deg`, `velocity_rmse_deg_s`,
//!   `peak_velocity_diff_deg_s`, `max_torsion_error_deg`, `vertical_rmse_deg`,
//!   `end_error_deg` (the horizontal position error at the window's last sample: `sim
//!   run` warns beyond [`saccade::END_ERROR_WARNING_DEG`]), the same for run 1 under
//!   `qp`, and `metric_window_ms` (tables: `trace.csv`);
//! - sop: `grid` [{h_deg, v_deg, dev_h_deg, dev_v_deg, dev_t_deg}], `failed_points`,
//!   `mean_abs_dev_deg` (tables: `sop.csv`);
//! - innervation_maps: `grid_points`, `failed_points` (status not `ok`), `off_gaze_points`
//!   (of those, fixated farther than 0.2° from the gaze), `max_fixation_error_deg`
//!   (tables: `maps.csv`);
//! - every kind: `pulley_travel_mm` {muscle: {min_mm, max_mm, limits_mm}}, each rectus
//!   pulley's extremes along its axis from primary position (every step of a pursuit or
//!   a saccade's two runs, the end state of each grid gaze), and `pulleys_beyond_travel`,
//!   the muscles whose pulley left the model's `pulley_travel_mm`, which the plant does
//!   not enforce ([`crate::pulley_travel`]).
//!
//! A grid experiment (sop, innervation_maps) some of whose gazes fail writes their
//! statuses in its table and counts them; one none of whose gazes gave a result is an
//! error naming the first failure, since its metrics would be means and maxima over
//! nothing.

use std::path::Path;

use serde_json::{Map, Value, json};

use crate::curves::CurvesSource;
use crate::error::{Result, SimError};
use crate::experiment::saccade::{DesiredTrace, SaccadeMetrics};
use crate::experiment::{ExperimentDef, ExperimentKind, maps, pursuit, saccade, sop};
use crate::model::Model;
use crate::pulley_travel::PulleyTravel;
use crate::spec::ModelSpec;
use crate::stretch::StretchTable;
use crate::table::write_run_files;

/// What a run produced, before it is written.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    /// The kind's metrics (merged into `metrics.json`).
    pub metrics: Map<String, Value>,
    /// Tables: file name and CSV text.
    pub tables: Vec<(String, String)>,
    /// Status of the comparison data, `none` without data.
    pub data_status: String,
    /// The model's force–length curves file and the status of the rows used.
    pub curves: Option<CurvesSource>,
}

/// Loads the experiment's model and compiles it at the experiment's time step.
///
/// # Errors
/// As [`ExperimentDef::model_spec`] and [`Model::compile`].
pub fn compile_model(def: &ExperimentDef) -> Result<Model> {
    compile_spec(def, &def.model_spec()?)
}

/// `spec` (the experiment's model, already loaded) compiled at the experiment's time step.
fn compile_spec(def: &ExperimentDef, spec: &ModelSpec) -> Result<Model> {
    Model::compile(spec)?.with_time_step(def.dt_s)
}

/// An experiment's comparison data, read and checked once: a fit runs every evaluation
/// against the same table or trace (the one its manifest hashed), not against whatever
/// the file holds at that moment.
#[derive(Debug, Clone, PartialEq)]
pub enum ExperimentData {
    /// A pursuit's stretch table (`None`: the experiment compares with nothing).
    Pursuit(Option<StretchTable>),
    /// A saccade's desired trace.
    Saccade(DesiredTrace),
    /// The SOP and the maps compare with nothing.
    None,
}

impl ExperimentData {
    /// The data's status column (MODELLED, DIGITISED, ...), if there are data.
    pub fn status(&self) -> Option<&str> {
        match self {
            ExperimentData::Pursuit(Some(t)) => Some(t.status().as_str()),
            ExperimentData::Saccade(d) => Some(&d.status),
            ExperimentData::Pursuit(None) | ExperimentData::None => None,
        }
    }
}

/// The kind's comparison data of `def`, through the kind's own loader (the pursuit's
/// stretch table, the saccade's desired trace and its checks against the experiment).
///
/// # Errors
/// As [`pursuit::load_data`] and [`saccade::load_desired`].
pub fn load_data(def: &ExperimentDef) -> Result<ExperimentData> {
    Ok(match &def.experiment {
        ExperimentKind::Pursuit(p) => ExperimentData::Pursuit(pursuit::load_data(def, p)?),
        ExperimentKind::Saccade(s) => ExperimentData::Saccade(saccade::load_desired(def, s)?),
        ExperimentKind::Sop(_) | ExperimentKind::InnervationMaps(_) => ExperimentData::None,
    })
}

/// Reads everything `def` references the way [`run`] does, without simulating: the
/// model `spec` (loaded by [`ExperimentDef::model_spec`], and compiled here at the
/// experiment's time step, so its curves file is read) and the kind's comparison data
/// ([`load_data`]), which it returns. `sim validate` calls it, so that a file the run
/// would refuse is refused there, with the same message.
///
/// # Errors
/// As [`Model::compile`] and [`load_data`].
pub fn check_inputs(def: &ExperimentDef, spec: &ModelSpec) -> Result<ExperimentData> {
    compile_spec(def, spec)?;
    load_data(def)
}

fn saccade_json(m: &SaccadeMetrics) -> Map<String, Value> {
    let v = json!({
        "position_rmse_deg": m.position_rmse_deg,
        "vertical_rmse_deg": m.vertical_rmse_deg,
        "velocity_rmse_deg_s": m.velocity_rmse_deg_s,
        "peak_velocity_diff_deg_s": m.peak_velocity_diff_deg_s,
        "max_torsion_error_deg": m.max_torsion_error_deg,
        "end_error_deg": m.end_error_deg,
    });
    match v {
        Value::Object(o) => o,
        _ => Map::new(),
    }
}

/// Runs `def` on `model`, reading its data first ([`load_data`]).
///
/// # Errors
/// As [`load_data`] and [`run_with_data`].
pub fn run(model: &Model, def: &ExperimentDef) -> Result<RunOutput> {
    run_with_data(model, def, &load_data(def)?)
}

/// Runs `def` on `model` against `data`, as [`load_data`] read it for `def`: only the
/// data's kind is checked here, its checks against the experiment are [`load_data`]'s.
///
/// # Errors
/// Whatever the kind's runner returns; [`SimError::Invalid`] if `data` is another kind's.
pub fn run_with_data(
    model: &Model,
    def: &ExperimentDef,
    data: &ExperimentData,
) -> Result<RunOutput> {
    let mut metrics = Map::new();
    let wrong_data = || {
        SimError::invalid(
            &def.path,
            "compare.data",
            format!(
                "the data given to the run are not a {} experiment's",
                def.kind_name()
            ),
        )
    };
    let (tables, data_status) = match (&def.experiment, data) {
        (ExperimentKind::Pursuit(p), ExperimentData::Pursuit(table)) => {
            let r = pursuit::run_with_data(model, def, p, table.as_ref())?;
            metrics.insert("mpd_percent".into(), json!(r.mpd_percent()));
            metrics.insert("rms_sd_residual".into(), json!(r.rms_sd_residual()));
            metrics.insert(
                "max_tracking_error_deg".into(),
                json!(r.max_tracking_error_deg),
            );
            metrics.insert(
                "max_vertical_error_deg".into(),
                json!(r.max_vertical_error_deg),
            );
            metrics.insert(
                "max_listing_torsion_deg".into(),
                json!(r.max_listing_torsion_deg),
            );
            metrics.insert("segment_path".into(), json!(p.segment_path));
            let status = r.data_status.clone().unwrap_or_else(|| "none".into());
            insert_pulley_travel(&mut metrics, &r.pulley_travel);
            (vec![("stretch.csv".to_string(), r.to_csv())], status)
        }
        (ExperimentKind::Saccade(s), ExperimentData::Saccade(desired)) => {
            let r = saccade::run_with_desired(model, def, s, desired.clone())?;
            metrics.insert("amplitude_deg".into(), json!(s.amplitude_deg));
            metrics.extend(saccade_json(&r.metrics_of(&r.driven)));
            metrics.insert(
                "qp".into(),
                Value::Object(saccade_json(&r.metrics_of(&r.qp))),
            );
            metrics.insert("metric_window_ms".into(), json!(s.metric_window_ms));
            metrics.insert("prescribed".into(), json!(s.prescribed.as_str()));
            let status = r.desired.status.clone();
            insert_pulley_travel(&mut metrics, &r.pulley_travel);
            (vec![("trace.csv".to_string(), r.to_csv())], status)
        }
        (ExperimentKind::Sop(s), ExperimentData::None) => {
            let points = sop::run(model, def, s)?;
            let ok: Vec<&sop::SopPoint> = points.iter().filter(|p| p.status == "ok").collect();
            if ok.is_empty() {
                return Err(no_point_held(
                    def,
                    points.iter().map(|p| (p.h_deg, p.v_deg, p.status.as_str())),
                ));
            }
            let grid: Vec<Value> = ok
                .iter()
                .map(|p| {
                    json!({"h_deg": p.h_deg, "v_deg": p.v_deg, "dev_h_deg": p.dev_deg[0],
                           "dev_v_deg": p.dev_deg[1], "dev_t_deg": p.dev_deg[2]})
                })
                .collect();
            // (folded from +0: an empty `sum` of f64 is −0)
            let mean_abs =
                |k: usize| ok.iter().fold(0.0, |acc, p| acc + p.dev_deg[k].abs()) / ok.len() as f64;
            metrics.insert("grid".into(), Value::Array(grid));
            metrics.insert("failed_points".into(), json!(points.len() - ok.len()));
            metrics.insert(
                "mean_abs_dev_deg".into(),
                json!({"h": mean_abs(0), "v": mean_abs(1), "t": mean_abs(2)}),
            );
            metrics.insert("palsied".into(), json!(s.palsied.as_str()));
            let mut travel = PulleyTravel::new(model)?;
            points.iter().for_each(|p| travel.take(&p.pulley_m));
            insert_pulley_travel(&mut metrics, &travel);
            (
                vec![(
                    "sop.csv".to_string(),
                    sop::to_csv(&points, s.palsied.as_str()),
                )],
                "none".to_string(),
            )
        }
        (ExperimentKind::InnervationMaps(m), ExperimentData::None) => {
            let points = maps::run(model, def, m)?;
            // a gaze fixated off its target still has an error; one that failed has none
            if !points.iter().any(|p| p.error_deg.is_finite()) {
                return Err(no_point_held(
                    def,
                    points.iter().map(|p| (p.h_deg, p.v_deg, p.status.as_str())),
                ));
            }
            let worst = points
                .iter()
                .map(|p| p.error_deg)
                .filter(|e| e.is_finite())
                .fold(0.0, f64::max);
            let failed = points.iter().filter(|p| p.status != "ok").count();
            let off_gaze = points
                .iter()
                .filter(|p| p.status.starts_with(crate::fixation::OFF_GAZE))
                .count();
            metrics.insert("grid_points".into(), json!(points.len()));
            // failed: not `ok`, of which off_gaze: fixated, but not within
            // fixation::AT_GAZE_TOLERANCE_DEG of the gaze
            metrics.insert("failed_points".into(), json!(failed));
            metrics.insert("off_gaze_points".into(), json!(off_gaze));
            metrics.insert("max_fixation_error_deg".into(), json!(worst));
            let mut travel = PulleyTravel::new(model)?;
            points.iter().for_each(|p| travel.take(&p.pulley_m));
            insert_pulley_travel(&mut metrics, &travel);
            (
                vec![("maps.csv".to_string(), maps::to_csv(&points))],
                "none".to_string(),
            )
        }
        _ => return Err(wrong_data()),
    };
    Ok(RunOutput {
        metrics,
        tables,
        data_status,
        curves: model.curves_source().cloned(),
    })
}

/// The data rows of a CSV table as the run writes it: records after the `#` banner and
/// the header (a quoted cell may hold a line break, so lines are not counted).
fn data_rows(csv_text: &str) -> usize {
    csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .flexible(true)
        .from_reader(csv_text.as_bytes())
        .records()
        .count()
}

/// The pulleys' extremes (`pulley_travel_mm`) and those beyond the model's limits
/// (`pulleys_beyond_travel`, [`PulleyTravel`]) into the metrics.
fn insert_pulley_travel(metrics: &mut Map<String, Value>, t: &PulleyTravel) {
    metrics.insert("pulley_travel_mm".into(), t.to_json());
    metrics.insert("pulleys_beyond_travel".into(), json!(t.beyond()));
}

/// The error of a grid experiment none of whose gazes gave a result: its metrics would
/// be means and maxima over nothing. Names the first gaze's failure and how many failed.
fn no_point_held<'a>(
    def: &ExperimentDef,
    points: impl Iterator<Item = (f64, f64, &'a str)>,
) -> SimError {
    let points: Vec<(f64, f64, &str)> = points.collect();
    let first = points.first().map_or_else(
        || "the grid is empty".to_string(),
        |(h, v, status)| format!("the first, at h = {h}°, v = {v}°: {status}"),
    );
    SimError::model(
        format!("experiment {}", def.path.display()),
        format!(
            "none of the {} grid gazes gave a result, so there are no metrics to write \
             ({first})",
            points.len()
        ),
    )
}

/// Writes the tables and `metrics.json` into `out` (created if needed), all of them
/// beside their targets first and `metrics.json` renamed into place last, so its
/// presence means the run directory is complete ([`write_run_files`]).
///
/// # Errors
/// [`SimError::Io`] naming the file.
pub fn write(out: &Path, def: &ExperimentDef, output: &RunOutput, wall_time_s: f64) -> Result<()> {
    write_annotated(out, def, output, wall_time_s, &Map::new(), None)
}

/// [`write()`], with `annotations` added to `metrics.json` (replacing keys of the same
/// name), and `model_file`, when a caller ran the experiment on another model than its
/// own: the file of the model simulated, which `model`, `model_fitted`, `file_hashes`
/// and the tables' inputs line then name (the fitter's predicted curves name the run's
/// fitted `model.toml`). The annotations say how the simulated model differs from the
/// experiment's own (the fitter's predicted curves record the fitted
/// parameters and its config's model overrides).
///
/// # Errors
/// As [`write()`].
pub fn write_annotated(
    out: &Path,
    def: &ExperimentDef,
    output: &RunOutput,
    wall_time_s: f64,
    annotations: &Map<String, Value>,
    model_file: Option<&Path>,
) -> Result<()> {
    let model_path = model_file.map_or_else(|| def.model_path(), Path::to_path_buf);
    // (the inputs by absolute path, here and in `file_hashes`: a report started in
    // another folder read a relative one from its own)
    let name = |p: &Path| crate::provenance::absolute(p).display().to_string();
    let mut m = Map::new();
    m.insert("experiment".into(), json!(name(&def.path)));
    m.insert("kind".into(), json!(def.kind_name()));
    m.insert("name".into(), json!(def.name));
    // the metrics the experiment is compared by (`compare.metrics`): every metric of its
    // kind is written, and `report --compare-with` (the nightly regression check) compares
    // these only
    if let Some(c) = &def.compare {
        m.insert("compare_metrics".into(), json!(c.metrics));
    }
    m.insert("model".into(), json!(name(&model_path)));
    // a model a fit wrote says so downstream: its fitted fields with their sources
    // (which name the fit and the status of its data; a run on a model fitted to the
    // MODELLED stand-in said only that its curves were MODELLED)
    let fitted = match model_file {
        Some(p) => ModelSpec::load(p),
        None => ModelSpec::load_with_overrides(
            &def.model_path(),
            def.model_overrides.as_ref(),
            &def.path,
        ),
    }
    .map(|spec| spec.fitted_fields())
    .unwrap_or_default();
    m.insert("model_fitted".into(), model_fitted_json(&fitted));
    if let Some(o) = &def.model_overrides {
        m.insert(
            "model_overrides".into(),
            serde_json::to_value(o).map_err(|e| {
                SimError::model(
                    "metrics.json",
                    format!("cannot serialise model_overrides: {e}"),
                )
            })?,
        );
    }
    // the fields `sim run --set` changed (merged into `model_overrides` above): the
    // experiment file does not hold them, so re-running from the record needs them
    // (empty without, as in `sim simulate`'s summary.json)
    m.insert("model_set".into(), json!(def.model_set));
    m.insert("data".into(), json!(def.data_path().map(|p| name(&p))));
    m.insert("data_status".into(), json!(output.data_status));
    // the curves are an input of every run, MODELLED as shipped: said here as the data's
    // status is (`datasets/README.md`: every output that uses a MODELLED input says so)
    m.insert(
        "curves".into(),
        json!(output.curves.as_ref().map(|c| name(&c.path))),
    );
    m.insert(
        "curves_status".into(),
        json!(output.curves.as_ref().map_or("none", |c| c.status.as_str())),
    );
    m.insert("dt_s".into(), json!(def.dt_s));
    m.insert("wall_time_s".into(), json!(wall_time_s));
    m.insert("code_version".into(), json!(env!("CARGO_PKG_VERSION")));
    let mut hashes = Map::new();
    for p in [
        Some(def.path.clone()),
        Some(model_path.clone()),
        output.curves.as_ref().map(|c| c.path.clone()),
        def.data_path(),
    ]
    .into_iter()
    .flatten()
    {
        hashes.insert(name(&p), json!(crate::provenance::file_hash(&p)?));
    }
    m.insert("file_hashes".into(), Value::Object(hashes));
    m.insert("date".into(), json!(crate::provenance::utc_now()));
    m.insert(
        "tables".into(),
        json!(output.tables.iter().map(|t| &t.0).collect::<Vec<_>>()),
    );
    // each table's data rows, so that a reader can tell a complete table from one cut
    // at a line boundary (`report` checks them)
    let rows: Map<String, Value> = output
        .tables
        .iter()
        .map(|(name, text)| (name.clone(), json!(data_rows(text))))
        .collect();
    m.insert("table_rows".into(), Value::Object(rows));
    m.extend(output.metrics.clone());
    m.extend(annotations.clone());
    let text = serde_json::to_string_pretty(&Value::Object(m)).map_err(|e| {
        SimError::model("metrics.json", format!("cannot serialise the metrics: {e}"))
    })?;
    // every table says what its numbers rest on, as metrics.json does: a table read on
    // its own (sop.csv, maps.csv have no data file) said nothing of the MODELLED curves
    let inputs =
        crate::provenance::inputs_line(output.curves.as_ref(), fitted.len(), &def.model_set);
    let tables: Vec<(&str, String)> = output
        .tables
        .iter()
        .map(|(name, text)| {
            (
                name.as_str(),
                crate::table::with_comment_line(text, &inputs),
            )
        })
        .collect();
    let tables: Vec<(&str, &[u8])> = tables
        .iter()
        .map(|(name, text)| (*name, text.as_bytes()))
        .collect();
    write_run_files(out, &tables, ("metrics.json", text.as_bytes()))
}

/// `model_fitted` of a `metrics.json` (and of `sim simulate`'s `summary.json`): the
/// fields a fit set, each `{field, source}` ([`ModelSpec::fitted_fields`]).
pub fn model_fitted_json(fitted: &[(String, String)]) -> Value {
    Value::Array(
        fitted
            .iter()
            .map(|(field, source)| json!({"field": field, "source": source}))
            .collect(),
    )
}
