//! The precog coordinator: each trial's population and mutation loop, the task queue that workers
//! pull from, the results on disk, checkpoints and the report.

pub mod checkpoint;
pub mod config;
pub mod connections;
pub mod dashboard;
pub mod evaluator;
pub mod evolution;
pub mod local;
pub mod message_budget;
pub mod metrics;
pub mod progress;
pub mod provenance;
pub mod remote;
pub mod rollback;
pub mod run;
pub mod run_lock;
pub mod scheduler;
pub mod service;
pub mod trial;

pub use report;
