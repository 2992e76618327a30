//! Every file the documentation names is in the repository.
//!
//! The Markdown files (README.md, docs/, the firmware's READMEs) and the Rust doc comments name
//! files by path (`docs/TUNING.md`, `tests/tests/timing_mcu.rs`, `src/store/flash.rs`). A path
//! resolves when it names a tracked file relative to the repository root or to the naming file's
//! folder, or when it is the tail of a tracked file's path, component by component (the layout
//! sections abbreviate within a crate: `store/flash.rs` for firmware-template/src/store/flash.rs).
//! What does not resolve fails the test with its place: a file that moved, or one that never
//! existed. Exempt: run outputs (paths under `out/`, and paths in scripts built from shell
//! variables, which this does not read), globs and placeholders, and a Markdown paragraph (or a comment line) that
//! names a commit in backticks: history speaks of the tree at that commit.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The file endings a quoted path is recognised by.
const ENDINGS: [&str; 9] = [".rs", ".md", ".toml", ".sh", ".x", ".json", ".csv", ".png", ".svg"];

fn repository_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// The tracked files (git ls-files), as '/'-separated paths from the root.
fn tracked_files(root: &Path) -> Vec<String> {
    let out = Command::new("git").arg("-C").arg(root).args(["ls-files", "-z"]).output().expect("git runs");
    assert!(out.status.success(), "git ls-files failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout)
        .expect("paths are UTF-8")
        .split('\0')
        .filter(|p| !p.is_empty())
        .map(str::to_owned)
        .collect()
}

/// The path-like tokens of a line: runs of `[A-Za-z0-9_.*/-]` with a '/' inside that end in one
/// of [`ENDINGS`] (a trailing '.' or ',' of the sentence dropped).
fn quoted_paths(line: &str) -> Vec<&str> {
    let is_path_char = |c: char| c.is_ascii_alphanumeric() || "_.*/-".contains(c);
    line.split(|c: char| !is_path_char(c))
        .map(|t| t.trim_end_matches(['.', ',']))
        .filter(|t| t.contains('/') && !t.starts_with('/') && !t.contains("//"))
        .filter(|t| ENDINGS.iter().any(|e| t.ends_with(e)))
        .collect()
}

/// A commit quoted in backticks: 7 to 40 lowercase hex digits, at least one a letter and one a
/// digit (so that a word such as `added` is none).
fn names_a_commit(line: &str) -> bool {
    line.split('`').skip(1).step_by(2).any(|t| {
        (7..=40).contains(&t.len())
            && t.chars().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase())
            && t.chars().any(|c| c.is_ascii_digit())
            && t.chars().any(|c| c.is_ascii_alphabetic())
    })
}

/// Whether `path`, named in `file`, resolves (module docs).
fn resolves(path: &str, file: &str, tracked: &BTreeSet<String>) -> bool {
    let here = Path::new(file).parent().unwrap_or(Path::new(""));
    let mut relative = PathBuf::new();
    for part in here.join(path).components() {
        match part {
            std::path::Component::ParentDir => {
                relative.pop();
            }
            std::path::Component::CurDir => {}
            other => relative.push(other),
        }
    }
    let relative = relative.to_string_lossy().replace('\\', "/");
    let tail = format!("/{}", path.trim_start_matches("./"));
    tracked.contains(path) || tracked.contains(&relative) || tracked.iter().any(|t| t.ends_with(&tail))
}

fn exempt(path: &str) -> bool {
    path.starts_with("out/") || path.contains('*') || path.contains("NAME") || path.starts_with("target/")
}

/// The lines of `file` that are documentation (all of a Markdown file, the doc comments of a
/// Rust file) that do not speak of history: in Markdown a paragraph (lines up to a blank one)
/// that names a commit, in Rust a comment line that does.
fn current_documentation(file: &str, text: &str) -> Vec<(usize, String)> {
    let lines: Vec<(usize, &str)> = text.lines().enumerate().map(|(i, l)| (i + 1, l)).collect();
    if file.ends_with(".md") {
        lines
            .split(|(_, l)| l.trim().is_empty())
            .filter(|paragraph| !paragraph.iter().any(|(_, l)| names_a_commit(l)))
            .flatten()
            .map(|(n, l)| (*n, (*l).to_owned()))
            .collect()
    } else {
        lines
            .into_iter()
            .filter(|(_, l)| l.trim_start().starts_with("//") && !names_a_commit(l))
            .map(|(n, l)| (n, l.to_owned()))
            .collect()
    }
}

#[test]
fn every_file_the_documentation_names_exists() {
    let root = repository_root();
    let tracked: Vec<String> = tracked_files(&root);
    let set: BTreeSet<String> = tracked.iter().cloned().collect();
    let mut checked = 0usize;
    let mut missing = Vec::new();
    for file in tracked.iter().filter(|f| f.ends_with(".md") || f.ends_with(".rs")) {
        let Ok(text) = std::fs::read_to_string(root.join(file)) else { continue };
        for (number, line) in current_documentation(file, &text) {
            for path in quoted_paths(&line).into_iter().filter(|p| !exempt(p)) {
                checked += 1;
                if !resolves(path, file, &set) {
                    missing.push(format!("{file}:{number}: {path}"));
                }
            }
        }
    }
    // The documentation names about 290 files (2026-12-22): a scan that finds far fewer has
    // stopped reading them.
    assert!(checked > 250, "only {checked} quoted paths found: the scan is broken");
    assert!(
        missing.is_empty(),
        "{} named files not in the repository:\n{}",
        missing.len(),
        missing.join("\n")
    );
}

#[test]
fn the_scan_finds_paths_and_commits_as_meant() {
    assert_eq!(
        quoted_paths("see `docs/TUNING.md`, and tests/tests/timing_mcu.rs."),
        ["docs/TUNING.md", "tests/tests/timing_mcu.rs"]
    );
    assert!(quoted_paths("a ratio 1/2 and lib.rs and https://x.org/a.md").is_empty());
    assert!(names_a_commit("measured at `db701dd` (2026-12-12)"));
    assert!(!names_a_commit("`added` and `deadbeef`"));
    let tracked: BTreeSet<String> =
        ["firmware-template/src/store/flash.rs".to_owned(), "docs/TUNING.md".to_owned()]
            .into_iter()
            .collect();
    assert!(resolves("store/flash.rs", "firmware-template/README.md", &tracked));
    assert!(resolves("TUNING.md", "docs/DESIGN.md", &tracked));
    assert!(resolves("../docs/TUNING.md", "host-sim/README.md", &tracked));
    assert!(!resolves("tore/flash.rs", "README.md", &tracked));
    assert!(!resolves("firmware-timing/README.md", "docs/BENCHMARKS.md", &tracked));
}
