//! The experiment's settings: everything that determines a run's results ([`Experiment`], its
//! defaults the paper's), and a validated new run ([`RunConfig`]). `config.rs` parses flags and
//! TOML into them; the manifest and every checkpoint record them.

use std::path::PathBuf;

use clap::ValueEnum;
use serde::{Deserialize, Serialize};
use sim_core::EvaluationConfig;
use sim_core::Preset;
use sim_core::episode::EpisodeConfig;
use sim_core::regression::{Budget, RegressionConfig};

use crate::experiment::evaluator::Method;
use crate::experiment::evolution::{AfpoCurve, KneedVersion};

/// PRECOG's second objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// R^2 on the training steps, as in the paper.
    #[default]
    Predictability,
    /// R^2 on the steps after the training steps (an option for experiments).
    Holdout,
}

impl Objective {
    /// Its name in flags and files.
    pub const fn name(self) -> &'static str {
        match self {
            Objective::Predictability => "predictability",
            Objective::Holdout => "holdout",
        }
    }
}

/// Which methods a run evolves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MethodChoice {
    /// PRECOG only.
    Precog,
    /// AFPO only.
    Afpo,
    /// Both, PRECOG first.
    Both,
}

impl MethodChoice {
    /// Its name in flags and files.
    pub const fn name(self) -> &'static str {
        match self {
            MethodChoice::Precog => "precog",
            MethodChoice::Afpo => "afpo",
            MethodChoice::Both => "both",
        }
    }

    /// The methods in output order.
    pub fn methods(self) -> Vec<Method> {
        match self {
            MethodChoice::Precog => vec![Method::Precog],
            MethodChoice::Afpo => vec![Method::Afpo],
            MethodChoice::Both => Method::ALL.to_vec(),
        }
    }
}

/// Everything that determines a run's results (and nothing else): recorded in `manifest.json` and
/// in every checkpoint, compared on resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Trials per method.
    pub trials: u32,
    /// The methods evolved.
    pub method: MethodChoice,
    /// Generations after the initial population.
    pub generations: u32,
    /// Parents kept each generation.
    pub population: u32,
    /// The run seed.
    pub seed: u64,
    /// Robot preset.
    pub preset: Preset,
    /// Symbolic-regression budget.
    pub regression: Budget,
    /// Physics steps per training episode.
    pub steps: usize,
    /// Steps simulated (at least `steps`); `None` simulates exactly `steps`.
    #[serde(default)]
    pub horizon: Option<usize>,
    /// PRECOG's second objective.
    #[serde(default)]
    pub objective: Objective,
    /// The `kneed` release the knee step follows.
    #[serde(default)]
    pub knee: KneedVersion,
    /// The curve the knee step reads on AFPO's fronts.
    #[serde(default)]
    pub afpo_knee: AfpoCurve,
}

impl Default for Experiment {
    /// The paper's experiment.
    fn default() -> Self {
        Experiment {
            trials: 30,
            method: MethodChoice::Both,
            generations: 50,
            population: 25,
            seed: 0,
            preset: Preset::Paper,
            regression: Budget::Fast,
            steps: EpisodeConfig::default().steps,
            horizon: None,
            objective: Objective::Predictability,
            knee: KneedVersion::default(),
            afpo_knee: AfpoCurve::default(),
        }
    }
}

impl Experiment {
    /// The evaluation settings of a task; `fit` turns symbolic regression on.
    pub fn evaluation_config(&self, fit: bool) -> EvaluationConfig {
        EvaluationConfig {
            episode: EpisodeConfig {
                steps: self.steps,
                horizon: self.horizon,
                ..EpisodeConfig::default()
            },
            regression: fit.then(|| RegressionConfig {
                budget: self.regression,
                ..RegressionConfig::default()
            }),
        }
    }

    /// Evaluations of a full run's generations (every trial, every generation); the final
    /// re-evaluations of the fronts, whose size is known only at the end, are not included.
    pub fn evolution_evaluations(&self) -> u64 {
        let p = u64::from(self.population);
        let g = u64::from(self.generations);
        self.method
            .methods()
            .iter()
            .map(|m| {
                let per_gen = p + u64::from(m.spec().newcomers);
                u64::from(self.trials) * (p + g * per_gen)
            })
            .sum()
    }
}

/// A validated new run: the experiment, where it goes and how many local threads evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// What determines the results.
    pub experiment: Experiment,
    /// The results directory.
    pub out: PathBuf,
    /// Local evaluation threads.
    pub local_workers: usize,
}
