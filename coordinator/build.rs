//! Build-time provenance of the coordinator, as `PRECOG_BUILD_*` environment variables read with
//! `option_env!` (`coordinator::observe::provenance`): the git commit and whether the tree had uncommitted
//! changes (only when built from a git checkout with `git` on the PATH), the `rustc` version, and
//! the versions of rapier3d and symbolic_regression as `Cargo.lock` resolved them. Anything that
//! cannot be found is left unset; this script never fails the build.

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let manifest_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let workspace = manifest_dir.parent().unwrap_or(&manifest_dir).to_path_buf();

    let lock = workspace.join("Cargo.lock");
    println!("cargo::rerun-if-changed={}", lock.display());
    if let Ok(text) = std::fs::read_to_string(&lock) {
        for (krate, var) in [
            ("rapier3d", "PRECOG_BUILD_RAPIER3D"),
            ("symbolic_regression", "PRECOG_BUILD_SYMBOLIC_REGRESSION"),
        ] {
            if let Some(v) = locked_version(&text, krate) {
                println!("cargo::rustc-env={var}={v}");
            }
        }
    }

    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    if let Some(v) = output(Command::new(rustc).arg("--version")) {
        println!("cargo::rustc-env=PRECOG_BUILD_RUSTC={v}");
    }

    git(&workspace);
}

/// The commit and the dirty flag, and what makes them change: the checked-out ref, the index
/// (any `git add` or commit) and the sources of the crates built into the binary.
fn git(workspace: &Path) {
    let git = |args: &[&str]| output(Command::new("git").current_dir(workspace).args(args));
    let Some(commit) = git(&["rev-parse", "HEAD"]) else {
        return;
    };
    println!("cargo::rustc-env=PRECOG_BUILD_COMMIT={commit}");
    if let Some(status) = git(&["status", "--porcelain", "--untracked-files=no"]) {
        let dirty = !status.is_empty();
        println!("cargo::rustc-env=PRECOG_BUILD_DIRTY={dirty}");
    }
    for file in ["HEAD", "index"] {
        if let Some(p) = git(&["rev-parse", "--git-path", file]) {
            println!("cargo::rerun-if-changed={}", workspace.join(p).display());
        }
    }
    if let Some(reference) = git(&["symbolic-ref", "-q", "HEAD"])
        && let Some(p) = git(&["rev-parse", "--git-path", &reference])
    {
        println!("cargo::rerun-if-changed={}", workspace.join(p).display());
    }
    for dir in [
        "Cargo.toml",
        "sim-core",
        "results",
        "report",
        "proto",
        "coordinator/src",
        "coordinator/Cargo.toml",
    ] {
        println!("cargo::rerun-if-changed={}", workspace.join(dir).display());
    }
}

/// The version of `krate` in the text of a `Cargo.lock` (the first, if several).
fn locked_version(lock: &str, krate: &str) -> Option<String> {
    let name = format!("name = \"{krate}\"");
    let mut lines = lock.lines();
    while let Some(line) = lines.next() {
        if line.trim() == name {
            let next = lines.next()?.trim();
            return next
                .strip_prefix("version = \"")
                .and_then(|v| v.strip_suffix('"'))
                .map(str::to_string);
        }
    }
    None
}

/// The trimmed standard output of a command that succeeded.
fn output(cmd: &mut Command) -> Option<String> {
    let out = cmd.output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}
