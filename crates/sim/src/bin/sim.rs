//! `sim`: command-line front end of the simulator.
//!
//! `sim validate <file>` checks a model file (`datasets/orbit/*.toml`) or an
//! experiment file (`datasets/experiments/*.toml`) and prints a one-screen summary, or
//! the error naming the file and field, with a non-zero exit status.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use sim::experiment::ExperimentDef;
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

#[derive(Subcommand)]
enum Command {
    /// Validate a model or experiment file and print a summary.
    Validate {
        /// A model file (datasets/orbit/*.toml) or an experiment file (datasets/experiments/*.toml).
        file: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Validate { file } => validate(&file),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// What kind of file this is, from its top-level keys.
fn validate(path: &Path) -> Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let table: toml::Table =
        toml::from_str(&text).with_context(|| format!("{} is not valid TOML", path.display()))?;
    if table.contains_key("experiment") {
        let def = ExperimentDef::parse(path, &text)?;
        let model = ModelSpec::load(&def.model_path())?;
        print!("{}", sim::validate::experiment_summary(&def, &model)?);
    } else if table.contains_key("meta") && table.contains_key("muscle") {
        let spec = ModelSpec::parse(path, &text)?;
        print!("{}", sim::validate::model_summary(&spec)?);
    } else {
        bail!(
            "{}: neither a model file ([meta] and [muscle.*]) nor an experiment file ([experiment])",
            path.display()
        );
    }
    println!("ok");
    Ok(())
}
