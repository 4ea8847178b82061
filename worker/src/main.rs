//! `worker`: evaluate genomes for a coordinator (`worker --connect HOST:PORT`), or locally
//! (`eval`, `fit`, `replay`, `random-genome`). Thin: parse, wire, exit code.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use sim_core::episode::EpisodeConfig;
use sim_core::regression::{Budget, RegressionConfig};
use sim_core::{EvaluationConfig, Genome, Preset, Seed};
use worker::connect::{ConnectArgs, run_connect};
use worker::fit::Columns;
use worker::replay::{Equations, ReplayOptions};

/// Evaluate PRECOG quadruped genomes: Rapier physics plus symbolic regression of the path, for a
/// coordinator over gRPC (`worker --connect HOST:PORT`) or locally (the subcommands).
#[derive(Debug, Parser)]
#[command(version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    connect: Option<ConnectArgs>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Evaluate one genome locally; write evaluation.json, trajectory.csv and predicted.csv.
    Eval(EvalArgs),
    /// Print a random genome as JSON (`{"preset": ..., "weights": [[...], ...]}`).
    RandomGenome(RandomGenomeArgs),
    /// Fit x(t) and y(t) of any recorded path (CSV); write fit.json and predicted.csv.
    Fit(FitArgs),
    /// Record one genome's episode; write poses.csv and replay.html, a page that plays it in 3D.
    Replay(ReplayArgs),
}

#[derive(Debug, clap::Args)]
struct EvalArgs {
    /// The genome file: `{"preset": "paper", "weights": [[...], ...]}`.
    #[arg(long, value_name = "FILE")]
    genome: PathBuf,
    /// Directory to write the results into (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Training steps of the episode (efficacy is x at the last one).
    #[arg(long, default_value_t = EpisodeConfig::default().steps)]
    steps: usize,
    /// Steps to simulate, at least --steps; the steps after --steps are the regression's holdout.
    #[arg(long)]
    horizon: Option<usize>,
    /// Regression budget: `fast` (default, beam search), `skeleton` (its seed engine alone) or
    /// `paper` (PySR's settings, the reference).
    #[arg(long, default_value = "fast", value_name = "fast|skeleton|paper")]
    regression: Budget,
    /// Skip the regression (efficacy and path only).
    #[arg(long)]
    no_regression: bool,
    /// Seed of the regression's random stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Debug, clap::Args)]
struct RandomGenomeArgs {
    /// Seed: the same seed always gives the same genome.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Controller layout: `paper` (5x8) or `original` (8x5).
    #[arg(long, default_value = "paper", value_name = "paper|original")]
    preset: Preset,
}

#[derive(Debug, clap::Args)]
struct FitArgs {
    /// The path: a CSV with a header and step (or time), x and y columns.
    #[arg(long, value_name = "FILE.csv")]
    trajectory: PathBuf,
    /// Directory to write fit.json and predicted.csv into (untouched on error).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Regression budget: `fast` (default) or `paper`.
    #[arg(long, default_value = "fast", value_name = "fast|skeleton|paper")]
    regression: Budget,
    /// Fit on the first N rows only and report R^2 on the rest as the holdout.
    #[arg(long, value_name = "N")]
    fit_steps: Option<usize>,
    /// Seed of the regression's random stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Name of the step (or time) column.
    #[arg(long, default_value = "step")]
    step_column: String,
    /// Name of the x column.
    #[arg(long, default_value = "x")]
    x_column: String,
    /// Name of the y column.
    #[arg(long, default_value = "y")]
    y_column: String,
}

#[derive(Debug, clap::Args)]
struct ReplayArgs {
    /// The genome file: `{"preset": "paper", "weights": [[...], ...]}`.
    #[arg(long, value_name = "FILE")]
    genome: PathBuf,
    /// Directory to write poses.csv and replay.html into (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Steps to simulate (the fit's training steps, as for `worker eval`).
    #[arg(long, default_value_t = EpisodeConfig::default().steps)]
    steps: usize,
    /// Record every K-th step (and the last); the page interpolates between them.
    #[arg(long, value_name = "K", default_value_t = 8)]
    every: usize,
    /// Take the equations from this evaluation.json (of `worker eval`) instead of fitting.
    #[arg(long, value_name = "FILE", conflicts_with = "no_regression")]
    evaluation: Option<PathBuf>,
    /// Regression budget of the fit: `fast` (default) or `paper`.
    #[arg(long, default_value = "fast", value_name = "fast|skeleton|paper")]
    regression: Budget,
    /// Draw no predicted path (no fit).
    #[arg(long)]
    no_regression: bool,
    /// Seed of the fit's random stream (as `worker eval --seed`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(2);
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(
            std::io::stderr().is_terminal()
                && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()),
        )
        .init();
    let result = match (cli.command, cli.connect) {
        (Some(command), _) => run(command),
        (None, Some(connect)) => serve(connect),
        (None, None) => {
            eprintln!("error: give --connect HOST:PORT or a subcommand (see worker --help)");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            // A coordinator stopped mid-run is not this worker's failure, nor success.
            let stopped = matches!(
                e.downcast_ref::<worker::client::ClientError>(),
                Some(worker::client::ClientError::Stopped(_))
            );
            ExitCode::from(if stopped {
                STOPPED_EXIT
            } else if bad_input(&e) {
                2
            } else {
                1
            })
        }
    }
}

/// Exit code when the coordinator stopped before its run finished (1 is a refusal or a failure,
/// 2 bad usage or bad input).
const STOPPED_EXIT: u8 = 3;

/// Whether an error is the input's fault (a file that is not what it must be, a flag out of
/// range): exit code 2, as for a bad command line.
fn bad_input(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<worker::eval::EvalError>()
            .is_some_and(worker::eval::EvalError::is_bad_input)
            || c.downcast_ref::<worker::replay::ReplayError>()
                .is_some_and(worker::replay::ReplayError::is_bad_input)
            || c.downcast_ref::<worker::fit::PathError>().is_some()
    })
}

/// The error and its causes on one line, skipping a cause its parent's text already shows.
fn message(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text = format!("{text}: {cause}");
        }
    }
    text
}

/// Work for a coordinator until told to stop.
fn serve(connect: ConnectArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let result = runtime.block_on(run_connect(connect));
    // Leaving now must not wait for evaluations still running on blocking threads (their tasks
    // were handed back): the process ends with them.
    runtime.shutdown_background();
    result
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Eval(a) => {
            let config = EvaluationConfig {
                episode: EpisodeConfig {
                    steps: a.steps,
                    horizon: a.horizon,
                    ..EpisodeConfig::default()
                },
                regression: (!a.no_regression).then(|| RegressionConfig {
                    budget: a.regression,
                    ..RegressionConfig::default()
                }),
            };
            let report = worker::eval::run(&a.genome, &config, a.seed, &a.out)?;
            match report.predictability {
                Some(p) => println!("efficacy {:.4}, predictability {p:.4}", report.efficacy),
                None => println!("efficacy {:.4}", report.efficacy),
            }
        }
        Command::RandomGenome(a) => {
            let genome = Genome::from_seed(a.preset, Seed::root(a.seed).label("random-genome"));
            println!("{}", serde_json::to_string(&genome)?);
        }
        Command::Fit(a) => {
            let columns = Columns {
                step: a.step_column,
                x: a.x_column,
                y: a.y_column,
            };
            let config = RegressionConfig {
                budget: a.regression,
                ..RegressionConfig::default()
            };
            let report = worker::fit::run(
                &a.trajectory,
                &columns,
                a.fit_steps,
                &config,
                a.seed,
                &a.out,
            )
            .context("worker fit")?;
            match report.holdout_predictability {
                Some(h) => println!(
                    "predictability {:.4} on {} rows, holdout {h:.4} on {}",
                    report.predictability,
                    report.fit_steps,
                    report.rows - report.fit_steps
                ),
                None => println!("predictability {:.4}", report.predictability),
            }
        }
        Command::Replay(a) => {
            let equations = match (a.evaluation, a.no_regression) {
                (Some(file), _) => Equations::File(file),
                (None, true) => Equations::None,
                (None, false) => Equations::Fit {
                    config: RegressionConfig {
                        budget: a.regression,
                        ..RegressionConfig::default()
                    },
                    seed: a.seed,
                },
            };
            let options = ReplayOptions {
                steps: a.steps,
                every: a.every,
                equations,
            };
            let summary =
                worker::replay::run(&a.genome, &options, &a.out).context("worker replay")?;
            println!(
                "wrote {} ({} rows) and {} ({} kB); efficacy {:.4}{}",
                a.out.join("poses.csv").display(),
                summary.rows,
                a.out.join("replay.html").display(),
                summary.page_bytes.div_ceil(1000),
                summary.efficacy,
                summary
                    .predictability
                    .map(|p| format!(", predictability {p:.4}"))
                    .unwrap_or_default()
            );
        }
    }
    Ok(())
}
