//! A full evaluation of a genome: the episode, then the fit of its path.
//!
//! This is the unit of work a worker does for a coordinator. Everything in an [`Evaluation`] but
//! its two timings is a pure function of the genome, the [`EvaluationConfig`] and the seed.
//!
//! An episode whose physics diverges (`episode::simulate`: a body's position not finite or
//! beyond `episode::BODY_BOUND`) is not an error: it is an evaluation marked `diverged`, with
//! efficacy `-inf`, no fit (none is attempted) and the path up to the step that diverged, so
//! that evolution can rank it last and go on.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::episode::{self, EpisodeConfig, EpisodeError, Trajectory};
use crate::genome::Genome;
use crate::regression::{self, Fit, RegressionConfig};
use crate::seed::Seed;

/// What an evaluation simulates and fits.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluationConfig {
    /// The physics episode.
    pub episode: EpisodeConfig,
    /// The fit of x(t) and y(t); `None` skips it (efficacy only, as AFPO's evolution needs).
    pub regression: Option<RegressionConfig>,
}

/// The result of evaluating one genome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Task efficacy: the torso's x at the last training step, metres; `-inf` when diverged.
    pub efficacy: f64,
    /// The fitted equations and their scores, when regression ran (never when diverged).
    pub fit: Option<Fit>,
    /// The torso's path over every simulated step; when diverged, the steps before the one that
    /// diverged (so its length is that step).
    pub trajectory: Trajectory,
    /// The episode's physics diverged: efficacy and (where asked for) predictability count as
    /// `-inf`.
    #[serde(default)]
    pub diverged: bool,
    /// Wall-clock seconds spent simulating (not part of the deterministic result).
    pub sim_seconds: f64,
    /// Wall-clock seconds spent fitting equations (not part of the deterministic result).
    pub regression_seconds: f64,
}

impl Evaluation {
    /// Predictability (mean R^2 of x and y on the training steps), when regression ran.
    pub fn predictability(&self) -> Option<f64> {
        self.fit.as_ref().map(|f| f.predictability)
    }

    /// The evaluation of an episode that diverged after the steps of `trajectory`: efficacy
    /// `-inf`, no fit, no regression time.
    pub fn diverged(trajectory: Trajectory, sim_seconds: f64) -> Self {
        Evaluation {
            efficacy: f64::NEG_INFINITY,
            fit: None,
            trajectory,
            diverged: true,
            sim_seconds,
            regression_seconds: 0.0,
        }
    }
}

/// Why an evaluation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvaluationError {
    /// The episode could not run (a bad config).
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    /// A regression config field is out of its range.
    #[error("regression config: {field} = {value} is invalid: {reason}")]
    Regression {
        /// The field's name.
        field: &'static str,
        /// The offending value.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
}

/// Check a regression config's ranges.
pub fn validate_regression(config: &RegressionConfig) -> Result<(), EvaluationError> {
    let bad = |field, value: String, reason| {
        Err(EvaluationError::Regression {
            field,
            value,
            reason,
        })
    };
    if config.max_size < 1 {
        return bad(
            "max_size",
            config.max_size.to_string(),
            "must be at least 1",
        );
    }
    if config.max_depth < 1 {
        return bad(
            "max_depth",
            config.max_depth.to_string(),
            "must be at least 1",
        );
    }
    if !(config.timeout_seconds.is_finite() && config.timeout_seconds > 0.0) {
        return bad(
            "timeout_seconds",
            config.timeout_seconds.to_string(),
            "must be a positive number of seconds",
        );
    }
    Ok(())
}

/// Simulate `genome` and, when configured, fit its path on the training steps; `seed` drives the
/// equation search. A diverged episode gives [`Evaluation::diverged`], not an error.
pub fn evaluate(
    genome: &Genome,
    config: &EvaluationConfig,
    seed: Seed,
) -> Result<Evaluation, EvaluationError> {
    if let Some(regression) = &config.regression {
        validate_regression(regression)?;
    }
    let started = Instant::now();
    let episode = episode::simulate(genome, &config.episode)?;
    let sim_seconds = started.elapsed().as_secs_f64();
    let trajectory = episode.trajectory;
    if episode.divergence.is_some() {
        return Ok(Evaluation::diverged(trajectory, sim_seconds));
    }
    let started = Instant::now();
    let fit = config.regression.as_ref().map(|regression| {
        regression::fit_path_holdout(
            &trajectory.x,
            &trajectory.y,
            config.episode.steps,
            regression,
            seed,
        )
    });
    let regression_seconds = if fit.is_some() {
        started.elapsed().as_secs_f64()
    } else {
        0.0
    };
    Ok(Evaluation {
        efficacy: trajectory.efficacy(),
        fit,
        trajectory,
        diverged: false,
        sim_seconds,
        regression_seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::genome::Preset;

    fn short() -> EvaluationConfig {
        EvaluationConfig {
            episode: EpisodeConfig {
                steps: 600,
                ..Default::default()
            },
            regression: Some(RegressionConfig::default()),
        }
    }

    #[test]
    fn evaluation_is_deterministic_but_for_timings() {
        let genome = Genome::from_seed(Preset::Paper, Seed::root(7));
        let a = evaluate(&genome, &short(), Seed::root(1)).unwrap();
        let b = evaluate(&genome, &short(), Seed::root(1)).unwrap();
        assert_eq!(a.trajectory, b.trajectory);
        assert_eq!(a.fit, b.fit);
        assert_eq!(a.efficacy.to_bits(), b.efficacy.to_bits());
        let fit = a.fit.unwrap();
        assert_eq!(fit.predicted_x.len(), 600);
        assert!(fit.predictability.is_finite());
    }

    #[test]
    fn horizon_fits_the_training_steps_and_scores_the_rest() {
        let mut config = short();
        config.episode.horizon = Some(900);
        let genome = Genome::from_seed(Preset::Paper, Seed::root(3));
        let e = evaluate(&genome, &config, Seed::root(1)).unwrap();
        assert_eq!(e.trajectory.len(), 900);
        let fit = e.fit.unwrap();
        assert_eq!(fit.predicted_x.len(), 900);
        assert!(fit.holdout_predictability.is_some());
    }

    #[test]
    fn a_diverged_episode_is_an_evaluation_not_an_error() {
        let config = EvaluationConfig {
            episode: crate::episode::tests::exploding(60),
            regression: Some(RegressionConfig::default()),
        };
        let genome = Genome::from_seed(Preset::Paper, Seed::root(2));
        let e = evaluate(&genome, &config, Seed::root(1)).unwrap();
        assert!(e.diverged);
        assert_eq!(e.efficacy, f64::NEG_INFINITY);
        assert_eq!(e.fit, None, "no fit is attempted");
        assert_eq!(e.regression_seconds, 0.0);
        assert!(e.trajectory.len() < 60);
        let calm = evaluate(&genome, &short(), Seed::root(1)).unwrap();
        assert!(!calm.diverged);
    }

    #[test]
    fn bad_regression_config_names_the_field() {
        let mut config = short();
        config.regression.as_mut().unwrap().timeout_seconds = -1.0;
        let err = evaluate(&Genome::zeros(Preset::Paper), &config, Seed::root(0)).unwrap_err();
        assert!(err.to_string().contains("timeout_seconds = -1"), "{err}");
    }
}
