//! Errors of the fitter: one enum, each variant naming the file, field or stage.

use std::path::PathBuf;

/// A fitter error.
///
/// Non-exhaustive, as `sim::SimError` is: a later release may name a new kind of
/// failure, so a caller outside this crate matches with a `_` arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FitError {
    /// A bad fit config entry.
    #[error("fit config: `{field}`: {message}")]
    Config {
        /// The field (e.g. `parameter[2] (tendon_stiffnes)`).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A bad command-line option (or one that does not fit the config).
    #[error("{option}: {message}")]
    Option {
        /// The option, e.g. `--starts`.
        option: String,
        /// What is wrong.
        message: String,
    },
    /// A file that cannot be read or parsed.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The simulator refused a model or failed.
    #[error(transparent)]
    Sim(#[from] sim::SimError),
    /// One part of the objective (an experiment, or the coupling fixations) failed.
    #[error("{part}: {source}")]
    Part {
        /// The part: the experiment's name, or `coupling`.
        part: String,
        /// What went wrong in it.
        source: Box<FitError>,
    },
    /// The optimiser could not proceed (e.g. no successful evaluation).
    #[error("optimiser: {0}")]
    Solver(String),
    /// A config of another target than the one asked for (`--target`).
    #[error(
        "{} is a `{}` config, but --target is `{}`",
        path.display(),
        config.as_str(),
        given.as_str()
    )]
    TargetMismatch {
        /// The config file.
        path: PathBuf,
        /// The config's `target`.
        config: crate::config::Target,
        /// The target asked for.
        given: crate::config::Target,
    },
    /// A run that failed after it had written resumable state (its manifest and
    /// checkpoints), which the run directory keeps.
    #[error(
        "{source}; the run's manifest and checkpoints are kept: the run can be resumed with \
         --resume {}",
        dir.display()
    )]
    Resumable {
        /// The run directory.
        dir: PathBuf,
        /// Why the run failed.
        source: Box<FitError>,
    },
}

/// Result alias.
pub type Result<T> = std::result::Result<T, FitError>;

impl FitError {
    /// This error as one of the config file at `path`: a [`FitError::Config`] becomes a
    /// [`FitError::File`] naming the file and the field (`<path>: field `x`: ...`), so
    /// that a message says which config is wrong; any other error is returned as it is.
    pub fn in_config(self, path: &std::path::Path) -> Self {
        match self {
            FitError::Config { field, message } => FitError::File {
                path: path.to_path_buf(),
                message: format!("field `{field}`: {message}"),
            },
            other => other,
        }
    }

    /// A file error.
    pub fn file(path: &std::path::Path, message: impl Into<String>) -> Self {
        FitError::File {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
