//! Pure, synchronous, deterministic evaluation of a PRECOG genome.
//!
//! `sim-core` never reads a file, never spawns a thread, and reads a clock only to time itself and
//! for the regression safety timeout: the same genome, config and
//! seed give the same bytes out in any process on any machine.

pub mod controller;
pub mod episode;
pub mod evaluate;
pub mod fitness;
pub mod float;
pub mod genome;
pub mod pose;
pub mod regression;
pub mod robot;
pub mod seed;

pub use controller::{Controller, Senses};
pub use episode::{EpisodeConfig, EpisodeError, JointModel, Trajectory};
pub use evaluate::{Evaluation, EvaluationConfig, EvaluationError, evaluate};
pub use genome::{Genome, GenomeError, Preset};
pub use robot::Robot;
pub use seed::Seed;
