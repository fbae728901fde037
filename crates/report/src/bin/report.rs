//! `report <run dir>`: figures and `report/index.html` for a `sim run` or `fit` directory.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

#[derive(Parser)]
#[command(
    name = "report",
    version,
    about = "Figures and an HTML report for a run directory",
    after_help = "The paper's published values are read from ./datasets/wei2010/benchmarks.csv; \
        without ./datasets in the working directory, from the source tree's datasets/ that \
        report was built from (said on stderr, and named on the page)."
)]
struct Cli {
    /// A `sim run --out` or `fit --out` directory.
    run_dir: PathBuf,
    /// Also print a one-line comparison of the scores (fit cost, error metrics) with this
    /// earlier run directory (the nightly job's regression check). Its record must read
    /// (metrics.json with its kind, or a fit's result.json): a damaged one is an error,
    /// before anything is written.
    #[arg(long)]
    compare_with: Option<PathBuf>,
    /// Print the one-line score summary even without an earlier run.
    #[arg(long)]
    summary: bool,
    /// Relative worsening of a score that counts as a regression (finite, >= 0).
    #[arg(long, default_value_t = 0.05, value_parser = relative_tolerance)]
    tolerance: f64,
}

/// A finite number >= 0.
fn relative_tolerance(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(_) => Err("expected a finite relative worsening >= 0".into()),
        Err(e) => Err(format!("`{s}`: {e}")),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // (a mistyped or damaged earlier run is refused before anything is written: it was
    // compared as "an unknown run" and the nightly check passed)
    if let Some(prev) = &cli.compare_with
        && let Err(e) = report::check_run_dir(prev)
    {
        eprintln!("error: --compare-with: {e:#}");
        return ExitCode::FAILURE;
    }
    if let Some(note) = report::datasets_note() {
        eprintln!("report: {note}");
    }
    match report::render(&cli.run_dir) {
        Ok(r) => {
            for p in &r.problems {
                eprintln!("report: could not draw {p}");
            }
            println!(
                "wrote {} ({} figures{})",
                r.index.display(),
                r.figures.len(),
                if r.problems.is_empty() {
                    String::new()
                } else {
                    format!(", {} parts not drawn: see the page", r.problems.len())
                }
            );
            if cli.summary || cli.compare_with.is_some() {
                match report::compare(&cli.run_dir, cli.compare_with.as_deref(), cli.tolerance) {
                    Ok(c) => println!("{}", c.line),
                    Err(e) => {
                        eprintln!("error: comparison failed: {e:#}");
                        return ExitCode::FAILURE;
                    }
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
