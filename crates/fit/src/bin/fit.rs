//! `fit`: parameter identification (DESIGN §7). `cargo run -p fit -- --target pursuit`
//! fits the shipped defaults (`datasets/fit/pursuit.toml`) and writes a run directory;
//! see the `fit` crate docs for its contents.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use fit::run::{RunOptions, run};
use fit::{SolverKind, Target, datasets_dir};

#[derive(Parser)]
#[command(
    name = "fit",
    version,
    about = "Fit strand-model parameters to the shipped data"
)]
struct Cli {
    /// pursuit, saccade, coupling or all [default: pursuit, or with --resume the
    /// target the run's manifest records].
    #[arg(long)]
    target: Option<String>,
    /// Fit config (default: datasets/fit/<target>.toml, where datasets/ is ./datasets or,
    /// without one, the source tree's fit was built from: said on stderr, and the config's
    /// absolute path is in the run's manifest.json; or with --resume the run's config, by
    /// the absolute path its manifest records).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run directory (default: runs/<target>-<UTC timestamp>, and runs/latest points to it;
    /// refused with --resume, which continues in the run's own directory).
    #[arg(long, conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Worker threads, 1 to 256 (results do not depend on it).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: u16,
    /// Number of starts, 1 to 1000: the config's defaults plus N-1 Latin-hypercube starts
    /// [default: 1, or with --resume the run's].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_STARTS as i64))]
    starts: Option<u32>,
    /// Evaluation budget, at least 1 (overrides the config): simulator runs, all starts
    /// together. It is checked after each iteration, so a start may end past it by its
    /// start point's Jacobian and the iteration that reaches it (an LM iteration's trial
    /// point and Jacobian: up to 2n + 1 runs for n parameters); the stop says how many ran.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    max_evals: Option<u32>,
    /// lm (default), nelder-mead or particle-swarm (overrides the config; the config's
    /// settings of its own solver that this one does not use, ftol and xtol of lm, are
    /// said on stderr).
    #[arg(long)]
    solver: Option<String>,
    /// Seed of the Latin-hypercube starts [default: 1, or with --resume the run's].
    #[arg(long)]
    seed: Option<u64>,
    /// Continue the run in this directory from its checkpoints, with the config, starts,
    /// seed, solver and budget its manifest records (given, they must be the same), from
    /// any working directory (the manifest names the config and the files by absolute
    /// path).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// No per-iteration log lines.
    #[arg(long)]
    quiet: bool,
    /// Wall-time budget [s], finite and > 0: stop after the iteration that ends past it
    /// (nightly jobs; the result then depends on the machine's speed).
    #[arg(long, value_parser = positive_seconds)]
    max_wall_s: Option<f64>,
}

/// A finite number of seconds > 0.
fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(_) => Err("expected a finite number of seconds > 0".into()),
        Err(e) => Err(format!("`{s}`: {e}")),
    }
}

/// A field of a run directory's `manifest.json` (`config`, `target`, `starts`, ...), for
/// `--resume`.
fn manifest_field(dir: &std::path::Path, key: &str) -> Result<serde_json::Value, String> {
    let path = dir.join("manifest.json");
    let text = sim::table::read_text(&path)
        .map_err(|e| format!("{}: nothing to resume: {e}", path.display()))?;
    let manifest: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| format!("{}: not a manifest: {e}", path.display()))?;
    match &manifest[key] {
        serde_json::Value::Null => Err(format!("{}: no `{key}` recorded", path.display())),
        v => Ok(v.clone()),
    }
}

/// A text field of the manifest.
fn from_manifest(dir: &std::path::Path, key: &str) -> Result<String, String> {
    manifest_field(dir, key)?
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| {
            format!(
                "{}: `{key}` is not text",
                dir.join("manifest.json").display()
            )
        })
}

/// Most starts a run may have (`--starts`, and a resumed run's manifest).
const MAX_STARTS: u64 = 1000;

/// A count of the manifest (`starts`, `seed`) for a resumed run, or `default` for a new one.
fn count_or(
    given: Option<u64>,
    resume: Option<&PathBuf>,
    key: &str,
    default: u64,
) -> Result<u64, String> {
    match (given, resume) {
        (Some(v), _) => Ok(v),
        (None, Some(dir)) => manifest_field(dir, key)?.as_u64().ok_or_else(|| {
            format!(
                "{}: `{key}` is not a count",
                dir.join("manifest.json").display()
            )
        }),
        (None, None) => Ok(default),
    }
}

/// The config a resumed run goes on with when `--config` is not given, the first that is
/// there of: the manifest's `config_path` (absolute, links kept: a run since 2026-12-25
/// resumes from any working directory), its `config` as given where the run started
/// (relative to the working directory, as before), and its canonical `config_absolute`
/// (an older run resumed from another directory; a config reached through a link then
/// names its files from the link's target, and a resume that finds them elsewhere is
/// refused by their hashes).
fn resumed_config(dir: &std::path::Path) -> Result<PathBuf, String> {
    let given = from_manifest(dir, "config")?;
    let recorded = |key: &str| {
        manifest_field(dir, key)
            .ok()
            .and_then(|v| v.as_str().map(PathBuf::from))
    };
    let (path, absolute) = (recorded("config_path"), recorded("config_absolute"));
    let candidates = path
        .iter()
        .cloned()
        .chain([PathBuf::from(&given)])
        .chain(absolute.iter().cloned());
    for c in candidates {
        if c.is_file() {
            return Ok(c);
        }
    }
    let absolute = path.or(absolute).map_or_else(String::new, |a| {
        format!(" (absolute: {}, not there either)", a.display())
    });
    Err(format!(
        "{given}: no such config file here{absolute}; it is the path {} records, as given \
         where the run was started: resume from that directory, or give --config",
        dir.join("manifest.json").display()
    ))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // a resumed run goes on with the target and the config it started with, unless
    // they are given
    let target = match (&cli.target, &cli.resume) {
        (Some(t), _) => Ok(t.clone()),
        (None, Some(dir)) => from_manifest(dir, "target"),
        (None, None) => Ok("pursuit".to_string()),
    };
    let target = match target.and_then(|t| Target::parse(&t).map_err(|e| e.to_string())) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let solver = match cli.solver.as_deref().map(SolverKind::parse).transpose() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let config = match (&cli.config, &cli.resume) {
        (Some(c), _) => c.clone(),
        (None, Some(dir)) => match resumed_config(dir) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        },
        (None, None) => {
            if let Some(note) = fit::datasets_note() {
                eprintln!("fit: {note}");
            }
            datasets_dir()
                .join("fit")
                .join(format!("{}.toml", target.as_str()))
        }
    };
    let (out, default_out) = match (&cli.resume, &cli.out) {
        // (clap refuses --out with --resume)
        (Some(dir), _) => (dir.clone(), false),
        (None, Some(dir)) => (dir.clone(), false),
        (None, None) => (
            PathBuf::from("runs").join(format!(
                "{}-{}",
                target.as_str(),
                sim::provenance::utc_stamp()
            )),
            true,
        ),
    };
    // a resumed run also keeps its starts and seed unless they are given (run.rs refuses
    // different ones, as a different solver or budget)
    // (a manifest's count is held to the option's range: an edited `starts = 0` ran on)
    let counts = count_or(cli.starts.map(u64::from), cli.resume.as_ref(), "starts", 1)
        .and_then(|starts| {
            if (1..=MAX_STARTS).contains(&starts) {
                Ok(starts)
            } else {
                Err(format!(
                    "{}: `starts` = {starts} is outside 1 to {MAX_STARTS} (as --starts)",
                    cli.resume.as_ref().map_or_else(String::new, |d| d
                        .join("manifest.json")
                        .display()
                        .to_string())
                ))
            }
        })
        .and_then(|starts| Ok((starts, count_or(cli.seed, cli.resume.as_ref(), "seed", 1)?)));
    let (starts, seed) = match counts {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let opts = RunOptions {
        config,
        out: out.clone(),
        threads: usize::from(cli.threads),
        starts: starts as usize,
        seed,
        max_evals: cli.max_evals.map(|m| m as usize),
        solver,
        quiet: cli.quiet,
        resume: cli.resume.is_some(),
        command_line: std::env::args().collect::<Vec<_>>().join(" "),
        max_wall_s: cli.max_wall_s,
    };
    // (a config of another target is named as such, before its fields are checked)
    if let Err(e) = fit::FitConfig::load_for(&opts.config, target) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let t0 = std::time::Instant::now();
    match run(&opts) {
        Ok(o) => {
            if default_out {
                let latest = PathBuf::from("runs").join("latest");
                let _ = std::fs::remove_file(&latest);
                #[cfg(unix)]
                let _ = std::os::unix::fs::symlink(out.file_name().unwrap_or_default(), &latest);
            }
            let names: Vec<String> = o.result["parameters"]
                .as_array()
                .map(|ps| {
                    ps.iter()
                        .map(|p| {
                            // no standard error where JᵀJ is singular in the parameter's
                            // direction: say so, with the identifiability flags
                            let se = p["standard_error"]
                                .as_f64()
                                .map_or("n/a".to_string(), |v| format!("{v:.4}"));
                            let flags: Vec<&str> = p["flags"]
                                .as_array()
                                .map(|f| f.iter().filter_map(|v| v.as_str()).collect())
                                .unwrap_or_default();
                            format!(
                                "{} = {:.4} ± {se} {}{}",
                                p["name"].as_str().unwrap_or("?"),
                                p["value"].as_f64().unwrap_or(f64::NAN),
                                p["unit"].as_str().unwrap_or(""),
                                if flags.is_empty() {
                                    String::new()
                                } else {
                                    format!(" [{}]", flags.join("; "))
                                }
                            )
                        })
                        .collect()
                })
                .unwrap_or_default();
            println!(
                "fit --target {}: cost {:.4e} -> {:.4e} in {} iterations, {} evaluations ({} failed), {:.1} s{}; {}",
                target.as_str(),
                o.best.cost_start,
                o.best.cost,
                o.best.iterations,
                o.best.evaluations,
                o.best.failures,
                t0.elapsed().as_secs_f64(),
                // (the counts are the whole run's, the time this command's)
                if cli.resume.is_some() {
                    " this session (the counts are the whole run's)"
                } else {
                    ""
                },
                o.best.termination
            );
            for n in names {
                println!("  {n}");
            }
            println!("wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
