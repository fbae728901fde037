//! `sim`: command-line front end of the simulator.
//!
//! `sim validate <file>` checks a model file (`datasets/orbit/*.toml`) or an
//! experiment file (`datasets/experiments/*.toml`) and prints a one-screen summary, or
//! the error naming the file and field, with a non-zero exit status.
//! `sim generate pursuit|saccade` writes the shipped MODELLED stand-in data;
//! `sim import-digitised` turns WebPlotDigitizer exports into a DIGITISED stretch table.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use sim::experiment::ExperimentDef;
use sim::provenance::RunDir;
use sim::spec::ModelSpec;

#[derive(Parser)]
#[command(
    name = "sim",
    version,
    about = "Strand-based extraocular muscle simulator"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--set`, shared by the commands that read a model.
#[derive(clap::Args, Debug)]
struct ModelSet {
    /// Change a model field, FIELD=VALUE (repeatable): a dotted path of the model file's
    /// keys and a TOML value, e.g. `--set orbital_tissue.k_cubic_gf_mm_per_deg3=0`. A
    /// sourced field keeps its range and source, and the value must lie in the range;
    /// merged after an experiment's own model_overrides; recorded in what the command
    /// writes (metrics.json or summary.json `model_set`, and every table).
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    set: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a model or experiment file and print a summary.
    Validate {
        /// A model file (datasets/orbit/*.toml) or an experiment file (datasets/experiments/*.toml).
        file: PathBuf,
        #[command(flatten)]
        set: ModelSet,
    },
    /// Write the MODELLED stand-in data files (datasets/piccirelli2007, datasets/sylvestre_cullen1999).
    Generate {
        #[command(subcommand)]
        what: Generate,
    },
    /// Run an experiment file; writes its tables and metrics.json into --out.
    Run {
        /// Experiment file (datasets/experiments/*.toml).
        experiment: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Worker threads for the grid experiments' gazes (maps, SOP), 1 to 256; each
        /// simulation runs on one thread and the results do not depend on it.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=256))]
        threads: u16,
        #[command(flatten)]
        set: ModelSet,
    },
    /// Simulate the plant with prescribed activations; writes trajectory.csv and summary.json.
    Simulate {
        /// Model file.
        #[arg(long)]
        model: PathBuf,
        /// Activations: a CSV with t_s and one column per muscle (LR, MR, SR, IR, SO, IO),
        /// linear in time between its rows and held at its first and last row before and
        /// after them, or `primary` for the model's primary-position activations.
        #[arg(long)]
        activations: String,
        /// Simulated time [s].
        #[arg(long)]
        duration: f64,
        /// Time step [s], at most the 1 ms the plant is validated at (larger steps gave
        /// wrong forces).
        #[arg(long, default_value_t = 1e-3)]
        dt: f64,
        /// Record every N steps.
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        set: ModelSet,
    },
    /// Build a DIGITISED stretch.csv from WebPlotDigitizer CSV exports listed in a manifest.
    ImportDigitised {
        /// Manifest TOML (x_unit, optional frames_s, one [[curve]] per muscle and segment
        /// with its mean/upper/lower WebPlotDigitizer files and the figure it was read from).
        manifest: PathBuf,
        /// Output stretch table (same format as datasets/piccirelli2007/stretch.csv).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum Generate {
    /// Pursuit protocol.csv and the MODELLED stretch.csv stand-in.
    Pursuit {
        /// Model file giving the globe radius and the LR/MR belly and tendon lengths (the
        /// stand-in's segments are thirds of their sum).
        #[arg(long)]
        model: PathBuf,
        /// Output folder (protocol.csv and stretch.csv are written there, atomically).
        #[arg(long)]
        out_dir: PathBuf,
    },
    /// A MODELLED desired saccade trace (Dai et al. 2016 waveform) with the ABN firing rate.
    Saccade {
        /// Amplitude of the abducting saccade [deg].
        #[arg(long)]
        amplitude_deg: f64,
        /// Elevation held during the saccade [deg].
        #[arg(long, default_value_t = 20.0)]
        elevation_deg: f64,
        /// Waveform peak-velocity parameter eta [deg/s].
        #[arg(long, default_value_t = sim::waveform::DAI_ETA_DEG_S)]
        eta_deg_s: f64,
        /// Waveform curvature parameter c [deg].
        #[arg(long, default_value_t = sim::waveform::DAI_C_DEG)]
        c_deg: f64,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Runs `run` into the output directory `out`, made first: an `--out` that exists and
/// is not a directory, or cannot be made, is refused before anything runs (the writes at
/// the end failed, after the whole simulation). A directory made here for a run that
/// failed is removed again with what the run wrote into it (a full disk left a
/// trajectory without its summary). A run that fails in a directory that holds an
/// earlier run (the same run, the only one the command writes over) leaves that run's
/// files as they were, and its error says so: they are not this command's result (the
/// error alone left a folder that looked like it). A `sim run` that succeeds there
/// removes the earlier run's report (`report/`, a folder, not a link, holding a report's
/// index.html and figures.json), which no longer describes the directory, and says so;
/// if it cannot, it says that instead, and the run still succeeds.
fn into_out_dir(out: &Path, run: impl FnOnce() -> Result<()>) -> Result<()> {
    // (the folders making `out` creates, its new parents too, go again on a failure)
    let made = sim::provenance::first_missing(out);
    let created = sim::provenance::prepare_out_dir(out)?;
    let held = (!created).then(|| sim::provenance::run_dir(out)).flatten();
    let result = run();
    if result.is_err()
        && let Some(top) = &made
    {
        let _ = std::fs::remove_dir_all(top);
    }
    // (not when the error is `--out` refusing the directory: it says what it holds)
    let refused = |e: &anyhow::Error| matches!(e.downcast_ref::<sim::error::SimError>(), Some(sim::error::SimError::Invalid { field, .. }) if field == "--out");
    match (result, held) {
        // a run written over an earlier one: the earlier one's report no longer
        // describes the directory (it named the other model, beside this run's metrics)
        // (only a `sim run` folder: `report` writes none for `sim simulate`, so a report/
        // there is the user's; a link is not followed; the run's result stands whatever
        // the removal does: the folder is moved aside first, then removed)
        (Ok(()), Some(RunDir::Experiment { .. })) => {
            let report = out.join("report");
            let is_report = std::fs::symlink_metadata(&report).is_ok_and(|m| m.is_dir())
                && report.join("index.html").is_file()
                && report.join("figures.json").is_file();
            if is_report {
                let aside = out.join(format!(".report-old-{}", std::process::id()));
                match std::fs::rename(&report, &aside) {
                    Ok(()) => {
                        let _ = std::fs::remove_dir_all(&aside);
                        eprintln!(
                            "note: removed {}, the report of the run written over; run \
                             `report {}` again",
                            report.display(),
                            out.display()
                        );
                    }
                    Err(e) => eprintln!(
                        "warning: {} is the report of the run written over, and could not \
                         be moved away ({e}): remove it, then run `report {}` again",
                        report.display(),
                        out.display()
                    ),
                }
            }
            Ok(())
        }
        (Err(e), Some(held))
            if !refused(&e) && sim::provenance::run_dir(out).as_ref() == Some(&held) =>
        {
            Err(anyhow::anyhow!(
                "{e:#}\nnote: {} still holds {held} from before, unchanged: not a result of \
                 this command",
                out.display()
            ))
        }
        (result, _) => result,
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Validate { file, set } => validate(&file, &set.set),
        Command::Generate { what } => generate(what),
        Command::ImportDigitised { manifest, out } => import_digitised(&manifest, &out),
        Command::Run {
            experiment,
            out,
            threads,
            set,
        } => into_out_dir(&out, || {
            run_experiment(&experiment, &out, usize::from(threads), &set.set)
        }),
        Command::Simulate {
            model,
            activations,
            duration,
            dt,
            every,
            out,
            set,
        } => into_out_dir(&out, || {
            simulate(&model, &activations, duration, dt, every, &out, &set.set)
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `r`, saying that the model was changed by `set` if it was: an error of building the
/// changed model (a strand that cannot carry its tension, say) names no field of it.
fn with_set<T, E>(r: std::result::Result<T, E>, set: &[String]) -> Result<T>
where
    anyhow::Error: From<E>,
{
    r.map_err(|e| {
        let e = anyhow::Error::from(e);
        match sim::provenance::set_said(set) {
            Some(said) => e.context(format!("the {said}")),
            None => e,
        }
    })
}

/// The kinds of TOML file the commands read, told apart by their top-level keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FileKind {
    Model,
    Experiment,
}

impl FileKind {
    /// The kind of the TOML `table`, if it is one of them.
    fn of(table: &toml::Table) -> Option<FileKind> {
        if table.contains_key("experiment") {
            Some(FileKind::Experiment)
        } else if table.contains_key("meta") || table.contains_key("muscle") {
            // (either: a model file cut short is named by its missing tables)
            Some(FileKind::Model)
        } else {
            None
        }
    }

    /// The kind of the file at `path`, if it reads as TOML of one of them.
    fn of_file(path: &Path) -> Option<FileKind> {
        let text = sim::table::read_text(path).ok()?;
        FileKind::of(&toml::from_str(&text).ok()?)
    }
}

/// `load(path)`, whose error, where `path` is a file of the `other` kind, also says that
/// `what` takes the `expected` kind (a model file given to `sim run` was reported as an
/// experiment file with unknown fields).
fn load_kind<T>(
    path: &Path,
    expected: FileKind,
    what: &str,
    load: impl FnOnce(&Path) -> sim::Result<T>,
) -> Result<T> {
    load(path).map_err(|e| {
        let e = anyhow::Error::from(e);
        match FileKind::of_file(path) {
            Some(kind) if kind != expected => {
                let (is, takes) = match kind {
                    FileKind::Model => {
                        ("a model file", "an experiment file (datasets/experiments/)")
                    }
                    FileKind::Experiment => {
                        ("an experiment file", "a model file (datasets/orbit/)")
                    }
                };
                e.context(format!("{}: is {is}; {what} takes {takes}", path.display()))
            }
            _ => e,
        }
    })
}

/// What kind of file this is, from its top-level keys.
fn validate(path: &Path, set: &[String]) -> Result<()> {
    let text =
        sim::table::read_text(path).with_context(|| format!("cannot read {}", path.display()))?;
    let table: toml::Table =
        toml::from_str(&text).with_context(|| format!("{} is not valid TOML", path.display()))?;
    let kind = FileKind::of(&table);
    if kind == Some(FileKind::Experiment) {
        let mut def = ExperimentDef::parse(path, &text)?;
        def.set_model_fields(set)?;
        let model = def.model_spec()?;
        print!(
            "{}",
            with_set(sim::validate::experiment_summary(&def, &model), set)?
        );
    } else if kind == Some(FileKind::Model) {
        let spec = ModelSpec::load_with_set(path, set)?;
        print!("{}", with_set(sim::validate::model_summary(&spec), set)?);
    } else {
        bail!(
            "{}: neither a model file ([meta] and [muscle.*]) nor an experiment file ([experiment])",
            path.display()
        );
    }
    if let Some(said) = sim::provenance::set_said(set) {
        println!("{said}");
    }
    println!("ok");
    Ok(())
}

fn generate(what: Generate) -> Result<()> {
    match what {
        Generate::Pursuit { model, out_dir } => {
            let spec = load_kind(&model, FileKind::Model, "--model", ModelSpec::load)?;
            let protocol = sim::waveform::PursuitProtocol::default();
            let protocol_path = out_dir.join("protocol.csv");
            let stretch_path = out_dir.join("stretch.csv");
            let protocol_csv = sim::generate::pursuit_protocol_csv(&protocol);
            let stretch_csv = sim::generate::pursuit_standin(&spec, &protocol)?.csv_text();
            // the pair together: a full disk leaves both as they were (the protocol was
            // replaced without its stretch table)
            sim::table::write_all_atomic(&[
                (&protocol_path, protocol_csv.as_bytes()),
                (&stretch_path, stretch_csv.as_bytes()),
            ])?;
            println!(
                "wrote {} and {} (MODELLED stand-in)",
                protocol_path.display(),
                stretch_path.display()
            );
        }
        Generate::Saccade {
            amplitude_deg,
            elevation_deg,
            eta_deg_s,
            c_deg,
            out,
        } => {
            // the waveform's errors name its fields: here they are options
            let as_option = |e: sim::SimError| match e {
                sim::SimError::Invalid { field, message, .. } => {
                    let option = match field.as_str() {
                        "amplitude_deg" => "--amplitude-deg",
                        "eta_deg_s" => "--eta-deg-s",
                        "c_deg" => "--c-deg",
                        "elevation_deg" => "--elevation-deg",
                        _ => "--amplitude-deg, --eta-deg-s, --c-deg",
                    };
                    anyhow::anyhow!("{option}: {message}")
                }
                e => e.into(),
            };
            let waveform = sim::waveform::DaiSaccade::new(amplitude_deg, eta_deg_s, c_deg, 0.0)
                .map_err(as_option)?;
            let spec = sim::generate::SaccadeTraceSpec {
                waveform,
                elevation_deg,
                threshold_deg_s: sim::waveform::SACCADE_THRESHOLD_DEG_S,
                t_start_ms: -50.0,
                t_end_ms: 250.0,
                dt_ms: 1.0,
                abn: sim::firing_rate::AbnModel::WEI2010,
            };
            let csv = sim::generate::saccade_trace_csv(&spec).map_err(as_option)?;
            sim::table::write_atomic(&out, csv.as_bytes())?;
            println!("wrote {} (MODELLED)", out.display());
        }
    }
    Ok(())
}

fn import_digitised(manifest: &Path, out: &Path) -> Result<()> {
    let sim::stretch::DigitisedImport { table, clamped } =
        sim::stretch::import_digitised(manifest)?;
    // (`--out` naming one of the exports replaced it with the table)
    if sim::provenance::was_read(out) {
        bail!(
            "--out {}: is one of the files this import read; write the table elsewhere",
            out.display()
        );
    }
    let mut banner = vec![
        "DIGITISED pursuit stretch ratios (mean = mean curve, sd = half the band width) read with WebPlotDigitizer".to_string(),
        format!("manifest: {}", manifest.display()),
        "generator: sim import-digitised (sim::stretch::import_digitised)".to_string(),
    ];
    // a frame beyond a curve's digitised range takes its end value: said where the
    // table is read and on the terminal, not only in the docs
    for note in &clamped {
        eprintln!("note: {note}");
        banner.push(format!("end value: {note}"));
    }
    table.write(out, &banner)?;
    println!(
        "wrote {} ({} rows, DIGITISED{})",
        out.display(),
        table.len(),
        if clamped.is_empty() {
            String::new()
        } else {
            let n = clamped.len();
            let values = if n == 1 { "value" } else { "values" };
            format!("; {n} {values} from a curve's end, listed above")
        }
    );
    Ok(())
}

fn simulate(
    model: &Path,
    activations: &str,
    duration: f64,
    dt: f64,
    every: usize,
    out: &Path,
    set: &[String],
) -> Result<()> {
    sim::provenance::check_out_dir(out, |held| *held == RunDir::Simulate)?;
    let spec = load_kind(model, FileKind::Model, "--model", |p| {
        ModelSpec::load_with_set(p, set)
    })?;
    let m = with_set(sim::model::Model::compile(&spec), set)?
        .with_time_step(dt)
        .with_context(|| format!("--dt {dt}"))?;
    if every == 0 {
        bail!("--every 0: record every N >= 1 steps");
    }
    let schedule = if activations == "primary" {
        sim::simulate::ActivationSchedule::constant(m.primary_activation)
    } else {
        // (the hint only where the file is not there: a mistyped `primary`, say; a bad
        // cell of a file that exists is named by the file's own error)
        let path = Path::new(activations);
        let loaded = sim::simulate::ActivationSchedule::load(path);
        if path.exists() {
            loaded?
        } else {
            loaded.with_context(|| {
                format!("--activations: `{activations}` is not `primary`, so it must be a CSV file")
            })?
        }
    };
    let traj = sim::simulate::simulate(&m, &schedule, duration, every)?;
    let implausible = traj.implausible_forces(&m);
    // the table says what it rests on, as sim run's tables do
    let fitted = spec.fitted_fields();
    let csv = sim::table::with_comment_line(
        &traj.csv,
        &sim::provenance::inputs_line(m.curves_source(), fitted.len(), set),
    );
    let summary = serde_json::json!({
        "model": sim::provenance::absolute(model).display().to_string(),
        "activations": activations,
        "dt_s": dt,
        "duration_s": duration,
        "steps": traj.steps,
        "wall_time_s": traj.wall_s,
        "steps_per_second": traj.steps as f64 / traj.wall_s.max(1e-12),
        "max_violation_mm": traj.max_violation * 1e3,
        "pulley_travel_mm": traj.pulley_travel.to_json(),
        "pulleys_beyond_travel": traj.pulley_travel.beyond(),
        "primary_activation": m.primary_activation,
        // (the curves are an input of every run, MODELLED as shipped: said as the
        // experiments' metrics say it)
        "curves": m
            .curves_source()
            .map(|c| sim::provenance::absolute(&c.path).display().to_string()),
        "curves_status": m.curves_source().map_or("none", |c| c.status.as_str()),
        "model_fitted": sim::experiment::runner::model_fitted_json(&fitted),
        // (the fields --set changed: the model file does not hold them)
        "model_set": set,
        "max_force_gf": sim::spec::MuscleName::ALL
            .iter()
            .zip(&traj.max_force)
            .map(|(n, f)| (n.to_string(), serde_json::json!(sim::units::GF.from_si(*f))))
            .collect::<serde_json::Map<_, _>>(),
        "implausible_forces": implausible
            .iter()
            .map(|(n, ..)| n.to_string())
            .collect::<Vec<_>>(),
        "code_version": env!("CARGO_PKG_VERSION"),
    });
    // summary.json last: its presence marks a complete run directory
    sim::table::write_run_files(
        out,
        &[("trajectory.csv", csv.as_bytes())],
        (
            "summary.json",
            serde_json::to_string_pretty(&summary)?.as_bytes(),
        ),
    )?;
    println!(
        "wrote {} and {} ({} steps, {:.0} steps/s)",
        out.join("trajectory.csv").display(),
        out.join("summary.json").display(),
        traj.steps,
        traj.steps as f64 / traj.wall_s.max(1e-12)
    );
    if let Some(w) = traj.pulley_travel.warning(&out.join("summary.json")) {
        eprintln!("{w}");
    }
    for (muscle, f, f_max) in implausible {
        eprintln!(
            "warning: the {muscle}'s force reached {:.0} gf, {:.0} times its F_max ({:.0} gf; \
             implausible_forces in {}): activations that jump between 0 and 1 every step or two \
             are not resolved by the step (smooth the schedule, or take a smaller --dt)",
            sim::units::GF.from_si(f),
            f / f_max,
            sim::units::GF.from_si(f_max),
            out.join("summary.json").display()
        );
    }
    Ok(())
}

fn run_experiment(path: &Path, out: &Path, threads: usize, set: &[String]) -> Result<()> {
    use sim::experiment::runner;
    let mut def = load_kind(path, FileKind::Experiment, "sim run", ExperimentDef::load)?;
    def.set_model_fields(set)?;
    sim::provenance::check_out_dir(
        out,
        |held| matches!(held, RunDir::Experiment { name, .. } if *name == def.name),
    )?;
    let model = with_set(runner::compile_model(&def), set)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| anyhow::anyhow!("--threads {threads}: {e}"))?;
    let t0 = std::time::Instant::now();
    let output = pool.install(|| runner::run(&model, &def))?;
    let wall = t0.elapsed().as_secs_f64();
    let mut extra = serde_json::Map::new();
    extra.insert("threads".into(), serde_json::json!(threads));
    runner::write_annotated(out, &def, &output, wall, &extra, None)?;
    // a grid with points that are not `ok` says so here too, not only in its files
    let not_ok = output.metrics.get("failed_points").and_then(|v| v.as_u64());
    println!(
        "wrote {} ({} tables, data status {}, curves {}{}{}) in {wall:.1} s",
        out.display(),
        output.tables.len(),
        output.data_status,
        output.curves.as_ref().map_or("none", |c| c.status.as_str()),
        sim::provenance::set_said(set).map_or_else(String::new, |s| format!(", {s}")),
        match not_ok {
            Some(n) if n > 0 => format!("; {n} grid points not ok: see their status"),
            _ => String::new(),
        }
    );
    // and a saccade that did not reach its target (the RMSEs alone said it)
    if let Some(e) = output.metrics.get("end_error_deg").and_then(|v| v.as_f64())
        && e > sim::experiment::saccade::END_ERROR_WARNING_DEG
    {
        eprintln!(
            "warning: the eye ended {e:.2} deg from the desired position at the end of the \
             metric window (end_error_deg in {}): the saccade did not reach its target",
            out.join("metrics.json").display()
        );
    }
    // and so does a pulley that left the model's travel limits (not enforced)
    let beyond: Vec<&str> = output
        .metrics
        .get("pulleys_beyond_travel")
        .and_then(|v| v.as_array())
        .map(|a| a.iter().filter_map(|m| m.as_str()).collect())
        .unwrap_or_default();
    if let Some(w) = sim::pulley_travel::warning(&beyond, &out.join("metrics.json")) {
        eprintln!("{w}");
    }
    Ok(())
}
