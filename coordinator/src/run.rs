//! The driver: prepares a new or resumed run directory, then runs every trial of every method
//! at once over one [`Evaluator`] (one async task per trial, each awaiting only its own
//! generation), appending results and checkpointing each trial after every generation.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use tokio::task::JoinSet;

use crate::checkpoint::{Checkpoint, CheckpointError, Manifest, program_version};
use crate::config::{Experiment, RunConfig};
use crate::evaluator::{Evaluator, EvaluatorError, Outcome, Task};
use crate::progress::Progress;
use results::names::{self, trial_dir};
use results::{TrialFiles, write_atomic};

use crate::trial::{EvaluationConfigs, Step, Trial, TrialError};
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
}

impl RunError {
    /// A refusal of the request (bad input, exit code 2) rather than a failure while running.
    pub fn is_refusal(&self) -> bool {
        match self {
            RunError::Refused(_) => true,
            RunError::Checkpoint(e) => !matches!(e, CheckpointError::Io { .. }),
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

/// A run directory ready to run: its experiment and every trial with its open files.
#[derive(Debug)]
pub struct Prepared {
    /// The run directory.
    pub dir: PathBuf,
    /// The experiment.
    pub experiment: Experiment,
    /// Every trial (finished ones included) with its files.
    pub trials: Vec<(Trial, TrialFiles)>,
    /// Continued from checkpoints.
    pub resumed: bool,
    /// Evaluations already done in earlier sessions.
    pub evaluations_done: u64,
}

/// Start a new run in `config.out`, which must not exist or be empty.
pub fn prepare_new(config: &RunConfig) -> Result<Prepared, RunError> {
    let dir = &config.out;
    if dir.exists() {
        let empty = fs::read_dir(dir)
            .map(|mut d| d.next().is_none())
            .unwrap_or(false);
        if !empty {
            let what = if dir.join(crate::checkpoint::MANIFEST_FILE).exists() {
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
    fs::create_dir_all(dir).map_err(io(dir))?;
    let experiment = config.experiment.clone();
    Manifest::new(&experiment).write(dir)?;
    let configs = EvaluationConfigs::new(&experiment);
    let mut trials = Vec::new();
    for method in experiment.method.methods() {
        for t in 0..experiment.trials {
            let tdir = trial_dir(dir, method, t);
            let files = TrialFiles::create(&tdir).map_err(io(&tdir))?;
            trials.push((Trial::new(&experiment, method, t, configs.clone()), files));
        }
    }
    Ok(Prepared {
        dir: dir.clone(),
        experiment,
        trials,
        resumed: false,
        evaluations_done: 0,
    })
}

/// Continue the run in `dir` from its checkpoints. Every checkpoint is checked before anything
/// is touched: a corrupted or mismatched one refuses the whole resume.
pub fn prepare_resume(dir: &Path) -> Result<Prepared, RunError> {
    if !dir.is_dir() {
        return Err(RunError::Refused(format!(
            "--resume {}: not a directory holding a precog run",
            dir.display()
        )));
    }
    let manifest = Manifest::read(dir)?;
    let experiment = manifest.experiment.clone();
    let mut checkpoints = Vec::new();
    for method in experiment.method.methods() {
        for t in 0..experiment.trials {
            checkpoints.push((method, t, Checkpoint::load(dir, &manifest, method, t)?));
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
                let files =
                    TrialFiles::resume(&tdir, cp.files, cp.state.next_id).map_err(io(&tdir))?;
                trials.push((
                    Trial::from_state(&experiment, cp.state, configs.clone()),
                    files,
                ));
            }
            None => {
                if tdir.exists() {
                    fs::remove_dir_all(&tdir).map_err(io(&tdir))?;
                }
                let files = TrialFiles::create(&tdir).map_err(io(&tdir))?;
                trials.push((Trial::new(&experiment, method, t, configs.clone()), files));
            }
        }
    }
    Ok(Prepared {
        dir: dir.to_path_buf(),
        experiment,
        trials,
        resumed: true,
        evaluations_done,
    })
}

/// Evaluate `tasks` all at once; outcomes in task order, whatever order they finish in.
async fn evaluate_all<E: Evaluator>(
    evaluator: &Arc<E>,
    tasks: Vec<Task>,
    progress: &Progress,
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
        progress.evaluated();
    }
    Ok(outcomes.into_iter().flatten().collect())
}

/// Run one trial to its end: generations, then the final front.
async fn drive<E: Evaluator>(
    mut trial: Trial,
    mut files: TrialFiles,
    dir: PathBuf,
    experiment: Arc<Experiment>,
    evaluator: Arc<E>,
    progress: Arc<Progress>,
) -> Result<(), RunError> {
    let tdir = trial_dir(&dir, trial.method(), trial.number());
    let save = |trial: &Trial, files: &TrialFiles| -> Result<(), RunError> {
        Checkpoint {
            program: program_version(),
            experiment: (*experiment).clone(),
            files: files.lengths().map_err(io(&tdir))?,
            state: trial.state().clone(),
        }
        .save(&dir)?;
        Ok(())
    };
    loop {
        match trial.step() {
            Step::Generation(g) => {
                let born = trial.newborns(g);
                let tasks = trial.tasks(&born);
                let outcomes = evaluate_all(&evaluator, tasks, &progress).await?;
                let record = trial.complete(g, born, outcomes)?;
                files.append(&record).map_err(io(&tdir))?;
                save(&trial, &files)?;
                let best = trial
                    .state()
                    .parents
                    .iter()
                    .map(|m| m.row.efficacy)
                    .fold(f64::NEG_INFINITY, f64::max);
                progress.generation(
                    trial.method(),
                    trial.number(),
                    g,
                    experiment.generations,
                    best,
                );
            }
            Step::Final => {
                let tasks = trial.final_tasks();
                progress.add_total(tasks.len() as u64);
                let outcomes = evaluate_all(&evaluator, tasks, &progress).await?;
                let record = trial.finish(outcomes)?;
                files
                    .write_final(&record.front, &record.knee, &record.paths)
                    .map_err(io(&tdir))?;
                write_front_genomes(&tdir, &record.genomes).map_err(io(&tdir))?;
                save(&trial, &files)?;
                progress.trial_done(
                    trial.method(),
                    trial.number(),
                    record.knee.id,
                    record.knee.found_knee,
                );
            }
            Step::Done => return Ok(()),
        }
    }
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
/// stops the run (checkpoints of completed generations stay, so it can be resumed).
pub async fn execute<E: Evaluator>(
    prepared: Prepared,
    evaluator: Arc<E>,
    progress: Arc<Progress>,
) -> Result<(), RunError> {
    progress.skip(prepared.evaluations_done);
    let experiment = Arc::new(prepared.experiment);
    let mut set = JoinSet::new();
    for (trial, files) in prepared.trials {
        if trial.step() == Step::Done {
            continue;
        }
        set.spawn(drive(
            trial,
            files,
            prepared.dir.clone(),
            Arc::clone(&experiment),
            Arc::clone(&evaluator),
            Arc::clone(&progress),
        ));
    }
    while let Some(joined) = set.join_next().await {
        joined.map_err(|e| RunError::Join(e.to_string()))??;
    }
    Ok(())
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
    };
    record_session(&dir, &session, true)?;
    let result = execute(prepared, evaluator, Arc::clone(&progress)).await;
    progress.finish();
    session.ended = Some(utc_now());
    session.seconds = Some(start.elapsed().as_secs_f64());
    session.evaluations = Some(progress.evaluations().saturating_sub(done_before));
    session.status = match &result {
        Ok(()) => "finished".into(),
        Err(e) => e.to_string(),
    };
    record_session(&dir, &session, false)?;
    result
}

/// The current time as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_now() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{MethodChoice, RunConfig};
    use crate::local::LocalEvaluator;
    use crate::trial::tests::fake_evaluate;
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
                    "timings.csv" | "run.json"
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

    #[test]
    fn utc_format() {
        let t = utc_now();
        assert_eq!(t.len(), 20);
        assert!(t.starts_with("20") && t.ends_with('Z'));
    }
}
