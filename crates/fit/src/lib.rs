//! Parameter identification for the strand EOM simulator (DESIGN §7).
//!
//! Not implemented yet (issue #6): the fitter needs the orbital plant (#4) and the
//! innervation solver with the experiment runners (#5). What exists today is the
//! command-line surface of `fit` (see `src/bin/fit.rs`), which checks that the shipped
//! experiment, model and data files for the requested target load and validate, and
//! then exits with status 2 saying what is missing. No fit result is ever produced by
//! this placeholder.
#![warn(missing_docs)]

use std::path::{Path, PathBuf};

/// Fit targets (DESIGN §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// Pursuit strain (Piccirelli stand-in).
    Pursuit,
    /// The three saccades.
    Saccade,
    /// IR–IO coupling ratio.
    Coupling,
    /// All of the above.
    All,
}

impl Target {
    /// Parses a target name.
    ///
    /// # Errors
    /// A message listing the valid names.
    pub fn parse(s: &str) -> Result<Target, String> {
        match s {
            "pursuit" => Ok(Target::Pursuit),
            "saccade" => Ok(Target::Saccade),
            "coupling" => Ok(Target::Coupling),
            "all" => Ok(Target::All),
            _ => Err(format!(
                "unknown target `{s}`; expected pursuit, saccade, coupling or all"
            )),
        }
    }

    /// Experiment files (relative to `datasets/experiments/`) the target uses.
    pub fn experiments(self) -> &'static [&'static str] {
        match self {
            Target::Pursuit => &["pursuit.toml"],
            Target::Saccade => &["saccade_10.toml", "saccade_20.toml", "saccade_30.toml"],
            Target::Coupling => &["innervation_maps.toml"],
            Target::All => &[
                "pursuit.toml",
                "saccade_10.toml",
                "saccade_20.toml",
                "saccade_30.toml",
                "innervation_maps.toml",
            ],
        }
    }
}

/// Locates `datasets/` from the working directory or the crate's own location.
pub fn datasets_dir() -> PathBuf {
    let here = Path::new("datasets");
    if here.is_dir() {
        return here.to_path_buf();
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets")
}
