//! The precog worker: evaluates genomes with `sim-core`, locally or for a coordinator over gRPC.

pub mod client;
pub mod connect;
pub mod eval;
pub mod fit;
#[cfg(feature = "noop")]
pub mod noop;
pub mod replay;
pub mod table;
