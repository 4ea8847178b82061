//! Reading a results directory (the files a run writes, nothing else) into memory.
//!
//! A run may be partial: stopped mid-trial, one method only, a single trial. What cannot be read
//! is not an error of the whole report but a [`Run::missing`] note, so the report can say what it
//! lacks and draw the rest.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use results::read::{self, ReadError};
use results::{
    EvaluationRow, ExperimentSettings, HallOfFame, KneeRecord, LogbookRow, Manifest, Method,
    RunInfo, Session, SurvivorRow, TimingRow, names,
};

pub use results::Track;

use super::ReportError;
use crate::refit::Refit;
use crate::repick::Repicked;

/// The methods a run can hold, in the order the report shows them.
pub const METHODS: [Method; 2] = Method::ALL;

/// One trial of one method.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The method.
    pub method: Method,
    /// Trial number (the `NN` of `trial-NN`).
    pub number: u32,
    /// The trial's directory.
    pub dir: PathBuf,
    /// Every evaluated robot, by id.
    pub evaluations: BTreeMap<u64, EvaluationRow>,
    /// The surviving parents of every generation, in file order.
    pub survivors: Vec<SurvivorRow>,
    /// The final Pareto front (empty if the trial did not finish).
    pub front: Vec<EvaluationRow>,
    /// The knee robot, if the trial finished.
    pub knee: Option<KneeRecord>,
    /// Wall-clock timings per robot.
    pub timings: Vec<TimingRow>,
    /// One row per generation: `logbook.csv`, or recomputed from `generations.csv` and
    /// `evaluations.csv` (by the same function the coordinator uses) when the run predates it.
    pub logbook: Vec<LogbookRow>,
    /// The logbook was recomputed, not read.
    pub logbook_recomputed: bool,
    /// `hall-of-fame.json`, if the run wrote it.
    pub hall_of_fame: Option<HallOfFame>,
    /// Robots the report fitted itself (AFPO's, which the run never fitted), by id.
    pub refits: BTreeMap<u64, Refit>,
}

impl Trial {
    /// The largest generation in `generations.csv`, if any.
    pub fn last_generation(&self) -> Option<u32> {
        self.survivors.iter().map(|s| s.generation).max()
    }

    /// The survivors of generation `g`.
    pub fn survivors_of(&self, g: u32) -> Vec<&SurvivorRow> {
        self.survivors
            .iter()
            .filter(|s| s.generation == g)
            .collect()
    }

    /// Relative path (from the run directory) of robot `id`'s simulated path, if the file exists.
    pub fn trajectory_file(&self, id: u64) -> Option<PathBuf> {
        let p = names::trajectory(&self.dir, id);
        p.is_file().then_some(p)
    }

    /// Relative path of robot `id`'s predicted path, if the file exists.
    pub fn predicted_file(&self, id: u64) -> Option<PathBuf> {
        let p = names::predicted(&self.dir, id);
        p.is_file().then_some(p)
    }
}

/// A results directory as read.
#[derive(Debug, Clone)]
pub struct Run {
    /// The results directory.
    pub dir: PathBuf,
    /// `manifest.json`, if present and of the expected shape (older and partial ones included).
    pub manifest: Option<Manifest>,
    /// `manifest.json` as JSON, if present and valid JSON: shown whole on the page.
    pub manifest_json: Option<serde_json::Value>,
    /// The sessions of `run.json` (each start or resume), if present and valid.
    pub sessions: Vec<Session>,
    /// Trials per method present, in trial order.
    pub trials: BTreeMap<Method, Vec<Trial>>,
    /// What is missing or unreadable, in plain sentences.
    pub missing: Vec<String>,
    /// Set when the knees were picked again under other settings than the run's.
    pub repicked: Option<Repicked>,
}

/// The physics a run's manifest records (`provenance.build.physics`); `None` for runs made
/// before the record, or without a manifest.
pub fn recorded_physics(manifest: Option<&serde_json::Value>) -> Option<&str> {
    manifest
        .and_then(|m| m.pointer("/provenance/build/physics"))
        .and_then(serde_json::Value::as_str)
}

impl Run {
    /// The physics the run was made on, as its manifest records it ([`recorded_physics`]).
    pub fn physics(&self) -> Option<&str> {
        recorded_physics(self.manifest_json.as_ref())
    }

    /// The methods with at least one trial in this run, in the report's order.
    pub fn methods(&self) -> Vec<Method> {
        METHODS
            .into_iter()
            .filter(|m| !self.trials_of(*m).is_empty())
            .collect()
    }

    /// The trials of `method` (empty if the method is absent).
    pub fn trials_of(&self, method: Method) -> &[Trial] {
        self.trials.get(&method).map_or(&[], Vec::as_slice)
    }

    /// The run's experiment settings, if it has a manifest.
    pub fn settings(&self) -> Option<&ExperimentSettings> {
        self.manifest.as_ref().map(|m| &m.experiment)
    }
}

/// Reads the run in `dir`. Fails only when `dir` is not a results directory at all.
pub fn load(dir: &Path) -> Result<Run, ReportError> {
    if !dir.is_dir() {
        return Err(ReportError::NotARun {
            dir: dir.to_path_buf(),
            reason: "no such directory".into(),
        });
    }
    let mut missing = Vec::new();
    let manifest_path = dir.join(names::MANIFEST);
    let manifest_json: Option<serde_json::Value> = match fs::read_to_string(&manifest_path) {
        // Shown whole on the page: a run written before redaction may hold a `--token` value.
        Ok(text) => match serde_json::from_str(&text) {
            Ok(mut v) => {
                results::redact::redact_json(&mut v);
                Some(v)
            }
            Err(e) => {
                missing.push(format!("manifest.json is not valid JSON ({e})"));
                None
            }
        },
        Err(_) => {
            missing.push("manifest.json is missing".to_string());
            None
        }
    };
    let manifest = manifest_json.as_ref().and_then(|v| {
        <Manifest>::deserialize(v)
            .map_err(|e| missing.push(format!("manifest.json: unexpected content ({e})")))
            .ok()
    });
    let sessions = read::run_info(&dir.join(names::RUN_INFO))
        .map(|info: RunInfo| info.sessions)
        .unwrap_or_default();
    if let Some(status) = sessions
        .last()
        .map(|s| s.status.as_str())
        .filter(|s| *s != "finished")
    {
        missing.push(format!(
            "the run's last session did not finish (run.json status: {status})"
        ));
    }
    let mut trials = BTreeMap::new();
    for method in METHODS {
        let mdir = dir.join(method.name());
        if !mdir.is_dir() {
            continue;
        }
        let mut found = Vec::new();
        let mut entries: Vec<(u32, PathBuf)> = Vec::new();
        for entry in fs::read_dir(&mdir).map_err(|e| ReportError::Io {
            path: mdir.clone(),
            source: e,
        })? {
            let entry = entry.map_err(|e| ReportError::Io {
                path: mdir.clone(),
                source: e,
            })?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if let Some(n) = names::parse_trial_dir_name(&name)
                && entry.path().is_dir()
            {
                entries.push((n, entry.path()));
            }
        }
        entries.sort();
        for (number, tdir) in entries {
            match load_trial(method, number, &tdir, &mut missing) {
                Ok(t) => found.push(t),
                Err(e) => missing.push(format!("{method} trial {number} is unreadable: {e}")),
            }
        }
        trials.insert(method, found);
    }
    if manifest_json.is_none() && trials.is_empty() {
        return Err(ReportError::NotARun {
            dir: dir.to_path_buf(),
            reason: "neither manifest.json nor a precog/ or afpo/ directory".into(),
        });
    }
    let mut run = Run {
        dir: dir.to_path_buf(),
        manifest,
        manifest_json,
        sessions,
        trials,
        missing,
        repicked: None,
    };
    note_expected(&mut run);
    Ok(run)
}

/// Compares what was found with what the manifest says the run was to hold.
fn note_expected(run: &mut Run) {
    let settings = run.settings().cloned().unwrap_or_default();
    let mut notes = Vec::new();
    if settings.text("objective") == Some("holdout") {
        notes.push(
            "PRECOG was selected on holdout predictability (objective = holdout); this report's \
             fronts, knees and tests use the training predictability, as the paper does"
                .to_string(),
        );
    }
    let wanted: Vec<Method> = match settings.text("method").map(str::parse::<Method>) {
        Some(Ok(one)) => {
            notes.push(format!(
                "this run evolved {} only (method = {one}): comparing PRECOG with AFPO needs a \
                 run of both",
                one.name().to_uppercase()
            ));
            vec![one]
        }
        _ => METHODS.to_vec(),
    };
    for m in wanted {
        let trials = run.trials_of(m);
        if trials.is_empty() {
            notes.push(format!("no {m} trials in this run"));
            continue;
        }
        if let Some(n) = settings.number("trials")
            && (trials.len() as u64) < n
        {
            notes.push(format!("{m}: {} of {n} trials present", trials.len()));
        }
        for t in trials {
            if let (Some(g), Some(last)) = (settings.number("generations"), t.last_generation())
                && u64::from(last) < g
            {
                notes.push(format!(
                    "{m} trial {}: generations.csv ends at generation {last} of {g}",
                    t.number
                ));
            }
        }
    }
    run.missing.extend(notes);
}

fn load_trial(
    method: Method,
    number: u32,
    dir: &Path,
    missing: &mut Vec<String>,
) -> Result<Trial, ReportError> {
    let label = format!("{method} trial {number}");
    let mut absent = Vec::new();
    let mut optional = |name: &'static str| -> Option<PathBuf> {
        let p = dir.join(name);
        if p.is_file() {
            if name.ends_with(".csv") && read::is_torn(&p) {
                missing.push(format!(
                    "{label}: the last line of {name} is incomplete (the run stopped while \
                     writing it) and is ignored"
                ));
            }
            Some(p)
        } else {
            absent.push(name);
            None
        }
    };
    let evaluations = match optional(names::EVALUATIONS) {
        Some(p) => read::evaluations(&p)?
            .into_iter()
            .map(|e| (e.id, e))
            .collect(),
        None => BTreeMap::new(),
    };
    let survivors = match optional(names::GENERATIONS) {
        Some(p) => read::survivors(&p)?,
        None => Vec::new(),
    };
    let timings = match optional(names::TIMINGS) {
        Some(p) => read::timings(&p)?,
        None => Vec::new(),
    };
    let front = match optional(names::FRONT) {
        Some(p) => read::evaluations(&p)?,
        None => Vec::new(),
    };
    let knee = match optional(names::KNEE) {
        Some(p) => Some(read::knee(&p)?),
        None => None,
    };
    let logbook_path = dir.join(names::LOGBOOK);
    let (logbook, logbook_recomputed) = if logbook_path.is_file() {
        (read::logbook(&logbook_path)?, false)
    } else {
        let born: Vec<u32> = evaluations.values().map(|e| e.generation).collect();
        (results::logbook(method, &survivors, &born), true)
    };
    let hall_path = dir.join(names::HALL_OF_FAME);
    let hall_of_fame = if hall_path.is_file() {
        Some(read::hall_of_fame(&hall_path)?)
    } else {
        None
    };
    if !absent.is_empty() {
        let unfinished = if absent
            .iter()
            .all(|n| [names::FRONT, names::KNEE].contains(n))
        {
            " (the trial did not finish)"
        } else {
            ""
        };
        missing.push(format!("{label}: no {}{unfinished}", absent.join(", ")));
    }
    Ok(Trial {
        method,
        number,
        dir: dir.to_path_buf(),
        evaluations,
        survivors,
        front,
        knee,
        timings,
        logbook,
        logbook_recomputed,
        hall_of_fame,
        refits: BTreeMap::new(),
    })
}

impl From<ReadError> for ReportError {
    fn from(e: ReadError) -> Self {
        match e {
            ReadError::Io { path, source } => ReportError::Io { path, source },
            ReadError::Bad { path, reason } => ReportError::BadFile { path, reason },
        }
    }
}

/// Reads `trajectories/<id>.csv` (`step,x,y,z`) or `predicted/<id>.csv` (`step,x,y`).
pub fn read_path(path: &Path) -> Result<Track, ReportError> {
    Ok(read::track(path)?)
}
