//! Parameter identification for the strand EOM simulator (DESIGN §7, issue #6).
//!
//! The simulator is a black box: θ → [`params::apply`] (the only code that edits a model,
//! within bounds held to the model's ranges when the config is read)
//! → `sim` experiments → residuals ([`objective`]). The default optimiser is a bounded
//! Levenberg–Marquardt written as an argmin solver whose box-constrained step is a small
//! clarabel QP ([`lm`]); Nelder–Mead and particle swarm (argmin's, drawing from a seeded
//! xoshiro256++ so a run is reproducible, its swarm evaluated on the fit's thread pool in
//! input order so the thread count does not change it) are the derivative-free
//! alternatives. A run
//! ([`run`]) writes a reproducible run directory with checkpoints, so `--resume` ends at
//! the same θ as an uninterrupted run (a run that fails once it has written one keeps
//! them, to be resumed), and reports standard errors, correlations and
//! poorly determined directions from JᵀJ at the optimum.
//!
//! Not done yet (see the issue note): per-muscle FL scaling (the model file has one shared
//! set).
#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod lm;
pub mod objective;
pub mod params;
pub mod run;

pub use config::{FitConfig, SolverKind, Target};
pub use error::{FitError, Result};

use std::path::{Path, PathBuf};

/// Locates `datasets/` from the working directory or the crate's own location.
pub fn datasets_dir() -> PathBuf {
    let here = Path::new("datasets");
    if here.is_dir() {
        return here.to_path_buf();
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets")
}
