//! `run.json`: the wall-clock facts of every session of work on a run (its start and each
//! resume). Nothing in it determines a result; the report reads it for wall times and status.

use serde::{Deserialize, Serialize};

use crate::float;
use crate::manifest::Provenance;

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
    /// The program's build and the machine and command line of this session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
    /// The task queue's verification and dispatch counters (absent when the run did not go
    /// through the queue).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub service: Option<ServiceCounters>,
}

/// What the worker service did to keep remote results honest in one session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ServiceCounters {
    /// Remote results checked against a second evaluation.
    #[serde(default)]
    pub verified: u64,
    /// Results that disagreed with another evaluation of the same task.
    #[serde(default)]
    pub disagreements: u64,
    /// Workers quarantined (a trusted evaluation contradicted one of their results).
    #[serde(default)]
    pub quarantined: u64,
    /// Trial steps redone because they used a quarantined worker's results.
    #[serde(default)]
    pub steps_redone: u64,
    /// Copies of slow tasks given to a second worker.
    #[serde(default)]
    pub reissued: u64,
    /// Leases returned to the queue (disconnects, silence, hand-backs, failures).
    #[serde(default)]
    pub requeued: u64,
    /// Results refused by validation.
    #[serde(default)]
    pub rejected: u64,
}

/// `run.json`: the sessions, in order. Every field has a default, so a reader takes older or
/// partial files.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The sessions (none in a file that lists none).
    #[serde(default)]
    pub sessions: Vec<Session>,
}
