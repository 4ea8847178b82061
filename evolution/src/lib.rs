//! The evolutionary algorithm of `docs/model.md` ("Evolution", "Selection") in one place, free of
//! I/O and of evaluation: the methods and what each one optimises ([`method`]), objectives and
//! Pareto dominance ([`pareto`]), survivor selection ([`selection`]), breeding (one-weight
//! mutation, AFPO newcomers and ages, [`breeding`]), the random streams they draw from
//! ([`streams`]) and the kneedle choice of one robot per trial ([`knee`]).

pub mod breeding;
pub mod knee;
pub mod method;
pub mod pareto;
pub mod selection;
pub mod streams;

pub use breeding::{Newborn, Parent, breed, random_individual};
pub use knee::{AfpoCurve, Curve, Direction, FrontPoint, KneePick, KneedVersion, kneedle, pick};
pub use method::{KneeDirection, Method, MethodSpec, SecondObjective};
pub use pareto::{Objectives, dominates, non_dominated};
pub use selection::select;
pub use streams::Streams;
