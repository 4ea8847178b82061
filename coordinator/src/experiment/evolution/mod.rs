//! The evolutionary algorithm of `docs/model.md` ("Evolution", "Selection"), free of I/O and of
//! evaluation: objectives and Pareto dominance, survivor selection, breeding (one-weight mutation,
//! AFPO newcomers and ages) and the kneedle choice of one robot per trial.

pub mod breeding;
pub mod knee;
pub use results::pareto;
pub mod selection;
pub mod streams;

pub use breeding::{Newborn, Parent, breed, random_individual};
pub use knee::{AfpoCurve, Curve, Direction, FrontPoint, KneePick, KneedVersion, kneedle, pick};
pub use pareto::{Objectives, dominates, non_dominated};
pub use selection::select;
pub use streams::Streams;
