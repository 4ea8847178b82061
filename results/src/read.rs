//! Reading a trial's files back into their row types. CSV columns are found by name (so their
//! order is free and an older file without a newer column still reads), a bad cell is reported
//! with its file, line and column, and a last line cut off by a stopped writer is dropped.

use std::fs;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::hall_of_fame::HallOfFame;
use crate::logbook::LogbookRow;
use crate::rows::{
    EvaluationCells, EvaluationRow, GenomeLine, KneeRecord, PredictedRow, SurvivorRow, TimingRow,
    Track,
};
use crate::session::RunInfo;

/// Why a results file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file does not have the expected content.
    #[error("{path}: {reason}")]
    Bad {
        /// The file.
        path: PathBuf,
        /// What is wrong, with line and column where known.
        reason: String,
    },
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    fs::read(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn bad(path: &Path, reason: impl ToString) -> ReadError {
    ReadError::Bad {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// The text up to and including its last newline: an appended file whose writer was stopped
/// mid-line ends in a partial row, which is dropped. Text without any newline is kept whole.
pub fn complete_lines(text: &[u8]) -> &[u8] {
    match text.iter().rposition(|&b| b == b'\n') {
        Some(i) => &text[..=i],
        None => text,
    }
}

/// Whether a file ends in a partial line (after at least one complete one).
pub fn is_torn(path: &Path) -> bool {
    fs::read(path).is_ok_and(|t| complete_lines(&t).len() < t.len())
}

/// The rows of a CSV file with a header, as `T`; `required` columns must be in the header.
pub fn read_csv<T: DeserializeOwned>(path: &Path, required: &[&str]) -> Result<Vec<T>, ReadError> {
    let text = read_bytes(path)?;
    let mut reader = csv::ReaderBuilder::new()
        .flexible(false)
        .trim(csv::Trim::All)
        .from_reader(complete_lines(&text));
    let headers = reader.headers().map_err(|e| bad(path, e))?.clone();
    for c in required {
        if !headers.iter().any(|h| h == *c) {
            return Err(bad(path, format!("no column {c}")));
        }
    }
    let mut out = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| bad(path, e))?;
        let line = record.position().map_or(0, csv::Position::line);
        let row = record.deserialize::<T>(Some(&headers)).map_err(|e| {
            let reason = match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => match err.field() {
                    Some(i) => {
                        let i = i as usize;
                        format!(
                            "line {line}: column {} = {:?}: {}",
                            headers.get(i).unwrap_or("?"),
                            record.get(i).unwrap_or(""),
                            err.kind()
                        )
                    }
                    None => format!("line {line}: {}", err.kind()),
                },
                _ => format!("line {line}: {e}"),
            };
            bad(path, reason)
        })?;
        out.push(row);
    }
    Ok(out)
}

/// `evaluations.csv` or `front.csv`.
pub fn evaluations(path: &Path) -> Result<Vec<EvaluationRow>, ReadError> {
    read_csv::<EvaluationCells>(path, &["id", "generation", "efficacy"])?
        .into_iter()
        .map(|c| EvaluationRow::try_from(c).map_err(|e| bad(path, e)))
        .collect()
}

/// `generations.csv`.
pub fn survivors(path: &Path) -> Result<Vec<SurvivorRow>, ReadError> {
    read_csv(path, &["generation", "id", "efficacy", "age"])
}

/// `timings.csv`.
pub fn timings(path: &Path) -> Result<Vec<TimingRow>, ReadError> {
    read_csv(path, &["id", "sim_seconds"])
}

/// `trajectories/<id>.csv` or `predicted/<id>.csv` (both have `step,x,y`).
pub fn track(path: &Path) -> Result<Track, ReadError> {
    let rows: Vec<PredictedRow> = read_csv(path, &["step", "x", "y"])?;
    let mut t = Track::default();
    for r in rows {
        t.step.push(r.step as f64);
        t.x.push(r.x);
        t.y.push(r.y);
    }
    Ok(t)
}

fn json<T: DeserializeOwned>(path: &Path) -> Result<T, ReadError> {
    let text = read_bytes(path)?;
    serde_json::from_slice(&text).map_err(|e| bad(path, e))
}

/// `logbook.csv`.
pub fn logbook(path: &Path) -> Result<Vec<LogbookRow>, ReadError> {
    read_csv(path, &["generation", "hypervolume"])
}

/// `hall-of-fame.json`.
pub fn hall_of_fame(path: &Path) -> Result<HallOfFame, ReadError> {
    json(path)
}

/// `knee.json`.
pub fn knee(path: &Path) -> Result<KneeRecord, ReadError> {
    json(path)
}

/// `run.json`.
pub fn run_info(path: &Path) -> Result<RunInfo, ReadError> {
    json(path)
}

/// `genomes.jsonl`, one robot a line (a cut-off last line is dropped).
pub fn genomes(path: &Path) -> Result<Vec<GenomeLine>, ReadError> {
    let text = read_bytes(path)?;
    complete_lines(&text)
        .split(|&b| b == b'\n')
        .enumerate()
        .filter(|(_, l)| !l.is_empty())
        .map(|(i, l)| {
            serde_json::from_slice(l).map_err(|e| bad(path, format!("line {}: {e}", i + 1)))
        })
        .collect()
}
