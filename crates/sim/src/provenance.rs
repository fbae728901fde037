//! Provenance stamps shared by every writer of run directories (`sim run`, `fit`,
//! `report`): a content hash of an input file and the UTC time, without extra crates.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::error::{Result, SimError};

/// FNV-1a 64 of the bytes this process last read from each file through
/// [`crate::table::read_text`], by canonical path.
static READ: Mutex<BTreeMap<PathBuf, u64>> = Mutex::new(BTreeMap::new());

/// The key of `path` in [`READ`]: its canonical form, or the path as given when it
/// cannot be resolved.
fn read_key(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// Records the bytes read from `path` (by [`crate::table::read_text`]).
pub(crate) fn record_read(path: &Path, bytes: &[u8]) {
    let hash = fnv1a64(bytes);
    // (a poisoned lock only loses the record: file_hash then reads the file again)
    if let Ok(mut read) = READ.lock() {
        read.insert(read_key(path), hash);
    }
}

/// The status vocabulary of `datasets/README.md`: where a number came from. A data file's
/// status cell must be one of these.
pub const STATUS_VOCABULARY: [&str; 8] = [
    "TEXT",
    "DERIVED",
    "MODELLED",
    "ASSUMED",
    "ESTIMATED",
    "DIGITISED",
    "MEASURED",
    "NOT_AVAILABLE",
];

/// `p` canonical (absolute, links resolved), or as given when it cannot be resolved:
/// how run files name their inputs, so that a run folder read from anywhere (another
/// working directory, a report started elsewhere) still names the files it used.
pub fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// The comment line every table `sim run` and `sim simulate` write carries: the
/// force–length curves (by absolute path, so that a table read elsewhere still names
/// the file) with the status of their rows, whether a fit set `fitted` of the model's
/// fields, and the fields the command line changed (`--set` of `sim run` and `sim
/// simulate`, `set`), which neither the experiment nor the model file holds.
pub fn inputs_line(
    curves: Option<&crate::curves::CurvesSource>,
    fitted: usize,
    set: &[String],
) -> String {
    let curves = curves.map_or_else(
        || "force-length curves built in code".to_string(),
        |c| {
            format!(
                "force-length curves {} ({})",
                absolute(&c.path).display(),
                c.status
            )
        },
    );
    let model = if fitted == 0 {
        String::new()
    } else {
        format!(
            "; model FITTED ({fitted} field(s) set by a fit; their sources in the model file \
             say against what data)"
        )
    };
    let set = set_said(set).map_or_else(String::new, |s| format!("; {s}"));
    format!("inputs: {curves}{model}{set}")
}

/// "model changed by --set ...", what every output of a command given `--set` says of
/// it (tables, console lines, errors); none without.
pub fn set_said(set: &[String]) -> Option<String> {
    (!set.is_empty()).then(|| format!("model changed by --set {}", set.join(" ")))
}

/// The distinct `items` in the order they first appear, joined by `/`: the one spelling
/// of a set of statuses (`MODELLED/DIGITISED`) in metrics, manifests, headers and reports.
pub fn join_distinct<'a>(items: impl IntoIterator<Item = &'a str>) -> String {
    let mut seen: Vec<&str> = Vec::new();
    for s in items {
        if !seen.contains(&s) {
            seen.push(s);
        }
    }
    seen.join("/")
}

/// Whether this process read `path` through [`crate::table::read_text`] (an input):
/// a command refuses to write its output over one of its inputs.
pub fn was_read(path: &Path) -> bool {
    READ.lock()
        .map(|read| read.contains_key(&read_key(path)))
        .unwrap_or(false)
}

/// FNV-1a 64 of a file's bytes, as `fnv1a64:<16 hex digits>` (a change detector for
/// manifests, not a cryptographic hash): of the bytes this process last read from it
/// through [`crate::table::read_text`], which are the ones a run used even if the file
/// has changed since, and otherwise of the file as it is now (read within
/// [`crate::table::MAX_INPUT_BYTES`]).
///
/// # Errors
/// [`SimError::Io`] naming the file.
pub fn file_hash(path: &Path) -> Result<String> {
    let recorded = READ
        .lock()
        .ok()
        .and_then(|read| read.get(&read_key(path)).copied());
    let hash = match recorded {
        Some(h) => h,
        None => fnv1a64(&crate::table::read_bytes(path).map_err(SimError::io(path))?),
    };
    Ok(format!("fnv1a64:{hash:016x}"))
}

/// FNV-1a 64 of bytes.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Civil UTC date and time (year, month, day, hour, minute, second) of a Unix time.
pub fn civil_utc(unix_s: i64) -> (i64, u32, u32, u32, u32, u32) {
    let (days, rem) = (unix_s.div_euclid(86_400), unix_s.rem_euclid(86_400));
    // days since 1970-01-01 to the proleptic Gregorian calendar (Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        y,
        m,
        d,
        (rem / 3600) as u32,
        (rem % 3600 / 60) as u32,
        (rem % 60) as u32,
    )
}

fn now_unix() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64)
}

/// The current UTC time as `YYYYMMDDTHHMMSSZ` (for folder names).
pub fn utc_stamp() -> String {
    let (y, m, d, hh, mm, ss) = civil_utc(now_unix());
    format!("{y:04}{m:02}{d:02}T{hh:02}{mm:02}{ss:02}Z")
}

/// The current UTC time as `YYYY-MM-DD HH:MM:SS UTC` (for reports).
pub fn utc_now() -> String {
    let (y, m, d, hh, mm, ss) = civil_utc(now_unix());
    format!("{y:04}-{m:02}-{d:02} {hh:02}:{mm:02}:{ss:02} UTC")
}

/// What a run directory holds, told by the files its writers leave: a fit
/// (`manifest.json` or `result.json`, with the target they record), a `sim simulate` run
/// (`summary.json`), or a `sim run` of an experiment (`metrics.json`, with its name and
/// kind). `report`, `sim run`, `sim simulate` and `fit` all tell run directories apart
/// by [`run_dir`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunDir {
    /// A fit, of its target if recorded.
    Fit {
        /// `pursuit`, `saccade`, `coupling` or `all`.
        target: Option<String>,
    },
    /// A `sim simulate` run.
    Simulate,
    /// A `sim run` of an experiment.
    Experiment {
        /// The experiment's `name`.
        name: String,
        /// Its kind (`pursuit`, `saccade`, `sop`, `innervation_maps`).
        kind: String,
    },
}

impl std::fmt::Display for RunDir {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunDir::Fit { target: Some(t) } => write!(f, "a fit of target {t}"),
            RunDir::Fit { target: None } => f.write_str("a fit"),
            RunDir::Simulate => f.write_str("a sim simulate run"),
            RunDir::Experiment { name, .. } => write!(f, "a sim run of {name}"),
        }
    }
}

/// What `dir` holds ([`RunDir`]), or `None`: missing, empty, or none of these.
pub fn run_dir(dir: &Path) -> Option<RunDir> {
    let json = |file: &str| {
        crate::table::read_text(dir.join(file))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    };
    let text = |v: &Option<serde_json::Value>, key: &str| {
        v.as_ref().and_then(|v| v[key].as_str().map(str::to_string))
    };
    let has = |f: &str| dir.join(f).is_file();
    if has("manifest.json") || has("result.json") {
        let target =
            text(&json("result.json"), "target").or(text(&json("manifest.json"), "target"));
        return Some(RunDir::Fit { target });
    }
    if has("summary.json") {
        return Some(RunDir::Simulate);
    }
    if has("metrics.json") {
        let m = json("metrics.json");
        return Some(RunDir::Experiment {
            name: text(&m, "name").unwrap_or_else(|| "an unknown experiment".into()),
            kind: text(&m, "kind").unwrap_or_else(|| "unknown".into()),
        });
    }
    None
}

/// The `datasets/` folder the programs read their defaults from (`fit`'s configs, the
/// report's paper values): `./datasets` when the working directory has one, otherwise
/// the source tree's that the binary was built from, by its absolute path (compiled in),
/// so that `cargo test`, whose working directory is a crate's, and a program run from
/// another folder still find the shipped files. The caller says the second case
/// ([`datasets_fallback`]): it read the source tree's data without a word before.
pub fn datasets_dir() -> std::path::PathBuf {
    datasets_fallback().unwrap_or_else(|| Path::new("datasets").to_path_buf())
}

/// The source tree's `datasets/` (absolute) when the working directory has no
/// `./datasets`, which [`datasets_dir`] then is; `None` when `./datasets` is used.
pub fn datasets_fallback() -> Option<std::path::PathBuf> {
    if Path::new("datasets").is_dir() {
        return None;
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets");
    Some(built.canonicalize().unwrap_or(built))
}

/// The highest of `dir` and its ancestors that does not exist, none if `dir` exists: the
/// folder that making `dir` creates, which a failed run removes again (removing `dir`
/// alone left the parents it had made, `--out new/deeper/run`). The working directory,
/// the empty path's, counts as existing.
pub fn first_missing(dir: &Path) -> Option<PathBuf> {
    let mut top = None;
    for a in dir.ancestors() {
        if a.as_os_str().is_empty() || std::fs::symlink_metadata(a).is_ok() {
            break;
        }
        top = Some(a.to_path_buf());
    }
    top
}

/// Makes the output directory `dir` (`--out`) before a run starts, so that a path that
/// cannot hold one (an existing file, an unwritable place) is refused before the run
/// rather than after it. Returns whether it was created here (so that the caller can
/// remove it again when the run fails).
///
/// # Errors
/// [`SimError::Invalid`] naming `--out` if `dir` exists and is not a directory or cannot
/// be created.
pub fn prepare_out_dir(dir: &Path) -> Result<bool> {
    if dir.exists() && !dir.is_dir() {
        return Err(SimError::invalid(
            dir,
            "--out",
            "exists and is not a directory",
        ));
    }
    let created = !dir.exists();
    std::fs::create_dir_all(dir).map_err(|e| {
        SimError::invalid(dir, "--out", format!("cannot create the directory: {e}"))
    })?;
    Ok(created)
}

/// Refuses an output directory that holds a run `may_overwrite` does not accept:
/// writing there would leave the other run's files beside this one's, a folder that
/// belongs to neither (the same run may be written again). A directory that holds files
/// but no run is refused too: `--out .` in a data folder wrote a run's tables among the
/// data, which other commands then refused as a run's folder.
///
/// # Errors
/// [`SimError::Invalid`] naming the directory (`--out`) and what it holds.
pub fn check_out_dir(dir: &Path, may_overwrite: impl Fn(&RunDir) -> bool) -> Result<()> {
    match run_dir(dir) {
        Some(held) if !may_overwrite(&held) => Err(SimError::invalid(
            dir,
            "--out",
            format!(
                "the directory holds {held}; writing there would mix the two runs: choose \
                 another directory or remove it"
            ),
        )),
        Some(_) => Ok(()),
        None => match other_files(dir) {
            Some(problem) => Err(SimError::invalid(dir, "--out", problem)),
            None => Ok(()),
        },
    }
}

/// Why `dir`, which holds no run, cannot take one: it holds other files (named by one
/// of them); `None` when it is missing or empty. For `--out`: writing there would put
/// the run among them (`sim run --out .` in a data folder wrote a run's tables among the
/// data).
pub fn other_files(dir: &Path) -> Option<String> {
    let entry = std::fs::read_dir(dir).ok()?.next()?;
    let name = entry.map_or_else(
        |_| "?".into(),
        |e| e.file_name().to_string_lossy().into_owned(),
    );
    Some(format!(
        "the directory holds files but no run (such as {name}): writing there would put the \
         run among them; choose a new or empty directory"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A manifest's hash is of the bytes the run read: a file changed after it was read
    /// keeps the hash of what was read, under any spelling of its path, while a file
    /// never read is hashed as it is.
    #[test]
    fn file_hash_is_of_the_bytes_read() {
        let dir = std::env::temp_dir().join(format!("sim-provenance-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (read, unread) = (dir.join("read.csv"), dir.join("unread.csv"));
        std::fs::write(&read, "a\n1\n").unwrap();
        std::fs::write(&unread, "b\n2\n").unwrap();
        let as_read = format!("fnv1a64:{:016x}", fnv1a64(b"a\n1\n"));
        assert_eq!(crate::table::read_text(&read).unwrap(), "a\n1\n");
        std::fs::write(&read, "a\n9\n").unwrap();
        assert_eq!(file_hash(&read).unwrap(), as_read);
        assert_eq!(file_hash(&dir.join(".").join("read.csv")).unwrap(), as_read);
        assert_eq!(
            file_hash(&unread).unwrap(),
            format!("fnv1a64:{:016x}", fnv1a64(b"b\n2\n"))
        );
        // read again, the new content is what the process uses and records
        crate::table::read_text(&read).unwrap();
        assert_eq!(
            file_hash(&read).unwrap(),
            format!("fnv1a64:{:016x}", fnv1a64(b"a\n9\n"))
        );
        assert!(file_hash(&dir.join("missing.csv")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn civil_dates() {
        assert_eq!(civil_utc(0), (1970, 1, 1, 0, 0, 0));
        // 2000-02-29 12:34:56 UTC = 951827696
        assert_eq!(civil_utc(951_827_696), (2000, 2, 29, 12, 34, 56));
        // 2026-12-12 00:00:00 UTC = 1797033600
        assert_eq!(civil_utc(1_797_033_600), (2026, 12, 12, 0, 0, 0));
    }

    #[test]
    fn fnv_reference_values() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
