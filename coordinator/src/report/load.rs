//! Reading a results directory (the files a run writes, nothing else) into memory.
//!
//! A run may be partial: stopped mid-trial, one method only, a single trial. What cannot be read
//! is not an error of the whole report but a [`Run::missing`] note, so the report can say what it
//! lacks and draw the rest.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::ReportError;

/// The methods a run can hold, in the order the report shows them.
pub const METHODS: [&str; 2] = ["precog", "afpo"];

/// One row of `evaluations.csv` or `front.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Robot id, unique within its trial.
    pub id: u64,
    /// The parent's id; `None` for an initial or newcomer robot.
    pub parent_id: Option<u64>,
    /// Generation in which the robot was evaluated.
    pub generation: u32,
    /// AFPO age.
    pub age: u32,
    /// Task efficacy (x at the last training step).
    pub efficacy: f64,
    /// Mean of R^2 of x and y; `None` where not fitted (AFPO during evolution).
    pub predictability: Option<f64>,
    /// R^2 of x(t).
    pub r2_x: Option<f64>,
    /// R^2 of y(t).
    pub r2_y: Option<f64>,
    /// Fitted x(t), infix.
    pub eq_x: Option<String>,
    /// Fitted y(t), infix.
    pub eq_y: Option<String>,
}

/// One row of `generations.csv`: a surviving parent after a generation.
#[derive(Debug, Clone, PartialEq)]
pub struct Survivor {
    /// Generation (0 = the initial population).
    pub generation: u32,
    /// Robot id.
    pub id: u64,
    /// Task efficacy.
    pub efficacy: f64,
    /// Predictability, where fitted.
    pub predictability: Option<f64>,
    /// AFPO age.
    pub age: Option<u32>,
}

/// One row of `timings.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// Robot id.
    pub id: u64,
    /// Seconds of physics.
    pub sim_seconds: f64,
    /// Seconds of equation fitting; `None` (or absent) where nothing was fitted.
    pub regression_seconds: Option<f64>,
}

/// `knee.json`: the robot kneedle picked from the trial's final front.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Knee {
    /// Robot id.
    pub id: u64,
    /// Task efficacy.
    pub efficacy: f64,
    /// Predictability (for AFPO fitted after evolution); `None` if not fitted.
    #[serde(default, deserialize_with = "lenient_f64")]
    pub predictability: Option<f64>,
    /// R^2 of x(t).
    #[serde(default, deserialize_with = "lenient_f64")]
    pub r2_x: Option<f64>,
    /// R^2 of y(t).
    #[serde(default, deserialize_with = "lenient_f64")]
    pub r2_y: Option<f64>,
    /// Fitted x(t).
    #[serde(default)]
    pub eq_x: Option<String>,
    /// Fitted y(t).
    #[serde(default)]
    pub eq_y: Option<String>,
    /// AFPO age.
    #[serde(default)]
    pub age: Option<u32>,
    /// Whether kneedle found a knee (otherwise the highest-efficacy robot was taken).
    #[serde(default)]
    pub found_knee: Option<bool>,
    /// Whether the knee robot had age 0 in the final population (absent in older runs).
    #[serde(default)]
    pub newborn: Option<bool>,
}

/// JSON cannot hold -inf; a writer may store a non-finite number as null or as a string.
fn lenient_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Num {
        F(f64),
        S(String),
    }
    match Option::<Num>::deserialize(d)? {
        None => Ok(None),
        Some(Num::F(v)) => Ok(Some(v)),
        Some(Num::S(s)) => s
            .parse::<f64>()
            .map(Some)
            .map_err(|_| serde::de::Error::custom(format!("not a number: {s:?}"))),
    }
}

/// A simulated path (`trajectories/<id>.csv`) or a predicted one (`predicted/<id>.csv`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Track {
    /// Step index of every point.
    pub step: Vec<f64>,
    /// Torso x.
    pub x: Vec<f64>,
    /// Torso y.
    pub y: Vec<f64>,
}

/// One trial of one method.
#[derive(Debug, Clone)]
pub struct Trial {
    /// `precog` or `afpo`.
    pub method: &'static str,
    /// Trial number (the `NN` of `trial-NN`).
    pub number: u32,
    /// The trial's directory.
    pub dir: PathBuf,
    /// Every evaluated robot, by id.
    pub evaluations: BTreeMap<u64, Evaluation>,
    /// The surviving parents of every generation, in file order.
    pub survivors: Vec<Survivor>,
    /// The final Pareto front (empty if the trial did not finish).
    pub front: Vec<Evaluation>,
    /// The knee robot, if the trial finished.
    pub knee: Option<Knee>,
    /// Wall-clock timings per robot.
    pub timings: Vec<Timing>,
}

impl Trial {
    /// The largest generation in `generations.csv`, if any.
    pub fn last_generation(&self) -> Option<u32> {
        self.survivors.iter().map(|s| s.generation).max()
    }

    /// The survivors of generation `g`.
    pub fn survivors_of(&self, g: u32) -> Vec<&Survivor> {
        self.survivors
            .iter()
            .filter(|s| s.generation == g)
            .collect()
    }

    /// Relative path (from the run directory) of robot `id`'s simulated path, if the file exists.
    pub fn trajectory_file(&self, id: u64) -> Option<PathBuf> {
        let p = self.dir.join("trajectories").join(format!("{id}.csv"));
        p.is_file().then_some(p)
    }

    /// Relative path of robot `id`'s predicted path, if the file exists.
    pub fn predicted_file(&self, id: u64) -> Option<PathBuf> {
        let p = self.dir.join("predicted").join(format!("{id}.csv"));
        p.is_file().then_some(p)
    }
}

/// A results directory as read.
#[derive(Debug, Clone)]
pub struct Run {
    /// The results directory.
    pub dir: PathBuf,
    /// `manifest.json`, if present and valid.
    pub manifest: Option<serde_json::Value>,
    /// The sessions of `run.json` (each start or resume), if present and valid.
    pub sessions: Vec<serde_json::Value>,
    /// Trials per method present, in trial order.
    pub trials: BTreeMap<&'static str, Vec<Trial>>,
    /// What is missing or unreadable, in plain sentences.
    pub missing: Vec<String>,
}

impl Run {
    /// The methods with at least one trial in this run, in the report's order.
    pub fn methods(&self) -> Vec<&'static str> {
        METHODS
            .into_iter()
            .filter(|m| !self.trials_of(m).is_empty())
            .collect()
    }

    /// The trials of `method` (empty if the method is absent).
    pub fn trials_of(&self, method: &str) -> &[Trial] {
        self.trials.get(method).map_or(&[], Vec::as_slice)
    }

    /// A setting of the run's experiment: `manifest.json`'s `experiment.<key>`.
    pub fn setting(&self, key: &str) -> Option<&serde_json::Value> {
        self.manifest.as_ref()?.get("experiment")?.get(key)
    }

    /// A number of the run's experiment (`trials`, `generations`, `population`, `steps`).
    pub fn manifest_number(&self, key: &str) -> Option<u64> {
        self.setting(key).and_then(serde_json::Value::as_u64)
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
    let manifest_path = dir.join("manifest.json");
    let manifest = match fs::read_to_string(&manifest_path) {
        Ok(text) => match serde_json::from_str(&text) {
            Ok(v) => Some(v),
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
    let sessions = fs::read_to_string(dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.get("sessions")?.as_array().cloned())
        .unwrap_or_default();
    if let Some(status) = sessions
        .last()
        .and_then(|s| s.get("status")?.as_str())
        .filter(|s| *s != "finished")
    {
        missing.push(format!(
            "the run's last session did not finish (run.json status: {status})"
        ));
    }
    let mut trials = BTreeMap::new();
    for method in METHODS {
        let mdir = dir.join(method);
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
            if let Some(n) = name
                .strip_prefix("trial-")
                .and_then(|n| n.parse::<u32>().ok())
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
    if manifest.is_none() && trials.is_empty() {
        return Err(ReportError::NotARun {
            dir: dir.to_path_buf(),
            reason: "neither manifest.json nor a precog/ or afpo/ directory".into(),
        });
    }
    let mut run = Run {
        dir: dir.to_path_buf(),
        manifest,
        sessions,
        trials,
        missing,
    };
    note_expected(&mut run);
    Ok(run)
}

/// Compares what was found with what the manifest says the run was to hold.
fn note_expected(run: &mut Run) {
    let expected_trials = run.manifest_number("trials");
    let expected_generations = run.manifest_number("generations");
    let method = run
        .setting("method")
        .and_then(serde_json::Value::as_str)
        .map(str::to_string);
    let mut notes = Vec::new();
    if run.setting("objective").and_then(serde_json::Value::as_str) == Some("holdout") {
        notes.push(
            "PRECOG was selected on holdout predictability (objective = holdout); this report's \
             fronts, knees and tests use the training predictability, as the paper does"
                .to_string(),
        );
    }
    let wanted: Vec<&str> = match method.as_deref() {
        Some(one @ ("precog" | "afpo")) => {
            notes.push(format!(
                "this run evolved {} only (method = {one}): comparing PRECOG with AFPO needs a \
                 run of both",
                one.to_uppercase()
            ));
            METHODS.into_iter().filter(|m| *m == one).collect()
        }
        _ => METHODS.to_vec(),
    };
    for m in wanted {
        let trials = run.trials_of(m);
        if trials.is_empty() {
            notes.push(format!("no {m} trials in this run"));
            continue;
        }
        if let Some(n) = expected_trials
            && (trials.len() as u64) < n
        {
            notes.push(format!("{m}: {} of {n} trials present", trials.len()));
        }
        for t in trials {
            if let (Some(g), Some(last)) = (expected_generations, t.last_generation())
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
    method: &'static str,
    number: u32,
    dir: &Path,
    missing: &mut Vec<String>,
) -> Result<Trial, ReportError> {
    let label = format!("{method} trial {number}");
    let mut absent = Vec::new();
    let mut optional = |name: &'static str| -> Option<PathBuf> {
        let p = dir.join(name);
        if p.is_file() {
            if name.ends_with(".csv") && torn(&p) {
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
    let evaluations = match optional("evaluations.csv") {
        Some(p) => read_evaluations(&p)?
            .into_iter()
            .map(|e| (e.id, e))
            .collect(),
        None => BTreeMap::new(),
    };
    let survivors = match optional("generations.csv") {
        Some(p) => read_survivors(&p)?,
        None => Vec::new(),
    };
    let timings = match optional("timings.csv") {
        Some(p) => read_timings(&p)?,
        None => Vec::new(),
    };
    let front = match optional("front.csv") {
        Some(p) => read_evaluations(&p)?,
        None => Vec::new(),
    };
    let knee = match optional("knee.json") {
        Some(p) => {
            let text = fs::read_to_string(&p).map_err(|e| ReportError::Io {
                path: p.clone(),
                source: e,
            })?;
            let mut knee =
                serde_json::from_str::<Knee>(&text).map_err(|e| ReportError::BadFile {
                    path: p.clone(),
                    reason: e.to_string(),
                })?;
            // JSON cannot hold -infinity, the score of a failed fit: the writer leaves it null.
            // A knee with equations but no predictability is such a fit.
            if knee.predictability.is_none() && knee.eq_x.is_some() {
                knee.predictability = Some(f64::NEG_INFINITY);
            }
            Some(knee)
        }
        None => None,
    };
    if !absent.is_empty() {
        let unfinished = if absent
            .iter()
            .all(|n| ["front.csv", "knee.json"].contains(n))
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
    })
}

/// The text up to and including its last newline: an appended file whose writer was stopped
/// mid-line ends in a partial row, which is dropped. Text without any newline is kept whole.
fn complete_lines(text: &[u8]) -> &[u8] {
    match text.iter().rposition(|&b| b == b'\n') {
        Some(i) => &text[..=i],
        None => text,
    }
}

/// Whether a file ends in a partial line (after at least one complete one).
fn torn(path: &Path) -> bool {
    fs::read(path).is_ok_and(|t| complete_lines(&t).len() < t.len())
}

/// A CSV file read by column name, so that the column order is free and a wrong cell is reported
/// with its file, line and column.
struct Table {
    path: PathBuf,
    columns: BTreeMap<String, usize>,
    rows: Vec<csv::StringRecord>,
}

impl Table {
    fn read(path: &Path) -> Result<Self, ReportError> {
        let bad = |reason: String| ReportError::BadFile {
            path: path.to_path_buf(),
            reason,
        };
        let text = fs::read(path).map_err(|e| ReportError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        let mut reader = csv::ReaderBuilder::new()
            .flexible(false)
            .from_reader(complete_lines(&text));
        let columns = reader
            .headers()
            .map_err(|e| bad(e.to_string()))?
            .iter()
            .enumerate()
            .map(|(i, h)| (h.trim().to_string(), i))
            .collect();
        let rows = reader
            .records()
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| bad(e.to_string()))?;
        Ok(Table {
            path: path.to_path_buf(),
            columns,
            rows,
        })
    }

    fn cell<'r>(&self, row: &'r csv::StringRecord, column: &str) -> Option<&'r str> {
        self.columns
            .get(column)
            .and_then(|&i| row.get(i))
            .map(str::trim)
            .filter(|s| !s.is_empty())
    }

    fn error(&self, line: usize, column: &str, value: &str, expected: &str) -> ReportError {
        ReportError::BadFile {
            path: self.path.clone(),
            reason: format!(
                "line {}: column {column} = {value:?} is not {expected}",
                line + 2
            ),
        }
    }

    fn require(&self, column: &str) -> Result<(), ReportError> {
        if self.columns.contains_key(column) {
            Ok(())
        } else {
            Err(ReportError::BadFile {
                path: self.path.clone(),
                reason: format!("no column {column}"),
            })
        }
    }

    fn opt<T: std::str::FromStr>(
        &self,
        line: usize,
        row: &csv::StringRecord,
        column: &str,
        expected: &str,
    ) -> Result<Option<T>, ReportError> {
        match self.cell(row, column) {
            None => Ok(None),
            Some(v) => v
                .parse::<T>()
                .map(Some)
                .map_err(|_| self.error(line, column, v, expected)),
        }
    }

    fn req<T: std::str::FromStr>(
        &self,
        line: usize,
        row: &csv::StringRecord,
        column: &str,
        expected: &str,
    ) -> Result<T, ReportError> {
        self.opt(line, row, column, expected)?
            .ok_or_else(|| self.error(line, column, "", expected))
    }
}

fn read_evaluations(path: &Path) -> Result<Vec<Evaluation>, ReportError> {
    let t = Table::read(path)?;
    for c in ["id", "generation", "efficacy"] {
        t.require(c)?;
    }
    let mut out = Vec::with_capacity(t.rows.len());
    for (i, row) in t.rows.iter().enumerate() {
        out.push(Evaluation {
            id: t.req(i, row, "id", "a robot id")?,
            parent_id: t.opt(i, row, "parent_id", "a robot id")?,
            generation: t.req(i, row, "generation", "a generation number")?,
            age: t.opt(i, row, "age", "an age")?.unwrap_or(0),
            efficacy: t.req(i, row, "efficacy", "a number")?,
            predictability: t.opt(i, row, "predictability", "a number")?,
            r2_x: t.opt(i, row, "r2_x", "a number")?,
            r2_y: t.opt(i, row, "r2_y", "a number")?,
            eq_x: t.cell(row, "eq_x").map(str::to_string),
            eq_y: t.cell(row, "eq_y").map(str::to_string),
        });
    }
    Ok(out)
}

fn read_survivors(path: &Path) -> Result<Vec<Survivor>, ReportError> {
    let t = Table::read(path)?;
    for c in ["generation", "id", "efficacy"] {
        t.require(c)?;
    }
    let mut out = Vec::with_capacity(t.rows.len());
    for (i, row) in t.rows.iter().enumerate() {
        out.push(Survivor {
            generation: t.req(i, row, "generation", "a generation number")?,
            id: t.req(i, row, "id", "a robot id")?,
            efficacy: t.req(i, row, "efficacy", "a number")?,
            predictability: t.opt(i, row, "predictability", "a number")?,
            age: t.opt(i, row, "age", "an age")?,
        });
    }
    Ok(out)
}

fn read_timings(path: &Path) -> Result<Vec<Timing>, ReportError> {
    let t = Table::read(path)?;
    for c in ["id", "sim_seconds"] {
        t.require(c)?;
    }
    let mut out = Vec::with_capacity(t.rows.len());
    for (i, row) in t.rows.iter().enumerate() {
        out.push(Timing {
            id: t.req(i, row, "id", "a robot id")?,
            sim_seconds: t.req(i, row, "sim_seconds", "a number of seconds")?,
            regression_seconds: t.opt(i, row, "regression_seconds", "a number of seconds")?,
        });
    }
    Ok(out)
}

/// Reads `trajectories/<id>.csv` (`step,x,y,z`) or `predicted/<id>.csv` (`step,x,y`).
pub fn read_path(path: &Path) -> Result<Track, ReportError> {
    let t = Table::read(path)?;
    for c in ["step", "x", "y"] {
        t.require(c)?;
    }
    let mut out = Track::default();
    for (i, row) in t.rows.iter().enumerate() {
        out.step.push(t.req(i, row, "step", "a step number")?);
        out.x.push(t.req(i, row, "x", "a number")?);
        out.y.push(t.req(i, row, "y", "a number")?);
    }
    Ok(out)
}
