//! `coordinator`: run (or resume) a PRECOG-vs-AFPO experiment. Thin: parse, wire, run, exit code.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use coordinator::config::{RunArgs, ServeConfig};
use coordinator::experiment::evolution::{AfpoCurve, KneedVersion};
use coordinator::experiment::run::{self, RunError};
use coordinator::observe::progress;
use coordinator::report::{self, ReportError};
use coordinator::session::{self, SessionError, Start};

/// What `--help` says about the log and the terminal, after the flags.
const LOGGING_HELP: &str = "\
Logging and the terminal:
  Log lines go to standard error; on a terminal a progress bar stays below them (evaluations out
  of the run's total, trials done, each method's best efficacy and predictability, rate, ETA).
  --quiet: no bar, warnings and errors only.
  RUST_LOG sets what is logged (default: info, or warn with --quiet), e.g. RUST_LOG=debug or
  RUST_LOG=coordinator=debug,info (tracing-subscriber's EnvFilter syntax).
  NO_COLOR=1, or standard error not being a terminal, turns colours off.";

/// Evolve quadruped controllers for efficacy and predictability (PRECOG) and for efficacy and
/// age (AFPO), evaluating every robot on local threads and on remote workers
/// (`worker --connect HOST:PORT`).
#[derive(Debug, Parser)]
#[command(version, args_conflicts_with_subcommands = true, after_help = LOGGING_HELP)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunCommand,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run an experiment (the default command).
    Run(Box<RunCommand>),
    /// Build DIR/report/ (index.html, SVG figures with their CSV, summary.json) from the
    /// results in DIR: a finished, stopped or partial run.
    Report {
        /// The results directory.
        #[arg(value_name = "DIR")]
        dir: PathBuf,
        /// Where the report goes instead of DIR/report/ (staged beside it in OUT.partial/), for
        /// a run on a read-only file system or a run directory that must not change.
        #[arg(long, value_name = "OUT")]
        out: Option<PathBuf>,
        /// Pick every trial's knee again with this kneed release (kneed-0.8.5 or kneed-0.9)
        /// from the saved final fronts, as a run made with it would have; DIR is only read and
        /// the report goes to OUT [default: report-<DIR>-<KNEED>-<CURVE> in the current
        /// directory]. Unset: the run's own.
        #[arg(long, value_name = "KNEED")]
        knee: Option<KneedVersion>,
        /// Likewise with this curve of AFPO's knee (efficacy-over-age or age-over-efficacy);
        /// AFPO knees the run never fitted are simulated again and fitted as the run would have.
        #[arg(long, value_name = "CURVE")]
        afpo_knee: Option<AfpoCurve>,
    },
    /// Compare two runs on one page (DIR/index.html): their settings side by side with the
    /// differing ones highlighted, Figure 3 and the other per-generation figures overlaid, the
    /// knee robots and the Mann-Whitney tests of each. Either run may be partial.
    Compare {
        /// The first run (A).
        #[arg(value_name = "DIR_A")]
        a: PathBuf,
        /// The second run (B).
        #[arg(value_name = "DIR_B")]
        b: PathBuf,
        /// Where the page goes [default: compare-<A>-vs-<B> in the current directory]
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
}

#[derive(Debug, clap::Args)]
struct RunCommand {
    /// A TOML file whose keys are the flags below (flags override it).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Continue the stopped run in DIR (its config comes from DIR/manifest.json; a --config
    /// file may then set only session keys such as listen or token).
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    #[command(flatten)]
    args: RunArgs,
}

/// What failed, and its exit code: 2 for the user's input (nothing was written), 128 + the
/// signal's number for a run a signal stopped (it can be resumed), 1 for a failed run.
struct Failure {
    code: u8,
    message: String,
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        let code = match &e {
            _ if e.is_refusal() => 2,
            RunError::Stopped("SIGINT") => 130,
            RunError::Stopped(_) => 143,
            _ => 1,
        };
        let message = match &e {
            RunError::Stopped(_) => format!("{e}; continue the run with --resume"),
            _ => e.to_string(),
        };
        Failure { code, message }
    }
}

impl From<SessionError> for Failure {
    fn from(e: SessionError) -> Self {
        match e {
            SessionError::Run(e) => e.into(),
            SessionError::ReportStopped(name) => Failure {
                code: if name == "SIGINT" { 130 } else { 143 },
                message: SessionError::ReportStopped(name).to_string(),
            },
            // The run's exit code and message, then the stop's failure.
            SessionError::Unstopped { run, stop } => {
                let run = Failure::from(run);
                Failure {
                    code: run.code,
                    message: format!(
                        "{}; stopping the worker service failed too: {stop}",
                        run.message
                    ),
                }
            }
            e => Failure {
                code: if e.is_refusal() { 2 } else { 1 },
                message: e.to_string(),
            },
        }
    }
}

fn usage(message: impl ToString) -> Failure {
    Failure {
        code: 2,
        message: message.to_string(),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let text = e.render().to_string();
            eprintln!("{}", text.lines().next().unwrap_or("error: bad arguments"));
            return ExitCode::from(2);
        }
    };
    let command = match cli.command {
        Some(Command::Run(r)) => *r,
        Some(Command::Report {
            dir,
            out,
            knee,
            afpo_knee,
        }) => {
            init_logging(false);
            if knee.is_some() || afpo_knee.is_some() {
                return repick_command(&dir, out, knee, afpo_knee);
            }
            return report_command(&dir, out.as_deref());
        }
        Some(Command::Compare { a, b, out }) => {
            init_logging(false);
            return compare_command(&a, &b, out);
        }
        None => cli.run,
    };
    match start(command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

/// Log to standard error through the progress bar (`progress::LogWriter`), without colours when
/// it is not a terminal or `NO_COLOR` is set; `RUST_LOG` overrides the level. The SVG renderer
/// (`usvg`, for the report's PNGs and PDFs) reads only the report's own figures, so only its
/// errors are shown.
fn init_logging(quiet: bool) {
    let level = if quiet {
        "warn,usvg=error"
    } else {
        "info,usvg=error"
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level)),
        )
        .with_ansi(progress::colour_allowed())
        .with_writer(progress::LogWriter)
        .init();
}

fn start(command: RunCommand) -> Result<(), Failure> {
    let file = match &command.config {
        Some(path) => RunArgs::from_toml_file(path).map_err(usage)?,
        None => RunArgs::default(),
    };
    let args = command.args.over(&file);
    let serving = args.serving().map_err(usage)?;
    init_logging(serving.quiet);
    let (start, workers) = match &command.resume {
        Some(dir) => {
            session_keys_only(&command, &file, dir)?;
            let workers = args.local_workers().map_err(usage)?;
            (Start::Resume(dir.clone()), workers)
        }
        None => {
            let config = args
                .validate(|| {
                    PathBuf::from("runs").join(format!("run-{}", run::utc_now().replace(':', "")))
                })
                .map_err(usage)?;
            let workers = config.local_workers;
            (Start::New(config), workers)
        }
    };
    run_session(start, workers, &serving)
}

/// The one rule of `--resume`: the run's experiment comes from its manifest, so neither the
/// flags nor the `--config` file may set an experiment key; session keys are free.
fn session_keys_only(command: &RunCommand, file: &RunArgs, dir: &Path) -> Result<(), Failure> {
    let manifest = dir.join(results::names::MANIFEST);
    if let Some(field) = command.args.experiment_fields_set().first() {
        return Err(usage(format!(
            "--{field} cannot be combined with --resume: the run's config comes from {}",
            manifest.display()
        )));
    }
    if let (Some(path), Some(field)) = (&command.config, file.experiment_fields_set().first()) {
        return Err(usage(format!(
            "config file {}: {field} cannot be set with --resume: the run's config comes from {}",
            path.display(),
            manifest.display()
        )));
    }
    Ok(())
}

/// Run the session on a runtime of two threads; SIGTERM and SIGINT stop it.
fn run_session(start: Start, local_workers: usize, serving: &ServeConfig) -> Result<(), Failure> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| Failure {
            code: 1,
            message: format!("starting the async runtime: {e}"),
        })?;
    let result = runtime.block_on(async move {
        // A file-size limit (`ulimit -f`) makes the write that crosses it fail with EFBIG, which
        // names its file, instead of killing the process with SIGXFSZ.
        let _file_size_limit = tokio::signal::unix::signal(
            tokio::signal::unix::SignalKind::from_raw(rustix::process::Signal::XFSZ.as_raw()),
        );
        session::run(start, serving, local_workers, stop_signals()).await
    });
    // Evaluation threads still busy after a stop end with the process.
    runtime.shutdown_background();
    Ok(result?)
}

/// Install the SIGTERM and SIGINT handlers now; the future ends with the name of the first of
/// them to arrive (never, when they cannot be installed, which is logged).
fn stop_signals() -> impl Future<Output = &'static str> {
    use tokio::signal::unix::{SignalKind, signal};
    let handlers = signal(SignalKind::terminate())
        .and_then(|term| signal(SignalKind::interrupt()).map(|int| (term, int)));
    async move {
        match handlers {
            Ok((mut term, mut int)) => tokio::select! {
                _ = term.recv() => "SIGTERM",
                _ = int.recv() => "SIGINT",
            },
            Err(e) => {
                tracing::warn!("signals will not stop the run cleanly: {e}");
                std::future::pending().await
            }
        }
    }
}

/// `coordinator compare A B [--out DIR]`: exit 0 with the page's path and the differing
/// settings, 2 when A or B is not a run, 1 when the page could not be written.
fn compare_command(a: &Path, b: &Path, out: Option<PathBuf>) -> ExitCode {
    let name = |p: &Path| {
        p.file_name()
            .map_or_else(|| "run".to_string(), |n| n.to_string_lossy().into_owned())
    };
    let out = out.unwrap_or_else(|| PathBuf::from(format!("compare-{}-vs-{}", name(a), name(b))));
    match report::compare::build(a, b, &out) {
        Ok(c) => {
            println!("{}", c.index.display());
            if c.differing.is_empty() {
                println!("the runs have the same settings");
            } else {
                println!("settings that differ: {}", c.differing.join(", "));
            }
            for m in &c.missing {
                eprintln!("missing: {m}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => report_failed(&e),
    }
}

/// `coordinator report DIR [--out OUT]`: exit 0 with the page's path and the verdict, 2 when DIR
/// is not a run or OUT is not a path a report can go to, 1 when the report could not be written.
fn report_command(dir: &Path, out: Option<&Path>) -> ExitCode {
    let built = match out {
        None => report::build(dir),
        Some(out) => {
            let Some(name) = out.file_name().and_then(|n| n.to_str()) else {
                eprintln!(
                    "error: --out {}: must end in a UTF-8 directory name",
                    out.display()
                );
                return ExitCode::from(2);
            };
            report::build_to(dir, out, &out.with_file_name(format!("{name}.partial")))
        }
    };
    match built {
        Ok(r) => {
            println!("{}", r.index.display());
            println!("{}", r.verdict);
            for m in &r.missing {
                eprintln!("missing: {m}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => report_failed(&e),
    }
}

/// `coordinator report DIR --knee K --afpo-knee C [--out OUT]`: the report of DIR with its knees
/// picked again (the settings not given are the run's own), DIR only read; exit codes as
/// [`report_command`].
fn repick_command(
    dir: &Path,
    out: Option<PathBuf>,
    knee: Option<KneedVersion>,
    afpo_knee: Option<AfpoCurve>,
) -> ExitCode {
    let run_variant = match report::load::load(dir).and_then(|r| report::repick::Variant::of(&r)) {
        Ok(v) => v,
        Err(e) => return report_failed(&e),
    };
    let variant = report::repick::Variant {
        knee: knee.unwrap_or(run_variant.knee),
        afpo_knee: afpo_knee.unwrap_or(run_variant.afpo_knee),
    };
    let out = out.unwrap_or_else(|| {
        let name = dir
            .file_name()
            .map_or_else(|| "run".to_string(), |n| n.to_string_lossy().into_owned());
        PathBuf::from(format!(
            "report-{name}-{}-{}",
            variant.knee,
            variant.afpo_knee.name()
        ))
    });
    let Some(name) = out.file_name().and_then(|n| n.to_str()) else {
        eprintln!(
            "error: --out {}: must end in a UTF-8 directory name",
            out.display()
        );
        return ExitCode::from(2);
    };
    let staging = out.with_file_name(format!("{name}.partial"));
    if let (Ok(run), Ok(target)) = (dir.canonicalize(), std::path::absolute(&out))
        && target.starts_with(&run)
    {
        eprintln!(
            "error: --out {}: inside the run directory {}, which a re-pick only reads",
            out.display(),
            dir.display()
        );
        return ExitCode::from(2);
    }
    match report::build_repicked(dir, variant, &out, &staging) {
        Ok((r, record)) => {
            println!("{}", r.index.display());
            println!(
                "knees picked again under {variant} (the run: {}): {} changed, {} fitted again",
                record.run, record.changed_knees, record.refitted_knees
            );
            println!("{}", r.verdict);
            for m in &r.missing {
                eprintln!("missing: {m}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => report_failed(&e),
    }
}

/// A report or comparison that failed: the error, and exit code 2 when a directory is not a run,
/// 1 when a file could not be written.
fn report_failed(e: &ReportError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(if matches!(e, ReportError::NotARun { .. }) {
        2
    } else {
        1
    })
}
