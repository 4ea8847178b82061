//! Pure, synchronous, deterministic evaluation of a PRECOG genome.
//!
//! `sim-core` never reads a clock or a file and never spawns a thread: the same genome, config and
//! seed give the same bytes out in any process on any machine.

pub mod controller;
pub mod episode;
pub mod genome;
pub mod robot;
pub mod seed;

pub use controller::{Controller, Senses};
pub use episode::{EpisodeConfig, EpisodeError, JointModel, Trajectory};
pub use genome::{Genome, GenomeError, Preset};
pub use robot::Robot;
pub use seed::Seed;
