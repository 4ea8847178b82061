//! Pure, synchronous, deterministic evaluation of a PRECOG genome.
//!
//! `sim-core` never reads a clock or a file and never spawns a thread: the same genome, config and
//! seed give the same bytes out in any process on any machine.

pub mod fitness;
pub mod genome;
pub mod regression;
pub mod seed;

pub use genome::{Genome, GenomeError, Preset};
pub use seed::Seed;
