//! A trial's hall of fame: the best robot ever evaluated on each objective, kept whether or not
//! it survives selection, with its genome: `hall-of-fame.json`.
//!
//! Selection keeps the first Pareto fronts of parents and newborns; when the non-dominated set
//! alone is larger than the population, a random subset of it survives (the authors' method,
//! unchanged here), so a trial's best robot can be lost. The hall of fame records when its
//! robots left the population and whether they were non-dominated when they did (lost to the
//! random choice, not to better robots).
//!
//! Best means: the highest efficacy (NaN read as `-inf`); for PRECOG also the highest value of
//! the second objective selection uses (training predictability, or holdout predictability when
//! the run selects on it). On a tie the earlier robot stays.

use serde::{Deserialize, Serialize};
use sim_core::Genome;

use crate::rows::EvaluationRow;

/// One robot of the hall of fame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HallEntry {
    /// Its row as evaluated (birth generation, age at birth, scores, equations).
    pub row: EvaluationRow,
    /// Its controller.
    pub genome: Genome,
    /// The generation whose selection dropped it from the population; `None` while it is a
    /// parent.
    pub lost_in_generation: Option<u32>,
    /// It was non-dominated among the robots selection chose from when it was dropped.
    #[serde(default)]
    pub lost_while_non_dominated: bool,
}

/// The hall of fame of one trial.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct HallOfFame {
    /// The last generation it has seen; `None` before the first.
    pub generation: Option<u32>,
    /// The highest-efficacy robot so far.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub efficacy: Option<HallEntry>,
    /// The robot with the best second objective so far (PRECOG only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub predictability: Option<HallEntry>,
}

/// How a robot scores on an objective (`None`: not scored).
pub type Score<'a> = dyn Fn(&EvaluationRow) -> Option<f64> + 'a;

/// A generation as the hall of fame sees it.
#[derive(Debug, Clone, Copy)]
pub struct GenerationView<'a> {
    /// The generation.
    pub generation: u32,
    /// The newborns' rows and genomes, by id.
    pub newborns: &'a [(EvaluationRow, Genome)],
    /// Ids of the non-dominated members of the pool selection chose from.
    pub non_dominated: &'a [u64],
    /// Ids of the survivors.
    pub survivors: &'a [u64],
}

fn worst_nan(v: f64) -> f64 {
    if v.is_nan() { f64::NEG_INFINITY } else { v }
}

fn contend(
    slot: &mut Option<HallEntry>,
    newborns: &[(EvaluationRow, Genome)],
    score: impl Fn(&EvaluationRow) -> Option<f64>,
) {
    for (row, genome) in newborns {
        let Some(s) = score(row).map(worst_nan) else {
            continue;
        };
        let better = match slot {
            None => true,
            Some(e) => score(&e.row).is_none_or(|held| s > worst_nan(held)),
        };
        if better {
            *slot = Some(HallEntry {
                row: row.clone(),
                genome: genome.clone(),
                lost_in_generation: None,
                lost_while_non_dominated: false,
            });
        }
    }
}

impl HallOfFame {
    /// Take in one generation: newborns that beat an entry replace it (`second` scores the
    /// second objective, `None` when the method has none), then entries no longer among the
    /// survivors are marked lost.
    pub fn update(&mut self, view: GenerationView<'_>, second: Option<&Score<'_>>) {
        contend(&mut self.efficacy, view.newborns, |r| Some(r.efficacy));
        if let Some(score) = second {
            contend(&mut self.predictability, view.newborns, score);
        }
        for entry in [&mut self.efficacy, &mut self.predictability]
            .into_iter()
            .flatten()
        {
            if entry.lost_in_generation.is_none() && !view.survivors.contains(&entry.row.id) {
                entry.lost_in_generation = Some(view.generation);
                entry.lost_while_non_dominated = view.non_dominated.contains(&entry.row.id);
            }
        }
        self.generation = Some(view.generation);
    }

    /// The file's JSON text (pretty, with a final newline).
    pub fn to_json(&self) -> serde_json::Result<String> {
        let mut text = serde_json::to_string_pretty(self)?;
        text.push('\n');
        Ok(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rows::FitSummary;
    use sim_core::{Preset, Seed};

    fn born(id: u64, efficacy: f64, predictability: f64) -> (EvaluationRow, Genome) {
        let row = EvaluationRow {
            id,
            parent_id: None,
            generation: 0,
            age: 0,
            efficacy,
            fit: Some(FitSummary {
                predictability,
                r2_x: predictability,
                r2_y: predictability,
                eq_x: "t".into(),
                eq_y: "t".into(),
                complexity_x: 1,
                length_x: 1,
                complexity_y: 1,
                length_y: 1,
                holdout_predictability: None,
            }),
            diverged: false,
        };
        (row, Genome::from_seed(Preset::Paper, Seed::root(id)))
    }

    fn predictability(r: &EvaluationRow) -> Option<f64> {
        r.predictability()
    }

    #[test]
    fn keeps_the_best_and_records_its_loss() {
        let mut hof = HallOfFame::default();
        let g0 = [
            born(0, 1.0, 0.9),
            born(1, 2.0, 0.5),
            born(2, f64::NAN, 0.95),
        ];
        hof.update(
            GenerationView {
                generation: 0,
                newborns: &g0,
                non_dominated: &[1, 2],
                survivors: &[0, 1, 2],
            },
            Some(&predictability),
        );
        assert_eq!(hof.efficacy.as_ref().unwrap().row.id, 1);
        assert_eq!(hof.predictability.as_ref().unwrap().row.id, 2);
        // Generation 1: an equal efficacy does not replace the earlier robot; robot 1 is
        // dropped although non-dominated, robot 2 is dropped dominated.
        let g1 = [born(3, 2.0, 0.1)];
        hof.update(
            GenerationView {
                generation: 1,
                newborns: &g1,
                non_dominated: &[1, 3],
                survivors: &[0, 3],
            },
            Some(&predictability),
        );
        let best = hof.efficacy.as_ref().unwrap();
        assert_eq!(best.row.id, 1);
        assert_eq!(best.lost_in_generation, Some(1));
        assert!(best.lost_while_non_dominated);
        let p = hof.predictability.as_ref().unwrap();
        assert_eq!(
            (p.lost_in_generation, p.lost_while_non_dominated),
            (Some(1), false)
        );
        assert_eq!(hof.generation, Some(1));
        // A later, better robot replaces a lost one and is a parent again.
        let g2 = [born(4, 5.0, 0.2)];
        hof.update(
            GenerationView {
                generation: 2,
                newborns: &g2,
                non_dominated: &[4],
                survivors: &[0, 4],
            },
            Some(&predictability),
        );
        assert_eq!(hof.efficacy.as_ref().unwrap().row.id, 4);
        assert_eq!(hof.efficacy.as_ref().unwrap().lost_in_generation, None);
        let text = hof.to_json().unwrap();
        // Robot 2's NaN efficacy reads back as NaN (so compare the text, not the values).
        let back: HallOfFame = serde_json::from_str(&text).unwrap();
        assert!(back.predictability.as_ref().unwrap().row.efficacy.is_nan());
        assert_eq!(back.to_json().unwrap(), text);
    }

    #[test]
    fn without_a_second_objective_only_efficacy_is_kept() {
        let mut hof = HallOfFame::default();
        let g0 = [born(0, f64::NEG_INFINITY, 0.0)];
        hof.update(
            GenerationView {
                generation: 0,
                newborns: &g0,
                non_dominated: &[0],
                survivors: &[0],
            },
            None,
        );
        assert_eq!(hof.efficacy.as_ref().unwrap().row.id, 0);
        assert!(hof.predictability.is_none());
    }
}
