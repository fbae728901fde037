//! Strand-based dynamic simulator of the six extraocular muscles.
//!
//! Reproduces and extends Wei, Sueda & Pai (2010), "Physically-based modeling and
//! simulation of extraocular muscles", Prog Biophys Mol Biol 103:273-283.
//!
//! # Map
//! - Edges: [`units`] (the only unit conversions, DESIGN §1), [`table`] (strict CSV
//!   reading, atomic writing), [`spec`] (the serde mirror of `datasets/orbit/*.toml`),
//!   [`experiment`] (experiment definitions, `datasets/experiments/*.toml`),
//!   [`validate`] (the summaries printed by `sim validate`).
//! - Coordinates: [`frame`] (Fick and Listing angles, Listing's law).
//! - Bodies: [`globe`] (rigid globe, orbital tissue suspension, Rodrigues update).
//! - Errors: [`error::SimError`], one enum for the crate.
#![warn(missing_docs)]

pub mod error;
pub mod experiment;
pub mod frame;
pub mod globe;
pub mod spec;
pub mod table;
pub mod units;
pub mod validate;

pub use error::{Result, SimError};
