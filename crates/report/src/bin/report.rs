//! `report <run dir>`: figures and `report/index.html` for a `sim run` or `fit` directory.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

#[derive(Parser)]
#[command(
    name = "report",
    version,
    about = "Figures and an HTML report for a run directory"
)]
struct Cli {
    /// A `sim run --out` or `fit --out` directory.
    run_dir: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match report::render(&cli.run_dir) {
        Ok(r) => {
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
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
