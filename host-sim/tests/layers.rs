//! host-sim's modules form the layers its crate docs list (src/lib.rs): every `crate::MODULE` path
//! in a module's code (comments aside) names a module of a lower layer, or of its own layer listed
//! before it, so the crate has no import cycle; and every module of lib.rs is in the table.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The source directory.
fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Each module of lib.rs's layer table: (layer, position in its row).
fn layers(lib: &str) -> BTreeMap<String, (usize, usize)> {
    let mut order = BTreeMap::new();
    for row in lib.lines().filter_map(|l| l.strip_prefix("//! | ")) {
        let cells: Vec<&str> = row.split(" | ").collect();
        let Some(layer) = cells.first().and_then(|c| c.split('.').next()?.parse::<usize>().ok()) else {
            continue;
        };
        let modules = cells.get(1).map_or("", |c| c);
        for (position, name) in modules.split(", ").enumerate() {
            order.insert(name.trim_matches(|c| "[]`".contains(c)).to_string(), (layer, position));
        }
    }
    order
}

/// The top-level module a source file belongs to (`plant_file/run.rs` -> `plant_file`).
fn module_of(file: &Path) -> String {
    let relative = file.strip_prefix(src()).unwrap_or(file);
    let first = relative.components().next().map(|c| c.as_os_str().to_string_lossy().into_owned());
    first.unwrap_or_default().trim_end_matches(".rs").to_string()
}

/// The top-level modules a file's code names as `crate::MODULE`, comments excluded.
fn uses(code: &str) -> Vec<String> {
    let mut found = Vec::new();
    for line in code.lines().map(str::trim_start).filter(|l| !l.starts_with("//")) {
        for (i, _) in line.match_indices("crate::") {
            let rest = &line[i + "crate::".len()..];
            let name: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                found.push(name);
            }
        }
        // `use crate::{a, b}` names several at once.
        if let Some(group) = line.strip_prefix("use crate::{") {
            found
                .extend(group.split([',', '}', ';']).map(|n| n.trim().to_string()).filter(|n| !n.is_empty()));
        }
    }
    found
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().map(Result::unwrap) {
        let path = entry.path();
        if path.is_dir() {
            // The binaries are crates of their own, above everything.
            if path.file_name().is_some_and(|n| n != "bin") {
                sources(&path, out);
            }
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn every_module_uses_only_the_layers_below_it() {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let order = layers(&lib);
    let declared: Vec<&str> =
        lib.lines().filter_map(|l| l.strip_prefix("pub mod ")?.strip_suffix(';')).collect();
    for name in &declared {
        assert!(order.contains_key(*name), "module {name} is not in lib.rs's layer table");
    }
    let mut files = Vec::new();
    sources(&src(), &mut files);
    let mut violations = Vec::new();
    for file in files.iter().filter(|f| !f.ends_with("lib.rs") && !f.ends_with("main.rs")) {
        let module = module_of(file);
        let Some(&own) = order.get(&module) else { panic!("{} is in no layer", file.display()) };
        for used in uses(&std::fs::read_to_string(file).unwrap()) {
            let Some(&theirs) = order.get(&used) else { continue };
            if used != module && theirs >= own {
                violations.push(format!(
                    "{} (layer {}) uses crate::{used} (layer {})",
                    file.display(),
                    own.0,
                    theirs.0
                ));
            }
        }
    }
    assert!(violations.is_empty(), "upward or sideways uses:\n{}", violations.join("\n"));
}

#[test]
fn the_check_sees_an_upward_use() {
    let order = layers("//! | 1. a | [`low`] | x |\n//! | 2. b | [`high`], [`top`] | y |");
    assert_eq!(order["low"], (1, 0));
    assert_eq!(order["top"], (2, 1));
    assert_eq!(
        uses("use crate::high::X;\n// crate::top in a comment\nlet y = crate::low::f();"),
        ["high", "low"]
    );
    assert_eq!(uses("use crate::{high, top};"), ["high", "top"]);
}
