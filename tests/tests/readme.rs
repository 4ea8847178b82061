//! The README's commands leave a clean clone's `git status` clean: every `worker` command of its
//! shell blocks is run as written (with the built binary for `target/release/worker`) in a
//! fresh git repository holding the project's `.gitignore`, and every `coordinator` command's
//! `--out` (too long to run here) must name a directory that `.gitignore` covers.

use std::path::Path;
use std::process::Command;

use precog_e2e::{binaries, scratch, serial, workspace};

/// The command lines of the README's `sh` blocks: comments dropped, `\` continuations joined.
fn commands(readme: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut pending = String::new();
    for line in readme.lines() {
        if line.starts_with("```") {
            in_sh = line == "```sh";
            continue;
        }
        if !in_sh {
            continue;
        }
        let code = line.split(" #").next().unwrap_or_default().trim();
        if code.starts_with('#') || code.is_empty() {
            continue;
        }
        match code.strip_suffix('\\') {
            Some(head) => pending.push_str(head),
            None => {
                pending.push_str(code);
                out.push(std::mem::take(&mut pending));
            }
        }
    }
    out
}

fn git(dir: &Path, args: &[&str]) -> String {
    let o = Command::new("git")
        .current_dir(dir)
        .args(args)
        .output()
        .expect("git runs");
    assert!(o.status.success(), "git {args:?}: {o:?}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn the_readmes_commands_leave_git_status_clean() {
    let _guard = serial();
    let readme = std::fs::read_to_string(workspace().join("README.md")).unwrap();
    let dir = scratch("readme");
    let clone = dir.join("clone");
    std::fs::create_dir_all(&clone).unwrap();
    std::fs::copy(workspace().join(".gitignore"), clone.join(".gitignore")).unwrap();
    git(&clone, &["init", "-q"]);
    git(&clone, &["add", ".gitignore"]);
    git(
        &clone,
        &[
            "-c",
            "user.name=t",
            "-c",
            "user.email=t@t",
            "commit",
            "-qm",
            "ignore",
        ],
    );
    let worker = binaries().worker.display().to_string();
    let mut ran = 0;
    for line in commands(&readme) {
        let words: Vec<&str> = line.split_whitespace().collect();
        if let Some(i) = words.iter().position(|w| *w == "--out")
            && line.contains("target/release/coordinator")
        {
            let out = words.get(i + 1).copied().unwrap_or_default();
            assert!(
                out.starts_with("runs/"),
                "`{line}` writes {out}, which .gitignore does not cover"
            );
        }
        if !(line.starts_with("target/release/worker ") || line.starts_with("mkdir ")) {
            continue;
        }
        let script = line.replace("target/release/worker", &format!("'{worker}'"));
        let o = Command::new("sh")
            .current_dir(&clone)
            .args(["-c", &script])
            .output()
            .expect("sh runs");
        assert!(o.status.success(), "`{line}` failed: {o:?}");
        ran += 1;
    }
    assert!(ran >= 5, "only {ran} README commands were run");
    let status = git(&clone, &["status", "--porcelain", "--untracked-files=all"]);
    assert!(
        status.is_empty(),
        "the README's commands left files git sees:\n{status}"
    );
    assert!(clone.join("runs/local/replay/replay.html").is_file());
}
