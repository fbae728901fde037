//! `fit`: parameter identification (issue #6; not implemented yet).
//!
//! Today this checks that the target's shipped experiment, model and data files load
//! and validate, then exits with status 2 and says which issues the fit waits for.

use std::process::ExitCode;

use clap::Parser;
use fit::{Target, datasets_dir};
use sim::experiment::ExperimentDef;
use sim::spec::ModelSpec;

#[derive(Parser)]
#[command(
    name = "fit",
    version,
    about = "Fit strand-model parameters to the shipped data"
)]
struct Cli {
    /// pursuit, saccade, coupling or all.
    #[arg(long, default_value = "pursuit")]
    target: String,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let target = match Target::parse(&cli.target) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let dir = datasets_dir().join("experiments");
    for name in target.experiments() {
        let path = dir.join(name);
        let checked = ExperimentDef::load(&path)
            .and_then(|d| ModelSpec::load(&d.model_path()).map(|m| (d, m)));
        match checked {
            Ok((d, m)) => eprintln!(
                "ok: {} (model `{}`, data {:?})",
                path.display(),
                m.meta.name,
                d.data_path()
            ),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    eprintln!(
        "fit --target {}: NOT IMPLEMENTED YET. The inputs above validate, but the fitter needs the \
         orbital plant (issue #4), the innervation solver and experiment runners (#5) and the \
         fitter itself (#6). No result was written.",
        cli.target
    );
    ExitCode::from(2)
}
