//! The one error type of the `sim` crate (STYLE §6.4).
//!
//! Every variant names *where* the problem is: the file and the row or field for bad
//! input, the step and time for a numerical failure. Nothing in the library panics
//! on bad input; binaries turn these into messages with `anyhow`.
//!
//! A number read from the input is quoted with `{:?}`, Rust's shortest form that reads
//! back to the same value, in exponent form outside about 1e-5..1e16: a mass of 1e308
//! is quoted as `1e308`, where `{}` writes out all 309 digits. (The `fit` crate's
//! messages do the same.)

use std::path::PathBuf;

/// Errors raised by loading, validating, compiling and simulating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A file could not be read or written.
    ///
    /// The message holds the I/O error's text, and the error is not also returned as
    /// `source()`: a printer of the whole chain (anyhow's `{:#}`) would say it twice.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        error: std::io::Error,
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
    /// [`SimError::Io`] naming `path`, for `map_err`.
    pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |error| SimError::Io {
            path: path.to_path_buf(),
            error,
        }
    }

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

    /// The error with `f` applied to the message of a parse or validation error
    /// ([`SimError::Parse`], [`SimError::Invalid`]), to say what the file was read
    /// with (overrides, `--set`); any other error as it is.
    pub fn with_message(self, f: impl FnOnce(String) -> String) -> Self {
        match self {
            SimError::Invalid {
                path,
                field,
                message,
            } => SimError::Invalid {
                path,
                field,
                message: f(message),
            },
            SimError::Parse { path, message } => SimError::Parse {
                path,
                message: f(message),
            },
            e => e,
        }
    }
}

/// Result alias used throughout the crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;

/// Whether any of `values` is non-finite. One pass without an early exit, which the
/// compiler vectorises: x · 0 is ±0.0 (at most the sign bit set) for every finite x and
/// a NaN (its exponent bits set) for an infinity or a NaN, so the bits of x · 0 or-ed
/// over all values have an exponent bit set exactly when one is not finite. That is a
/// multiplication (reading the value itself) and an or per four values, where masking
/// and comparing the exponents of the values took two instructions more. The checks on
/// every step's vectors cost little when all is well.
pub(crate) fn any_non_finite(values: impl IntoIterator<Item = f64>) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    let bits = values
        .into_iter()
        .fold(0u64, |acc, x| acc | (x * 0.0).to_bits());
    bits & EXPONENT != 0
}

/// The position of the first non-finite value of `v`, if any (the fast
/// [`any_non_finite`] pass first, the search only when it finds something).
pub(crate) fn first_non_finite(v: &[f64]) -> Option<usize> {
    if any_non_finite(v.iter().copied()) {
        v.iter().position(|x| !x.is_finite())
    } else {
        None
    }
}

#[cfg(test)]
mod finite_tests {
    use super::*;

    /// The bit test agrees with `is_finite` on the values at its edges, and the position
    /// is the first bad one.
    #[test]
    fn non_finite_values_are_found_and_finite_ones_pass() {
        let finite = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 4.0, // subnormal
            f64::MAX,
            f64::MIN,
            1.0,
            -3.5e-300,
        ];
        assert!(!any_non_finite(finite));
        assert_eq!(first_non_finite(&finite), None);
        for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in [0, 3, finite.len()] {
                let mut v = finite.to_vec();
                v.insert(at, bad);
                v.push(f64::NAN);
                assert!(any_non_finite(v.iter().copied()));
                assert_eq!(first_non_finite(&v), Some(at), "{bad} at {at}");
            }
        }
        assert_eq!(first_non_finite(&[]), None);
    }
}
