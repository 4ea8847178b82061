//! The driver: prepares a new or resumed run directory, then runs every trial of every method
//! at once over one [`Evaluator`] (one async task per trial, each awaiting only its own
//! generation), appending results and checkpointing each trial after every generation.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Instant, SystemTime};

use tokio::task::JoinSet;

use crate::config::{Experiment, RunConfig};
use crate::dispatch::evaluator::{Evaluator, EvaluatorError, Outcome, Task};
use crate::experiment::checkpoint::{Checkpoint, CheckpointError, Manifest, program_version};
use crate::experiment::run_lock::{LockError, RunLock};
use crate::observe::progress::Progress;
use results::names::{self, trial_dir};
use results::{StoreError, TrialFiles, write_atomic};

use crate::experiment::front_check;
use crate::experiment::rollback::{History, Snapshot};
use crate::experiment::trial::{EvaluationConfigs, Step, Trial, TrialError};
pub use results::{RunInfo, Session};

/// Why a run stopped or could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The request itself is refused (an existing `--out`, a `--resume` dir that is not a run);
    /// nothing was written.
    #[error("{0}")]
    Refused(String),
    /// A checkpoint or manifest cannot be resumed; nothing was written.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// Another coordinator holds the run directory's lock, or it cannot be locked.
    #[error(transparent)]
    Lock(#[from] LockError),
    /// Writing a trial's results failed (the error names the file).
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Writing results failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// An evaluation failed.
    #[error(transparent)]
    Evaluator(#[from] EvaluatorError),
    /// Outcomes did not fit a trial.
    #[error(transparent)]
    Trial(#[from] TrialError),
    /// A trial's task panicked.
    #[error("a trial task failed: {0}")]
    Join(String),
    /// A final front robot's verified re-evaluation contradicts its row, which came from a
    /// worker of an earlier session: its steps cannot be undone, and the files would publish a
    /// number no honest evaluation may give.
    #[error("{0}")]
    Unverified(String),
    /// A signal stopped the run; its checkpoints stay, so it can be resumed.
    #[error("stopped by {0}")]
    Stopped(&'static str),
    /// The run ended with `run`, and recording that in `run.json` failed with `record`.
    #[error("{run}; recording that in run.json failed too: {record}")]
    Unrecorded {
        /// What ended the run.
        run: Box<RunError>,
        /// Why `run.json` could not be written.
        record: Box<RunError>,
    },
}

impl RunError {
    /// A refusal of the request (bad input, exit code 2) rather than a failure while running.
    pub fn is_refusal(&self) -> bool {
        match self {
            RunError::Refused(_) => true,
            RunError::Checkpoint(e) => !matches!(e, CheckpointError::Io { .. }),
            RunError::Lock(e) => matches!(e, LockError::Held(_)),
            _ => false,
        }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A run directory ready to run: its experiment and every trial with its files' writer.
#[derive(Debug)]
pub struct Prepared {
    /// The run directory.
    pub dir: PathBuf,
    /// Its lock, held until the session's end is recorded.
    pub lock: RunLock,
    /// The experiment.
    pub experiment: Experiment,
    /// Every trial (finished ones included) with its files.
    pub trials: Vec<(Trial, TrialFiles)>,
    /// Continued from checkpoints.
    pub resumed: bool,
    /// Evaluations already done in earlier sessions.
    pub evaluations_done: u64,
}

/// Whether `name` is the leftover of an atomic write (`results::write_atomic`'s `.NAME.tmp`) that
/// a kill cut short: a new run may start over it.
fn is_leftover(name: &std::ffi::OsStr) -> bool {
    name.to_str()
        .is_some_and(|n| n.starts_with('.') && n.ends_with(".tmp"))
}

/// Refuse `dir` as a new run's directory unless it is missing or empty (but for the leftovers
/// of a run killed before its manifest was written, [`is_leftover`]); a path that is a file or a
/// symbolic link to nothing is refused too.
fn refuse_unless_empty(dir: &Path) -> Result<(), RunError> {
    if let Ok(meta) = fs::symlink_metadata(dir)
        && !dir.is_dir()
    {
        let what = if meta.file_type().is_symlink() {
            "is a symbolic link to nothing"
        } else {
            "is a file, not a directory"
        };
        return Err(RunError::Refused(format!(
            "--out {}: {what}; choose another --out",
            dir.display()
        )));
    }
    if dir.exists() {
        let empty = fs::read_dir(dir)
            .map(|d| {
                d.flatten()
                    .all(|e| is_leftover(&e.file_name()) && e.path().is_file())
            })
            .unwrap_or(false);
        if !empty {
            let what = if dir
                .join(crate::experiment::checkpoint::MANIFEST_FILE)
                .exists()
            {
                "already holds a run (continue it with --resume)"
            } else {
                "exists and is not an empty directory"
            };
            return Err(RunError::Refused(format!(
                "--out {}: {what}; choose another --out",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// Write a checkpoint of `trial` as its files stand (first the digest of `timings.csv`, kept
/// beside it).
fn save(
    dir: &Path,
    experiment: &Experiment,
    trial: &Trial,
    files: &mut TrialFiles,
) -> Result<(), RunError> {
    files.save_timings_digest(trial.state().next_id)?;
    Checkpoint {
        program: program_version(),
        experiment: experiment.clone(),
        files: files.digests(),
        state: trial.state().clone(),
    }
    .save(dir)?;
    Ok(())
}

/// A fresh trial: its files (headers only) and its first checkpoint, so that every trial
/// directory holding results has a checkpoint.
fn create_trial(
    dir: &Path,
    experiment: &Experiment,
    method: crate::dispatch::evaluator::Method,
    t: u32,
    configs: &EvaluationConfigs,
) -> Result<(Trial, TrialFiles), RunError> {
    let mut files = TrialFiles::create(&trial_dir(dir, method, t))?;
    let trial = Trial::new(experiment, method, t, configs.clone());
    save(dir, experiment, &trial, &mut files)?;
    Ok((trial, files))
}

/// Start a new run in `config.out`, which must not exist or be empty. The directory is locked
/// before anything is written in it.
pub fn prepare_new(config: &RunConfig) -> Result<Prepared, RunError> {
    let dir = &config.out;
    refuse_unless_empty(dir)?;
    fs::create_dir_all(dir).map_err(io(dir))?;
    let lock = RunLock::acquire(dir)?;
    // Another coordinator may have started on it between the check and the lock.
    refuse_unless_empty(dir)?;
    for entry in fs::read_dir(dir).map_err(io(dir))?.flatten() {
        let path = entry.path();
        fs::remove_file(&path).map_err(io(&path))?;
    }
    let experiment = config.experiment.clone();
    Manifest::new(&experiment)
        .with_provenance(crate::observe::provenance::current())
        .write(dir)?;
    let configs = EvaluationConfigs::new(&experiment);
    let mut trials = Vec::new();
    for method in experiment.method.methods() {
        for t in 0..experiment.trials {
            trials.push(create_trial(dir, &experiment, method, t, &configs)?);
        }
    }
    Ok(Prepared {
        dir: dir.clone(),
        lock,
        experiment,
        trials,
        resumed: false,
        evaluations_done: 0,
    })
}

/// Continue the run in `dir` from its checkpoints. The directory is locked first, then every
/// checkpoint and every appended file it records is checked before anything is touched: a
/// corrupted or mismatched one, an altered file, or a trial holding results without a
/// checkpoint refuses the whole resume.
pub fn prepare_resume(dir: &Path) -> Result<Prepared, RunError> {
    if !dir.is_dir() {
        return Err(RunError::Refused(format!(
            "--resume {}: not a directory holding a precog run",
            dir.display()
        )));
    }
    let lock = RunLock::acquire(dir)?;
    let leftovers_only = fs::read_dir(dir)
        .map(|d| d.flatten().all(|e| is_leftover(&e.file_name())))
        .unwrap_or(false);
    if leftovers_only {
        return Err(RunError::Refused(format!(
            "--resume {}: the run was stopped before its manifest was written, so nothing was run; start it again with --out {}",
            dir.display(),
            dir.display()
        )));
    }
    let manifest = Manifest::read(dir)?;
    let experiment = manifest.experiment.clone();
    let mut checkpoints = Vec::new();
    for method in experiment.method.methods() {
        for t in 0..experiment.trials {
            let cp = Checkpoint::load(dir, &manifest, method, t)?;
            if cp.is_none()
                && let Some(file) = TrialFiles::holds_results(&trial_dir(dir, method, t))?
            {
                return Err(CheckpointError::Altered {
                    path: Checkpoint::path(dir, method, t),
                    reason: format!(
                        "missing, but {} holds results (every trial is created with a checkpoint, so it was deleted)",
                        file.display()
                    ),
                }
                .into());
            }
            checkpoints.push((method, t, cp));
        }
    }
    let configs = EvaluationConfigs::new(&experiment);
    let mut trials = Vec::new();
    let mut evaluations_done = 0;
    for (method, t, cp) in checkpoints {
        let tdir = trial_dir(dir, method, t);
        match cp {
            Some(cp) => {
                evaluations_done += cp.state.next_id;
                let files = TrialFiles::resume(&tdir, cp.files, cp.state.next_id)
                    .map_err(CheckpointError::from)?;
                trials.push((
                    Trial::from_state(&experiment, cp.state, configs.clone()),
                    files,
                ));
            }
            None => {
                // Created by a session that stopped before the trial's first checkpoint: no
                // results in it (checked above).
                if tdir.exists() {
                    fs::remove_dir_all(&tdir).map_err(io(&tdir))?;
                }
                trials.push(create_trial(dir, &experiment, method, t, &configs)?);
            }
        }
    }
    Ok(Prepared {
        dir: dir.to_path_buf(),
        lock,
        experiment,
        trials,
        resumed: true,
        evaluations_done,
    })
}

/// Evaluate `tasks` all at once; outcomes in task order, whatever order they finish in.
/// `reevaluation`: the final front's, counted apart from the generations' evaluations.
async fn evaluate_all<E: Evaluator>(
    evaluator: &Arc<E>,
    tasks: Vec<Task>,
    progress: &Progress,
    reevaluation: bool,
) -> Result<Vec<Outcome>, RunError> {
    let n = tasks.len();
    let mut set = JoinSet::new();
    for (i, task) in tasks.into_iter().enumerate() {
        let evaluator = Arc::clone(evaluator);
        set.spawn(async move { (i, evaluator.evaluate(task).await) });
    }
    let mut outcomes: Vec<Option<Outcome>> = (0..n).map(|_| None).collect();
    while let Some(joined) = set.join_next().await {
        let (i, outcome) = joined.map_err(|e| RunError::Join(e.to_string()))?;
        outcomes[i] = Some(outcome?);
        if reevaluation {
            progress.reevaluated();
        } else {
            progress.evaluated();
        }
    }
    Ok(outcomes.into_iter().flatten().collect())
}

/// One trial being driven: its state, its files and what it needs to undo steps.
struct Driven {
    trial: Trial,
    files: TrialFiles,
    history: History,
    redone: u64,
    /// Who gave each robot's row in this session (to distrust it when the final front's
    /// re-evaluation contradicts the row).
    origin: HashMap<u64, String>,
}

/// Undo the steps of `d` that used a distrusted worker's results (see [`crate::experiment::rollback`]):
/// cut the files back, restore the state and save it as the checkpoint. Whether it rewound.
fn rewind<E: Evaluator>(
    d: &mut Driven,
    dir: &Path,
    experiment: &Experiment,
    evaluator: &E,
) -> Result<bool, RunError> {
    let Some((at, snapshot)) = d.history.rewind(|w| evaluator.distrusted(w)) else {
        return Ok(false);
    };
    let tdir = trial_dir(dir, d.trial.method(), d.trial.number());
    let from = d.trial.state().generations_done;
    tracing::warn!(
        method = %d.trial.method(),
        trial = d.trial.number(),
        from_generation = snapshot.state.generations_done,
        to_generation = from,
        final_step = at == u32::MAX,
        "a quarantined worker's results were used: redoing the trial from before them"
    );
    for name in [names::FRONT, names::KNEE] {
        remove_if_present(&tdir.join(name))?;
    }
    for name in [names::TRAJECTORIES, names::PREDICTED] {
        let path = tdir.join(name);
        if path.exists() {
            fs::remove_dir_all(&path).map_err(io(&path))?;
        }
    }
    d.files = TrialFiles::rewind(&tdir, snapshot.files)?;
    d.trial = Trial::from_state(
        experiment,
        snapshot.state,
        EvaluationConfigs::new(experiment),
    );
    d.redone += u64::from(from.saturating_sub(d.trial.state().generations_done)) + 1;
    save(dir, experiment, &d.trial, &mut d.files)?;
    Ok(true)
}

fn remove_if_present(path: &Path) -> Result<(), RunError> {
    match fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io(path)(e)),
        _ => Ok(()),
    }
}

/// The state before the next step, to undo it.
fn snapshot(d: &Driven) -> Snapshot {
    Snapshot {
        state: d.trial.state().clone(),
        files: d.files.mark(),
    }
}

/// Run one trial to its end: generations, then the final front. A step that used a distrusted
/// worker's results is undone and redone.
async fn drive<E: Evaluator>(
    mut d: Driven,
    dir: PathBuf,
    experiment: Arc<Experiment>,
    evaluator: Arc<E>,
    progress: Arc<Progress>,
) -> Result<Driven, RunError> {
    loop {
        let step = d.trial.step();
        match step {
            Step::Generation(g) => {
                let before = snapshot(&d);
                let born = d.trial.newborns(g);
                let tasks = d.trial.tasks(&born);
                let robots: Vec<u64> = tasks.iter().map(|t| t.id.robot).collect();
                let outcomes = evaluate_all(&evaluator, tasks, &progress, false).await?;
                let workers: Vec<String> = outcomes.iter().map(|o| o.worker.clone()).collect();
                d.origin
                    .extend(robots.into_iter().zip(workers.iter().cloned()));
                let record = d.trial.complete(g, born, outcomes)?;
                d.files.append(&record)?;
                save(&dir, &experiment, &d.trial, &mut d.files)?;
                d.history.record(g, before, workers);
                if rewind(&mut d, &dir, &experiment, &*evaluator)? {
                    continue;
                }
                let parents = &d.trial.state().parents;
                let efficacy = parents
                    .iter()
                    .map(|m| m.row.efficacy)
                    .fold(f64::NEG_INFINITY, f64::max);
                let predictability = parents
                    .iter()
                    .filter_map(|m| m.predictability())
                    .reduce(f64::max);
                progress.generation(
                    d.trial.method(),
                    d.trial.number(),
                    g,
                    experiment.generations,
                    efficacy,
                    predictability,
                );
            }
            Step::Final => {
                let before = snapshot(&d);
                let tasks = d.trial.final_tasks();
                let outcomes = evaluate_all(&evaluator, tasks, &progress, true).await?;
                distrust_contradicted_rows(&d, &outcomes, &*evaluator)?;
                let workers: Vec<String> = outcomes.iter().map(|o| o.worker.clone()).collect();
                d.history.record(u32::MAX, before, workers);
                if rewind(&mut d, &dir, &experiment, &*evaluator)? {
                    continue;
                }
                let record = d.trial.finish(outcomes)?;
                d.files
                    .write_final(&record.front, &record.knee, &record.paths)?;
                let tdir = trial_dir(&dir, d.trial.method(), d.trial.number());
                write_front_genomes(&tdir, &record.genomes).map_err(io(&tdir))?;
                save(&dir, &experiment, &d.trial, &mut d.files)?;
                progress.trial_done(
                    d.trial.method(),
                    d.trial.number(),
                    record.knee.id,
                    record.knee.found_knee,
                );
            }
            Step::Done => return Ok(d),
        }
    }
}

/// Compare the final front's verified re-evaluations with the rows they replace
/// ([`front_check`]); distrust the remote worker of every row they contradict, so that the rewind
/// after this step redoes the trial from before its results. A row of a trusted thread that
/// disagrees (the evaluation is not deterministic) is kept, with a warning: both are honest
/// evaluations. A row whose worker is unknown (given in an earlier session, which left no
/// history to undo) fails the run instead of being published.
fn distrust_contradicted_rows<E: Evaluator>(
    d: &Driven,
    outcomes: &[Outcome],
    evaluator: &E,
) -> Result<(), RunError> {
    let front = d.trial.front();
    let fitted = d.trial.spec().fits_during_evolution;
    for m in front_check::mismatches(front.iter().map(|m| &m.row), outcomes, fitted) {
        let (method, trial) = (d.trial.method(), d.trial.number());
        let Some(worker) = d.origin.get(&m.robot) else {
            return Err(RunError::Unverified(format!(
                "{method}/trial-{trial:02}: {m}; its row came from an earlier session, which left \
                 nothing to undo, so the final files are not written"
            )));
        };
        if evaluator.distrust(worker, &format!("the final front's re-evaluation of {m}")) {
            tracing::warn!(%method, trial, %worker, "a final front row contradicted by its verified re-evaluation: {m}");
        } else {
            tracing::warn!(%method, trial, %worker, "a trusted evaluation is not reproducible: {m}");
        }
    }
    Ok(())
}

/// `front-genomes.jsonl`: the final front's genomes (the knee's among them), one
/// `genomes.jsonl` line each, so the report can replay them where `genomes.jsonl` is not kept.
fn write_front_genomes(tdir: &Path, genomes: &[(u64, sim_core::Genome)]) -> std::io::Result<()> {
    let mut text = String::new();
    for (id, genome) in genomes {
        let line = results::GenomeLine {
            id: *id,
            genome: genome.clone(),
        };
        text.push_str(&serde_json::to_string(&line).map_err(std::io::Error::other)?);
        text.push('\n');
    }
    results::store::write_atomic(&tdir.join(results::names::FRONT_GENOMES), text.as_bytes())
}

/// Run every unfinished trial of `prepared` concurrently over `evaluator`. The first failure
/// stops the run (checkpoints of completed generations stay, so it can be resumed). A trial that
/// finished with a result of a worker quarantined later is redone from before it; the count of
/// redone steps is returned.
pub async fn execute<E: Evaluator>(
    prepared: Prepared,
    evaluator: Arc<E>,
    progress: Arc<Progress>,
) -> Result<u64, RunError> {
    let finished = prepared
        .trials
        .iter()
        .filter(|(t, _)| t.step() == Step::Done)
        .count();
    progress.skip(prepared.evaluations_done, finished as u64);
    let experiment = Arc::new(prepared.experiment);
    let dir = prepared.dir;
    let mut set = JoinSet::new();
    let spawn = |set: &mut JoinSet<_>, d: Driven| {
        set.spawn(drive(
            d,
            dir.clone(),
            Arc::clone(&experiment),
            Arc::clone(&evaluator),
            Arc::clone(&progress),
        ));
    };
    for (trial, files) in prepared.trials {
        if trial.step() == Step::Done {
            continue;
        }
        let d = Driven {
            trial,
            files,
            history: History::default(),
            redone: 0,
            origin: HashMap::new(),
        };
        spawn(&mut set, d);
    }
    let mut finished = Vec::new();
    let mut redone = 0;
    loop {
        while let Some(joined) = set.join_next().await {
            finished.push(joined.map_err(|e| RunError::Join(e.to_string()))??);
        }
        let mut again = Vec::new();
        for mut d in std::mem::take(&mut finished) {
            if rewind(&mut d, &dir, &experiment, &*evaluator)? {
                again.push(d);
            } else {
                redone += d.redone;
            }
        }
        if again.is_empty() {
            return Ok(redone);
        }
        for d in again {
            spawn(&mut set, d);
        }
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
    let mut text =
        serde_json::to_string_pretty(&info).map_err(|e| io(&path)(std::io::Error::other(e)))?;
    text.push('\n');
    write_atomic(&path, text.as_bytes()).map_err(io(&path))
}

/// A run of `prepared` with progress and `run.json` bookkeeping around [`execute`].
pub async fn run_with_session<E: Evaluator>(
    prepared: Prepared,
    evaluator: Arc<E>,
    local_workers: usize,
    progress_bar: bool,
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
        provenance: Some(crate::observe::provenance::current()),
    };
    let stop = stop_signals();
    let _lock = prepared.lock.clone();
    record_session(&dir, &session, true)?;
    let result = tokio::select! {
        result = execute(prepared, Arc::clone(&evaluator), Arc::clone(&progress)) => result,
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

/// Install the SIGTERM and SIGINT handlers now; the future ends with the name of the first of
/// them to arrive (never, when they cannot be installed, which is logged).
pub fn stop_signals() -> impl Future<Output = &'static str> {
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

/// The current time as `YYYY-MM-DDTHH:MM:SSZ` (RFC 3339, whole seconds, UTC).
pub fn utc_now() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now()).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{MethodChoice, RunConfig};
    use crate::dispatch::local::LocalEvaluator;
    use crate::experiment::trial::tests::fake_evaluate;
    use std::collections::BTreeMap;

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
        run_with_session(prepared, ev, threads, false).await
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
        let err = run_with_session(prepare_new(&config(&c)).unwrap(), failing, 2, false).await;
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
        assert!(Checkpoint::path(&a, crate::dispatch::evaluator::Method::Afpo, 1).is_file());
        run_fake(prepared, 2).await.unwrap();

        // A deleted checkpoint of a trial with results.
        let cp = Checkpoint::path(&a, crate::dispatch::evaluator::Method::Precog, 1);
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
        let err = run_with_session(prepare_new(&config(&b)).unwrap(), failing, 1, false)
            .await
            .unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, RunError::Unrecorded { .. }), "{text}");
        assert!(text.contains("simulated crash"), "{text}");
        assert!(text.contains("run.json"), "{text}");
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
}
