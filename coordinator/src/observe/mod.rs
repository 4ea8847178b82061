//! Observing a run: the progress bar, the queue's metrics, the live dashboard and the
//! provenance of the build and machine.

pub mod dashboard;
pub mod http;
pub mod metrics;
pub mod progress;
pub mod provenance;
