//! The results directory of a precog run, in one place: every file name ([`names`]), the row
//! type of every file ([`rows`]), the one float policy ([`float`]), the writer of a trial's files
//! ([`store`]) and their reader ([`read`]), `manifest.json` with its strict and its tolerant
//! reading ([`manifest`]), and the tolerant reading of `run.json` ([`session`]). The coordinator
//! writes through it and the report reads through it, so the two cannot drift apart.

pub mod checksum;
pub mod float;
pub mod hall_of_fame;
pub mod logbook;
pub mod manifest;
pub mod method;
pub mod names;
pub mod pareto;
pub mod read;
pub mod rows;
pub mod session;
pub mod store;

pub use hall_of_fame::{GenerationView, HallEntry, HallOfFame};
pub use logbook::{LOGBOOK_HEADER, LogbookRow, logbook, logbook_row};
pub use manifest::{
    Build, ExperimentConfig, ExperimentSettings, Host, Manifest, ManifestError, Provenance,
    TrialSeed,
};
pub use method::{KneeDirection, Method, MethodSpec, SecondObjective};
pub use read::ReadError;
pub use rows::{
    EvaluationRow, FitSummary, GenerationRecord, GenomeLine, KneeRecord, RobotPaths, SurvivorRow,
    TimingRow, Track,
};
pub use session::{RunInfo, Session};
pub use store::{
    FileDigest, FileDigests, FileMark, StoreError, TrialFiles, VerifyError, write_atomic,
};
