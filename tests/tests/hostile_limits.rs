//! Hostile round two, against the real binaries: hoarders next to a local thread, TLS that cannot
//! work (an expired certificate, a handshake that fails), a signal during the end-of-run report,
//! a run directory whose `run.json` cannot be written, a token left in an old run's provenance,
//! and an efficacy too large for the episode. Every loop here is bounded in count and time.

use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use precog_e2e::{
    assert_same_results, coordinator, coordinator_output, path, scratch, serial, service_addr,
    session,
};
use precog_proto::v1::WorkerMessage;

/// Longest any one step may take before the test fails (a hang, not a speed check).
const LIMIT: Duration = Duration::from_secs(300);

/// Most messages a hoarder handles before it gives up (a bound, never reached in a passing run).
const MAX_MESSAGES: usize = 200_000;

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// The run of issue 32's hoarder case: one trial of both methods, 4 generations of 6, 2,000
/// steps, on one local evaluation thread, serving workers on a free loopback port.
fn hoarded_run(out: &Path) -> Vec<String> {
    [
        "--trials",
        "1",
        "--generations",
        "4",
        "--population",
        "6",
        "--steps",
        "2000",
        "--seed",
        "11",
        "--local-workers",
        "1",
        "--listen",
        "127.0.0.1:0",
        "--out",
        path(out),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// A hoarder: sessions of 64 threads that take every task they are given, never answer,
/// heartbeat every second and reconnect every `reconnect`, until the run is finished or the
/// coordinator is gone. Returns (tasks taken, sessions opened).
async fn hoarder(addr: SocketAddr, name: String, reconnect: Duration) -> Result<(usize, usize)> {
    let started = Instant::now();
    let (mut taken, mut sessions, mut messages) = (0usize, 0usize, 0usize);
    while started.elapsed() < LIMIT {
        let Ok((tx, mut inbound)) = session(addr, &name, 64, None).await else {
            // The coordinator is gone (the run ended between two sessions).
            return Ok((taken, sessions));
        };
        sessions += 1;
        let until = tokio::time::Instant::now() + reconnect;
        let mut beat = tokio::time::interval(Duration::from_secs(1));
        loop {
            messages += 1;
            if messages > MAX_MESSAGES {
                bail!("hoarder bound reached ({messages} messages)");
            }
            let msg = tokio::select! {
                m = inbound.message() => m,
                _ = beat.tick() => {
                    if tx.send(WorkerMessage::default()).await.is_err() {
                        break;
                    }
                    continue;
                }
                _ = tokio::time::sleep_until(until) => break,
            };
            match msg {
                Ok(Some(m)) if m.run_finished || !m.run_stopped.is_empty() => {
                    return Ok((taken, sessions));
                }
                Ok(Some(m)) => taken += m.tasks.len(),
                Ok(None) | Err(_) => break,
            }
        }
    }
    Ok((taken, sessions))
}

/// Issue 32, point 7: three hoarders next to one local evaluation thread cost the run at most
/// its share of the leases, not a stall: it finishes within twice the time of the same run
/// undisturbed (measured here, one after the other), with the same bytes.
#[test]
fn three_hoarders_next_to_a_local_thread_at_most_double_the_time() -> Result<()> {
    let _serial = serial();
    let dir = scratch("hostile-hoarders");
    let (quiet, hoarded) = (dir.join("undisturbed"), dir.join("hoarded"));
    let started = Instant::now();
    let mut c = coordinator(&dir, "undisturbed", hoarded_run(&quiet))?;
    c.wait_success(LIMIT)?;
    let alone = started.elapsed();

    let started = Instant::now();
    let mut c = coordinator(&dir, "hoarded", hoarded_run(&hoarded))?;
    let addr = service_addr(&mut c)?;
    let rt = runtime()?;
    let hoarders: Vec<_> = (0..3)
        .map(|i| {
            rt.spawn(hoarder(
                addr,
                format!("hoarder-{i}"),
                Duration::from_secs(3),
            ))
        })
        .collect();
    c.wait_success(LIMIT)?;
    let took = started.elapsed();
    let mut taken = 0;
    let mut sessions = 0;
    for h in hoarders {
        let (t, s) = rt
            .block_on(async { tokio::time::timeout(LIMIT, h).await })
            .context("a hoarder hung")???;
        taken += t;
        sessions += s;
    }
    let ratio = took.as_secs_f64() / alone.as_secs_f64();
    eprintln!(
        "hoarders: {:.1} s against {:.1} s undisturbed (ratio {ratio:.2}); {taken} tasks taken over {sessions} sessions",
        took.as_secs_f64(),
        alone.as_secs_f64()
    );
    assert_same_results(&quiet, &hoarded)?;
    if taken == 0 {
        bail!("the hoarders were never given a task:\n{}", c.log());
    }
    if ratio > 2.0 {
        bail!(
            "three hoarders stalled the run: {ratio:.2} times the undisturbed time:\n{}",
            c.log()
        );
    }
    Ok(())
}

/// The tiny run into `out` on two local threads, no worker service.
fn tiny_embedded(out: &Path) -> Vec<String> {
    precog_e2e::tiny_args(&[
        "--out",
        path(out),
        "--local-workers",
        "2",
        "--listen",
        "none",
    ])
}

/// The last session's status in `run.json`.
fn last_status(run: &Path) -> Result<String> {
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json"))?)?;
    Ok(info["sessions"]
        .as_array()
        .and_then(|s| s.last())
        .and_then(|s| s["status"].as_str())
        .unwrap_or_default()
        .to_string())
}

/// SIGTERM and SIGINT while the end-of-run report is being built: the coordinator exits at once
/// with 128 + the signal's number, says the results are complete and how to build the report, and
/// `run.json` says the run finished (it did: the report is not part of the results).
#[test]
fn a_signal_during_the_report_stops_the_coordinator_promptly() -> Result<()> {
    let _serial = serial();
    let dir = scratch("hostile-report-signal");
    for (signal, code) in [("TERM", 143), ("INT", 130)] {
        let out = dir.join(format!("run-{signal}"));
        let mut c = coordinator(&dir, &format!("coordinator-{signal}"), tiny_embedded(&out))?;
        c.wait_for_log("finished: results in", LIMIT)?;
        c.signal(signal)?;
        let signalled = Instant::now();
        let status = c.wait(Duration::from_secs(30))?;
        let log = c.log();
        eprintln!(
            "SIG{signal} during the report: exit {status} after {:.2} s",
            signalled.elapsed().as_secs_f64()
        );
        if log.contains("report: ") {
            bail!(
                "the report was finished before SIG{signal} arrived; the test proves nothing:\n{log}"
            );
        }
        if status.code() != Some(code) || !log.contains("while building the report") {
            bail!("SIG{signal} during the report: {status} (want {code}):\n{log}");
        }
        if !log.contains("coordinator report") {
            bail!("no advice on how to build the report:\n{log}");
        }
        let s = last_status(&out)?;
        if s != "finished" {
            bail!("run.json says {s:?} for a run whose results are complete");
        }
    }
    Ok(())
}

/// `run.json` replaced by a directory while the run goes on: the last write of it fails, and the
/// coordinator says so on stderr, naming the file, and exits non-zero.
#[test]
fn a_run_that_cannot_write_run_json_says_so_and_fails() -> Result<()> {
    let _serial = serial();
    let dir = scratch("hostile-run-json");
    let out = dir.join("run");
    let mut c = coordinator(&dir, "coordinator", tiny_embedded(&out))?;
    c.wait_for_log("starting", LIMIT)?;
    let run_json = out.join("run.json");
    std::fs::remove_file(&run_json).context("run.json is written at the start")?;
    std::fs::create_dir(&run_json)?;
    std::fs::write(run_json.join("in-the-way"), "x")?;
    let status = c.wait(LIMIT)?;
    let log = c.log();
    if status.success() || !log.contains("run.json") {
        bail!("a run that could not write run.json: {status}:\n{log}");
    }
    Ok(())
}

/// An old run directory whose provenance still holds a `--token VALUE` (written before the token
/// was redacted): the report (which the dashboard serves) shows the command line with the value
/// redacted, in no page or file.
#[test]
fn a_token_left_in_an_old_run_never_reaches_the_report() -> Result<()> {
    let _serial = serial();
    let dir = scratch("hostile-old-token");
    let run = dir.join("run");
    let mut c = coordinator(&dir, "coordinator", tiny_embedded(&run))?;
    c.wait_success(LIMIT)?;
    std::fs::remove_dir_all(run.join("report"))?;
    let secret = "old-run-secret-token-0123456789";
    let leak = |json: &mut serde_json::Value| {
        if let Some(line) = json["host"]["command_line"].as_array_mut() {
            line.push("--token".into());
            line.push(secret.into());
            line.push(format!("--token={secret}").into());
        }
    };
    let manifest = run.join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&manifest)?)?;
    leak(&mut m["provenance"]);
    std::fs::write(&manifest, serde_json::to_vec_pretty(&m)?)?;
    let info = run.join("run.json");
    let mut r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&info)?)?;
    for s in r["sessions"].as_array_mut().context("sessions")? {
        leak(&mut s["provenance"]);
    }
    std::fs::write(&info, serde_json::to_vec_pretty(&r)?)?;
    if precog_e2e::files_containing(&run, secret.as_bytes())?.len() != 2 {
        bail!("the planted token is not in manifest.json and run.json");
    }
    let report = coordinator_output(&dir, &["report", path(&run)]);
    if !report.status.success() {
        bail!("report failed: {}", String::from_utf8_lossy(&report.stderr));
    }
    let leaks = precog_e2e::files_containing(&run.join("report"), secret.as_bytes())?;
    if !leaks.is_empty() {
        bail!("the old token reached {leaks:?}");
    }
    let page = std::fs::read_to_string(run.join("report/index.html"))?;
    if !page.contains("(redacted)") {
        bail!("the page does not show the redacted command line");
    }
    Ok(())
}

/// A coordinator given an expired certificate refuses to start, naming the file and its dates;
/// a worker whose TLS handshake fails (a CA that did not sign the coordinator's certificate)
/// stops after a few attempts with exit code 1 and says why; a worker whose connections are
/// refused (nothing listens) keeps reconnecting.
#[test]
fn tls_that_cannot_work_is_refused_and_never_retried_forever() -> Result<()> {
    let _serial = serial();
    let tls = precog_e2e::workspace().join("tests/data/tls");
    let dir = scratch("hostile-tls");
    let expired = tls.join("expired");
    let cert = expired.join("cert.pem");
    let out = dir.join("expired-run");
    let refused = coordinator_output(
        &dir,
        &[
            "--tls-cert",
            path(&cert),
            "--tls-key",
            path(&expired.join("key.pem")),
            "--listen",
            "127.0.0.1:0",
            "--local-workers",
            "0",
            "--out",
            path(&out),
        ],
    );
    let text = String::from_utf8_lossy(&refused.stderr);
    let named = text.contains(path(&cert)) && text.contains("expired on 2021-01-01");
    if refused.status.code() != Some(2) || !named || out.exists() {
        bail!(
            "an expired certificate was not refused by name and date ({}): {text}",
            refused.status
        );
    }

    let run = dir.join("run");
    let token = "tls-test-token-0123456789abcdef";
    let mut args = vec![
        "--tls-cert".to_string(),
        path(&tls.join("cert.pem")).to_string(),
        "--tls-key".to_string(),
        path(&tls.join("key.pem")).to_string(),
        "--token".to_string(),
        token.to_string(),
    ];
    args.extend(precog_e2e::remote_only(&run, &[]));
    let mut c = coordinator(&dir, "coordinator", args)?;
    let addr = service_addr(&mut c)?;
    let wrong_ca = path(&expired.join("ca.pem")).to_string();
    let connect = format!("localhost:{}", addr.port());
    let mut w = precog_e2e::Proc::start(
        "wrong-ca",
        &precog_e2e::binaries().worker,
        &[
            "--connect".into(),
            connect,
            "--tls-ca".into(),
            wrong_ca,
            "--token".into(),
            token.into(),
            "--backoff-max-secs".into(),
            "1".into(),
        ],
        dir.join("wrong-ca.log"),
    )?;
    let status = w.wait(Duration::from_secs(60))?;
    let log = w.log();
    if status.code() != Some(1)
        || !log.contains("TLS handshake with the coordinator failed 3 times")
    {
        bail!("a worker with the wrong CA ({status}):\n{log}");
    }
    c.kill();

    // Nothing listens on a port just freed: connection refused, again and again.
    let closed = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?;
    let mut w = precog_e2e::worker(&dir, "refused", closed, &[])?;
    std::thread::sleep(Duration::from_secs(6));
    let log = w.log();
    let retries = log.matches("reconnecting").count();
    if w.wait(Duration::from_millis(1)).is_ok() || retries < 3 {
        bail!(
            "a worker whose connections are refused stopped reconnecting ({retries} retries):\n{log}"
        );
    }
    w.kill();
    Ok(())
}
