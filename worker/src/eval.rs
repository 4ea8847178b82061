//! `worker eval`: evaluate one genome locally and write its path, predictions and scores.

use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;
use sim_core::regression::{Equation, float_serde};
use sim_core::{Evaluation, EvaluationConfig, Genome, Preset, Seed};
use thiserror::Error;

use crate::table;

/// Why a genome file could not be evaluated or its results written.
#[derive(Debug, Error)]
pub enum EvalError {
    /// The genome file could not be read.
    #[error("cannot read genome file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The genome file is not a valid genome.
    #[error("genome file {path}: {source}")]
    Genome {
        /// The file.
        path: PathBuf,
        /// What is wrong with it (names the offending entry).
        source: serde_json::Error,
    },
    /// The evaluation failed.
    #[error(transparent)]
    Evaluate(#[from] sim_core::EvaluationError),
    /// Writing a result file failed.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

impl EvalError {
    /// Whether the input is at fault (the genome file, or a flag out of range), not the
    /// machine or the physics: the CLI's exit code 2.
    pub fn is_bad_input(&self) -> bool {
        use sim_core::{EpisodeError, EvaluationError};
        match self {
            EvalError::Read { .. } | EvalError::Genome { .. } => true,
            EvalError::Evaluate(EvaluationError::Episode(EpisodeError::Config { .. }))
            | EvalError::Evaluate(EvaluationError::Regression { .. }) => true,
            EvalError::Evaluate(_) | EvalError::Write { .. } => false,
        }
    }
}

/// What `worker eval` writes to `DIR/evaluation.json`.
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationReport {
    /// The genome's preset.
    pub preset: Preset,
    /// The seed of the evaluation's random stream (the regression's).
    pub seed: u64,
    /// Episode and regression settings used.
    pub config: EvaluationConfig,
    /// Torso x at the last training step, metres.
    pub efficacy: f64,
    /// Mean R^2 of x and y on the training steps (absent with `--no-regression`).
    #[serde(with = "float_serde::option")]
    pub predictability: Option<f64>,
    /// R^2 of x on the training steps.
    #[serde(with = "float_serde::option")]
    pub r2_x: Option<f64>,
    /// R^2 of y on the training steps.
    #[serde(with = "float_serde::option")]
    pub r2_y: Option<f64>,
    /// The equation of x(t).
    pub eq_x: Option<Equation>,
    /// The equation of y(t).
    pub eq_y: Option<Equation>,
    /// Mean R^2 on the steps after the training steps, when `horizon` simulates beyond them.
    #[serde(with = "float_serde::option")]
    pub holdout_predictability: Option<f64>,
    /// R^2 of x on the holdout steps.
    #[serde(with = "float_serde::option")]
    pub holdout_r2_x: Option<f64>,
    /// R^2 of y on the holdout steps.
    #[serde(with = "float_serde::option")]
    pub holdout_r2_y: Option<f64>,
    /// Whether the regression safety timeout cut a search short.
    pub timed_out: bool,
    /// Steps simulated.
    pub simulated_steps: usize,
    /// Wall-clock seconds of simulation.
    pub sim_seconds: f64,
    /// Wall-clock seconds of equation fitting.
    pub regression_seconds: f64,
}

impl EvaluationReport {
    /// Summarise `evaluation` of a `preset` genome under `config` and `seed`.
    pub fn new(preset: Preset, seed: u64, config: &EvaluationConfig, e: &Evaluation) -> Self {
        let fit = e.fit.as_ref();
        EvaluationReport {
            preset,
            seed,
            config: config.clone(),
            efficacy: e.efficacy,
            predictability: fit.map(|f| f.predictability),
            r2_x: fit.map(|f| f.r2_x),
            r2_y: fit.map(|f| f.r2_y),
            eq_x: fit.map(|f| f.x.clone()),
            eq_y: fit.map(|f| f.y.clone()),
            holdout_predictability: fit.and_then(|f| f.holdout_predictability),
            holdout_r2_x: fit.and_then(|f| f.holdout_r2_x),
            holdout_r2_y: fit.and_then(|f| f.holdout_r2_y),
            timed_out: fit.is_some_and(|f| f.timed_out),
            simulated_steps: e.trajectory.len(),
            sim_seconds: e.sim_seconds,
            regression_seconds: e.regression_seconds,
        }
    }
}

/// Read and validate a genome file (`{"preset": "paper", "weights": [[...], ...]}`).
pub fn read_genome(path: &Path) -> Result<Genome, EvalError> {
    let text = fs::read_to_string(path).map_err(|source| EvalError::Read {
        path: path.to_owned(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| EvalError::Genome {
        path: path.to_owned(),
        source,
    })
}

/// `step,x,y,z` for every simulated step.
pub fn trajectory_csv(e: &Evaluation) -> String {
    let t = &e.trajectory;
    table::csv(
        "step,x,y,z",
        (0..t.len()).map(|i| i.to_string()),
        &[&t.x, &t.y, &t.z],
    )
}

/// `step,x,y` of the equations at every simulated step, when regression ran.
pub fn predicted_csv(e: &Evaluation) -> Option<String> {
    let fit = e.fit.as_ref()?;
    let n = fit.predicted_x.len().min(fit.predicted_y.len());
    Some(table::csv(
        "step,x,y",
        (0..n).map(|i| i.to_string()),
        &[&fit.predicted_x, &fit.predicted_y],
    ))
}

/// Evaluate the genome in `genome_file` and write `evaluation.json`, `trajectory.csv` and (with
/// regression) `predicted.csv` into `out`, which is created; nothing is written on error.
pub fn run(
    genome_file: &Path,
    config: &EvaluationConfig,
    seed: u64,
    out: &Path,
) -> Result<EvaluationReport, EvalError> {
    let genome = read_genome(genome_file)?;
    let evaluation = sim_core::evaluate(&genome, config, Seed::root(seed).label("eval"))?;
    let report = EvaluationReport::new(genome.preset(), seed, config, &evaluation);
    let json = serde_json::to_string_pretty(&report).expect("the report serialises") + "\n";
    let write = |name: &str, text: &str| {
        let path = out.join(name);
        fs::write(&path, text).map_err(|source| EvalError::Write { path, source })
    };
    fs::create_dir_all(out).map_err(|source| EvalError::Write {
        path: out.to_owned(),
        source,
    })?;
    write("trajectory.csv", &trajectory_csv(&evaluation))?;
    if let Some(csv) = predicted_csv(&evaluation) {
        write("predicted.csv", &csv)?;
    }
    write("evaluation.json", &json)?;
    Ok(report)
}
