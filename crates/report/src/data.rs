//! Reading the run directories' tidy CSV tables with polars (DESIGN §9), behind a small
//! wrapper whose errors name the file and the column.
//!
//! The tables start with `# ` banner lines, which polars skips as comments; empty cells
//! (a failed grid point's numbers) read as NaN.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, anyhow};
use polars::prelude::*;

/// A table read from a run directory.
pub struct Frame {
    path: PathBuf,
    df: DataFrame,
}

impl Frame {
    /// Reads a CSV with a header and `#` comment lines.
    ///
    /// # Errors
    /// Naming the file, if it is missing or not a CSV.
    pub fn read(path: &Path) -> Result<Frame> {
        if !path.is_file() {
            return Err(anyhow!("{} does not exist", path.display()));
        }
        let df = CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(None)
            .with_parse_options(CsvParseOptions::default().with_comment_prefix(Some("#")))
            .try_into_reader_with_file_path(Some(path.to_path_buf()))
            .and_then(|r| r.finish())
            .map_err(|e| anyhow!("{} is not a readable CSV table: {e}", path.display()))?;
        Ok(Frame {
            path: path.to_path_buf(),
            df,
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.df.height()
    }

    /// Whether the table has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Column names, in order.
    pub fn columns(&self) -> Vec<String> {
        self.df
            .get_column_names()
            .iter()
            .map(|c| c.to_string())
            .collect()
    }

    /// Whether the column exists.
    pub fn has(&self, col: &str) -> bool {
        self.df.column(col).is_ok()
    }

    fn column(&self, col: &str) -> Result<&Column> {
        self.df
            .column(col)
            .map_err(|_| anyhow!("{}: no column `{col}`", self.path.display()))
    }

    /// A numeric column; empty cells are NaN.
    ///
    /// # Errors
    /// Naming the file and column, if it is missing or not numeric.
    pub fn f64s(&self, col: &str) -> Result<Vec<f64>> {
        let c = self.column(col)?.cast(&DataType::Float64).map_err(|e| {
            anyhow!(
                "{}: column `{col}` is not numeric: {e}",
                self.path.display()
            )
        })?;
        let ca = c.f64().map_err(|e| {
            anyhow!(
                "{}: column `{col}` is not numeric: {e}",
                self.path.display()
            )
        })?;
        Ok(ca.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
    }

    /// A text column; empty cells are "".
    ///
    /// # Errors
    /// Naming the file and column, if it is missing.
    pub fn strs(&self, col: &str) -> Result<Vec<String>> {
        let c = self
            .column(col)?
            .cast(&DataType::String)
            .map_err(|e| anyhow!("{}: column `{col}`: {e}", self.path.display()))?;
        let ca = c
            .str()
            .map_err(|e| anyhow!("{}: column `{col}`: {e}", self.path.display()))?;
        Ok(ca.iter().map(|v| v.unwrap_or("").to_string()).collect())
    }
}

/// Reads a JSON file.
///
/// # Errors
/// Naming the file.
pub fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{} is missing", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not valid JSON", path.display()))
}
