//! Stand-in for `sim_core::{episode, regression, evaluate}` while those modules are being built:
//! the same names and fields as the agreed interface, so the coordinator compiles and its tests run
//! against a fake evaluator. Replaced by re-exports of the real types once they are on main.

use serde::{Deserialize, Serialize};
use sim_core::{Genome, Seed};

/// Episode parameters (stand-in for `sim_core::episode::EpisodeConfig`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeConfig {
    /// Training steps.
    pub steps: usize,
    /// Steps simulated (>= steps); `None` = steps.
    pub horizon: Option<usize>,
    /// Time step in seconds.
    pub dt: f64,
    /// Gravity along z.
    pub gravity: f64,
    /// Combined friction coefficient.
    pub friction: f64,
    /// Solver iterations per step.
    pub solver_iterations: usize,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        EpisodeConfig {
            steps: 10_000,
            horizon: None,
            dt: 1.0 / 240.0,
            gravity: -9.8,
            friction: 0.5,
            solver_iterations: 4,
        }
    }
}

/// The torso's path (stand-in for `sim_core::episode::Trajectory`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Trajectory {
    /// Torso x per step.
    pub x: Vec<f64>,
    /// Torso y per step.
    pub y: Vec<f64>,
    /// Torso z per step.
    pub z: Vec<f64>,
    /// Touch sensors per step.
    pub touch: Vec<[i8; 4]>,
}

impl Trajectory {
    /// Number of steps recorded.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when no step was recorded.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Regression budget (stand-in for `sim_core::regression::Budget`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Budget {
    /// Short searches for tests and quick runs.
    #[default]
    Fast,
    /// The paper's settings.
    Paper,
}

impl std::str::FromStr for Budget {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "fast" => Ok(Budget::Fast),
            "paper" => Ok(Budget::Paper),
            other => Err(format!(
                "unknown regression budget {other:?} (expected \"fast\" or \"paper\")"
            )),
        }
    }
}

/// Regression settings (stand-in for `sim_core::regression::RegressionConfig`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RegressionConfig {
    /// Search budget.
    pub budget: Budget,
    /// Safety timeout per equation, seconds.
    pub timeout_seconds: f64,
}

/// One fitted equation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Equation {
    /// Infix text.
    pub infix: String,
    /// Complexity (node count).
    pub complexity: u32,
    /// Pre-order length.
    pub length: u32,
}

/// Both fitted equations and their scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// Equation for x(t).
    pub x: Equation,
    /// Equation for y(t).
    pub y: Equation,
    /// R^2 of x.
    pub r2_x: f64,
    /// R^2 of y.
    pub r2_y: f64,
    /// Mean of the two R^2.
    pub predictability: f64,
    /// The safety timeout stopped the search.
    pub timed_out: bool,
    /// x predicted per step.
    pub predicted_x: Vec<f64>,
    /// y predicted per step.
    pub predicted_y: Vec<f64>,
}

/// What evaluation runs (stand-in for `sim_core::evaluate::EvaluationConfig`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EvaluationConfig {
    /// The physics episode.
    pub episode: EpisodeConfig,
    /// Symbolic regression; `None` = no fitting.
    pub regression: Option<RegressionConfig>,
}

/// One genome's evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Torso x at the last training step.
    pub efficacy: f64,
    /// The fit, when regression ran.
    pub fit: Option<Fit>,
    /// The path.
    pub trajectory: Trajectory,
    /// Seconds of physics.
    pub sim_seconds: f64,
    /// Seconds of regression.
    pub regression_seconds: f64,
}

/// Why an evaluation failed.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct EvaluateError(pub String);

/// Stand-in for `sim_core::evaluate`: refuses, since the real physics is not on main yet.
pub fn evaluate(
    _genome: &Genome,
    _config: &EvaluationConfig,
    _seed: Seed,
) -> Result<Evaluation, EvaluateError> {
    Err(EvaluateError(
        "sim_core::evaluate is not available in this build yet".into(),
    ))
}
