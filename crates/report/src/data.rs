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
    /// Reads a CSV with a header and `#` comment lines (the file is read once: the text
    /// checked is the text parsed).
    ///
    /// Every row must have the header's number of cells and the table at least one row:
    /// an empty cell reads as NaN (a failed grid point), but a short row or a table cut
    /// after its header is a damaged file, which polars would read as NaN too (and the
    /// figure be drawn from it).
    ///
    /// # Errors
    /// Naming the file, if it is missing, not a CSV, has no rows, or has a row (named by
    /// its line) with another number of cells than its header.
    pub fn read(path: &Path) -> Result<Frame> {
        if !path.is_file() {
            return Err(anyhow!("{} does not exist", path.display()));
        }
        let text = sim::table::read_text(path)
            .map_err(|e| anyhow!("{} cannot be read: {e}", path.display()))?;
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Err(anyhow!("{} has no header", path.display()));
        };
        let width = cells(header);
        let mut rows = 0;
        for (i, line) in lines {
            let n = cells(line);
            if n != width {
                return Err(anyhow!(
                    "{}: line {} has {n} cells, the header {width} (a truncated or damaged table)",
                    path.display(),
                    i + 1
                ));
            }
            rows += 1;
        }
        if rows == 0 {
            return Err(anyhow!("{} has a header and no rows", path.display()));
        }
        let df = CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(None)
            .with_parse_options(CsvParseOptions::default().with_comment_prefix(Some("#")))
            // (the text checked above, not the file read a second time)
            .into_reader_with_file_handle(std::io::Cursor::new(text.into_bytes()))
            .finish()
            .map_err(|e| anyhow!("{} is not a readable CSV table: {e}", path.display()))?;
        // (a line of blanks passes the cell count above as no line at all, and polars
        // reads it as a row of NaN)
        if df.height() != rows {
            return Err(anyhow!(
                "{} has {} rows where its text has {rows} (a line of blanks, or a damaged table)",
                path.display(),
                df.height()
            ));
        }
        Ok(Frame {
            path: path.to_path_buf(),
            df,
        })
    }

    /// The file it was read from.
    pub fn path(&self) -> &Path {
        &self.path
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

    /// A numeric column; empty cells are NaN (the runs write an empty cell where they
    /// have no number, e.g. a failed grid point's).
    ///
    /// # Errors
    /// Naming the file and column, if it is missing or not numeric; naming the row too
    /// for a cell that is not a number (`abc`) or an explicit non-finite one (`NaN`,
    /// `inf`): the cast read both as NaN, and the figure drew a dip where the damage was.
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
        let raw = self.strs(col)?;
        ca.iter()
            .zip(&raw)
            .enumerate()
            .map(|(i, (v, text))| match v {
                _ if text.trim().is_empty() => Ok(f64::NAN),
                Some(x) if x.is_finite() => Ok(x),
                _ => Err(anyhow!(
                    "{}: row {}, column `{col}`: `{text}` is not a finite number (a run \
                     writes an empty cell where it has none: a damaged table)",
                    self.path.display(),
                    i + 1
                )),
            })
            .collect()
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

/// The number of cells of a CSV line: its commas outside double quotes, plus one.
fn cells(line: &str) -> usize {
    let mut quoted = false;
    1 + line
        .chars()
        .filter(|&c| {
            if c == '"' {
                quoted = !quoted;
            }
            c == ',' && !quoted
        })
        .count()
}

/// Reads a JSON file.
///
/// # Errors
/// Naming the file.
pub fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text =
        sim::table::read_text(path).with_context(|| format!("{} is missing", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not valid JSON", path.display()))
}
