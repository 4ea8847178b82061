//! `run.json`: the wall-clock facts of every session of work on a run (its start and each
//! resume). Nothing in it determines a result; the report reads it for wall times and status.

use serde::{Deserialize, Serialize};

use crate::float;

/// One session of work on a run (a start or a resume).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// The program.
    #[serde(default)]
    pub program: String,
    /// Continued from checkpoints.
    #[serde(default)]
    pub resumed: bool,
    /// Local evaluation threads.
    #[serde(default)]
    pub local_workers: usize,
    /// Start, UTC.
    #[serde(default)]
    pub started: String,
    /// End, UTC (`None` while running or after a crash).
    #[serde(default)]
    pub ended: Option<String>,
    /// Wall-clock seconds.
    #[serde(default, with = "float::json::option")]
    pub seconds: Option<f64>,
    /// Evaluations this session ran.
    #[serde(default)]
    pub evaluations: Option<u64>,
    /// "running", "finished", "stopped by SIGTERM" / "stopped by SIGINT", or "failed: " and the
    /// error that stopped it ("running" after a crash or SIGKILL).
    #[serde(default)]
    pub status: String,
}

/// `run.json`: the sessions, in order. Every field has a default, so a reader takes older or
/// partial files.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The sessions (none in a file that lists none).
    #[serde(default)]
    pub sessions: Vec<Session>,
}
