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
//! The default config is `datasets/fit/<target>.toml`, where `datasets/` is `./datasets`
//! or, without one, the source tree's `fit` was built from, which it then says on stderr
//! ([`datasets_dir`]). A config gives only the settings its target and solver use
//! ([`config`]).
//!
//! The force–length curves can be scaled for all muscles at once (`fl_*_scale`) and per
//! muscle (`fl_*_factor.<M>`, on top of the shared scale), and the tendon modulus
//! likewise ([`params`]).
#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod lm;
pub mod objective;
pub mod params;
pub mod run;

pub use config::{FitConfig, SolverKind, Target};
pub use error::{FitError, Result};

use std::path::PathBuf;

/// The `datasets/` folder `fit` takes its default config from
/// (`datasets/fit/<target>.toml`): `./datasets` when the working directory has one,
/// otherwise the source tree's that this binary was built from, by its absolute path
/// (compiled in), so that `cargo test`, whose working directory is the crate's, and
/// `fit` run from another folder still find the shipped configs. That second case is
/// said once on stderr ([`datasets_note`]: it fitted the source tree's data without a
/// word) and, as the config's absolute path, in the run's `manifest.json`
/// (`config_absolute`). `--config` gives any other config; its paths are relative to it.
pub fn datasets_dir() -> PathBuf {
    sim::provenance::datasets_dir()
}

/// What `fit` says on stderr when it takes its default config from the source tree's
/// `datasets/` ([`datasets_dir`]): which folder that is; `None` with `./datasets`.
pub fn datasets_note() -> Option<String> {
    sim::provenance::datasets_fallback().map(|d| {
        format!(
            "no ./datasets here: using {} (the source tree fit was built from)",
            d.display()
        )
    })
}
