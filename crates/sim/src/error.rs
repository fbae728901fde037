//! The one error type of the `sim` crate (STYLE §6.4).
//!
//! Every variant names *where* the problem is: the file and the row or field for bad
//! input, the step and time for a numerical failure. Nothing in the library panics
//! on bad input; binaries turn these into messages with `anyhow`.

use std::path::PathBuf;

/// Errors raised by loading, validating, compiling and simulating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A TOML file did not parse or did not match the expected schema.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said, including line and column when known.
        message: String,
    },
    /// A value in an input file is invalid (NaN, negative length, min > max, ...).
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// The file (or `<memory>` for specs built in code).
        path: PathBuf,
        /// Dotted path of the field, e.g. `muscle.LR.belly_length_mm.value`.
        field: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A CSV file is missing a column, has an extra one, or has a bad cell.
    #[error("{path}: {location}: {message}")]
    Table {
        /// The file.
        path: PathBuf,
        /// `header`, `row N` (1-based data row) or `row N, column C`.
        location: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A model-level inconsistency found while building a strand or a model.
    #[error("{what}: {message}")]
    Model {
        /// The strand, muscle or constraint concerned.
        what: String,
        /// What is wrong.
        message: String,
    },
    /// A numerical failure during simulation or a static solve.
    #[error("step {step} (t = {t_s:.6} s): {what}: {message}")]
    Numerical {
        /// Step index (0-based).
        step: usize,
        /// Simulated time at the failing step \[s\].
        t_s: f64,
        /// The strand, muscle or constraint with the worst value.
        what: String,
        /// What failed.
        message: String,
    },
}

impl SimError {
    /// Shorthand for [`SimError::Invalid`].
    pub fn invalid(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        SimError::Invalid {
            path: path.into(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// Shorthand for [`SimError::Model`].
    pub fn model(what: impl Into<String>, message: impl Into<String>) -> Self {
        SimError::Model {
            what: what.into(),
            message: message.into(),
        }
    }
}

/// Result alias used throughout the crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;
