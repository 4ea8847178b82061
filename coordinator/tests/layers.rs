//! The coordinator's modules in layers, and no import running back up one: `main.rs` uses
//! `session`, which uses `config`, `observe`, `dispatch` and `experiment`; `config` uses those
//! below it, `observe` uses `dispatch` and `experiment`, `dispatch` uses `experiment`, and
//! `experiment` uses none of them (only other crates). Every `crate::<module>` path in the code
//! of a layer (comments aside, tests included) must name its own layer or one below it.

use std::fs;
use std::path::{Path, PathBuf};

/// The layers from the bottom up: a module may use its own layer and those before it.
const LAYERS: [&str; 5] = ["experiment", "dispatch", "observe", "config", "session"];

/// Other names a `crate::` path may start with: re-exported crates, below every layer.
const BELOW_ALL: [&str; 1] = ["report"];

fn rank(module: &str) -> Option<usize> {
    if BELOW_ALL.contains(&module) {
        return Some(0);
    }
    LAYERS.iter().position(|l| *l == module).map(|i| i + 1)
}

/// The layer of a source file: its top module under `src/`.
fn layer_of(src: &Path, file: &Path) -> Option<&'static str> {
    let relative = file.strip_prefix(src).ok()?;
    let first = relative.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    LAYERS.iter().find(|l| **l == name).copied()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The module each `crate::` path of `line` starts with (`None` for a grouped `crate::{..}`,
/// which this check cannot read and so refuses).
fn crate_paths(line: &str) -> Vec<Option<String>> {
    let code = line.split("//").next().unwrap_or("");
    code.match_indices("crate::")
        .filter(|(i, _)| {
            // `precog_crate::` or `$crate::` are not this crate.
            code[..*i]
                .chars()
                .next_back()
                .is_none_or(|c| !(c.is_alphanumeric() || c == '_' || c == '$'))
        })
        .map(|(i, m)| {
            let rest = &code[i + m.len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            (!name.is_empty()).then_some(name)
        })
        .collect()
}

/// Every import of `src` that runs up a layer, as `file:line: text`.
fn upward_imports(src: &Path) -> Vec<String> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.sort();
    let mut found = Vec::new();
    for file in files {
        let Some(layer) = layer_of(src, &file) else {
            continue;
        };
        let own = rank(layer).unwrap();
        for (n, line) in fs::read_to_string(&file).unwrap().lines().enumerate() {
            for module in crate_paths(line) {
                let allowed = module.as_deref().and_then(rank).is_some_and(|r| r <= own);
                if !allowed {
                    found.push(format!(
                        "{}:{}: {} (layer {layer})",
                        file.display(),
                        n + 1,
                        line.trim()
                    ));
                }
            }
        }
    }
    found
}

#[test]
fn no_import_runs_up_a_layer() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let found = upward_imports(&src);
    assert!(
        found.is_empty(),
        "{} imports run up a layer (see docs/architecture.md):\n{}",
        found.len(),
        found.join("\n")
    );
}

#[test]
fn the_check_sees_an_upward_import() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path();
    fs::create_dir_all(src.join("experiment")).unwrap();
    fs::write(
        src.join("experiment/run.rs"),
        "use crate::experiment::trial::Trial;\n\
         // crate::observe in a comment is fine\n\
         use crate::observe::progress::Progress;\n\
         fn f() { crate::dispatch::local::outcome(); }\n\
         use crate::{config, experiment};\n",
    )
    .unwrap();
    fs::write(src.join("session.rs"), "use crate::config::ServeConfig;\n").unwrap();
    let found = upward_imports(src);
    assert_eq!(found.len(), 3, "{found:#?}");
    assert!(found[0].contains("run.rs:3:"), "{}", found[0]);
    assert!(found[1].contains("run.rs:4:"), "{}", found[1]);
    assert!(found[2].contains("run.rs:5:"), "{}", found[2]);
}
