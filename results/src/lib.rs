//! The results directory of a precog run, in one place: every file name ([`names`]), the row
//! type of every file ([`rows`]), the one float policy ([`float`]), the writer of a trial's files
//! ([`store`]) and their reader ([`read`]), `manifest.json` with its strict and its tolerant
//! reading ([`manifest`]), the experiment's settings by name ([`settings`]), and the tolerant
//! reading of `run.json` ([`session`]). The coordinator writes through it and the report reads
//! through it, so the two cannot drift apart.

/// Version of the results layout (checkpoints, manifest and the trial files): bump it when the
/// meaning of a file changes; a run of another format is refused by its manifest.
///
/// 2: non-finite floats in JSON files (`knee.json`, `checkpoint.json`, `run.json`) are the strings
/// `"-inf"`, `"inf"`, `"NaN"`; format 1 wrote `null`, which lost the value and left a checkpoint
/// holding a parent whose fit failed unreadable.
///
/// 3: a checkpoint records the length and checksum of every appended file (`timings.csv` too),
/// and a resume refuses a file whose recorded bytes changed; every trial directory is created
/// with its first checkpoint, so a trial with results and no checkpoint is refused, never
/// silently recomputed. Format 2 checkpoints recorded lengths only. Also since 2:
/// `evaluations.csv` and `front.csv` end in a `diverged` column (a robot whose physics
/// diverged: efficacy and, where fitted, predictability `-inf`); every trial also writes
/// `logbook.csv` (its length in the checkpoint) and `hall-of-fame.json` (its state in the
/// checkpoint).
pub const FORMAT: u32 = 3;

pub mod checksum;
pub mod float;
pub mod hall_of_fame;
pub mod logbook;
pub mod manifest;
pub mod names;
pub mod read;
pub mod redact;
pub mod rows;
pub mod session;
pub mod settings;
pub mod store;

pub use evolution::method::{self, KneeDirection, Method, MethodSpec, SecondObjective};
pub use evolution::pareto;
pub use hall_of_fame::{GenerationView, HallEntry, HallOfFame};
pub use logbook::{LOGBOOK_HEADER, LogbookRow, logbook, logbook_row};
pub use manifest::{
    Build, ExperimentConfig, ExperimentSettings, Host, Manifest, ManifestError, Provenance,
    TrialSeed,
};
pub use read::ReadError;
pub use rows::{
    EvaluationRow, FitSummary, GenerationRecord, GenomeLine, KneeRecord, RobotPaths, SurvivorRow,
    TimingRow, Track,
};
pub use session::{RunInfo, Session};
pub use store::{
    FileDigest, FileDigests, FileMark, StoreError, TrialFiles, VerifyError, write_atomic,
};
