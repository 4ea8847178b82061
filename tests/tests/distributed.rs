//! Distributed runs of the real binaries on loopback give the same result files, byte for byte,
//! as the same run on embedded (local) workers: with several workers, with workers killed and
//! added mid-run, with the coordinator killed and resumed, and with a worker that sends garbage.
//! A worker with a wrong token is refused with a clear message.
//!
//! Each test runs the tiny experiment of [`precog_e2e::TINY`]; they run one at a time.

use std::path::Path;
use std::sync::OnceLock;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use precog_e2e::{
    EmbeddedReference, assert_same_results, coordinator, embedded_reference, metrics_addr, path,
    remote_only, scrape, scratch, serial, service_addr, session, tiny_args, wait_metric, worker,
};
use precog_proto::v1::{TaskFailure, TaskResult, WorkerMessage};

/// Longest any one step may take before the test fails (a hang, not a speed check).
const LIMIT: Duration = Duration::from_secs(240);

/// The tiny run on two embedded threads, no worker service: the bytes every other run must give.
fn reference() -> &'static Path {
    static REFERENCE: OnceLock<EmbeddedReference> = OnceLock::new();
    &REFERENCE
        .get_or_init(|| embedded_reference("reference", LIMIT))
        .out
}

#[test]
fn three_remote_workers_give_the_embedded_bytes() -> Result<()> {
    let _serial = serial();
    let reference = reference();
    let dir = scratch("three");
    let out = dir.join("run");
    let mut c = coordinator(&dir, "coordinator", remote_only(&out, &[]))?;
    let addr = service_addr(&mut c)?;
    let mut workers = Vec::new();
    for i in 0..3 {
        workers.push(worker(&dir, &format!("w{i}"), addr, &["--threads", "1"])?);
    }
    c.wait_success(LIMIT)?;
    for w in &mut workers {
        w.wait_success(LIMIT)?;
        if !w.log().contains("run is finished") {
            bail!("worker not told the run is finished:\n{}", w.log());
        }
        if w.log().contains('\u{1b}') {
            bail!("colour codes in a worker's redirected log:\n{:?}", w.log());
        }
    }
    let timings = std::fs::read_to_string(out.join("precog/trial-00/timings.csv"))?;
    if !["w0", "w1", "w2"].iter().any(|w| timings.contains(w)) {
        bail!("timings.csv names no remote worker:\n{timings}");
    }
    assert_same_results(reference, &out)
}

#[test]
fn killed_frozen_stopped_and_late_workers_change_nothing() -> Result<()> {
    let _serial = serial();
    let reference = reference();
    let dir = scratch("killed-worker");
    let out = dir.join("run");
    let mut c = coordinator(
        &dir,
        "coordinator",
        remote_only(
            &out,
            &["--metrics", "127.0.0.1:0", "--lease-timeout-secs", "2"],
        ),
    )?;
    let addr = service_addr(&mut c)?;
    let metrics = metrics_addr(&mut c)?;
    // A worker frozen (SIGSTOP) while it holds a task: only the lease timeout can free it.
    let mut frozen = worker(&dir, "frozen", addr, &["--threads", "1"])?;
    wait_metric(metrics, "precog_evaluations_total", 1.0, LIMIT)?;
    let mut holds = false;
    for _ in 0..50 {
        frozen.signal("STOP")?;
        std::thread::sleep(Duration::from_millis(100));
        if scrape(metrics)?.get("precog_tasks_leased").copied() >= Some(1.0) {
            holds = true;
            break;
        }
        frozen.signal("CONT")?;
        std::thread::sleep(Duration::from_millis(20));
    }
    if !holds {
        bail!("could not freeze the worker while it held a task");
    }
    let figures = scrape(metrics)?;
    let done = figures["precog_evaluations_total"];
    // The message budget of the real service is reported (1 GiB by default, nothing held now
    // beyond the messages of a few workers).
    let budget = figures.get("precog_message_bytes_budget").copied();
    if budget != Some(1024.0 * 1024.0 * 1024.0) {
        bail!("message budget reported as {budget:?}");
    }
    match figures.get("precog_message_bytes_in_use") {
        Some(&fill) if fill <= 16.0 * 1024.0 * 1024.0 => {}
        fill => bail!("message budget fill reported as {fill:?}"),
    }
    let mut doomed = worker(&dir, "doomed", addr, &["--threads", "2"])?;
    let mut polite = worker(&dir, "polite", addr, &["--threads", "1"])?;
    let mut steady = worker(&dir, "steady", addr, &["--threads", "1"])?;
    wait_metric(metrics, "precog_evaluations_total", done + 3.0, LIMIT)?;
    doomed.kill();
    polite.terminate()?;
    let mut late = worker(&dir, "late", addr, &["--threads", "1"])?;
    polite.wait_success(LIMIT)?;
    if !polite.log().contains("draining") {
        bail!("SIGTERM did not drain the worker:\n{}", polite.log());
    }
    c.wait_success(LIMIT)?;
    steady.wait_success(LIMIT)?;
    late.wait_success(LIMIT)?;
    frozen.kill();
    if !c.log().contains("doomed") {
        bail!("the coordinator never saw the doomed worker:\n{}", c.log());
    }
    let silent = c
        .log()
        .lines()
        .any(|l| l.contains("frozen") && l.contains("silent past the lease timeout"));
    if !silent {
        bail!("the frozen worker's session was not dropped:\n{}", c.log());
    }
    assert_same_results(reference, &out)
}

#[test]
fn a_killed_and_resumed_coordinator_changes_nothing() -> Result<()> {
    let _serial = serial();
    let reference = reference();
    let dir = scratch("resume");
    let out = dir.join("run");
    let mut first = coordinator(
        &dir,
        "coordinator-1",
        remote_only(&out, &["--metrics", "127.0.0.1:0"]),
    )?;
    let addr = service_addr(&mut first)?;
    let metrics = metrics_addr(&mut first)?;
    let mut workers = vec![
        worker(&dir, "a", addr, &["--threads", "1"])?,
        worker(&dir, "b", addr, &["--threads", "1"])?,
    ];
    // Past the first generation of at least one trial, so there are checkpoints to resume.
    wait_metric(metrics, "precog_evaluations_total", 10.0, LIMIT)?;
    first.kill();
    // Session settings may come from a config file on resume (experiment keys may not).
    let session = dir.join("session.toml");
    std::fs::write(
        &session,
        format!("listen = \"{addr}\"\nlocal-workers = 0\n"),
    )?;
    let mut second = coordinator(
        &dir,
        "coordinator-2",
        vec![
            "--resume".into(),
            path(&out).into(),
            "--config".into(),
            path(&session).into(),
        ],
    )?;
    second.wait_success(LIMIT)?;
    if !second.log().contains("resuming") {
        bail!("the second coordinator did not resume:\n{}", second.log());
    }
    for w in &mut workers {
        w.wait_success(LIMIT)?;
        if !w.log().contains("reconnecting") {
            bail!("worker did not reconnect:\n{}", w.log());
        }
    }
    assert_same_results(reference, &out)
}

#[test]
fn workers_over_tls_give_the_embedded_bytes() -> Result<()> {
    let _serial = serial();
    let reference = reference();
    let tls = precog_e2e::workspace().join("tests/data/tls");
    let dir = scratch("tls");
    let out = dir.join("run");
    let mut c = coordinator(
        &dir,
        "coordinator",
        remote_only(
            &out,
            &[
                "--tls-cert",
                path(&tls.join("cert.pem")),
                "--tls-key",
                path(&tls.join("key.pem")),
                "--token",
                "over-tls-over-tls",
            ],
        ),
    )?;
    let addr = service_addr(&mut c)?;
    // Without TLS the worker cannot talk to a TLS coordinator, and is not believed either.
    let mut plain = worker(&dir, "plain", addr, &["--token", "over-tls-over-tls"])?;
    let ca = path(&tls.join("ca.pem")).to_string();
    let mut workers = vec![
        worker(
            &dir,
            "t0",
            addr,
            &[
                "--token",
                "over-tls-over-tls",
                "--tls-ca",
                &ca,
                "--threads",
                "2",
            ],
        )?,
        worker(
            &dir,
            "t1",
            addr,
            &[
                "--token",
                "over-tls-over-tls",
                "--tls-ca",
                &ca,
                "--threads",
                "1",
            ],
        )?,
    ];
    c.wait_success(LIMIT)?;
    for w in &mut workers {
        w.wait_success(LIMIT)?;
    }
    if plain.log().contains("connected to coordinator") {
        bail!(
            "a plain-text worker got a session with a TLS coordinator:\n{}",
            plain.log()
        );
    }
    plain.kill();
    assert_same_results(reference, &out)
}

#[test]
fn a_worker_with_a_wrong_or_missing_token_is_refused() -> Result<()> {
    let _serial = serial();
    let dir = scratch("token");
    let out = dir.join("run");
    let mut c = coordinator(
        &dir,
        "coordinator",
        remote_only(&out, &["--token", "right-token-right-token"]),
    )?;
    let addr = service_addr(&mut c)?;
    for (name, extra, want) in [
        (
            "wrong",
            &["--token", "wrong-token-wrong-token"][..],
            "wrong token",
        ),
        ("missing", &[][..], "requires a token"),
    ] {
        let mut w = worker(&dir, name, addr, extra)?;
        let status = w.wait(LIMIT)?;
        let log = w.log();
        if status.success() || !log.contains("refused") || !log.contains(want) {
            bail!("{name} token: expected a refusal saying {want:?}, got {status}:\n{log}");
        }
    }
    let mut good = worker(
        &dir,
        "good",
        addr,
        &["--token", "right-token-right-token", "--threads", "2"],
    )?;
    c.wait_success(LIMIT)?;
    good.wait_success(LIMIT)?;
    assert_same_results(reference(), &out)
}

/// A worker that answers every task it gets with garbage, and reports what it was told.
async fn garbage_worker(addr: std::net::SocketAddr) -> Result<(u64, Vec<String>)> {
    let (tx, mut inbound) = session(addr, "garbage", 2, Some("t0ken-t0ken-t0ken")).await?;
    let mut reasons = Vec::new();
    let mut seen = 0u64;
    let mut earlier: Vec<u64> = Vec::new();
    while let Some(msg) = inbound.message().await? {
        reasons.extend(msg.rejections.into_iter().map(|r| r.reason));
        if msg.run_finished {
            break;
        }
        for task in msg.tasks {
            let good = worker::noop::evaluate(&task).map_err(anyhow::Error::msg)?;
            let mut results: Vec<TaskResult> = Vec::new();
            let mut failures = Vec::new();
            let mut spoiled = good.clone();
            match (seen % 6, task.paths) {
                (0, _) => spoiled.id.as_mut().context("id")?.robot += 1,
                (1, _) => spoiled.efficacy = f64::NAN,
                (2, true) => {
                    spoiled.trajectory.as_mut().context("trajectory")?.x.pop();
                }
                (3, true) => {
                    spoiled.trajectory.as_mut().context("trajectory")?.z[5] = f64::INFINITY
                }
                (4, true) => spoiled.trajectory.as_mut().context("trajectory")?.touch[0] = 0,
                // Summaries (no paths asked for): a cut digest, a path nobody asked for, a
                // non-finite timing.
                (2, false) => {
                    spoiled.trajectory_digest.pop();
                }
                (3, false) => spoiled.trajectory = Some(Default::default()),
                (4, false) => spoiled.sim_seconds = f64::INFINITY,
                _ => {
                    spoiled.id = None;
                    let mut unknown = good.clone();
                    unknown.key += 1_000_000;
                    results.push(unknown);
                    failures.push(TaskFailure {
                        key: 999_999_999,
                        message: "made up".into(),
                    });
                }
            }
            results.push(spoiled);
            if let Some(&old) = earlier.last() {
                let mut late = good.clone();
                late.key = old;
                late.efficacy = f64::NAN;
                results.push(late);
            }
            earlier.push(task.key);
            seen += 1;
            tx.send(WorkerMessage {
                credit: 1,
                results,
                failures,
                ..Default::default()
            })
            .await?;
        }
    }
    Ok((seen, reasons))
}

#[test]
fn a_garbage_worker_changes_nothing() -> Result<()> {
    let _serial = serial();
    let reference = reference();
    let dir = scratch("garbage");
    let out = dir.join("run");
    let mut c = coordinator(
        &dir,
        "coordinator",
        tiny_args(&[
            "--out",
            path(&out),
            "--local-workers",
            "1",
            "--listen",
            "127.0.0.1:0",
            "--token",
            "t0ken-t0ken-t0ken",
        ]),
    )?;
    let addr = service_addr(&mut c)?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let (seen, reasons) = runtime.block_on(async {
        tokio::time::timeout(LIMIT, garbage_worker(addr))
            .await
            .context("garbage worker timed out")?
    })?;
    c.wait_success(LIMIT)?;
    eprintln!(
        "the garbage worker got {seen} tasks, {} rejections",
        reasons.len()
    );
    if seen < 6 {
        bail!("the garbage worker got only {seen} tasks");
    }
    for want in [
        "id:",
        "efficacy",
        "trajectory",
        "trajectory_digest",
        "sim_seconds",
        "unknown task key",
    ] {
        if !reasons.iter().any(|r| r.contains(want)) {
            bail!("no rejection mentioning {want:?} in {reasons:?}");
        }
    }
    if !c.log().contains("invalid result refused") {
        bail!("the coordinator did not log the refusals:\n{}", c.log());
    }
    assert_same_results(reference, &out)
}

/// A coordinator stopped by SIGTERM mid-run tells its workers the truth: the run stopped (and
/// why), not that it finished; they log it and exit with status 3, the coordinator with 143.
#[test]
fn workers_of_a_coordinator_stopped_by_sigterm_exit_saying_so() -> Result<()> {
    use std::os::unix::process::ExitStatusExt;
    let _serial = serial();
    let dir = scratch("stopped");
    let out = dir.join("run");
    // Long enough that SIGTERM comes mid-run.
    let args: Vec<String> = [
        "--trials",
        "1",
        "--generations",
        "200",
        "--population",
        "4",
        "--steps",
        "400",
        "--out",
        path(&out),
        "--local-workers",
        "0",
        "--listen",
        "127.0.0.1:0",
        "--metrics",
        "127.0.0.1:0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut c = coordinator(&dir, "coordinator", args)?;
    let addr = service_addr(&mut c)?;
    let metrics = metrics_addr(&mut c)?;
    let mut w = worker(&dir, "w", addr, &["--threads", "1"])?;
    wait_metric(metrics, "precog_evaluations_total", 2.0, LIMIT)?;
    c.terminate()?;
    let status = c.wait(LIMIT)?;
    if status.code() != Some(143) {
        bail!("coordinator exit {status}, not 143:\n{}", c.log());
    }
    let status = w.wait(LIMIT)?;
    if status.code() != Some(3) || status.signal().is_some() {
        bail!("worker exit {status}, not 3:\n{}", w.log());
    }
    let log = w.log();
    for want in [
        "the coordinator stopped before its run finished",
        "stopped by SIGTERM",
    ] {
        if !log.contains(want) {
            bail!("the worker's log does not say {want:?}:\n{log}");
        }
    }
    if log.contains("run is finished") {
        bail!("the worker was told the run is finished:\n{log}");
    }
    Ok(())
}

/// Paper-size PRECOG evaluations (10,000 steps, with fit) travel as summaries of at most 4 kB:
/// the coordinator's bytes-per-result metric, read while a remote-only run goes on.
#[test]
#[ignore = "heavy: 10,000-step evaluations with regression (about a minute on two cores)"]
fn paper_size_summaries_fit_in_4_kb() -> Result<()> {
    let _serial = serial();
    let dir = scratch("paper-size");
    let out = dir.join("run");
    let args: Vec<String> = [
        "--trials",
        "1",
        "--method",
        "precog",
        "--generations",
        "1",
        "--population",
        "4",
        "--steps",
        "10000",
        "--seed",
        "3",
        "--out",
        path(&out),
        "--local-workers",
        "0",
        "--listen",
        "127.0.0.1:0",
        "--metrics",
        "127.0.0.1:0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut c = coordinator(&dir, "coordinator", args)?;
    let addr = service_addr(&mut c)?;
    let metrics = metrics_addr(&mut c)?;
    let mut w = worker(&dir, "w", addr, &["--threads", "2"])?;
    // Generation 0 and 1: 8 summaries; the final front asks for paths.
    wait_metric(
        metrics,
        "precog_summary_results_total",
        8.0,
        Duration::from_secs(1800),
    )?;
    let m = scrape(metrics)?;
    let (count, mean, max) = (
        m["precog_summary_results_total"],
        m["precog_summary_result_bytes_mean"],
        m["precog_summary_result_bytes_max"],
    );
    eprintln!("paper-size summaries: {count} results, mean {mean} bytes, max {max} bytes");
    c.wait_success(Duration::from_secs(1800))?;
    w.wait_success(LIMIT)?;
    if max > 4096.0 {
        bail!("a paper-size summary took {max} bytes, over 4 kB");
    }
    Ok(())
}
