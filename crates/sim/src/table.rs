//! Tidy CSV tables: strict reading and atomic writing (DESIGN §9).
//!
//! Every dataset the toolkit reads goes through [`Table::read`], which checks the
//! header against the columns the caller expects (a missing or an unexpected column is
//! an error naming it) and gives typed, validated access to cells: a cell that is not a
//! finite number where one is expected is an error naming the file, the data row and the
//! column. Lines starting with `#` are comments, so every shipped CSV can carry its
//! provenance banner (for example `# MODELLED stand-in ...`) in the file itself.
//!
//! `sim` reads CSV with the `csv` crate rather than polars: polars is about two thirds
//! of a clean build (rust-stack.md §6) and the simulator's tests must start fast.
//! `report` reads the same files with polars.
//!
//! Writes go through [`write_atomic`]: the bytes go to a temporary file in the same
//! directory, which is then renamed over the target, so a crash never leaves a
//! half-written result file.

use std::path::{Path, PathBuf};

use crate::error::{Result, SimError};

/// The largest input file any command reads \[bytes\]: 64 MiB, far above any model,
/// experiment, data table, fit config or checkpoint (the largest shipped file is a few
/// hundred kB).
pub const MAX_INPUT_BYTES: u64 = 64 << 20;

/// Reads an input file as UTF-8 text, at most [`MAX_INPUT_BYTES`]: a larger file, or a
/// device that never ends such as `/dev/zero`, is an error instead of a hang or an
/// exhausted memory. Every input of `sim`, `fit` and `report` is read through it, and
/// the hash of the bytes it read is kept for [`crate::provenance::file_hash`], so that a
/// manifest records the content a run used even if the file changes afterwards.
///
/// # Errors
/// The I/O error of opening or reading `path`; `InvalidData` for text that is not UTF-8
/// or longer than the limit.
pub fn read_text(path: impl AsRef<Path>) -> std::io::Result<String> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    crate::provenance::record_read(path, &bytes);
    let mut text = String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text: {e}"),
        )
    })?;
    // a byte-order mark, as spreadsheet and digitiser exports on Windows write, is not
    // part of the text (it made the first cell `\u{feff}0.0000` and the first key of a
    // TOML file unreadable)
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

/// The bytes of a file, at most [`MAX_INPUT_BYTES`] (as [`read_text`], without the
/// text check).
///
/// # Errors
/// The I/O error of opening or reading `path`; `InvalidData` for a file longer than the
/// limit.
pub(crate) fn read_bytes(path: impl AsRef<Path>) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let file = std::fs::File::open(path)?;
    // (the bytes first: a cut at the limit may split a character, and a file over the
    // limit is to be called that, not invalid UTF-8)
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "larger than the {} MiB limit on input files",
                MAX_INPUT_BYTES >> 20
            ),
        ));
    }
    Ok(bytes)
}

/// A CSV file held in memory with its header checked.
#[derive(Debug, Clone)]
pub struct Table {
    path: PathBuf,
    headers: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// Reads `path` and checks that its header holds exactly the `required` columns plus
    /// any of the `optional` ones, in any order.
    ///
    /// # Errors
    /// [`SimError::Io`] if the file cannot be read; [`SimError::Table`] for a missing,
    /// duplicated or unexpected column, or a row with the wrong number of cells.
    pub fn read(path: &Path, required: &[&str], optional: &[&str]) -> Result<Table> {
        let text = read_text(path).map_err(SimError::io(path))?;
        Self::parse(path, &text, required, optional)
    }

    /// Reads `path` accepting any header (for generic inspection such as collecting
    /// the `status` column of a data file).
    ///
    /// # Errors
    /// As [`Table::read`], without the column checks.
    pub fn read_any(path: &Path) -> Result<Table> {
        let text = read_text(path).map_err(SimError::io(path))?;
        Self::parse_checked(path, &text, None)
    }

    /// Parses CSV text as if it had been read from `path` (used by tests and for
    /// embedded tables).
    ///
    /// # Errors
    /// As [`Table::read`], without the I/O error.
    pub fn parse(path: &Path, text: &str, required: &[&str], optional: &[&str]) -> Result<Table> {
        Self::parse_checked(path, text, Some((required, optional)))
    }

    fn parse_checked(
        path: &Path,
        text: &str,
        columns: Option<(&[&str], &[&str])>,
    ) -> Result<Table> {
        let err = |location: String, message: String| SimError::Table {
            path: path.to_path_buf(),
            location,
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let headers: Vec<String> = reader
            .headers()
            .map_err(|e| err("header".into(), e.to_string()))?
            .iter()
            .map(str::to_string)
            .collect();
        if headers.is_empty() || headers.iter().all(String::is_empty) {
            return Err(err("header".into(), "the file has no header row".into()));
        }
        // header: no duplicates, nothing unexpected, nothing missing
        if let Some(h) = first_repeated(&headers) {
            return Err(err("header".into(), format!("column `{h}` appears twice")));
        }
        let (required, optional) = columns.unwrap_or((&[], &[]));
        for h in headers.iter().filter(|_| columns.is_some()) {
            if !required.contains(&h.as_str()) && !optional.contains(&h.as_str()) {
                let mut expected: Vec<&str> = required.to_vec();
                expected.extend_from_slice(optional);
                return Err(err(
                    "header".into(),
                    format!(
                        "unexpected column `{h}`; expected columns: {}",
                        expected.join(", ")
                    ),
                ));
            }
        }
        for r in required {
            if !headers.iter().any(|h| h == r) {
                return Err(err("header".into(), format!("missing column `{r}`")));
            }
        }
        // rows: each as wide as the header
        let mut rows = Vec::new();
        for (i, rec) in reader.records().enumerate() {
            let rec = rec.map_err(|e| err(format!("row {}", i + 1), e.to_string()))?;
            if rec.len() != headers.len() {
                return Err(err(
                    format!("row {}", i + 1),
                    format!("has {} cells, the header has {}", rec.len(), headers.len()),
                ));
            }
            rows.push(rec.iter().map(str::to_string).collect());
        }
        Ok(Table {
            path: path.to_path_buf(),
            headers,
            rows,
        })
    }

    /// The file this table came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True if the table has no data rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The header's column names, in file order.
    pub fn headers(&self) -> &[String] {
        &self.headers
    }

    /// The distinct values of a column, in order of first appearance.
    ///
    /// # Errors
    /// [`SimError::Table`] if the column does not exist.
    pub fn distinct(&self, col: &str) -> Result<Vec<String>> {
        let mut out: Vec<String> = Vec::new();
        for r in 0..self.len() {
            let v = self.str(r, col)?;
            if !out.iter().any(|o| o == v) {
                out.push(v.to_string());
            }
        }
        Ok(out)
    }

    /// True if the header has column `col`.
    pub fn has_column(&self, col: &str) -> bool {
        self.headers.iter().any(|h| h == col)
    }

    fn cell_error(&self, row: usize, col: &str, message: String) -> SimError {
        SimError::Table {
            path: self.path.clone(),
            location: format!("row {}, column `{col}`", row + 1),
            message,
        }
    }

    /// The raw text of a cell (0-based data row).
    ///
    /// # Errors
    /// [`SimError::Table`] if the column does not exist or the row is out of range.
    pub fn str(&self, row: usize, col: &str) -> Result<&str> {
        let j = self
            .headers
            .iter()
            .position(|h| h == col)
            .ok_or_else(|| SimError::Table {
                path: self.path.clone(),
                location: "header".into(),
                message: format!("missing column `{col}`"),
            })?;
        self.rows
            .get(row)
            .map(|r| r[j].as_str())
            .ok_or_else(|| self.cell_error(row, col, "row out of range".into()))
    }

    /// A cell parsed as a finite `f64`.
    ///
    /// # Errors
    /// [`SimError::Table`] naming the row and column if the cell is empty, not a number,
    /// NaN or infinite.
    pub fn f64(&self, row: usize, col: &str) -> Result<f64> {
        let s = self.str(row, col)?;
        let x: f64 = s
            .parse()
            .map_err(|_| self.cell_error(row, col, format!("expected a number, got `{s}`")))?;
        if !x.is_finite() {
            return Err(self.cell_error(row, col, format!("expected a finite number, got `{s}`")));
        }
        Ok(x)
    }

    /// A cell parsed as a finite, non-negative `f64`.
    ///
    /// # Errors
    /// As [`Table::f64`], and for a negative value.
    pub fn f64_non_negative(&self, row: usize, col: &str) -> Result<f64> {
        let x = self.f64(row, col)?;
        if x < 0.0 {
            return Err(self.cell_error(row, col, format!("expected a value >= 0, got {x:?}")));
        }
        Ok(x)
    }

    /// A cell parsed as an unsigned integer.
    ///
    /// # Errors
    /// [`SimError::Table`] naming the row and column if it is not a non-negative integer.
    pub fn usize(&self, row: usize, col: &str) -> Result<usize> {
        let s = self.str(row, col)?;
        s.parse().map_err(|_| {
            self.cell_error(
                row,
                col,
                format!("expected a non-negative integer, got `{s}`"),
            )
        })
    }

    /// A cell that must be one of `allowed`.
    ///
    /// # Errors
    /// [`SimError::Table`] naming the row, column and the allowed values otherwise.
    pub fn one_of<'a>(&'a self, row: usize, col: &str, allowed: &[&str]) -> Result<&'a str> {
        let s = self.str(row, col)?;
        if allowed.contains(&s) {
            Ok(s)
        } else {
            Err(self.cell_error(
                row,
                col,
                format!("`{s}` is not one of: {}", allowed.join(", ")),
            ))
        }
    }
}

/// The first item of `items` that an earlier one equals (a list of names, muscles or
/// files where each may appear once).
pub fn first_repeated<T: PartialEq>(items: &[T]) -> Option<&T> {
    items
        .iter()
        .enumerate()
        .find(|(i, x)| items[..*i].contains(x))
        .map(|(_, x)| x)
}

/// `x` with `decimals` decimals, trailing zeros trimmed (0.35000000000000003 at 12 →
/// `0.35`, 0.00015 at 9 → `0.00015`) and no `-0`.
pub fn trimmed(x: f64, decimals: usize) -> String {
    let s = format!("{x:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" { "0".to_string() } else { s }
}

/// `x` for a message: three decimals, or in exponent form when it is far from 1 (a
/// value of 10³⁰⁰ printed with `{:.3}` ran to 300 digits).
pub fn readable(x: f64) -> String {
    if x != 0.0 && !(1e-3..1e6).contains(&x.abs()) {
        format!("{x:.4e}")
    } else {
        format!("{x:.3}")
    }
}

/// Why `path` is not a file to read, if it is not: it does not exist, or it is a
/// directory or another kind of entry (for the configs' early file checks).
pub fn not_a_file(path: &Path) -> Option<String> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => None,
        Ok(m) if m.is_dir() => Some(format!("{} is a directory, not a file", path.display())),
        Ok(_) => Some(format!("{} is not a regular file", path.display())),
        Err(_) => Some(format!("file {} does not exist", path.display())),
    }
}

/// A number as a CSV cell with `decimals` decimals, or an empty cell if it is not finite
/// (a failed grid point's values).
pub fn finite_cell(x: f64, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
    } else {
        String::new()
    }
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, then a rename.
///
/// # Errors
/// [`SimError::Io`] naming the path if any step fails; the target is then untouched and
/// the temporary file removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_all_atomic(&[(path, bytes)])
}

/// Writes several files together: every one to a temporary file beside it first, then
/// each renamed into place, in order. A target that is a folder, or a write that fails
/// (a full disk), leaves every target as it was and no temporary file; only a failed
/// rename, after all the writes succeeded, can leave the files before it replaced.
///
/// # Errors
/// [`SimError::Io`] naming the file whose write or rename failed.
pub fn write_all_atomic(files: &[(&Path, &[u8])]) -> Result<()> {
    let tmps = stage(files)?;
    commit(files, &tmps)
}

/// Removes the temporary files `tmps` (best effort: after a failure).
fn remove_all(tmps: &[PathBuf]) {
    for t in tmps {
        let _ = std::fs::remove_file(t);
    }
}

/// The first half of [`write_all_atomic`]: every file's bytes to its temporary file
/// (directories created). On failure no temporary file is left and no target touched.
fn stage(files: &[(&Path, &[u8])]) -> Result<Vec<PathBuf>> {
    // a folder where a file goes cannot be renamed onto: refused before anything is
    // written (its rename failed after the files before it had replaced theirs)
    if let Some((path, _)) = files.iter().find(|(p, _)| p.is_dir()) {
        return Err(SimError::io(path)(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "a folder stands where the file goes",
        )));
    }
    let mut tmps = Vec::with_capacity(files.len());
    for (path, bytes) in files {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                remove_all(&tmps);
                // a file where a folder of the path must be (it said only "File exists")
                let e = match dir.ancestors().find(|a| a.exists()).filter(|a| !a.is_dir()) {
                    Some(file) => std::io::Error::new(
                        std::io::ErrorKind::NotADirectory,
                        format!(
                            "cannot make its folder: {} is a file, not a folder",
                            file.display()
                        ),
                    ),
                    None => e,
                };
                SimError::io(path)(e)
            })?;
        }
        let tmp = temp_path(path);
        tmps.push(tmp.clone());
        std::fs::write(&tmp, bytes).map_err(|e| {
            remove_all(&tmps);
            SimError::io(path)(e)
        })?;
    }
    Ok(tmps)
}

/// The second half of [`write_all_atomic`]: each staged file renamed into place, in
/// order.
fn commit(files: &[(&Path, &[u8])], tmps: &[PathBuf]) -> Result<()> {
    for (k, (path, _)) in files.iter().enumerate() {
        std::fs::rename(&tmps[k], path).map_err(|e| {
            remove_all(&tmps[k..]);
            SimError::io(path)(e)
        })?;
    }
    Ok(())
}

/// The temporary file [`write_all_atomic`] writes `path`'s bytes to first: hidden, beside
/// it, named by the process.
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes a run's files into `dir` (created if needed), together ([`write_all_atomic`]),
/// `marker` last: the file whose presence says that the directory holds a complete run
/// ([`crate::provenance::run_dir`]). Every file is written beside its target first; only
/// when all of them are written is an old marker removed and are the files renamed into
/// place, the marker last. So a write that fails (a full disk) leaves an earlier run in
/// the directory whole, marker and all (before, its marker went first and the earlier
/// tables stayed without it), and a failed rename leaves a directory without a marker,
/// never an earlier run's marker beside this run's files.
///
/// # Errors
/// [`SimError::Io`] naming the file that could not be written, removed or renamed.
pub fn write_run_files(dir: &Path, files: &[(&str, &[u8])], marker: (&str, &[u8])) -> Result<()> {
    // (stage makes the directory)
    let marker_path = dir.join(marker.0);
    let paths: Vec<PathBuf> = files.iter().map(|(name, _)| dir.join(name)).collect();
    let mut all: Vec<(&Path, &[u8])> = paths
        .iter()
        .zip(files)
        .map(|(p, (_, bytes))| (p.as_path(), *bytes))
        .collect();
    all.push((&marker_path, marker.1));
    let tmps = stage(&all)?;
    match std::fs::remove_file(&marker_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            remove_all(&tmps);
            return Err(SimError::io(&marker_path)(e));
        }
        _ => {}
    }
    commit(&all, &tmps)
}

/// `text` as `# ` comment lines, one per line of it: a line break inside (a file name
/// with a newline in a banner) stays inside the comment instead of starting a line the
/// reader takes for data.
pub fn comment(text: &str) -> String {
    text.split(['\n', '\r'])
        .map(|line| format!("# {line}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// `csv_text` with the comment `line` after its leading comment lines (before the
/// column header), so that a banner stays the first line.
pub fn with_comment_line(csv_text: &str, line: &str) -> String {
    let at = csv_text
        .split_inclusive('\n')
        .take_while(|l| l.starts_with('#'))
        .map(str::len)
        .sum::<usize>();
    let (head, rest) = csv_text.split_at(at);
    format!("{head}{}\n{rest}", comment(line))
}

/// Builds CSV text row by row: a comment banner, a header, then rows of cells.
#[derive(Debug, Default, Clone)]
pub struct CsvText {
    text: String,
}

impl CsvText {
    /// Starts a CSV with `# `-prefixed banner lines (provenance) and a header.
    pub fn new(banner: &[&str], header: &[&str]) -> Self {
        let mut text = String::new();
        for line in banner {
            text.push_str(&comment(line));
            text.push('\n');
        }
        text.push_str(&header.join(","));
        text.push('\n');
        CsvText { text }
    }

    /// Appends one row; cells containing a comma or quote are quoted.
    pub fn row<S: AsRef<str>>(&mut self, cells: &[S]) {
        let mut first = true;
        for c in cells {
            if !first {
                self.text.push(',');
            }
            first = false;
            let c = c.as_ref();
            if c.contains([',', '"', '\n']) {
                self.text.push('"');
                self.text.push_str(&c.replace('"', "\"\""));
                self.text.push('"');
            } else {
                self.text.push_str(c);
            }
        }
        self.text.push('\n');
    }

    /// The finished text.
    pub fn into_string(self) -> String {
        self.text
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn inputs_are_read_up_to_the_limit() {
        let dir = std::env::temp_dir().join(format!("sim-read-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("small.csv");
        std::fs::write(&p, "a,b\n1,2\n").unwrap();
        assert_eq!(read_text(&p).unwrap(), "a,b\n1,2\n");
        let e = read_text("/dev/zero").unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("64 MiB limit"), "{e}");
        assert!(read_text(dir.join("missing.csv")).is_err());
        // two-byte characters past the limit: the cut splits one, and the error is still
        // the limit (it said the file was not UTF-8)
        let big = dir.join("big.csv");
        std::fs::write(&big, "é".repeat((MAX_INPUT_BYTES / 2 + 1) as usize)).unwrap();
        let e = read_text(&big).unwrap_err();
        assert!(e.to_string().contains("64 MiB limit"), "{e}");
        std::fs::remove_file(&big).unwrap();
        std::fs::write(&p, b"a,b\n\xff,2\n").unwrap();
        let e = read_text(&p).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("not UTF-8"), "{e}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    use super::*;

    /// A file where a folder of the target's path must be is named (the error said only
    /// "File exists"), and nothing is written.
    #[test]
    fn a_file_in_the_way_of_the_folder_is_named() {
        let dir = std::env::temp_dir().join(format!("sim-write-in-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("a-file");
        std::fs::write(&file, "x").unwrap();
        let target = file.join("sub/out.csv");
        let e = write_atomic(&target, b"a\n1\n").unwrap_err().to_string();
        assert!(
            e.contains("out.csv")
                && e.contains(&format!("{} is a file, not a folder", file.display())),
            "{e}"
        );
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
        std::fs::remove_dir_all(dir).unwrap();
    }

    fn parse(text: &str) -> Result<Table> {
        Table::parse(Path::new("t.csv"), text, &["a", "b"], &["c"])
    }

    #[test]
    fn reads_comments_and_optional_columns() {
        let t = parse("# banner\na,b\n1,2\n# mid comment\n3, 4\n").unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t.f64(1, "b").unwrap(), 4.0);
        let t = parse("b,c,a\n1,x,2\n").unwrap();
        assert_eq!(t.f64(0, "a").unwrap(), 2.0);
        assert_eq!(t.str(0, "c").unwrap(), "x");
    }

    #[test]
    fn missing_and_extra_columns_are_named() {
        let e = parse("a\n1\n").unwrap_err().to_string();
        assert!(
            e.contains("t.csv") && e.contains("missing column `b`"),
            "{e}"
        );
        let e = parse("a,b,zz\n1,2,3\n").unwrap_err().to_string();
        assert!(e.contains("unexpected column `zz`"), "{e}");
        let e = parse("a,b,a\n1,2,3\n").unwrap_err().to_string();
        assert!(e.contains("appears twice"), "{e}");
    }

    #[test]
    fn bad_cells_name_row_and_column() {
        let t = parse("a,b\n1,2\n1,NaN\n1,x\n1,-1\n").unwrap();
        let e = t.f64(1, "b").unwrap_err().to_string();
        assert!(
            e.contains("row 2, column `b`") && e.contains("finite"),
            "{e}"
        );
        let e = t.f64(2, "b").unwrap_err().to_string();
        assert!(
            e.contains("row 3, column `b`") && e.contains("expected a number"),
            "{e}"
        );
        let e = t.f64_non_negative(3, "b").unwrap_err().to_string();
        assert!(e.contains("row 4") && e.contains(">= 0"), "{e}");
        let e = parse("a,b\n1,2,3\n").unwrap_err().to_string();
        assert!(e.contains("row 1") && e.contains("3 cells"), "{e}");
    }

    #[test]
    fn csv_text_round_trips_through_the_reader() {
        // (a banner line with line breaks in it stays a comment: a manifest path with a
        // newline wrote a line the reader took for the header)
        let mut w = CsvText::new(&["MODELLED", "from dir/a\nb.toml\r\nx"], &["a", "b", "c"]);
        w.row(&["1", "2", "x, y"]);
        let t = parse(&w.into_string()).unwrap();
        assert_eq!(t.str(0, "c").unwrap(), "x, y");
    }

    /// A leading byte-order mark is dropped: the header's first column is found.
    #[test]
    fn a_byte_order_mark_is_not_text() {
        let dir = std::env::temp_dir().join(format!("sim-table-bom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bom.csv");
        std::fs::write(&p, "\u{feff}t_s,x\n0,1\n").unwrap();
        assert_eq!(read_text(&p).unwrap(), "t_s,x\n0,1\n");
        let t = Table::read(&p, &["t_s", "x"], &[]).unwrap();
        assert_eq!(t.f64(0, "x").unwrap(), 1.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn numbers_for_messages_and_cells() {
        assert_eq!(readable(6.71), "6.710");
        assert_eq!(readable(0.0), "0.000");
        assert_eq!(readable(2.9e300), "2.9000e300");
        assert_eq!(readable(-1.5e-7), "-1.5000e-7");
        assert_eq!(trimmed(0.35000000000000003, 12), "0.35");
        assert_eq!(trimmed(0.00015, 9), "0.00015");
        assert_eq!(trimmed(-1e-13, 12), "0");
        assert_eq!(trimmed(2.0, 9), "2");
        assert_eq!(first_repeated(&["a", "b", "a", "b"]), Some(&"a"));
        assert_eq!(first_repeated(&[1, 2, 3]), None);
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("sim-table-test-{}", std::process::id()));
        let p = dir.join("out.csv");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        let n = std::fs::read_dir(&dir).unwrap().count();
        assert_eq!(n, 1, "temporary file left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Makes the temporary file of `name` in `dir` a link to /dev/full, so that writing
    /// it fails part-way as on a full disk; returns its path.
    #[cfg(target_os = "linux")]
    fn full_disk_for(dir: &Path, name: &str) -> PathBuf {
        let tmp = temp_path(&dir.join(name));
        std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
        tmp
    }

    /// A write that fails part-way leaves the old file as it was and no temporary file;
    /// files written together change together (a failed write of the second leaves the
    /// first as it was).
    #[cfg(target_os = "linux")]
    #[test]
    fn failed_writes_leave_the_targets_and_no_temp() {
        let dir = std::env::temp_dir().join(format!("sim-table-pair-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (a, b) = (dir.join("protocol.csv"), dir.join("stretch.csv"));
        write_all_atomic(&[(&a, b"a1"), (&b, b"b1")]).unwrap();
        full_disk_for(&dir, "protocol.csv");
        let e = write_atomic(&a, b"a2").unwrap_err().to_string();
        assert!(e.contains("protocol.csv"), "{e}");
        full_disk_for(&dir, "stretch.csv");
        let e = write_all_atomic(&[(&a, b"a2"), (&b, b"b2")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("stretch.csv"), "{e}");
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "a1");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "b1");
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            2,
            "temporary file left"
        );
        // a folder where the second goes: refused by name before the first is replaced
        // (its rename failed after the first had replaced its file)
        for f in ["protocol.csv", "stretch.csv"] {
            let _ = std::fs::remove_file(temp_path(&dir.join(f)));
        }
        std::fs::remove_file(&b).unwrap();
        std::fs::create_dir(&b).unwrap();
        let e = write_all_atomic(&[(&a, b"a3"), (&b, b"b3")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("stretch.csv") && e.contains("a folder stands where the file goes"),
            "{e}"
        );
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "a1");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A run written again into its directory whose write fails leaves the earlier run
    /// whole, marker included (its marker was removed first, which left its tables in a
    /// directory that no longer passed for a run), and never the old marker beside new
    /// files.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_failed_rerun_leaves_the_earlier_run_whole() {
        let dir = std::env::temp_dir().join(format!("sim-table-run-{}", std::process::id()));
        let files: [(&str, &[u8]); 2] = [("a.csv", b"a1"), ("b.csv", b"b1")];
        write_run_files(&dir, &files, ("metrics.json", b"{}")).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.join("metrics.json")).unwrap(),
            "{}"
        );
        // the second table cannot be written (its temporary file is /dev/full)
        let tmp = full_disk_for(&dir, "b.csv");
        let files: [(&str, &[u8]); 2] = [("a.csv", b"a2"), ("b.csv", b"b2")];
        let e = write_run_files(&dir, &files, ("metrics.json", b"{\"new\": 1}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("b.csv"), "{e}");
        assert_eq!(
            std::fs::read_to_string(dir.join("metrics.json")).unwrap(),
            "{}",
            "the earlier run's marker"
        );
        assert!(!temp_path(&dir.join("metrics.json")).exists());
        // (both tables as they were: the writes all come before any rename)
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "a1");
        assert_eq!(std::fs::read_to_string(dir.join("b.csv")).unwrap(), "b1");
        assert!(!temp_path(&dir.join("a.csv")).exists());
        assert!(!tmp.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
