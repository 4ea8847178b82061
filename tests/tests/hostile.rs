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
    embedded_reference, path, remote_only, scratch, serial, service_addr, session, worker,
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
                    Behaviour::Lie | Behaviour::LieAlways => continue 'sessions,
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
                    Behaviour::Lie | Behaviour::LieAlways => {
                        let mut answer =
                            worker::connect::evaluate_task(&task).map_err(anyhow::Error::msg)?;
                        let lie = behaviour == Behaviour::LieAlways || seen.is_multiple_of(2);
                        if lie && !task.paths {
                            answer.efficacy += 10.0;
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

#[test]
fn idle_sockets_under_a_low_descriptor_limit_lock_nobody_out() -> Result<()> {
    let _serial = serial();
    reference();
    let dir = scratch("hostile-idle");
    let out = dir.join("run");
    let started = Instant::now();
    // The coordinator may open 256 descriptors; the flood tries 400 idle sockets at once.
    let mut args = vec![
        "--nofile=256:256".to_string(),
        "--".to_string(),
        path(&binaries().coordinator).to_string(),
    ];
    args.extend(remote_only(&out, &[]));
    let mut c = Proc::start(
        "coordinator",
        Path::new("prlimit"),
        &args,
        dir.join("coordinator.log"),
    )?;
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
