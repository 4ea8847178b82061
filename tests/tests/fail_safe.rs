//! The coordinator binary fails safe (issue #14): bad input (TLS files, numbers too big for the
//! machine or the wire) is one line, exit code 2 and nothing written; 200 trials run under a
//! small descriptor limit; a full disk and a SIGTERM leave a run directory whose `run.json` says
//! what happened and that resumes to byte-identical results; a resume refuses a deleted
//! checkpoint and an altered file; a second coordinator on a run directory is refused.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};

use precog_e2e::{assert_same_results, binaries, coordinator, result_files, scratch, serial};

/// The coordinator with `args`, logging warnings only, in `cwd`.
fn command(cwd: &Path, args: &[&str]) -> Command {
    let mut cmd = Command::new(&binaries().coordinator);
    cmd.current_dir(cwd)
        .args(args)
        .env("RUST_LOG", "warn")
        .env("NO_COLOR", "1")
        .env_remove("PRECOG_TOKEN");
    cmd
}

fn output(mut cmd: Command) -> Output {
    cmd.output().expect("the coordinator starts")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Assert a refusal: exit code 2 and one line holding every needle.
fn assert_refused(out: &Output, needles: &[&str], what: &str) {
    let text = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{what}: {text}");
    assert_eq!(text.trim().lines().count(), 1, "{what}: {text}");
    for n in needles {
        assert!(text.contains(n), "{what}: {n:?} not in {text}");
    }
}

/// The small real experiment of these tests (the cheapest regression budget), serving workers
/// on `listen`.
fn small(generations: u32, listen: &str) -> Vec<String> {
    let g = generations.to_string();
    [
        "--trials",
        "1",
        "--generations",
        &g,
        "--population",
        "3",
        "--steps",
        "120",
        "--seed",
        "7",
        "--regression",
        "skeleton",
        "--listen",
        listen,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn small_run(out: &Path, generations: u32, workers: usize) -> Command {
    let mut cmd = command(Path::new("."), &[]);
    cmd.args(small(generations, "none"))
        .args(["--local-workers", &workers.to_string()])
        .arg("--out")
        .arg(out);
    cmd
}

fn resume(dir: &Path) -> Command {
    let mut cmd = command(
        Path::new("."),
        &["--listen", "none", "--local-workers", "2"],
    );
    cmd.arg("--resume").arg(dir);
    cmd
}

fn run_ok(cmd: Command) {
    let out = output(cmd);
    assert!(out.status.success(), "coordinator failed: {}", stderr(&out));
}

/// The last session of `dir/run.json`: (status, ended).
fn last_session(dir: &Path) -> (String, Option<String>) {
    let text = fs::read_to_string(dir.join("run.json")).expect("run.json");
    let info: serde_json::Value = serde_json::from_str(&text).expect("run.json parses");
    let last = info["sessions"]
        .as_array()
        .and_then(|s| s.last())
        .cloned()
        .expect("a session");
    (
        last["status"].as_str().unwrap_or_default().to_string(),
        last["ended"].as_str().map(str::to_string),
    )
}

/// Files of the run in `dir` (not its report) and their sizes.
fn sizes(dir: &Path) -> Vec<(PathBuf, u64)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p == dir.join("report") {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else {
                let len = fs::metadata(&p).unwrap().len();
                out.push((p, len));
            }
        }
    }
    out
}

fn openssl() -> bool {
    Command::new("openssl")
        .arg("version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A self-signed certificate and its key in `dir` as `<name>.crt` / `<name>.key`.
fn self_signed(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    let (cert, key) = (
        dir.join(format!("{name}.crt")),
        dir.join(format!("{name}.key")),
    );
    let status = Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
        ])
        .args(["-nodes", "-days", "2", "-subj", "/CN=localhost", "-keyout"])
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("openssl runs");
    assert!(status.success(), "openssl req failed");
    (cert, key)
}

#[test]
fn bad_tls_files_are_refused_before_anything_is_written() {
    let _serial = serial();
    let dir = scratch("fail-safe-tls");
    let out = dir.join("out");
    let garbage = dir.join("garbage.pem");
    fs::write(&garbage, "this is not a certificate\n").unwrap();
    let empty_pem = dir.join("bad-base64.pem");
    fs::write(
        &empty_pem,
        "-----BEGIN CERTIFICATE-----\n!!!!\n-----END CERTIFICATE-----\n",
    )
    .unwrap();
    let mut cases: Vec<(PathBuf, PathBuf, &str, PathBuf)> = vec![
        (
            garbage.clone(),
            garbage.clone(),
            "tls-cert",
            garbage.clone(),
        ),
        (
            empty_pem.clone(),
            garbage.clone(),
            "tls-cert",
            empty_pem.clone(),
        ),
    ];
    let mut valid = None;
    if openssl() {
        let (cert, key) = self_signed(&dir, "a");
        let (_, other_key) = self_signed(&dir, "b");
        cases.push((cert.clone(), garbage.clone(), "tls-key", garbage.clone()));
        cases.push((cert.clone(), other_key.clone(), "tls-key", other_key));
        valid = Some((cert, key));
    } else {
        eprintln!("openssl is missing: only unparsable certificates are tried");
    }
    for (cert, key, field, named) in &cases {
        let mut cmd = command(&dir, &["--tls-cert"]);
        cmd.arg(cert)
            .arg("--tls-key")
            .arg(key)
            .arg("--out")
            .arg(&out);
        cmd.args(small(0, "127.0.0.1:0"));
        let o = output(cmd);
        let what = format!("{field} {}", named.display());
        assert_refused(&o, &[field, &named.display().to_string()], &what);
        assert!(
            !out.exists(),
            "{what}: the refused run created {}",
            out.display()
        );
    }
    // The same flags with a good pair run.
    if let Some((cert, key)) = valid {
        let mut cmd = command(&dir, &["--tls-cert"]);
        cmd.arg(&cert)
            .arg("--tls-key")
            .arg(&key)
            .arg("--out")
            .arg(&out);
        cmd.args(small(0, "127.0.0.1:0"));
        cmd.args(["--local-workers", "2"]);
        let o = output(cmd);
        assert!(o.status.success(), "a good TLS pair: {}", stderr(&o));
        assert_eq!(last_session(&out).0, "finished");
    }
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn numbers_too_big_for_the_machine_or_the_wire_are_refused() {
    let _serial = serial();
    let dir = scratch("fail-safe-numbers");
    let out = dir.join("out");
    let out_s = out.to_str().unwrap();
    let config = dir.join("huge.toml");
    fs::write(&config, "local-workers = 100000\n").unwrap();
    let config_s = config.to_str().unwrap();
    let cases: [(&[&str], &[&str]); 8] = [
        (
            &["--local-workers", "100000"],
            &["local-workers = 100000", "per core"],
        ),
        (&["--config", config_s], &["local-workers = 100000"]),
        (
            &["--population", "4294967295"],
            &["population = 4294967295", "memory"],
        ),
        (
            &["--steps", "9223372036854775807"],
            &["steps = 9223372036854775807", "message limit"],
        ),
        (
            &["--steps", "400", "--horizon", "100000000"],
            &["horizon = 100000000", "message limit"],
        ),
        (
            &["--trials", "4294967295"],
            &["trials = 4294967295", "memory"],
        ),
        (
            &["--generations", "4294967295"],
            &["generations = 4294967295", "free"],
        ),
        (
            &["--resume", out_s, "--local-workers", "100000"],
            &["local-workers = 100000"],
        ),
    ];
    for (args, needles) in cases {
        // Without --out, too: the default runs/run-<time> must not appear either.
        for with_out in [true, false] {
            if !with_out && args.contains(&"--resume") {
                continue;
            }
            let mut cmd = command(&dir, args);
            if with_out && !args.contains(&"--resume") {
                cmd.args(["--out", out_s]);
            }
            let o = output(cmd);
            assert_refused(&o, needles, &format!("{args:?}"));
            assert!(!out.exists(), "{args:?} created {out_s}");
            assert!(!dir.join("runs").exists(), "{args:?} created runs/");
        }
    }
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn two_hundred_trials_run_under_a_small_descriptor_limit() {
    let _serial = serial();
    if Command::new("prlimit").arg("--version").output().is_err() {
        eprintln!("prlimit (util-linux) is missing: skipped");
        return;
    }
    let dir = scratch("fail-safe-nofile");
    let out = dir.join("out");
    // 200 trials under 256 descriptors: one open file per trial would not fit (four did before).
    let o = Command::new("prlimit")
        .arg("--nofile=256")
        .arg(&binaries().coordinator)
        .args([
            "--trials",
            "200",
            "--method",
            "precog",
            "--generations",
            "1",
        ])
        .args(["--population", "2"])
        .args(["--steps", "20", "--regression", "skeleton", "--seed", "3"])
        .args(["--local-workers", "2", "--listen", "none", "--out"])
        .arg(&out)
        .env("RUST_LOG", "warn")
        .output()
        .expect("prlimit runs");
    assert!(o.status.success(), "{}", stderr(&o));
    for t in [0, 199] {
        let knee = out.join(format!("precog/trial-{t:02}/knee.json"));
        assert!(knee.is_file(), "{} missing", knee.display());
    }
    assert_eq!(last_session(&out).0, "finished");
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn a_full_disk_and_a_sigterm_leave_a_run_that_resumes_to_the_same_bytes() {
    let _serial = serial();
    let dir = scratch("fail-safe-stops");
    let generations = 6;
    let reference = dir.join("reference");
    run_ok(small_run(&reference, generations, 2));
    assert_eq!(last_session(&reference).0, "finished");

    // A file-size limit below genomes.jsonl's final size and above every other file's: the
    // write that crosses it fails with EFBIG, which must be the error, naming the file.
    let files = sizes(&reference);
    let genomes = files
        .iter()
        .find(|(p, _)| p.ends_with("precog/trial-00/genomes.jsonl"))
        .map(|(_, len)| *len)
        .expect("genomes.jsonl");
    let limit = genomes * 2 / 3;
    let others = files
        .iter()
        .filter(|(p, _)| !p.ends_with("genomes.jsonl"))
        .map(|(_, len)| *len)
        .max()
        .unwrap_or(0);
    assert!(
        others < limit,
        "the file-size limit {limit} would also stop a file of {others} bytes"
    );
    if Command::new("prlimit").arg("--version").output().is_ok() {
        let full = dir.join("full");
        let o = Command::new("prlimit")
            .arg(format!("--fsize={limit}"))
            .arg(&binaries().coordinator)
            .args(small(generations, "none"))
            .args(["--local-workers", "2", "--out"])
            .arg(&full)
            .env("RUST_LOG", "warn")
            .output()
            .expect("prlimit runs");
        let text = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{text}");
        assert!(
            text.contains("genomes.jsonl") && text.contains("too large"),
            "{text}"
        );
        let (status, ended) = last_session(&full);
        assert!(
            status.starts_with("failed: ") && status.contains("genomes.jsonl"),
            "{status}"
        );
        assert!(ended.is_some());
        run_ok(resume(&full));
        assert_same_results(&reference, &full).unwrap();
        assert_eq!(last_session(&full).0, "finished");
    } else {
        eprintln!("prlimit (util-linux) is missing: the full-disk case is skipped");
    }

    // SIGTERM once a generation after the first is checkpointed.
    let stopped = dir.join("stopped");
    let mut args: Vec<String> = small(generations, "none");
    args.extend(["--local-workers", "1", "--out"].map(String::from));
    args.push(stopped.display().to_string());
    let mut proc = coordinator(&dir, "stopped", args).unwrap();
    let generations_csv = stopped.join("afpo/trial-00/generations.csv");
    let start = Instant::now();
    while fs::read_to_string(&generations_csv).map_or(0, |t| t.lines().count()) < 4 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no generation was written"
        );
        sleep(Duration::from_millis(20));
    }
    proc.terminate().unwrap();
    let status = proc.wait(Duration::from_secs(60)).unwrap();
    assert_eq!(status.code(), Some(143), "{}", proc.log());
    assert!(proc.log().contains("stopped by SIGTERM"), "{}", proc.log());
    let (status, ended) = last_session(&stopped);
    assert_eq!(status, "stopped by SIGTERM");
    assert!(ended.is_some());
    assert_ne!(
        result_files(&stopped).unwrap(),
        result_files(&reference).unwrap(),
        "the run had finished before SIGTERM; the stop went untested"
    );
    run_ok(resume(&stopped));
    assert_same_results(&reference, &stopped).unwrap();
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn resume_refuses_a_deleted_checkpoint_and_an_altered_file() {
    let _serial = serial();
    let dir = scratch("fail-safe-resume");
    let run = dir.join("run");
    run_ok(small_run(&run, 2, 2));
    for name in [
        "evaluations.csv",
        "genomes.jsonl",
        "generations.csv",
        "timings.csv",
    ] {
        let path = run.join("precog/trial-00").join(name);
        let good = fs::read(&path).unwrap();
        let mut bad = good.clone();
        // A byte of the last row (a digit or a separator) changed by one bit.
        let at = good.len() - 3;
        bad[at] ^= 1;
        fs::write(&path, &bad).unwrap();
        let o = output(resume(&run));
        assert_refused(&o, &[&path.display().to_string(), "changed"], name);
        fs::write(&path, &good).unwrap();
    }
    let checkpoint = run.join("afpo/trial-00/checkpoint.json");
    let saved = fs::read(&checkpoint).unwrap();
    fs::remove_file(&checkpoint).unwrap();
    let o = output(resume(&run));
    assert_refused(
        &o,
        &[&checkpoint.display().to_string(), "missing"],
        "deleted checkpoint",
    );
    fs::write(&checkpoint, saved).unwrap();
    // Nothing was changed by the refusals: the run resumes (it is finished) and stays the same.
    let before = result_files(&run).unwrap();
    run_ok(resume(&run));
    assert_eq!(result_files(&run).unwrap(), before);
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn a_second_coordinator_on_a_run_directory_is_refused() {
    let _serial = serial();
    let dir = scratch("fail-safe-lock");
    let run = dir.join("run");
    // No local workers and no worker connecting: the first coordinator holds the run open.
    let mut args: Vec<String> = small(2, "127.0.0.1:0");
    args.extend(["--local-workers", "0", "--out"].map(String::from));
    args.push(run.display().to_string());
    let mut first = coordinator(&dir, "first", args).unwrap();
    first
        .wait_for_log("starting", Duration::from_secs(60))
        .unwrap();
    let o = output(resume(&run));
    assert_refused(
        &o,
        &[&run.display().to_string(), "another coordinator"],
        "second",
    );
    let o = output(small_run(&run, 2, 1));
    assert_refused(&o, &["already holds a run"], "second --out");
    first.terminate().unwrap();
    assert_eq!(
        first.wait(Duration::from_secs(60)).unwrap().code(),
        Some(143)
    );
    assert_eq!(last_session(&run).0, "stopped by SIGTERM");
    // The lock ends with its holder.
    run_ok(resume(&run));
    assert_eq!(last_session(&run).0, "finished");
    let _ = fs::remove_dir_all(&dir);
}
