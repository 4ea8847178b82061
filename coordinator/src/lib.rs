//! The precog coordinator: each trial's population and mutation loop, the task queue that workers
//! pull from, the results on disk, checkpoints and the report.

pub mod config;
pub mod dispatch;
pub mod experiment;
pub mod observe;
pub mod session;

pub use report;
