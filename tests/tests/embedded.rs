//! The coordinator binary with embedded workers: determinism across worker counts and across a
//! SIGKILL and `--resume`, and clear refusals of bad input.

use std::process::{Command, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};

use precog_e2e::{assert_same_results, binaries, result_files, scratch};

/// A small real run: 2 trials per method, 3 generations, short episodes.
fn small_run(out: &std::path::Path, workers: usize) -> Command {
    let mut cmd = Command::new(&binaries().coordinator);
    cmd.args(["--trials", "2", "--generations", "3", "--population", "4"])
        .args(["--steps", "400", "--seed", "11"])
        .args(["--local-workers", &workers.to_string(), "--listen", "none"])
        .arg("--out")
        .arg(out)
        .env("RUST_LOG", "warn");
    cmd
}

fn run_ok(mut cmd: Command) {
    let out = cmd.output().expect("coordinator starts");
    assert!(
        out.status.success(),
        "coordinator failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn same_results_with_one_or_three_workers_and_after_kill_and_resume() {
    let dir = scratch("embedded");
    let (one, three, killed) = (dir.join("one"), dir.join("three"), dir.join("killed"));
    run_ok(small_run(&one, 1));
    run_ok(small_run(&three, 3));
    assert_same_results(&one, &three).unwrap();
    for name in [
        "manifest.json",
        "precog/trial-00/evaluations.csv",
        "precog/trial-01/generations.csv",
        "precog/trial-00/genomes.jsonl",
        "precog/trial-00/front.csv",
        "afpo/trial-01/knee.json",
        "precog/trial-00/logbook.csv",
        "afpo/trial-01/hall-of-fame.json",
    ] {
        assert!(one.join(name).is_file(), "{name} missing");
    }
    assert!(three.join("precog/trial-00/timings.csv").is_file());
    assert!(three.join("run.json").is_file());

    // Kill the run with SIGKILL once a first checkpoint is on disk, then resume it.
    let mut child = small_run(&killed, 2)
        .stderr(Stdio::null())
        .spawn()
        .expect("coordinator starts");
    let start = Instant::now();
    let checkpoint = killed.join("precog/trial-00/checkpoint.json");
    while !checkpoint.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before its first checkpoint"
        );
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no checkpoint appeared"
        );
        sleep(Duration::from_millis(20));
    }
    child.kill().expect("SIGKILL");
    child.wait().unwrap();
    assert_ne!(
        result_files(&killed).unwrap(),
        result_files(&one).unwrap(),
        "the run was killed after it had finished; the resume path went untested"
    );
    let mut resume = Command::new(&binaries().coordinator);
    resume
        .arg("--resume")
        .arg(&killed)
        .args(["--listen", "none"])
        .env("RUST_LOG", "warn");
    run_ok(resume);
    assert_same_results(&one, &killed).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Run the coordinator with `args` and return (exit code, stderr).
fn refused(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(&binaries().coordinator)
        .args(args)
        .output()
        .expect("coordinator starts");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_flags_get_one_clear_line_and_exit_code_2() {
    let dir = scratch("flags");
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["--trials", "-3", "--out", out], "trials"),
        (vec!["--method", "both-ish", "--out", out], "both-ish"),
        (vec!["--population", "1", "--out", out], "population"),
        (vec!["--generations", "x", "--out", out], "generations"),
        (vec!["--preset", "hexapod", "--out", out], "hexapod"),
        (vec!["--regression", "slow", "--out", out], "slow"),
        (vec!["--resume", dir.to_str().unwrap()], "not a precog run"),
    ] {
        let (code, stderr) = refused(&args);
        assert_eq!(code, Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
    }
    assert!(
        !std::path::Path::new(out).exists(),
        "a refused run wrote {out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
