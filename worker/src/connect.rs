//! `worker --connect HOST:PORT`: work for a coordinator. The flags, the real evaluation of a wire
//! task, and the signal handling around [`crate::client::run`].

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use precog_proto::convert;
use precog_proto::v1::{Task, TaskResult};
use tokio::sync::watch;
use tracing::info;

use crate::client::{self, ClientConfig, EvaluateFn};

/// Flags of `worker --connect`.
#[derive(Debug, Clone, clap::Args)]
pub struct ConnectArgs {
    /// Coordinator to work for: HOST:PORT, or an http:// or https:// URL
    #[arg(long, value_name = "HOST:PORT")]
    pub connect: String,
    /// Evaluations run at once (tasks in flight) [default: the number of cores]
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=65_536))]
    pub threads: Option<u32>,
    /// Shared secret of the coordinator (its --token)
    #[arg(
        long,
        value_name = "TOKEN",
        env = "PRECOG_TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
    /// CA certificate (PEM) the coordinator's TLS certificate is checked against; turns TLS on
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// Name of this worker in the coordinator's logs and timings [default: host-pid]
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
    /// On SIGTERM, seconds running tasks may take before they are handed back
    #[arg(long, value_name = "SECS", default_value_t = 20)]
    pub drain_secs: u64,
    /// Longest pause between reconnection attempts, seconds
    #[arg(long, value_name = "SECS", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub backoff_max_secs: u64,
    /// TEST ONLY: answer every task at once with a fixed result, without simulating
    #[cfg(feature = "noop")]
    #[arg(long, hide = true)]
    pub noop: bool,
}

/// Evaluate a wire task with `sim_core::evaluate`; a bad task, a failed evaluation or a panic is
/// an error message for the coordinator.
pub fn evaluate_task(task: &Task) -> Result<TaskResult, String> {
    let (genome, config, seed) = convert::task_inputs(task).map_err(|e| e.to_string())?;
    let evaluation = catch_unwind(AssertUnwindSafe(|| {
        sim_core::evaluate(&genome, &config, seed)
    }))
    .map_err(|_| "the evaluation panicked".to_string())?
    .map_err(|e| e.to_string())?;
    Ok(convert::answer(task, &evaluation))
}

/// The evaluation this worker runs, and whether it is the test-only no-op (`--noop`, only in
/// builds with the `noop` feature).
fn evaluation(args: &ConnectArgs) -> (EvaluateFn, bool) {
    #[cfg(feature = "noop")]
    if args.noop {
        return (Arc::new(crate::noop::evaluate), true);
    }
    let _ = args;
    (Arc::new(evaluate_task), false)
}

/// Shutdown level from signals: the first SIGTERM or SIGINT drains (finish running tasks, take no
/// more), the next one hands running tasks back and leaves at once.
fn watch_signals() -> anyhow::Result<watch::Receiver<u32>> {
    use tokio::signal::unix::{SignalKind, signal};
    let (tx, rx) = watch::channel(0u32);
    let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = term.recv() => info!("SIGTERM"),
                _ = int.recv() => info!("SIGINT"),
            }
            tx.send_modify(|level| *level += 1);
        }
    });
    Ok(rx)
}

/// Work for the coordinator at `args.connect` until its run is finished, a signal stops the
/// worker, or the coordinator refuses it (wrong token or version: an error).
pub async fn run_connect(args: ConnectArgs) -> anyhow::Result<()> {
    let (evaluate, noop) = evaluation(&args);
    let mut config = ClientConfig::new(args.connect.clone());
    if let Some(threads) = args.threads {
        config.threads = threads as usize;
    }
    config.token = args.token.filter(|t| !t.is_empty());
    config.tls_ca = args.tls_ca;
    if let Some(name) = args.name {
        config.name = name;
    }
    config.drain_timeout = Duration::from_secs(args.drain_secs);
    config.backoff_max = Duration::from_secs(args.backoff_max_secs);
    config.inline = noop;
    let shutdown = watch_signals()?;
    info!(
        coordinator = %args.connect,
        threads = config.threads,
        name = %config.name,
        noop,
        "worker starting"
    );
    client::run(config, evaluate, shutdown)
        .await
        .with_context(|| format!("working for {}", args.connect))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::episode::EpisodeConfig;
    use sim_core::{EvaluationConfig, Genome, Preset, Seed};

    #[test]
    fn a_wire_task_evaluates_exactly_as_locally() {
        let config = EvaluationConfig {
            episode: EpisodeConfig {
                steps: 50,
                ..EpisodeConfig::default()
            },
            regression: None,
        };
        let genome = Genome::from_seed(Preset::Paper, Seed(3));
        let json = convert::config_json(&config).unwrap();
        let task = convert::task_message(1, Default::default(), &genome, json, Seed(4), true);
        let remote = convert::evaluation(evaluate_task(&task).unwrap(), &config, true).unwrap();
        let local = sim_core::evaluate(&genome, &config, Seed(4)).unwrap();
        assert_eq!(remote.evaluation.trajectory, local.trajectory);
        assert_eq!(
            remote.evaluation.efficacy.to_bits(),
            local.efficacy.to_bits()
        );
        let summary_task = Task {
            paths: false,
            ..task.clone()
        };
        let summary = evaluate_task(&summary_task).unwrap();
        assert!(summary.trajectory.is_none());
        let summary = convert::evaluation(summary, &config, false).unwrap();
        assert_eq!(summary.digest, remote.digest);
        let broken = Task {
            config_json: "{}x".into(),
            ..task
        };
        assert!(evaluate_task(&broken).unwrap_err().contains("config_json"));
    }
}
