//! The driver: prepares a new or resumed run directory, then runs every trial of every method
//! at once over one [`Evaluator`] (one async task per trial, each awaiting only its own
//! generation), appending results and checkpointing each trial after every generation.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;

use tokio::task::JoinSet;

use crate::experiment::checkpoint::{Checkpoint, CheckpointError, Manifest, program_version};
use crate::experiment::evaluator::{Evaluator, EvaluatorError, Method, Outcome, Task};
use crate::experiment::observer::{GenerationDone, Observer};
use crate::experiment::run_lock::{LockError, RunLock};
use crate::experiment::settings::{Experiment, RunConfig};
use results::names::{self, trial_dir};
use results::{StoreError, TrialFiles};

use crate::experiment::front_check;
use crate::experiment::rollback::{History, Snapshot};
use crate::experiment::trial::{EvaluationConfigs, Step, Trial, TrialError};
pub use results::{Provenance, RunInfo, Session};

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
    method: Method,
    t: u32,
    configs: &EvaluationConfigs,
) -> Result<(Trial, TrialFiles), RunError> {
    let mut files = TrialFiles::create(&trial_dir(dir, method, t))?;
    let trial = Trial::new(experiment, method, t, configs.clone());
    save(dir, experiment, &trial, &mut files)?;
    Ok((trial, files))
}

/// Start a new run in `config.out`, which must not exist or be empty, its manifest recording
/// `provenance`. The directory is locked before anything is written in it.
pub fn prepare_new(config: &RunConfig, provenance: Provenance) -> Result<Prepared, RunError> {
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
        .with_provenance(provenance)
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
        .map(|d| {
            let names: Vec<_> = d.flatten().map(|e| e.file_name()).collect();
            !names.is_empty() && names.iter().all(|n| is_leftover(n))
        })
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
    progress: &dyn Observer,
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
    progress: Arc<dyn Observer>,
) -> Result<Driven, RunError> {
    loop {
        let step = d.trial.step();
        match step {
            Step::Generation(g) => {
                let before = snapshot(&d);
                let born = d.trial.newborns(g);
                let tasks = d.trial.tasks(&born);
                let robots: Vec<u64> = tasks.iter().map(|t| t.id.robot).collect();
                let outcomes = evaluate_all(&evaluator, tasks, &*progress, false).await?;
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
                progress.generation(GenerationDone {
                    method: d.trial.method(),
                    trial: d.trial.number(),
                    generation: g,
                    generations: experiment.generations,
                    efficacy,
                    predictability,
                });
            }
            Step::Final => {
                let before = snapshot(&d);
                let tasks = d.trial.final_tasks();
                let outcomes = evaluate_all(&evaluator, tasks, &*progress, true).await?;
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
    progress: Arc<dyn Observer>,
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

/// The current time as `YYYY-MM-DDTHH:MM:SSZ` (RFC 3339, whole seconds, UTC).
pub fn utc_now() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now()).to_string()
}
