//! The one float policy of every results file, from `sim-core` (which the worker's files and the
//! regression's JSON use too): see [`sim_core::float`].

pub use sim_core::float::{cell, json, parse, plain, text};
