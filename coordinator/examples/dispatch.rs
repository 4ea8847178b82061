//! Dispatch benchmark: tasks per second through the coordinator's queue, gRPC service and result
//! validation, with no-op evaluations on 1, 8 and 64 concurrent loopback workers, and the
//! coordinator's CPU time per task.
//!
//! ```text
//! cargo run --release -p coordinator --example dispatch -- [--tasks N] [--slots N] [--steps N]
//!     [--fit] [--workers N ...]
//! ```
//! Defaults: 100000 tasks per round, 32 slots (credit) per worker, 10-step trajectories without
//! a fit, rounds of 1, 8 and 64 workers. `--steps 10000 --fit` gives paper-size results, as
//! summaries, or with `--paths` as full results (what every result was before wire version 3). The coordinator (queue, service, the trial-side `evaluate`
//! futures) runs on its own two-thread runtime whose threads are named `coord`; the workers run on
//! another runtime in the same process, and only the `coord` threads' CPU time
//! (`/proc/self/task/*/stat`) is counted as the coordinator's.

use std::sync::Arc;
use std::time::{Duration, Instant};

use coordinator::config::Experiment;
use coordinator::dispatch::dispatcher::{Dispatcher, QueuedTask};
use coordinator::dispatch::scheduler::SchedulerConfig;
use coordinator::dispatch::service::{Bound, RunEnd, ServiceConfig, Serving, WireTask};
use coordinator::experiment::evaluator::{Evaluator, Method, Task, TaskId};
use prost::Message;
use sim_core::{EvaluationConfig, Genome, Preset, Seed};
use worker::client::{self, ClientConfig};

/// CPU seconds (user + system) of this process's threads named `coord`.
fn coordinator_cpu() -> f64 {
    let mut ticks = 0u64;
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    for t in tasks.flatten() {
        let Ok(stat) = std::fs::read_to_string(t.path().join("stat")) else {
            continue;
        };
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        if !stat[open + 1..close].starts_with("coord") {
            continue;
        }
        let fields: Vec<&str> = stat[close + 2..].split(' ').collect();
        // Fields after the name: state is 0, utime 11, stime 12 (clock ticks of 1/100 s).
        let field = |i: usize| {
            fields
                .get(i)
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap_or(0)
        };
        ticks += field(11) + field(12);
    }
    ticks as f64 / 100.0
}

/// What to measure.
#[derive(Debug, clap::Parser)]
struct Args {
    /// Tasks per round.
    #[arg(long, default_value_t = 100_000)]
    tasks: u64,
    /// Slots (credit) per worker.
    #[arg(long, default_value_t = 32)]
    slots: usize,
    /// Training steps of each task (the length of its paths).
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Tasks ask for a fit (equations and predicted series), as PRECOG's do.
    #[arg(long)]
    fit: bool,
    /// Tasks ask for their full paths (as every task did before wire version 3, and as the
    /// final front's do now) instead of summaries.
    #[arg(long)]
    paths: bool,
    /// Worker counts, one round each.
    #[arg(long, num_args = 1.., default_values_t = [1, 8, 64])]
    workers: Vec<usize>,
}

/// The benchmark's task for `robot`.
fn task(robot: u64, config: &Arc<EvaluationConfig>, paths: bool) -> Task {
    Task {
        id: TaskId {
            method: Method::Afpo,
            trial: 0,
            robot,
        },
        genome: Genome::from_seed(Preset::Paper, Seed(robot)),
        config: Arc::clone(config),
        seed: Seed(robot),
        paths,
    }
}

fn main() -> anyhow::Result<()> {
    let args = <Args as clap::Parser>::parse();
    let (tasks, slots, steps) = (args.tasks, args.slots, args.steps);
    let rounds = args.workers.clone();
    let coord = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("coord")
        .enable_all()
        .build()?;
    let workers_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("workers")
        .enable_all()
        .build()?;
    let config = Arc::new(
        Experiment {
            steps,
            ..Experiment::default()
        }
        .evaluation_config(args.fit),
    );
    println!(
        "{tasks} no-op tasks per round, {slots} slots per worker, {steps}-step trajectories{}, {}, {} cores",
        if args.fit { " with a fit" } else { "" },
        if args.paths {
            "full paths"
        } else {
            "summaries"
        },
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let sample = QueuedTask {
        task: task(0, &config, args.paths),
        config_json: precog_proto::convert::config_json(&config)?.into(),
    }
    .to_wire(1);
    let result_bytes = worker::noop::evaluate(&sample)
        .map_err(anyhow::Error::msg)?
        .encoded_len();
    println!("one result is {result_bytes} bytes on the wire");
    println!("workers  tasks/s  coordinator CPU µs/task  bytes/result received");
    for n in rounds {
        round(n, &args, &config, &coord, &workers_rt)?;
    }
    Ok(())
}

/// One round: `n` workers connect, every task goes through the dispatcher, and the round's
/// rate, the coordinator's CPU per task and the bytes per result are printed.
fn round(
    n: usize,
    args: &Args,
    config: &Arc<EvaluationConfig>,
    coord: &tokio::runtime::Runtime,
    workers_rt: &tokio::runtime::Runtime,
) -> anyhow::Result<()> {
    let (tasks, slots) = (args.tasks, args.slots);
    // No verification: its cost is a second evaluation of a sample of tasks on the workers,
    // and no-op results could not be confirmed by a real one anyway.
    let evaluator = Arc::new(Dispatcher::new(SchedulerConfig {
        verify_fraction: 0.0,
        ..SchedulerConfig::default()
    }));
    let queue = evaluator.queue().clone();
    let serving = coord.block_on(async {
        let bound = Bound::bind(ServiceConfig {
            listen: "127.0.0.1:0".parse()?,
            ..ServiceConfig::default()
        })
        .await?;
        anyhow::Ok(Serving::start(bound, queue))
    })?;
    let addr = serving.local_addr();
    let (_stop, stop_rx) = tokio::sync::watch::channel(0u32);
    let mut clients = Vec::new();
    for i in 0..n {
        let mut c = ClientConfig::new(addr.to_string());
        c.threads = slots;
        c.inline = true;
        c.name = format!("bench-{i}");
        clients.push(workers_rt.spawn(client::run(
            c,
            Arc::new(worker::noop::evaluate),
            stop_rx.clone(),
        )));
    }
    let stats_queue = evaluator.queue().clone();
    coord.block_on(async {
        while stats_queue.stats().workers < n {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    });
    let cpu0 = coordinator_cpu();
    let start = Instant::now();
    coord.block_on(async {
        let mut set = tokio::task::JoinSet::new();
        for robot in 0..tasks {
            let ev = Arc::clone(&evaluator);
            let task = task(robot, config, args.paths);
            set.spawn(async move { ev.evaluate(task).await });
        }
        while let Some(done) = set.join_next().await {
            done??;
        }
        anyhow::Ok(())
    })?;
    let secs = start.elapsed().as_secs_f64();
    let cpu = coordinator_cpu() - cpu0;
    let st = evaluator.queue().stats();
    let received = st.summary_results + st.path_results;
    let bytes = (st.summary_bytes + st.path_bytes) as f64 / received.max(1) as f64;
    println!(
        "{n:7}  {:7.0}  {:23.1}  {bytes:.0}",
        tasks as f64 / secs,
        cpu / tasks as f64 * 1e6
    );
    coord.block_on(serving.stop(RunEnd::Finished, Duration::from_secs(5)))?;
    workers_rt.block_on(async {
        for c in clients {
            let _ = c.await;
        }
    });
    Ok(())
}
