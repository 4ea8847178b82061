//! The evolutionary algorithm, from its own crate (`precog-evolution`): objectives and Pareto
//! dominance, survivor selection, breeding and the kneedle choice of one robot per trial.

pub use evolution::{
    AfpoCurve, Curve, Direction, FrontPoint, KneePick, KneedVersion, Newborn, Objectives, Parent,
    Streams, breed, breeding, dominates, knee, kneedle, non_dominated, pareto, pick,
    random_individual, select, selection, streams,
};
