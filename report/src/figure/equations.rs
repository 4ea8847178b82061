//! The equations of the sample PRECOG trial's Pareto fronts every 10 generations, read with
//! sim-core's parser: the data behind Figures 8 ([`super::operators`]) and 9
//! ([`super::lengths`]).

use std::collections::BTreeMap;

use super::{every_tenth, pareto_front, sample_trial};
use crate::load::Run;
use results::Method;

/// The parsed front equations of one generation (at least one equation).
#[derive(Debug, Clone)]
pub struct Generation {
    /// The generation.
    pub generation: u32,
    /// Robots on its front.
    pub front_size: usize,
    /// Occurrences of each operator in its equations.
    pub counts: BTreeMap<String, usize>,
    /// Pre-order lengths of its x(t) equations.
    pub x_lengths: Vec<f64>,
    /// Pre-order lengths of its y(t) equations.
    pub y_lengths: Vec<f64>,
}

impl Generation {
    /// The lengths of all its equations, x(t) first.
    pub fn lengths(&self) -> Vec<f64> {
        self.x_lengths
            .iter()
            .chain(&self.y_lengths)
            .copied()
            .collect()
    }
}

/// The front equations of the sample PRECOG trial.
#[derive(Debug, Clone, Default)]
pub struct Equations {
    /// The sample trial, `None` when the run has no PRECOG trial.
    pub trial: Option<u32>,
    /// The generations drawn that have equations, in order.
    pub generations: Vec<Generation>,
    /// Front robots or equations not found in evaluations.csv.
    pub absent: usize,
    /// The equations that could not be parsed, as parse errors.
    pub bad: Vec<String>,
}

impl Equations {
    /// Notes shared by both figures when there is nothing to draw.
    pub fn nothing_to_draw(&self) -> Option<String> {
        match self.trial {
            None => Some("no PRECOG trial: AFPO fits no equations during evolution".into()),
            Some(t) if self.generations.is_empty() => {
                Some(format!("precog trial {t}: no equations on its fronts"))
            }
            Some(_) => None,
        }
    }
}

/// Reads the front equations of every 10th generation of the sample PRECOG trial.
pub fn data(run: &Run) -> Equations {
    let Some(trial) = sample_trial(run, Method::Precog) else {
        return Equations::default();
    };
    let mut out = Equations {
        trial: Some(trial.number),
        ..Equations::default()
    };
    let last = trial.last_generation().unwrap_or(0);
    for g in every_tenth(last) {
        let members = trial.survivors_of(g);
        let valid: Vec<(u64, f64, f64)> = members
            .iter()
            .filter_map(|m| Some((m.id, m.efficacy, m.predictability.filter(|p| !p.is_nan())?)))
            .collect();
        let front: Vec<u64> = pareto_front(&valid)
            .into_iter()
            .map(|i| valid[i].0)
            .collect();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let (mut lx, mut ly) = (Vec::new(), Vec::new());
        for id in &front {
            let Some(e) = trial.evaluations.get(id) else {
                out.absent += 1;
                continue;
            };
            for (eq, sink) in [(e.eq_x(), &mut lx), (e.eq_y(), &mut ly)] {
                let Some(text) = eq else {
                    out.absent += 1;
                    continue;
                };
                match sim_core::regression::parse(text) {
                    Ok(expr) => {
                        for op in expr.operators() {
                            *counts.entry(op.to_string()).or_insert(0) += 1;
                        }
                        sink.push(expr.preorder().len() as f64);
                    }
                    Err(err) => out.bad.push(err.to_string()),
                }
            }
        }
        if lx.is_empty() && ly.is_empty() {
            continue;
        }
        out.generations.push(Generation {
            generation: g,
            front_size: front.len(),
            counts,
            x_lengths: lx,
            y_lengths: ly,
        });
    }
    out
}
