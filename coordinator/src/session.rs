//! One session of work on a run directory, wired in one place: a new run or a resume, the
//! listeners (worker service, metrics, dashboard) bound before the directory is touched, the
//! evaluators, the progress bar, the session's record in `run.json`, and the stop signal, which
//! the caller passes in. Above every other module: it may use them all, and none uses it.

use std::fs;
use std::future::Future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;
use tracing::{info, warn};

use crate::config::ServeConfig;
use crate::dispatch::connections::ConnectionStats;
use crate::dispatch::dispatcher::Dispatcher;
use crate::dispatch::local::LocalEvaluator;
use crate::dispatch::scheduler::SchedulerConfig;
use crate::dispatch::service::{Bound, RunEnd, ServiceConfig, ServiceError, Serving};
use crate::experiment::checkpoint::program_version;
use crate::experiment::evaluator::Evaluator;
use crate::experiment::observer::Observer;
use crate::experiment::run::{self, Prepared, RunError, RunInfo, Session, execute, utc_now};
use crate::experiment::settings::RunConfig;
use crate::observe::dashboard::{self, Dashboard};
use crate::observe::metrics::{self, Monitor};
use crate::observe::progress::Progress;
use crate::observe::provenance;
use results::{names, write_atomic};

/// What a session works on: a new run, or the stopped run in a directory.
#[derive(Debug, Clone)]
pub enum Start {
    /// A new run of a validated config.
    New(RunConfig),
    /// Continue the run in this directory from its checkpoints.
    Resume(PathBuf),
}

impl Start {
    /// Lock and check the run directory, creating it for a new run.
    fn prepare(&self) -> Result<Prepared, RunError> {
        match self {
            Start::New(config) => run::prepare_new(config, provenance::current()),
            Start::Resume(dir) => run::prepare_resume(dir),
        }
    }
}

/// Run one session: bind the listeners of `serving` (a port in use refuses the run before
/// anything is written), prepare `start`, serve the dashboard, evaluate on `local_workers`
/// threads and every remote worker until the run ends or `stop` names the signal that stops it,
/// then build the report of a finished run. Must be called inside a tokio runtime.
pub async fn run(
    start: Start,
    serving: &ServeConfig,
    local_workers: usize,
    stop: impl Future<Output = &'static str>,
) -> Result<(), SessionError> {
    let endpoints = Endpoints::bind(serving, local_workers).await?;
    let dashboard_listener = match serving.dashboard {
        Some(addr) => Some(
            dashboard::bind(addr)
                .await
                .map_err(|source| SessionError::DashboardBind { addr, source })?,
        ),
        None => None,
    };
    let prepared = start.prepare()?;
    let dashboard = match dashboard_listener {
        Some(listener) => {
            Some(Dashboard::start(listener, &prepared.dir).map_err(SessionError::Dashboard)?)
        }
        None => None,
    };
    info!(
        "{} {}: {} trials, {} local workers, {}",
        if prepared.resumed {
            "resuming"
        } else {
            "starting"
        },
        prepared.dir.display(),
        prepared.trials.len(),
        local_workers,
        match endpoints.service_addr() {
            Some(addr) => format!("remote workers on {addr}"),
            None => "no remote workers".to_string(),
        }
    );
    let dir = prepared.dir.clone();
    let mut stop = std::pin::pin!(stop);
    let result = endpoints
        .run(prepared, local_workers, !serving.quiet, stop.as_mut())
        .await;
    if let Some(d) = dashboard {
        d.stop().await;
    }
    result?;
    info!("finished: results in {}", dir.display());
    final_report(dir, stop).await
}

/// The end-of-run report, on a blocking thread so that `stop` still ends the session while it is
/// built (the results are complete either way, and `coordinator report DIR` builds it again).
async fn final_report(
    dir: PathBuf,
    stop: impl Future<Output = &'static str>,
) -> Result<(), SessionError> {
    let again = format!(
        "the results are complete; build the report with `coordinator report {}`",
        dir.display()
    );
    let build = tokio::task::spawn_blocking(move || report::build(&dir));
    tokio::select! {
        built = build => match built {
            Ok(Ok(r)) => {
                info!("report: {} ({})", r.index.display(), r.verdict);
                Ok(())
            }
            Ok(Err(e)) => Err(SessionError::Report(format!("the report was not built: {e}; {again}"))),
            Err(e) => Err(SessionError::Report(format!("building the report failed: {e}; {again}"))),
        },
        name = stop => {
            warn!("stopped by {name} while building the report; {again}");
            Err(SessionError::ReportStopped(name))
        }
    }
}

/// Why a distributed session stopped or could not start.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The worker service or the metrics endpoint could not start; nothing was run.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// The dashboard's address cannot be listened on; nothing was run.
    #[error("dashboard = {addr}: cannot listen: {source}")]
    DashboardBind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The dashboard could not start.
    #[error("starting the dashboard: {0}")]
    Dashboard(std::io::Error),
    /// The run failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The run finished but its report could not be built (exit code 1).
    #[error("{0}")]
    Report(String),
    /// A signal stopped the session while the finished run's report was built.
    #[error(
        "stopped by {0} while building the report; the results are complete, `coordinator report DIR` builds it"
    )]
    ReportStopped(&'static str),
    /// The run ended with `run` (an error: it wins), and stopping the worker service failed too.
    #[error("{run}; stopping the worker service failed too: {stop}")]
    Unstopped {
        /// What ended the run.
        run: RunError,
        /// Why the service did not stop cleanly.
        stop: ServiceError,
    },
}

impl SessionError {
    /// A refusal of the request (exit code 2): a bad address, a port in use, a bad TLS file, or a
    /// refused run directory.
    pub fn is_refusal(&self) -> bool {
        match self {
            SessionError::Service(_) | SessionError::DashboardBind { .. } => true,
            SessionError::Dashboard(_)
            | SessionError::Report(_)
            | SessionError::ReportStopped(_) => false,
            SessionError::Run(e) | SessionError::Unstopped { run: e, .. } => e.is_refusal(),
        }
    }
}

/// The listeners of a session, bound before the run directory is touched so that a port in use
/// refuses the run without leaving anything behind.
#[derive(Debug)]
pub struct Endpoints {
    service: Option<Bound>,
    metrics: Option<TcpListener>,
    config: ServeConfig,
    connections: Arc<ConnectionStats>,
    /// Why the default address is not served (logged when the run starts, so that a refused
    /// run prints its one error line only).
    unserved: Option<String>,
}

impl Endpoints {
    /// Bind the worker service and the metrics endpoint of `config`. The default address in
    /// use is only a warning when local threads can do the work (`local_workers > 0`).
    pub async fn bind(config: &ServeConfig, local_workers: usize) -> Result<Self, ServiceError> {
        let mut unserved = None;
        let connections = Arc::new(ConnectionStats::default());
        let service = match config.listen {
            None => None,
            Some(listen) => {
                let sc = ServiceConfig {
                    listen,
                    token: config.token.clone(),
                    tls: config.tls.clone(),
                    message_memory_bytes: config.message_memory_bytes,
                    connection_stats: Arc::clone(&connections),
                    // The dashboard's and the metrics' connections too.
                    fd_reserve: crate::dispatch::service::FILES_FD_RESERVE
                        + 2 * crate::observe::http::MAX_CONNECTIONS as u64,
                    ..ServiceConfig::default()
                };
                match Bound::bind(sc).await {
                    Ok(b) => Some(b),
                    Err(e) if !config.listen_given && local_workers > 0 => {
                        unserved = Some(e.to_string());
                        None
                    }
                    Err(e) => return Err(e),
                }
            }
        };
        let metrics = match config.metrics {
            None => None,
            Some(addr) => Some(
                TcpListener::bind(addr)
                    .await
                    .map_err(|source| ServiceError::MetricsBind { addr, source })?,
            ),
        };
        Ok(Endpoints {
            service,
            metrics,
            config: config.clone(),
            connections,
            unserved,
        })
    }

    /// The address remote workers connect to, when serving.
    pub fn service_addr(&self) -> Option<std::net::SocketAddr> {
        self.service.as_ref().map(Bound::local_addr)
    }

    /// Run `prepared` on `local_workers` local threads and every remote worker that connects,
    /// with `run.json` bookkeeping; at the end, connected workers are told how it ended: finished,
    /// or stopped (by a signal, or an error) and why. The run's own error wins over one from
    /// stopping the service; when both happen, both are reported ([`SessionError::Unstopped`]).
    pub async fn run(
        self,
        prepared: Prepared,
        local_workers: usize,
        progress_bar: bool,
        stop: impl Future<Output = &'static str>,
    ) -> Result<(), SessionError> {
        if let Some(error) = &self.unserved {
            warn!(%error, "not serving remote workers (pass --listen ADDR to choose another address)");
        }
        let evaluator = Arc::new(Dispatcher::new(SchedulerConfig {
            lease_timeout: self.config.lease_timeout,
            verify_fraction: self.config.verify_fraction,
            ..SchedulerConfig::default()
        }));
        if local_workers > 0 {
            evaluator.attach_local(Arc::new(LocalEvaluator::new(local_workers)));
        }
        if self.service.is_some() {
            evaluator.attach_verifier(Arc::new(LocalEvaluator::new(1)));
        }
        let queue = evaluator.queue().clone();
        let local_sessions = usize::from(local_workers > 0) + usize::from(self.service.is_some());
        let monitor = Monitor::new(
            Box::new(move || queue.stats()),
            local_sessions,
            self.service.as_ref().map(|_| Arc::clone(&self.connections)),
        );
        monitor.spawn_logger(Duration::from_secs(10));
        if let Some(listener) = self.metrics {
            if let Ok(addr) = listener.local_addr() {
                info!(%addr, "serving metrics at /metrics");
            }
            metrics::serve(listener, Arc::clone(&monitor));
        }
        let serving = self
            .service
            .map(|bound| Serving::start(bound, evaluator.queue().clone()));
        let result = recorded(prepared, evaluator, local_workers, progress_bar, stop).await;
        let Some(serving) = serving else {
            return Ok(result?);
        };
        let end = match &result {
            Ok(()) => RunEnd::Finished,
            Err(e) => RunEnd::Stopped(e.to_string()),
        };
        ended(result, serving.stop(end, Duration::from_secs(3)).await)
    }
}

/// A session's outcome from the run's and the service stop's: the run's error wins, and is
/// reported with the stop's when both failed.
fn ended(run: Result<(), RunError>, stop: Result<(), ServiceError>) -> Result<(), SessionError> {
    match (run, stop) {
        (run, Ok(())) => Ok(run?),
        (Ok(()), Err(stop)) => Err(stop.into()),
        (Err(run), Err(stop)) => Err(SessionError::Unstopped { run, stop }),
    }
}

fn io_error(path: &Path, source: std::io::Error) -> RunError {
    RunError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Write `session` as the last session of `run.json` (appending it when `new`).
pub fn record_session(dir: &Path, session: &Session, new: bool) -> Result<(), RunError> {
    let path = dir.join(names::RUN_INFO);
    let mut info: RunInfo = fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    if new || info.sessions.is_empty() {
        info.sessions.push(session.clone());
    } else if let Some(last) = info.sessions.last_mut() {
        *last = session.clone();
    }
    let mut text = serde_json::to_string_pretty(&info)
        .map_err(|e| io_error(&path, std::io::Error::other(e)))?;
    text.push('\n');
    write_atomic(&path, text.as_bytes()).map_err(|e| io_error(&path, e))
}

/// A run of `prepared` with progress and `run.json` bookkeeping around [`execute`], until it
/// ends or `stop` gives the name of the signal that stops it.
pub async fn recorded<E: Evaluator>(
    prepared: Prepared,
    evaluator: Arc<E>,
    local_workers: usize,
    progress_bar: bool,
    stop: impl Future<Output = &'static str>,
) -> Result<(), RunError> {
    let dir = prepared.dir.clone();
    let trials = prepared.trials.len() as u64;
    let progress = Arc::new(Progress::new(
        trials,
        prepared.experiment.evolution_evaluations(),
        progress_bar,
    ));
    let done_before = prepared.evaluations_done;
    let start = Instant::now();
    let mut session = Session {
        program: program_version(),
        resumed: prepared.resumed,
        local_workers,
        started: utc_now(),
        ended: None,
        seconds: None,
        evaluations: None,
        status: "running".into(),
        service: None,
        provenance: Some(provenance::current()),
    };
    let _lock = prepared.lock.clone();
    record_session(&dir, &session, true)?;
    let result = tokio::select! {
        result = execute(prepared, Arc::clone(&evaluator), Arc::clone(&progress) as Arc<dyn Observer>) => result,
        name = stop => Err(RunError::Stopped(name)),
    };
    progress.finish();
    session.service = evaluator.counters().map(|mut c| {
        c.steps_redone = *result.as_ref().unwrap_or(&0);
        c
    });
    session.ended = Some(utc_now());
    session.seconds = Some(start.elapsed().as_secs_f64());
    session.evaluations = Some(progress.evaluations().saturating_sub(done_before));
    session.status = match &result {
        Ok(_) => "finished".into(),
        Err(e @ RunError::Stopped(_)) => e.to_string(),
        Err(e) => format!("failed: {e}"),
    };
    // The run's own error wins over one recording it; when both happen, both are reported.
    match (result, record_session(&dir, &session, false)) {
        (result, Ok(())) => result.map(|_| ()),
        (Ok(_), Err(record)) => Err(record),
        (Err(run), Err(record)) => Err(RunError::Unrecorded {
            run: Box::new(run),
            record: Box::new(record),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::checkpoint::Checkpoint;
    use crate::experiment::evaluator::{Method, Task};
    use crate::experiment::run::prepare_resume;
    use crate::experiment::settings::{Experiment, MethodChoice};
    use crate::experiment::trial::tests::fake_evaluate;
    use std::collections::BTreeMap;
    use std::fs;

    fn prepare_new(config: &RunConfig) -> Result<Prepared, RunError> {
        run::prepare_new(config, provenance::current())
    }

    /// Never stops the run.
    fn no_stop() -> impl Future<Output = &'static str> {
        std::future::pending()
    }

    fn config(out: &Path) -> RunConfig {
        RunConfig {
            experiment: Experiment {
                trials: 2,
                method: MethodChoice::Both,
                generations: 3,
                population: 5,
                steps: 20,
                ..Experiment::default()
            },
            out: out.to_path_buf(),
            local_workers: 1,
        }
    }

    #[test]
    fn a_run_killed_before_its_manifest_starts_again_and_odd_outs_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        // Killed while writing the manifest: only its temporary file is left.
        let killed = tmp.path().join("killed");
        fs::create_dir_all(&killed).unwrap();
        fs::write(killed.join(".manifest.json.tmp"), "{\"for").unwrap();
        let err = prepare_resume(&killed).unwrap_err();
        assert!(
            err.is_refusal() && err.to_string().contains("start it again with --out"),
            "{err}"
        );
        // An empty directory is no run at all, not a killed one.
        let empty = tmp.path().join("empty");
        fs::create_dir_all(&empty).unwrap();
        let err = prepare_resume(&empty).unwrap_err();
        assert!(!err.to_string().contains("start it again"), "{err}");
        let prepared = prepare_new(&config(&killed)).unwrap();
        assert!(!killed.join(".manifest.json.tmp").exists());
        drop(prepared);
        let file = tmp.path().join("file");
        fs::write(&file, "x").unwrap();
        let dangling = tmp.path().join("dangling");
        std::os::unix::fs::symlink(tmp.path().join("nowhere"), &dangling).unwrap();
        for (out, want) in [
            (&file, "is a file"),
            (&dangling, "is a symbolic link to nothing"),
        ] {
            let err = prepare_new(&config(out)).unwrap_err();
            assert!(err.is_refusal() && err.to_string().contains(want), "{err}");
        }
    }

    #[test]
    fn utc_format() {
        let t = utc_now();
        assert_eq!(t.len(), 20);
        assert!(t.starts_with("20") && t.ends_with('Z'));
    }

    fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
        let mut out = BTreeMap::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if !matches!(
                    p.file_name().unwrap().to_str().unwrap(),
                    "timings.csv" | "timings.digest.json" | "run.json"
                ) {
                    out.insert(
                        p.strip_prefix(dir).unwrap().to_path_buf(),
                        fs::read(&p).unwrap(),
                    );
                }
            }
        }
        out
    }

    async fn run_fake(prepared: Prepared, threads: usize) -> Result<(), RunError> {
        let ev = Arc::new(LocalEvaluator::with_function(
            threads,
            Arc::new(|t: &Task| Ok(fake_evaluate(t))),
        ));
        recorded(prepared, ev, threads, false, no_stop()).await
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn same_bytes_with_any_thread_count_and_after_resume() {
        let tmp = tempfile::tempdir().unwrap();
        let base = tmp.path().to_path_buf();
        let (a, b, c) = (base.join("a"), base.join("b"), base.join("c"));
        run_fake(prepare_new(&config(&a)).unwrap(), 1)
            .await
            .unwrap();
        run_fake(prepare_new(&config(&b)).unwrap(), 3)
            .await
            .unwrap();
        let fa = files(&a);
        assert_eq!(fa, files(&b));
        for name in [
            "manifest.json",
            "precog/trial-01/knee.json",
            "afpo/trial-00/front.csv",
            "afpo/trial-01/genomes.jsonl",
        ] {
            assert!(fa.contains_key(Path::new(name)), "{name}");
        }
        // Stop c after one trial's generation 1 by failing an evaluation, then resume it.
        let failing = Arc::new(LocalEvaluator::with_function(
            2,
            Arc::new(|t: &Task| {
                if t.id.trial == 1 && t.id.robot == 12 {
                    Err("simulated crash".to_string())
                } else {
                    Ok(fake_evaluate(t))
                }
            }),
        ));
        let err = recorded(
            prepare_new(&config(&c)).unwrap(),
            failing,
            2,
            false,
            no_stop(),
        )
        .await;
        assert!(err.unwrap_err().to_string().contains("simulated crash"));
        assert_ne!(files(&c), fa);
        // Some half-written garbage after the last checkpoint is cut off on resume.
        let e = c.join("precog/trial-00/evaluations.csv");
        let mut text = fs::read(&e).unwrap();
        text.extend_from_slice(b"999,1,2,");
        fs::write(&e, text).unwrap();
        run_fake(prepare_resume(&c).unwrap(), 2).await.unwrap();
        assert_eq!(files(&c), fa);
        let info: RunInfo =
            serde_json::from_str(&fs::read_to_string(c.join("run.json")).unwrap()).unwrap();
        assert_eq!(info.sessions.len(), 2);
        assert!(info.sessions[1].resumed);

        // Refusals: an existing run as --out, a non-run as --resume.
        let err = prepare_new(&config(&a)).unwrap_err();
        assert!(
            err.is_refusal() && err.to_string().contains("already holds a run"),
            "{err}"
        );
        let err = prepare_resume(&base.join("nothing")).unwrap_err();
        assert!(err.is_refusal(), "{err}");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn refusals_of_resume_and_the_run_error_winning() {
        let tmp = tempfile::tempdir().unwrap();
        let a = tmp.path().join("a");
        let prepared = prepare_new(&config(&a)).unwrap();
        // The directory is locked while prepared; a second coordinator is refused.
        let err = prepare_resume(&a).unwrap_err();
        assert!(
            err.is_refusal() && err.to_string().contains("another coordinator"),
            "{err}"
        );
        // Every trial starts with a checkpoint.
        assert!(Checkpoint::path(&a, Method::Afpo, 1).is_file());
        run_fake(prepared, 2).await.unwrap();

        // A deleted checkpoint of a trial with results.
        let cp = Checkpoint::path(&a, Method::Precog, 1);
        let saved = fs::read(&cp).unwrap();
        fs::remove_file(&cp).unwrap();
        let err = prepare_resume(&a).unwrap_err();
        let text = err.to_string();
        assert!(err.is_refusal(), "{text}");
        assert!(
            text.contains(&cp.display().to_string()) && text.contains("missing"),
            "{text}"
        );
        fs::write(&cp, saved).unwrap();

        // An altered evaluations.csv.
        let ev = a.join("afpo/trial-00/evaluations.csv");
        let good = fs::read(&ev).unwrap();
        let mut bad = good.clone();
        bad[good.len() - 2] ^= 1;
        fs::write(&ev, &bad).unwrap();
        let err = prepare_resume(&a).unwrap_err();
        assert!(err.is_refusal(), "{err}");
        assert!(err.to_string().contains(&ev.display().to_string()), "{err}");
        fs::write(&ev, &good).unwrap();
        drop(prepare_resume(&a).unwrap());

        // The run fails, and run.json cannot be written at its end: both errors are reported.
        let b = tmp.path().join("b");
        let info = b.join(names::RUN_INFO);
        let failing = Arc::new(LocalEvaluator::with_function(
            1,
            Arc::new(move |t: &Task| {
                if t.id.robot == 3 {
                    let _ = fs::remove_file(&info);
                    let _ = fs::create_dir_all(info.join("in-the-way"));
                    Err("simulated crash".to_string())
                } else {
                    Ok(fake_evaluate(t))
                }
            }),
        ));
        let err = recorded(
            prepare_new(&config(&b)).unwrap(),
            failing,
            1,
            false,
            no_stop(),
        )
        .await
        .unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, RunError::Unrecorded { .. }), "{text}");
        assert!(text.contains("simulated crash"), "{text}");
        assert!(text.contains("run.json"), "{text}");
    }

    #[test]
    fn the_run_error_wins_over_the_service_stop_and_both_are_reported() {
        let io = |what: &str| ServiceError::TlsFile {
            path: what.into(),
            source: std::io::Error::other("disk gone"),
        };
        assert!(ended(Ok(()), Ok(())).is_ok());
        let err = ended(Err(RunError::Stopped("SIGTERM")), Ok(())).unwrap_err();
        assert!(matches!(
            err,
            SessionError::Run(RunError::Stopped("SIGTERM"))
        ));
        let err = ended(Ok(()), Err(io("a"))).unwrap_err();
        assert!(matches!(err, SessionError::Service(_)));
        let err = ended(Err(RunError::Stopped("SIGTERM")), Err(io("b"))).unwrap_err();
        assert_eq!(
            err.to_string(),
            "stopped by SIGTERM; stopping the worker service failed too: cannot read TLS file b: disk gone"
        );
        assert!(matches!(
            err,
            SessionError::Unstopped {
                run: RunError::Stopped("SIGTERM"),
                ..
            }
        ));
    }
}
