//! What a run's own records say its tables hold, checked before a table is drawn.
//!
//! A table cut at a line boundary (a copy interrupted, `head -n 40`) is a well-formed,
//! shorter table: [`Frame::read`] cannot tell it from a complete one, and the figure was
//! drawn from what was left (the MR panels of a pursuit empty beside a metric table that
//! listed all six segments). So every table the report draws is checked against an
//! [`Expectation`] derived from the record written with it, one mechanism for every
//! table:
//!
//! - a row count, where the record implies one: a maps run's `grid_points`, a SOP run's
//!   held gazes (`grid`) plus its `failed_points`, a fit's `residual_count` and the trace
//!   rows of its `starts` (`result.json`), and a pursuit's `n_frames` × muscles × segments
//!   of the experiment file `metrics.json` names (when that file is still there with the
//!   recorded hash: [`recorded_experiment`]);
//! - groups, where the record names them: every (muscle, segment) of a pursuit's
//!   `mpd_percent` (or of its experiment) must have rows, and every (muscle, segment) of
//!   the table the same frames, numbered 1 to N;
//! - a time span: a saccade's `t_s` steps by the run's `dt_s` (its rows are then its
//!   span over the step, plus one) from the start of its `metric_window_ms` to its end
//!   (with the experiment file: from its `t_start_ms` to its `t_end_ms`), within the
//!   desired trace's tolerance ([`sim::experiment::saccade::TIME_TOLERANCE_MS`]).
//!
//! A run that recorded each table's data rows (`table_rows` in `metrics.json`) is held
//! to that count instead of the inferred one: it closes what the inference leaves open
//! (a saccade trace cut after its metric window, when the experiment file has gone).
//!
//! What the record does not say is not checked; the message of a failed check names the
//! file, what is missing and where the expectation comes from.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use serde_json::Value;
use sim::experiment::{ExperimentDef, ExperimentKind};

use crate::data::Frame;

/// What one table must hold; empty (everything passes) by default.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expectation {
    rows: Option<(usize, String)>,
    groups: Option<Groups>,
    span: Option<Span>,
}

/// Rows grouped by the values of `keys`: every group of `required` is there, and every
/// group has the same values of `within`, which run from 1 without a gap.
#[derive(Debug, Clone, PartialEq)]
struct Groups {
    keys: Vec<String>,
    required: Vec<Vec<String>>,
    within: String,
    because: String,
}

/// A time column that steps by `step`, reaching (when the record says) from one time to
/// another within `tol`, as `because` says (all in the column's unit).
#[derive(Debug, Clone, PartialEq)]
struct Span {
    column: String,
    step: f64,
    reach: Option<(f64, f64, String)>,
    tol: f64,
}

impl Expectation {
    /// The table has `rows` rows, as `because` says.
    pub fn rows(mut self, rows: usize, because: impl Into<String>) -> Self {
        self.rows = Some((rows, because.into()));
        self
    }

    /// Grouped by the values of `keys`, every group of `required` has rows and every
    /// group the same values of `within`, numbered 1, 2, … without a gap.
    pub fn groups(
        mut self,
        keys: &[&str],
        required: Vec<Vec<String>>,
        within: &str,
        because: impl Into<String>,
    ) -> Self {
        self.groups = Some(Groups {
            keys: keys.iter().map(|k| k.to_string()).collect(),
            required,
            within: within.to_string(),
            because: because.into(),
        });
        self
    }

    /// Column `column` steps by `step`, and reaches from `from` to `to` within `tol` when
    /// `reach` is given (as its text says).
    pub fn span(
        mut self,
        column: &str,
        step: f64,
        reach: Option<((f64, f64), String)>,
        tol: f64,
    ) -> Self {
        self.span = Some(Span {
            column: column.to_string(),
            step,
            reach: reach.map(|((from, to), because)| (from, to, because)),
            tol,
        });
        self
    }

    /// Checks `table`.
    ///
    /// # Errors
    /// Naming the table's file, what is missing and where the expectation comes from.
    pub fn check(&self, table: &Frame) -> Result<()> {
        let file = table.path().display();
        if let Some((rows, because)) = &self.rows
            && table.len() != *rows
        {
            return Err(anyhow!(
                "{file} has {} where {rows} {} expected ({because}): {}",
                row_count(table.len()),
                if *rows == 1 { "is" } else { "are" },
                if table.len() < *rows {
                    "a truncated table"
                } else {
                    "a damaged table or another run's"
                }
            ));
        }
        if let Some(g) = &self.groups {
            check_groups(table, g)?;
        }
        if let Some(s) = &self.span {
            check_span(table, s)?;
        }
        Ok(())
    }
}

/// `n rows`, or `1 row`.
fn row_count(n: usize) -> String {
    if n == 1 {
        "1 row".into()
    } else {
        format!("{n} rows")
    }
}

fn check_groups(table: &Frame, g: &Groups) -> Result<()> {
    let file = table.path().display();
    let keys: Vec<Vec<String>> = g
        .keys
        .iter()
        .map(|k| table.strs(k))
        .collect::<Result<_>>()?;
    let within = table.f64s(&g.within)?;
    // the values of `within` of each group, in the table's order of first appearance
    let mut seen: Vec<(Vec<String>, Vec<f64>)> = Vec::new();
    for (i, w) in within.iter().enumerate() {
        let key: Vec<String> = keys.iter().map(|k| k[i].clone()).collect();
        match seen.iter_mut().find(|(k, _)| *k == key) {
            Some((_, ws)) => ws.push(*w),
            None => seen.push((key, vec![*w])),
        }
    }
    let missing: Vec<String> = g
        .required
        .iter()
        .filter(|r| !seen.iter().any(|(k, _)| k == *r))
        .map(|r| r.join(" "))
        .collect();
    if !missing.is_empty() {
        return Err(anyhow!(
            "{file} has no rows of {} ({} lists them): a truncated table",
            missing.join(", "),
            g.because
        ));
    }
    let numbered = |ws: &[f64]| {
        let mut sorted = ws.to_vec();
        sorted.sort_by(f64::total_cmp);
        sorted.iter().enumerate().all(|(k, w)| *w == (k + 1) as f64)
    };
    let Some((first_key, first)) = seen.first() else {
        return Ok(());
    };
    for (key, ws) in &seen {
        if !numbered(ws) {
            return Err(anyhow!(
                "{file}: {} has {} {} {}, not 1 to {} once each: a damaged table",
                key.join(" "),
                ws.len(),
                g.within,
                if ws.len() == 1 { "value" } else { "values" },
                ws.len()
            ));
        }
        if ws.len() != first.len() {
            let mut msg = format!(
                "{file}: {} has {} {}s where {} has {}",
                key.join(" "),
                ws.len(),
                g.within,
                first_key.join(" "),
                first.len()
            );
            let _ = write!(
                msg,
                ": a truncated table (every {} has the same {}s)",
                g.keys.join(", "),
                g.within
            );
            return Err(anyhow!(msg));
        }
    }
    Ok(())
}

fn check_span(table: &Frame, s: &Span) -> Result<()> {
    let file = table.path().display();
    let t = table.f64s(&s.column)?;
    let (Some(&first), Some(&last)) = (t.first(), t.last()) else {
        return Ok(());
    };
    if let Some(k) =
        (1..t.len()).find(|&k| t[k].partial_cmp(&t[k - 1]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(anyhow!(
            "{file}: row {}: `{}` = {} after {}: not increasing (a damaged table)",
            k + 1,
            s.column,
            t[k],
            t[k - 1]
        ));
    }
    if let Some((from, to, because)) = &s.reach
        && (first > from + s.tol || last < to - s.tol)
    {
        return Err(anyhow!(
            "{file}: `{}` runs from {first} to {last} where {from} to {to} is expected \
             ({because}): {}",
            s.column,
            if last < to - s.tol {
                "a truncated table"
            } else {
                "a damaged table"
            }
        ));
    }
    if s.step > 0.0 {
        let rows = ((last - first) / s.step).round() + 1.0;
        if rows != t.len() as f64 {
            return Err(anyhow!(
                "{file} has {} where its `{}` from {first} to {last} in steps of {} \
                 (the run's dt_s) makes {rows}: rows are missing or repeated (a damaged table)",
                row_count(t.len()),
                s.column,
                s.step
            ));
        }
    }
    Ok(())
}

/// The experiment file a run's `metrics.json` names, if it is still there with the hash
/// the run recorded (`file_hashes`), read once: its text is the text hashed. `None` if
/// it moved or changed since (runs since 2026-12-24 record absolute paths; an older
/// run's relative one is read from the current directory, as the run wrote it): the
/// report then checks what `metrics.json` alone implies.
pub fn recorded_experiment(metrics: &Value) -> Option<ExperimentDef> {
    let path = PathBuf::from(metrics["experiment"].as_str()?);
    let recorded = metrics["file_hashes"][path.to_str()?].as_str()?;
    let bytes = std::fs::read(&path).ok()?;
    let hash = format!("fnv1a64:{:016x}", sim::provenance::fnv1a64(&bytes));
    if hash != recorded {
        return None;
    }
    ExperimentDef::parse(&path, std::str::from_utf8(&bytes).ok()?).ok()
}

/// The muscle × segment groups of a pursuit's `mpd_percent`.
fn mpd_groups(metrics: &Value) -> Vec<Vec<String>> {
    metrics["mpd_percent"]
        .as_object()
        .into_iter()
        .flatten()
        .flat_map(|(muscle, segs)| {
            segs.as_object()
                .into_iter()
                .flatten()
                .map(move |(seg, _)| vec![muscle.clone(), seg.clone()])
        })
        .collect()
}

/// The table of an experiment run of `kind` (`sim run` or a fit's `predicted/<name>`)
/// and what it must hold, from its `metrics.json` (in `dir`) and, if it is still as
/// recorded, the experiment file that names ([`recorded_experiment`]).
pub fn of_experiment(dir: &Path, kind: &str, metrics: &Value) -> Expectation {
    let e = inferred(dir, kind, metrics);
    // a run that recorded its tables' rows (`table_rows`, sim since 2026-12-24) says
    // exactly how many its table has, whatever the experiment file says now
    let table = match kind {
        "pursuit" => "stretch.csv",
        "saccade" => "trace.csv",
        "sop" => "sop.csv",
        "innervation_maps" => "maps.csv",
        _ => return e,
    };
    match metrics["table_rows"][table].as_u64() {
        Some(n) => e.rows(
            usize::try_from(n).unwrap_or(usize::MAX),
            format!("the table_rows of {}", dir.join("metrics.json").display()),
        ),
        None => e,
    }
}

/// [`of_experiment`] from the rest of the record (a run without `table_rows`, and the
/// groups and span of any run).
fn inferred(dir: &Path, kind: &str, metrics: &Value) -> Expectation {
    let def = recorded_experiment(metrics);
    let exp_name = || {
        def.as_ref()
            .map_or_else(String::new, |d| d.path.display().to_string())
    };
    let record = dir.join("metrics.json").display().to_string();
    let e = Expectation::default();
    match (kind, def.as_ref().map(|d| &d.experiment)) {
        ("pursuit", exp) => {
            let (required, because) = match exp {
                Some(ExperimentKind::Pursuit(p)) => (
                    p.muscles
                        .iter()
                        .flat_map(|m| {
                            p.segments
                                .iter()
                                .map(move |s| vec![m.as_str().to_string(), s.clone()])
                        })
                        .collect(),
                    exp_name(),
                ),
                _ => (mpd_groups(metrics), format!("the mpd_percent of {record}")),
            };
            let e = e.groups(&["muscle", "segment"], required, "frame", because);
            match exp {
                Some(ExperimentKind::Pursuit(p)) => e.rows(
                    p.n_frames * p.muscles.len() * p.segments.len(),
                    format!(
                        "{}: {} frames × {} muscles × {} segments",
                        exp_name(),
                        p.n_frames,
                        p.muscles.len(),
                        p.segments.len()
                    ),
                ),
                _ => e,
            }
        }
        ("saccade", exp) => {
            let Some(dt_s) = metrics["dt_s"].as_f64().filter(|d| *d > 0.0) else {
                return e;
            };
            // (the desired trace's ends may lie that far from the experiment's, the
            // samples' times are printed to 0.1 ms)
            let tol = sim::experiment::saccade::TIME_TOLERANCE_MS / 1000.0 + 1e-4;
            let window = match metrics["metric_window_ms"].as_array().map(Vec::as_slice) {
                Some([a, b]) => a.as_f64().zip(b.as_f64()),
                _ => None,
            };
            let reach = match exp {
                Some(ExperimentKind::Saccade(s)) => Some((
                    (s.t_start_ms / 1000.0, s.t_end_ms / 1000.0),
                    format!("the t_start_ms and t_end_ms of {}", exp_name()),
                )),
                _ => window.map(|(a, b)| {
                    (
                        (a / 1000.0, b / 1000.0),
                        format!("the metric_window_ms of {record}"),
                    )
                }),
            };
            e.span("t_s", dt_s, reach, tol)
        }
        ("sop", _) => match (
            metrics["grid"].as_array(),
            metrics["failed_points"].as_u64(),
        ) {
            (Some(held), Some(failed)) => e.rows(
                held.len() + usize::try_from(failed).unwrap_or(usize::MAX),
                format!(
                    "{record}: {} gazes in `grid` and {failed} failed_points",
                    held.len()
                ),
            ),
            _ => e,
        },
        ("innervation_maps", _) => match metrics["grid_points"].as_u64() {
            Some(n) => e.rows(
                usize::try_from(n).unwrap_or(usize::MAX),
                format!("the grid_points of {record}"),
            ),
            None => e,
        },
        _ => e,
    }
}

/// What a fit's `trace.csv` must hold: one row per trace row of each start in
/// `result.json` (in `dir`).
pub fn of_fit_trace(dir: &Path, result: &Value) -> Expectation {
    let rows: Option<usize> = result["starts"].as_array().and_then(|starts| {
        starts
            .iter()
            .map(|s| s["trace"].as_array().map(Vec::len))
            .sum()
    });
    match rows {
        Some(n) => Expectation::default().rows(
            n,
            format!(
                "the trace rows of the starts in {}",
                dir.join("result.json").display()
            ),
        ),
        None => Expectation::default(),
    }
}

/// What a fit's `residuals.csv` must hold: `result.json`'s `residual_count` rows.
pub fn of_fit_residuals(dir: &Path, result: &Value) -> Expectation {
    match result["residual_count"].as_u64() {
        Some(n) => Expectation::default().rows(
            usize::try_from(n).unwrap_or(usize::MAX),
            format!(
                "the residual_count of {}",
                dir.join("result.json").display()
            ),
        ),
        None => Expectation::default(),
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    /// `csv` (header first) as a table read from a file named `name` in a scratch folder.
    fn table(name: &str, csv: &str) -> Frame {
        let dir = std::env::temp_dir().join(format!("report-expect-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, csv).unwrap();
        Frame::read(&path).unwrap()
    }

    /// A pursuit table of `frames` frames of each of LR/MR × anterior/posterior, in the
    /// runner's order (muscle, segment, frame), cut after `keep` rows.
    fn stretch(name: &str, frames: usize, keep: usize) -> Frame {
        let mut csv = String::from("# banner\nmuscle,segment,frame,t_s,simulated\n");
        let rows = ["LR", "MR"]
            .iter()
            .flat_map(|m| ["anterior", "posterior"].map(move |s| (m, s)))
            .flat_map(|(m, s)| (1..=frames).map(move |f| format!("{m},{s},{f},0.0,1.0\n")));
        csv.extend(rows.take(keep));
        table(name, &csv)
    }

    fn pursuit_metrics() -> Value {
        json!({"kind": "pursuit", "experiment": "/no/such/pursuit.toml",
               "mpd_percent": {"LR": {"anterior": 1.0, "posterior": 2.0},
                               "MR": {"anterior": 1.0, "posterior": 2.0}}})
    }

    /// A pursuit table cut at a row boundary is refused, whether the cut leaves a group
    /// short or drops whole groups; the complete one passes.
    #[test]
    fn a_cut_pursuit_table_is_refused() {
        let m = pursuit_metrics();
        let e = of_experiment(Path::new("run"), "pursuit", &m);
        assert!(e.check(&stretch("s-full.csv", 4, 16)).is_ok());
        // the last group cut after 3 of 4 frames
        let err = e
            .check(&stretch("s-short.csv", 4, 15))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("s-short.csv: MR posterior has 3 frames where LR anterior has 4"),
            "{err}"
        );
        // cut at a group boundary: MR missing, named with where the list comes from
        let err = e.check(&stretch("s-lr.csv", 4, 8)).unwrap_err().to_string();
        assert!(
            err.contains("s-lr.csv has no rows of MR anterior, MR posterior")
                && err.contains("mpd_percent of run/metrics.json"),
            "{err}"
        );
        // a frame missing in the middle of a group, the group the same length as the others
        // elsewhere is not numbered 1..N
        let mut csv = String::from("muscle,segment,frame\n");
        csv.push_str("LR,anterior,1\nLR,anterior,3\nMR,anterior,1\nMR,anterior,2\n");
        let e = Expectation::default().groups(&["muscle", "segment"], vec![], "frame", "");
        let err = e.check(&table("s-gap.csv", &csv)).unwrap_err().to_string();
        assert!(
            err.contains("LR anterior has 2 frame values, not 1 to 2"),
            "{err}"
        );
    }

    /// A row count the record gives is checked both ways; the message names the file and
    /// the record.
    #[test]
    fn row_counts_come_from_the_record() {
        let maps = json!({"kind": "innervation_maps", "grid_points": 3});
        let e = of_experiment(Path::new("run"), "innervation_maps", &maps);
        let t = table("m.csv", "h_deg,v_deg\n0,0\n10,0\n");
        let err = e.check(&t).unwrap_err().to_string();
        assert!(
            err.contains("m.csv has 2 rows where 3 are expected (the grid_points of run/metrics.json): a truncated table"),
            "{err}"
        );
        assert!(
            e.check(&table("m3.csv", "h_deg,v_deg\n0,0\n10,0\n20,0\n"))
                .is_ok()
        );
        // and one row too many (only too few were tried: a check of `<` passed them)
        let err = e
            .check(&table("m4.csv", "h_deg,v_deg\n0,0\n10,0\n20,0\n30,0\n"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("m4.csv has 4 rows where 3 are expected (the grid_points of run/metrics.json): a damaged table or another run's"),
            "{err}"
        );
        // a SOP run: its held gazes (`grid`) and its failed ones
        let sop = json!({"kind": "sop", "grid": [{}, {}], "failed_points": 1});
        let e = of_experiment(Path::new("run"), "sop", &sop);
        let err = e.check(&t).unwrap_err().to_string();
        assert!(
            err.contains(
                "3 are expected (run/metrics.json: 2 gazes in `grid` and 1 failed_points)"
            ),
            "{err}"
        );
        // a fit: the trace rows of its starts, and its residual count
        let result = json!({"starts": [{"trace": [{}, {}]}, {"trace": [{}]}], "residual_count": 2});
        assert!(of_fit_trace(Path::new("fit"), &result).check(&t).is_err());
        assert!(
            of_fit_residuals(Path::new("fit"), &result)
                .check(&t)
                .is_ok()
        );
        // a record without the numbers checks nothing
        assert!(of_fit_trace(Path::new("fit"), &json!({})).check(&t).is_ok());
    }

    /// A run that recorded its table's rows is held to that count: a saccade trace cut
    /// after its metric window passes the span check without its experiment file, and
    /// is refused by the recorded count.
    #[test]
    fn recorded_table_rows_are_the_count() {
        let m = json!({"kind": "saccade", "experiment": "/no/such/saccade.toml",
                       "dt_s": 0.0005, "metric_window_ms": [-20.0, 200.0],
                       "table_rows": {"trace.csv": 601}});
        let mut csv = String::from("t_s,h_sim_deg\n");
        for k in 0..=520 {
            csv.push_str(&format!("{:.4},0\n", -0.05 + f64::from(k) * 0.0005));
        }
        let cut = table("t-late-cut.csv", &csv);
        let mut without = m.clone();
        without.as_object_mut().unwrap().remove("table_rows");
        assert!(
            of_experiment(Path::new("run"), "saccade", &without)
                .check(&cut)
                .is_ok()
        );
        let err = of_experiment(Path::new("run"), "saccade", &m)
            .check(&cut)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("t-late-cut.csv has 521 rows where 601 are expected (the table_rows of run/metrics.json)"),
            "{err}"
        );
    }

    /// A saccade trace must step by the run's dt_s over its metric window: a cut one, or
    /// one with a row missing in the middle, is refused.
    #[test]
    fn a_cut_saccade_trace_is_refused() {
        let m = json!({"kind": "saccade", "experiment": "/no/such/saccade.toml",
                       "dt_s": 0.0005, "metric_window_ms": [-20.0, 200.0]});
        let e = of_experiment(Path::new("run"), "saccade", &m);
        let trace = |name: &str, rows: &mut dyn Iterator<Item = i32>| {
            let mut csv = String::from("t_s,h_sim_deg\n");
            for k in rows {
                csv.push_str(&format!("{:.4},0\n", -0.05 + f64::from(k) * 0.0005));
            }
            table(name, &csv)
        };
        assert!(e.check(&trace("t-full.csv", &mut (0..=600))).is_ok());
        let err = e
            .check(&trace("t-cut.csv", &mut (0..98)))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("t-cut.csv: `t_s` runs from -0.05 to -0.0015 where -0.02 to 0.2 is expected (the metric_window_ms of run/metrics.json): a truncated table"),
            "{err}"
        );
        let err = e
            .check(&trace("t-gap.csv", &mut (0..=600).filter(|&k| k != 300)))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("t-gap.csv has 600 rows where")
                && err.contains("makes 601: rows are missing"),
            "{err}"
        );
    }

    /// The experiment file is used only while it has the hash the run recorded.
    #[test]
    fn a_changed_experiment_file_is_not_used() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/experiments");
        let path = root.join("pursuit.toml");
        let hash = sim::provenance::file_hash(&path).unwrap();
        let p = path.display().to_string();
        let m = json!({"experiment": p, "file_hashes": {p.clone(): hash}});
        assert!(recorded_experiment(&m).is_some());
        let m = json!({"experiment": p, "file_hashes": {p: "fnv1a64:0000000000000000"}});
        assert!(recorded_experiment(&m).is_none());
    }
}
