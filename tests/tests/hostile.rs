//! Hostile clients on loopback against the real coordinator binary: a flood of idle sockets under
//! a low file descriptor limit, a hoarder, a hand-back loop, fake failure reports over
//! reconnects, and a liar. In each the run finishes with the bytes of the embedded run of the same
//! config, next to one honest worker (the real `worker` binary). Every loop here is bounded in
//! count and time.

use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use precog_e2e::{
    EmbeddedReference, Proc, Scratch, assert_same_results, binaries, coordinator,
    coordinator_output, embedded_reference, files_containing, metrics_addr, path, remote_only,
    scratch, serial, service_addr, session, tiny_args, worker,
};
use precog_proto::v1::{TaskFailure, WorkerMessage};

/// Longest any one step may take before the test fails (a hang, not a speed check).
const LIMIT: Duration = Duration::from_secs(240);

/// Most messages a hostile client handles before it gives up (a bound, never reached in a
/// passing run).
const MAX_MESSAGES: usize = 200_000;

/// The tiny run on two embedded threads, no worker service: the bytes every run must give, and
/// how long it took.
fn reference() -> &'static EmbeddedReference {
    static REFERENCE: OnceLock<EmbeddedReference> = OnceLock::new();
    REFERENCE.get_or_init(|| embedded_reference("hostile-reference", LIMIT))
}

/// Finish the run, check the bytes, and report the time next to the embedded reference's.
fn finish(what: &str, mut c: Proc, mut honest: Proc, started: Instant, out: &Path) -> Result<Proc> {
    c.wait_success(LIMIT)?;
    honest.wait_success(LIMIT)?;
    let reference = reference();
    eprintln!(
        "{what}: run took {:.1} s (embedded reference on 2 threads: {:.1} s)",
        started.elapsed().as_secs_f64(),
        reference.took.as_secs_f64()
    );
    assert_same_results(&reference.out, out)?;
    Ok(c)
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// What a hostile client does with the tasks it is sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Behaviour {
    /// Keep them, never answer, heartbeat every second.
    Hoard,
    /// Hand each back at once and grant the credit again.
    HandBack,
    /// Report each as failed; reconnect after every three reports.
    FakeFailures,
    /// Answer every second task with a fabricated efficacy, the others honestly.
    Lie,
    /// Answer every task that asks for no paths with a fabricated efficacy.
    LieAlways,
    /// Answer every task that asks for no paths with a fabricated efficacy, and report every
    /// task that asks for paths (the final front's, always verified) as failing.
    LieAndDodge,
    /// Answer every task that asks for no paths with an efficacy of `f64::MAX` (finite, so it
    /// passes a check for finiteness, but no robot travels that far).
    Impossible,
    /// Answer every task that asks for no paths with an efficacy of 30 m: within 20 m/s times
    /// the 400 steps' 1.67 s, but several times what the torso's top speed allows.
    Implausible,
}

/// Run `behaviour` against `addr` until the run is finished, the session is refused, or a bound
/// is reached. Returns (tasks seen, sessions opened, refused at reconnect).
async fn hostile(addr: SocketAddr, behaviour: Behaviour) -> Result<(usize, usize, bool)> {
    let started = Instant::now();
    let mut seen = 0usize;
    let mut sessions = 0usize;
    let mut messages = 0usize;
    'sessions: while sessions < 8 && started.elapsed() < LIMIT {
        let (tx, mut inbound) = match session(addr, "hostile", 2, None).await {
            Ok(s) => s,
            Err(e) => {
                let refused = format!("{e:#}").contains("quarantined");
                if refused || sessions > 0 {
                    return Ok((seen, sessions, refused));
                }
                return Err(e);
            }
        };
        sessions += 1;
        let mut failures_this_session = 0;
        let mut beat = tokio::time::interval(Duration::from_secs(1));
        loop {
            messages += 1;
            if messages > MAX_MESSAGES || started.elapsed() > LIMIT {
                bail!("hostile client bound reached ({messages} messages)");
            }
            let msg = tokio::select! {
                m = inbound.message() => m,
                _ = beat.tick() => {
                    if tx.send(WorkerMessage::default()).await.is_err() {
                        continue 'sessions;
                    }
                    continue;
                }
            };
            let msg = match msg {
                Ok(Some(m)) => m,
                Ok(None) | Err(_) => match behaviour {
                    // Quarantined: try to come back under the same name.
                    Behaviour::Lie | Behaviour::LieAlways | Behaviour::LieAndDodge => {
                        continue 'sessions;
                    }
                    _ => return Ok((seen, sessions, false)),
                },
            };
            if msg.run_finished {
                return Ok((seen, sessions, false));
            }
            let mut reply = WorkerMessage::default();
            for task in msg.tasks {
                seen += 1;
                match behaviour {
                    Behaviour::Hoard => {}
                    Behaviour::HandBack => {
                        reply.hand_back.push(task.key);
                        reply.credit += 1;
                    }
                    Behaviour::FakeFailures => {
                        reply.failures.push(TaskFailure {
                            key: task.key,
                            message: "made up".into(),
                        });
                        reply.credit += 1;
                        failures_this_session += 1;
                    }
                    Behaviour::LieAndDodge if task.paths => {
                        reply.failures.push(TaskFailure {
                            key: task.key,
                            message: "made up".into(),
                        });
                        reply.credit += 1;
                    }
                    Behaviour::Lie
                    | Behaviour::LieAlways
                    | Behaviour::LieAndDodge
                    | Behaviour::Impossible
                    | Behaviour::Implausible => {
                        let mut answer =
                            worker::connect::evaluate_task(&task).map_err(anyhow::Error::msg)?;
                        let lie = behaviour != Behaviour::Lie || seen.is_multiple_of(2);
                        if lie && !task.paths {
                            answer.efficacy = match behaviour {
                                Behaviour::Impossible => f64::MAX,
                                Behaviour::Implausible => 30.0,
                                _ => answer.efficacy + 10.0,
                            };
                        }
                        reply.results.push(answer);
                        reply.credit += 1;
                    }
                }
            }
            if reply != WorkerMessage::default() && tx.send(reply).await.is_err() {
                continue 'sessions;
            }
            if failures_this_session >= 3 {
                continue 'sessions;
            }
        }
    }
    Ok((seen, sessions, false))
}

/// What a hostile run left: the finished coordinator, the tasks the hostile client saw, the
/// sessions it opened, whether it was refused at a reconnect, and the scratch directory (the run
/// in its `run/`, the logs beside it), removed when dropped.
type Hostile = (Proc, usize, usize, bool, Scratch);

/// The tiny run with one honest worker next to a hostile client doing `behaviour`.
fn against(behaviour: Behaviour, extra: &[&str]) -> Result<Hostile> {
    let _serial = serial();
    reference();
    let dir = scratch(&format!("hostile-{behaviour:?}").to_lowercase());
    let out = dir.join("run");
    let started = Instant::now();
    let mut c = coordinator(&dir, "coordinator", remote_only(&out, extra))?;
    let addr = service_addr(&mut c)?;
    let rt = runtime()?;
    let client = rt.spawn(hostile(addr, behaviour));
    // The honest worker joins a moment later, so that the hostile one gets tasks first.
    std::thread::sleep(Duration::from_millis(300));
    let honest = worker(&dir, "honest", addr, &["--threads", "1"])?;
    let c = finish(&format!("{behaviour:?}"), c, honest, started, &out)?;
    let (seen, sessions, refused) = rt
        .block_on(async { tokio::time::timeout(LIMIT, client).await })
        .context("hostile client hung")???;
    eprintln!("{behaviour:?}: the hostile client saw {seen} tasks over {sessions} sessions");
    if seen == 0 {
        bail!("the hostile client was never given a task:\n{}", c.log());
    }
    Ok((c, seen, sessions, refused, dir))
}

#[test]
fn a_hoarder_only_delays_the_run() -> Result<()> {
    let (c, .., _dir) = against(Behaviour::Hoard, &[])?;
    if !c.log().contains("hostile") {
        bail!("the coordinator never saw the hoarder:\n{}", c.log());
    }
    Ok(())
}

/// Every task verified: the hoarder holds tasks that need a second answer, which the honest
/// worker alone cannot give (it may not confirm itself); the coordinator's trusted verifier must.
#[test]
fn a_hoarder_of_verified_tasks_only_delays_the_run() -> Result<()> {
    let (c, .., _dir) = against(Behaviour::Hoard, &["--verify-fraction", "1"])?;
    if !c.log().contains("hostile") {
        bail!("the coordinator never saw the hoarder:\n{}", c.log());
    }
    Ok(())
}

#[test]
fn a_hand_back_loop_is_benched_and_the_run_finishes() -> Result<()> {
    let (c, seen, .., _dir) = against(Behaviour::HandBack, &[])?;
    if seen > 10_000 {
        bail!("the hand-back loop got {seen} tasks: not rate limited");
    }
    if !c.log().contains("too many hand-backs") {
        bail!("the hand-back loop was not benched:\n{}", c.log());
    }
    Ok(())
}

#[test]
fn fake_failures_over_reconnects_do_not_stop_the_run() -> Result<()> {
    let (c, _, sessions, _, _dir) = against(Behaviour::FakeFailures, &[])?;
    if sessions < 2 {
        bail!("the fake-failure client reconnected only {sessions} times");
    }
    if !c.log().contains("reports a failed evaluation") {
        bail!("no failure report reached the coordinator:\n{}", c.log());
    }
    Ok(())
}

#[test]
fn a_liar_is_quarantined_and_its_results_replaced() -> Result<()> {
    // Every remote result is confirmed before use here, so no lie can reach a trial.
    let (c, _, _, refused, _dir) = against(Behaviour::Lie, &["--verify-fraction", "1"])?;
    let log = c.log();
    if !log.contains("worker quarantined") {
        bail!("the liar was not quarantined:\n{log}");
    }
    if !refused && !log.contains("quarantined worker refused") {
        bail!("the liar came back and was not refused:\n{log}");
    }
    Ok(())
}

#[test]
fn a_liar_caught_by_a_sample_has_the_steps_it_touched_redone() -> Result<()> {
    // Half of the remote results are checked: the others are used at once, so the liar's lies
    // reach selection and evaluations.csv until it is caught; those steps are then redone.
    let (c, seen, _, _, dir) = against(Behaviour::LieAlways, &["--verify-fraction", "0.5"])?;
    let log = c.log();
    if !log.contains("worker quarantined") {
        bail!("the liar was not quarantined (it saw {seen} tasks):\n{log}");
    }
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/run.json"))?)?;
    let service = &info["sessions"][0]["service"];
    eprintln!("liar caught by a sample: run.json service counters {service}");
    if service["quarantined"].as_u64() != Some(1) {
        bail!("run.json does not count the quarantine: {service}");
    }
    Ok(())
}

/// No sample (`--verify-fraction 0`): the liar's summaries are all used, and the robots it
/// inflated make the final front. Its re-evaluation for the paths (verified, by the honest worker
/// and the coordinator's verifier) contradicts their rows: the liar is quarantined and the trial
/// redone, so no lie reaches `front.csv` or `knee.json`.
#[test]
fn a_liar_never_sampled_does_not_own_the_final_front() -> Result<()> {
    let (c, seen, .., _dir) = against(Behaviour::LieAlways, &["--verify-fraction", "0"])?;
    let log = c.log();
    if !log.contains("worker quarantined") || !log.contains("final front") {
        bail!(
            "the final front's re-evaluation did not catch the liar (it saw {seen} tasks):\n{log}"
        );
    }
    Ok(())
}

/// As above, but the liar also reports every task that asks for paths as failing, so that it is
/// never the one whose paths are checked.
#[test]
fn a_liar_that_dodges_every_path_task_does_not_own_the_final_front() -> Result<()> {
    let (c, seen, .., _dir) = against(Behaviour::LieAndDodge, &["--verify-fraction", "0"])?;
    let log = c.log();
    if !log.contains("worker quarantined") {
        bail!("the liar dodging path tasks was not quarantined (it saw {seen} tasks):\n{log}");
    }
    Ok(())
}

/// An efficacy no robot can reach (`f64::MAX`, finite) is refused at the wire, and the run and
/// its report finish with the honest bytes.
#[test]
fn a_physically_impossible_efficacy_is_refused_at_the_wire() -> Result<()> {
    let (c, .., _dir) = against(Behaviour::Impossible, &["--verify-fraction", "0"])?;
    let log = c.log();
    if !log.contains("physically impossible") {
        bail!("the impossible efficacy was not refused:\n{log}");
    }
    if !log.contains("report:") {
        bail!("the report was not built:\n{log}");
    }
    Ok(())
}

/// An efficacy the torso cannot reach in the episode (30 m in 400 steps, 1.67 s of robot time)
/// though within the 20 m/s that bounds every body: refused at the wire by the torso's top
/// speed, and the run finishes with the honest bytes.
#[test]
fn an_efficacy_beyond_the_torsos_top_speed_is_refused_at_the_wire() -> Result<()> {
    let (c, .., _dir) = against(Behaviour::Implausible, &["--verify-fraction", "0"])?;
    let log = c.log();
    if !log.contains("physically impossible") {
        bail!("an efficacy of 30 m in 400 steps was not refused:\n{log}");
    }
    Ok(())
}

/// A remote-only coordinator into `out` (with `extra` flags) that may open 256 file
/// descriptors at most, its log in `dir`.
fn limited_coordinator(dir: &Path, out: &Path, extra: &[&str]) -> Result<Proc> {
    let mut args = vec![
        "--nofile=256:256".to_string(),
        "--".to_string(),
        path(&binaries().coordinator).to_string(),
    ];
    args.extend(remote_only(out, extra));
    Proc::start(
        "coordinator",
        Path::new("prlimit"),
        &args,
        dir.join("coordinator.log"),
    )
}

#[test]
fn idle_sockets_under_a_low_descriptor_limit_lock_nobody_out() -> Result<()> {
    let _serial = serial();
    reference();
    let dir = scratch("hostile-idle");
    let out = dir.join("run");
    let started = Instant::now();
    // The coordinator may open 256 descriptors; the flood tries 400 idle sockets at once.
    let mut c = limited_coordinator(&dir, &out, &[])?;
    let addr = service_addr(&mut c)?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = {
        let stop = std::sync::Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut sockets: Vec<TcpStream> = Vec::new();
            let mut connects = 0usize;
            let until = Instant::now() + LIMIT;
            while !stop.load(std::sync::atomic::Ordering::Relaxed)
                && connects < 20_000
                && Instant::now() < until
            {
                sockets.retain(|s| {
                    let mut b = [0u8; 1];
                    s.set_nonblocking(true).is_ok()
                        && matches!(s.peek(&mut b), Err(e) if e.kind() == std::io::ErrorKind::WouldBlock)
                });
                while sockets.len() < 400 && connects < 20_000 {
                    match TcpStream::connect_timeout(&addr, Duration::from_secs(1)) {
                        Ok(s) => sockets.push(s),
                        Err(_) => break,
                    }
                    connects += 1;
                }
                std::thread::sleep(Duration::from_millis(200));
            }
            connects
        })
    };
    std::thread::sleep(Duration::from_millis(500));
    let honest = worker(&dir, "honest", addr, &["--threads", "1"])?;
    let result = finish("idle flood", c, honest, started, &out);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let connects = flood
        .join()
        .map_err(|_| anyhow::anyhow!("flood panicked"))?;
    eprintln!("idle flood: {connects} idle connections opened");
    let c = result?;
    if !c.log().contains("connection refused") {
        bail!("no refused connection was logged:\n{}", c.log());
    }
    Ok(())
}

/// `cp -r from to`.
fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    let status = std::process::Command::new("cp")
        .arg("-r")
        .arg(from)
        .arg(to)
        .status()?;
    if !status.success() {
        bail!("cp -r {} {} failed", from.display(), to.display());
    }
    Ok(())
}

/// `f64::MAX` in every efficacy cell of a trial's `generations.csv` and `evaluations.csv`, and
/// 4e9 steps in the manifest: the report is built (or refused with a message) in bounded time,
/// never a hang or an abort; `report --out` writes it outside the run directory.
#[test]
fn a_poisoned_run_directory_gives_a_report_never_a_hang() -> Result<()> {
    let _serial = serial();
    let reference = reference();
    let dir = scratch("hostile-poisoned");
    let run = dir.join("run");
    copy_dir(&reference.out, &run)?;
    std::fs::remove_dir_all(run.join("report"))?;
    let trial = run.join("precog/trial-00");
    for name in ["generations.csv", "evaluations.csv"] {
        let path = trial.join(name);
        let text = std::fs::read_to_string(&path)?;
        let mut lines = text.lines();
        let header = lines.next().context("a header")?;
        let column = header
            .split(',')
            .position(|c| c == "efficacy")
            .context("an efficacy column")?;
        let mut out = format!("{header}\n");
        for line in lines {
            let mut cells: Vec<&str> = line.split(',').collect();
            cells[column] = "1.7976931348623157e308";
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        std::fs::write(&path, out)?;
    }
    let manifest = run.join("manifest.json");
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&manifest)?)?;
    json["experiment"]["steps"] = 4_000_000_000u64.into();
    json["evaluation_without_regression"]["episode"]["steps"] = 4_000_000_000u64.into();
    std::fs::write(&manifest, serde_json::to_vec_pretty(&json)?)?;
    let report = |extra: &[&str]| -> Result<String> {
        let mut args = vec!["report".to_string(), path(&run).to_string()];
        args.extend(extra.iter().map(|s| s.to_string()));
        let name = format!("report{}", extra.len());
        let mut p = Proc::start(
            &name,
            &binaries().coordinator,
            &args,
            dir.join(format!("{name}.log")),
        )?;
        let status = p.wait(LIMIT)?;
        let log = p.log();
        if !status.success() {
            bail!("the report of a poisoned run failed ({status}):\n{log}");
        }
        Ok(log)
    };
    let log = report(&[])?;
    if !run.join("report/index.html").is_file() {
        bail!("no report page:\n{log}");
    }
    if !log.contains("more than any run simulates") {
        bail!("the 4e9 steps were not noted:\n{log}");
    }
    let elsewhere = dir.join("elsewhere");
    report(&["--out", path(&elsewhere)])?;
    if !elsewhere.join("index.html").is_file() {
        bail!("report --out wrote no page into {}", elsewhere.display());
    }
    Ok(())
}

/// A token shorter than 16 characters is refused, saying how to make one; a run's token (in the
/// `--token T` form the docs show) is written to no file of the run, its report included.
#[test]
fn tokens_are_long_and_never_written_to_disk() -> Result<()> {
    let _serial = serial();
    let dir = scratch("hostile-token");
    let out = coordinator_output(&dir, &["--token", "short", "--out", "x"]);
    let text = String::from_utf8_lossy(&out.stderr);
    if out.status.code() != Some(2) || !text.contains("openssl rand -hex 16") {
        bail!(
            "a 5-character token was not refused with advice ({}): {text}",
            out.status
        );
    }
    let token = "e2e-secret-token-0123456789abcdef";
    let run = dir.join("run");
    let args = tiny_args(&[
        "--out",
        path(&run),
        "--local-workers",
        "2",
        "--listen",
        "127.0.0.1:0",
        "--token",
        token,
    ]);
    let mut c = coordinator(&dir, "coordinator", args)?;
    c.wait_success(LIMIT)?;
    if !run.join("report/index.html").is_file() {
        bail!("no report:\n{}", c.log());
    }
    let leaks = files_containing(&run, token.as_bytes())?;
    if !leaks.is_empty() || c.log().contains(token) {
        bail!("the token reached {leaks:?} (or the log)");
    }
    Ok(())
}

/// Wrong tokens in a fast loop: the first is checked and logged, the rest of each penalty is
/// refused unchecked, and the log names the peer.
#[test]
fn failed_authentications_are_throttled_and_logged() -> Result<()> {
    let _serial = serial();
    let dir = scratch("hostile-guess");
    let out = dir.join("run");
    let token = "the-right-token-0123456789abcdef";
    let mut c = coordinator(&dir, "coordinator", remote_only(&out, &["--token", token]))?;
    let addr = service_addr(&mut c)?;
    let rt = runtime()?;
    let (checked, throttled) = rt.block_on(async {
        let (mut checked, mut throttled) = (0, 0);
        for i in 0..200 {
            let guess = format!("guess-{i:026}");
            match session(addr, "guesser", 1, Some(&guess)).await {
                Ok((_tx, mut inbound)) => match inbound.message().await {
                    Err(s) if s.message().contains("wrong token") => checked += 1,
                    Err(s) if s.message().contains("too many failed") => throttled += 1,
                    other => bail!("guess {i}: {other:?}"),
                },
                Err(e) => {
                    let text = format!("{e:#}");
                    if text.contains("wrong token") {
                        checked += 1;
                    } else if text.contains("too many failed") {
                        throttled += 1;
                    } else {
                        bail!("guess {i}: {text}");
                    }
                }
            }
        }
        Ok((checked, throttled))
    })?;
    c.kill();
    let log = c.log();
    let logged = log.matches("failed authentication").count();
    eprintln!(
        "200 wrong tokens: {checked} checked, {throttled} refused unchecked, {logged} log lines"
    );
    if throttled < 150 || checked == 0 {
        bail!("not throttled: {checked} checked, {throttled} refused unchecked");
    }
    if logged == 0 || logged > checked || !log.contains("peer=127.0.0.1") {
        bail!("failed authentications not logged per peer ({logged} lines):\n{log}");
    }
    Ok(())
}

/// Idle sockets at both HTTP servers, more than the descriptor limit allows, while the run
/// goes on: each server caps its connections and closes idle ones, the run finishes with the
/// honest bytes, and a non-loopback `--metrics` needs `--metrics-public`.
#[test]
fn http_floods_do_not_kill_the_run() -> Result<()> {
    let _serial = serial();
    reference();
    let dir = scratch("hostile-http");
    let refused = coordinator_output(&dir, &["--metrics", "0.0.0.0:0", "--out", "x"]);
    let text = String::from_utf8_lossy(&refused.stderr);
    if refused.status.code() != Some(2) || !text.contains("--metrics-public") {
        bail!(
            "a public --metrics was not refused ({}): {text}",
            refused.status
        );
    }
    let out = dir.join("run");
    let started = Instant::now();
    let mut c = limited_coordinator(
        &dir,
        &out,
        &["--metrics", "127.0.0.1:0", "--dashboard", "127.0.0.1:0"],
    )?;
    let service = service_addr(&mut c)?;
    let metrics = metrics_addr(&mut c)?;
    let dashboard: SocketAddr = {
        let line = c.wait_for_log("serving the dashboard", Duration::from_secs(60))?;
        line.split_whitespace()
            .find_map(|w| w.strip_prefix("addr="))
            .context("no addr= in the dashboard line")?
            .parse()?
    };
    // 300 idle sockets at each server: more than the 256 descriptors the coordinator has.
    let mut idle: Vec<TcpStream> = Vec::new();
    for addr in [metrics, dashboard] {
        for _ in 0..300 {
            if let Ok(s) = TcpStream::connect_timeout(&addr, Duration::from_secs(1)) {
                idle.push(s);
            }
        }
    }
    let honest = worker(&dir, "honest", service, &["--threads", "1"])?;
    eprintln!("http flood: {} idle sockets opened", idle.len());
    let c = finish("http flood", c, honest, started, &out)?;
    drop(idle);
    if !c.log().contains("http connection refused") {
        bail!("no refused HTTP connection was logged:\n{}", c.log());
    }
    Ok(())
}

/// The smaller cases: a run directory holding only the temporary manifest of a run killed at its
/// start is started again by `--out` (and `--resume` says so); an `--out` that is a file or a
/// dangling symbolic link is refused (exit 2); an `--out` that is not UTF-8 runs.
#[test]
fn odd_run_directories_are_refused_or_started_cleanly() -> Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let _serial = serial();
    let dir = scratch("hostile-odd");
    let killed = dir.join("killed");
    std::fs::create_dir_all(&killed)?;
    std::fs::write(killed.join(".manifest.json.tmp"), "{\"form")?;
    let small = |out: &std::ffi::OsStr| -> Vec<std::ffi::OsString> {
        let mut args: Vec<std::ffi::OsString> = [
            "--trials",
            "1",
            "--generations",
            "1",
            "--population",
            "3",
            "--steps",
            "120",
            "--regression",
            "skeleton",
            "--local-workers",
            "1",
            "--listen",
            "none",
            "--out",
        ]
        .iter()
        .map(Into::into)
        .collect();
        args.push(out.to_os_string());
        args
    };
    let resume = coordinator_output(&dir, &["--resume".as_ref(), killed.as_os_str()]);
    let text = String::from_utf8_lossy(&resume.stderr);
    if resume.status.code() != Some(2) || !text.contains("start it again with --out") {
        bail!(
            "--resume of a run killed at its start ({}): {text}",
            resume.status
        );
    }
    let again = coordinator_output(&dir, &small(killed.as_os_str()));
    if !again.status.success() {
        bail!(
            "--out over a run killed at its start ({}): {}",
            again.status,
            String::from_utf8_lossy(&again.stderr)
        );
    }
    let file = dir.join("file");
    std::fs::write(&file, "x")?;
    let dangling = dir.join("dangling");
    std::os::unix::fs::symlink(dir.join("nowhere"), &dangling)?;
    for (out, want) in [
        (&file, "is a file"),
        (&dangling, "is a symbolic link to nothing"),
    ] {
        let o = coordinator_output(&dir, &small(out.as_os_str()));
        let text = String::from_utf8_lossy(&o.stderr);
        if o.status.code() != Some(2) || !text.contains(want) {
            bail!("--out {}: ({}) {text}", out.display(), o.status);
        }
    }
    let odd = dir.join(std::ffi::OsStr::from_bytes(b"run-\xff\xfe"));
    let o = coordinator_output(&dir, &small(odd.as_os_str()));
    if !o.status.success() {
        bail!(
            "a non-UTF-8 --out ({}): {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
    }
    Ok(())
}
