//! The shipped data name their sources (issue #2's data rules): every source id a file in
//! `datasets/` cites is a row of the registry `datasets/sources.csv`, and every key of the
//! model file's own `[sources]` table maps to one (`datasets/README.md`); `CITATION.cff`
//! cites the built version and the method's paper.

mod common;
use common::root;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The registry's ids.
fn registry() -> BTreeSet<String> {
    let path = root().join("datasets/sources.csv");
    let mut r = csv::Reader::from_path(&path).unwrap();
    let ids: BTreeSet<String> = r.records().map(|rec| rec.unwrap()[0].to_string()).collect();
    assert!(ids.contains("WEI2010"), "{ids:?}");
    ids
}

/// Every CSV under `dir`, recursively.
fn csv_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            csv_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "csv") {
            out.push(p);
        }
    }
}

/// The ids of a `;`-separated source cell.
fn ids(cell: &str) -> impl Iterator<Item = &str> {
    cell.split(';').map(str::trim).filter(|s| !s.is_empty())
}

#[test]
fn every_source_id_column_resolves_in_the_registry() {
    let known = registry();
    let mut files = Vec::new();
    csv_files(&root().join("datasets"), &mut files);
    files.sort();
    let mut checked = 0;
    for f in &files {
        if f.ends_with("datasets/sources.csv") {
            continue;
        }
        let mut r = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .flexible(false)
            .from_path(f)
            .unwrap();
        let headers = r.headers().unwrap().clone();
        let Some(col) = headers.iter().position(|h| h == "source_id") else {
            continue;
        };
        for (line, rec) in r.records().enumerate() {
            let rec = rec.unwrap();
            for id in ids(&rec[col]) {
                assert!(
                    known.contains(id),
                    "{}: record {}: source_id `{id}` is not in datasets/sources.csv",
                    f.display(),
                    line + 1
                );
                checked += 1;
            }
        }
    }
    // (the curves, the firing-rate model and the paper's tables carry the column)
    assert!(checked > 20, "only {checked} source ids found");
}

#[test]
fn modelled_stand_ins_name_their_sources_in_the_banner() {
    let known = registry();
    for f in [
        "datasets/piccirelli2007/stretch.csv",
        "datasets/sylvestre_cullen1999/saccade_desired_10.csv",
        "datasets/sylvestre_cullen1999/saccade_desired_20.csv",
        "datasets/sylvestre_cullen1999/saccade_desired_30.csv",
    ] {
        let text = std::fs::read_to_string(root().join(f)).unwrap();
        assert!(text.starts_with("# MODELLED"), "{f}");
        let line = text
            .lines()
            .find(|l| l.starts_with("# sources (datasets/sources.csv): "))
            .unwrap_or_else(|| panic!("{f}: no sources line in the banner"));
        // the ids are the words in capitals and digits that the registry could hold
        let named: Vec<&str> = line
            .split(|c: char| !(c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_'))
            .filter(|w| w.len() >= 4 && w.chars().any(|c| c.is_ascii_digit()) || *w == "THIS")
            .collect();
        assert!(!named.is_empty(), "{f}: {line}");
        for id in named {
            assert!(
                known.contains(id),
                "{f}: `{id}` is not in datasets/sources.csv"
            );
        }
    }
}

#[test]
fn model_file_source_keys_map_to_the_registry() {
    let known = registry();
    let model: toml::Table =
        std::fs::read_to_string(root().join("datasets/orbit/human_right.toml"))
            .unwrap()
            .parse()
            .unwrap();
    let keys: Vec<&String> = model["sources"]
        .as_table()
        .unwrap()
        .keys()
        .filter(|k| !matches!(k.as_str(), "ASSUMED" | "DERIVED" | "ESTIMATED"))
        .collect();
    assert!(keys.len() >= 10, "{keys:?}");
    // the mapping table of datasets/README.md: | keys | registry id (note) |
    let readme = std::fs::read_to_string(root().join("datasets/README.md")).unwrap();
    let mut mapped = std::collections::BTreeMap::new();
    for line in readme.lines().filter(|l| l.starts_with("| S")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let id = cells[2].split_whitespace().next().unwrap_or_default();
        for k in cells[1].split(',').map(str::trim) {
            mapped.insert(k.to_string(), id.to_string());
        }
    }
    for k in keys {
        let id = mapped
            .get(k)
            .unwrap_or_else(|| panic!("model source key {k} has no row in datasets/README.md"));
        assert!(
            known.contains(id),
            "model source key {k} maps to `{id}`, which is not in datasets/sources.csv"
        );
    }
}

/// `CITATION.cff` names the version the workspace builds (the `code_version` every run
/// records) and the method's paper by the DOI the registry gives it.
#[test]
fn the_citation_file_names_the_built_version_and_the_paper() {
    let path = root().join("CITATION.cff");
    let text = std::fs::read_to_string(&path).unwrap();
    let version = text
        .lines()
        .find_map(|l| l.strip_prefix("version: "))
        .unwrap_or_else(|| panic!("{}: no top-level version", path.display()));
    assert_eq!(version.trim(), env!("CARGO_PKG_VERSION"));
    let registry = std::fs::read_to_string(root().join("datasets/sources.csv")).unwrap();
    let wei = registry
        .lines()
        .find(|l| l.starts_with("WEI2010,"))
        .unwrap();
    let doi = "10.1016/j.pbiomolbio.2010.09.002";
    assert!(
        wei.contains(doi) && text.contains(&format!("doi: {doi}")),
        "{wei}"
    );
}
