//! `worker replay`: simulate one genome, record every link's pose, and write `poses.csv` and a
//! self-contained `replay.html` that plays the robot in 3D offline.
//!
//! The page and `poses.csv` are the `replay` crate's (the report writes its replays with it too).
//! The episode is the one `worker eval` simulates for the same genome and steps, and the fitted
//! equations are the ones `worker eval --seed S` fits (or those of an `evaluation.json` given).

use std::fs;
use std::path::{Path, PathBuf};

use replay::{Predicted, page, poses_csv};
use serde_json::Value;
use sim_core::episode::EpisodeConfig;
use sim_core::pose;
use sim_core::regression::{self, RegressionConfig};
use sim_core::{Genome, Seed};
use thiserror::Error;

use crate::eval::{EvalError, read_genome};

/// Most steps a replay simulates (about 70 minutes of robot time).
pub const MAX_STEPS: usize = 1_000_000;

/// Why a replay could not be made.
#[derive(Debug, Error)]
pub enum ReplayError {
    /// The genome file could not be read or is not a genome.
    #[error(transparent)]
    Genome(#[from] EvalError),
    /// A command-line value is out of range.
    #[error("{flag} = {value} is invalid: {reason}")]
    Option {
        /// The flag, e.g. `--every`.
        flag: &'static str,
        /// The value given.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// The evaluation file could not be read.
    #[error("cannot read evaluation file {path}: {source}")]
    ReadEvaluation {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The evaluation file is not what `worker eval` writes.
    #[error("evaluation file {path}: {reason}")]
    Evaluation {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field.
        reason: String,
    },
    /// The episode could not run (bad config, or the simulation diverged).
    #[error(transparent)]
    Episode(#[from] sim_core::EpisodeError),
    /// The output directory or a file in it could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The directory or file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

impl ReplayError {
    /// Whether the input is at fault (the genome or evaluation file, or a flag out of range):
    /// the CLI's exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            ReplayError::Genome(e) => e.is_bad_input(),
            ReplayError::Option { .. }
            | ReplayError::ReadEvaluation { .. }
            | ReplayError::Evaluation { .. }
            | ReplayError::Episode(sim_core::EpisodeError::Config { .. }) => true,
            ReplayError::Episode(_) | ReplayError::Write { .. } => false,
        }
    }
}

/// Where the replay's predicted path comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Equations {
    /// None: the page shows the simulated path only.
    None,
    /// Fit x(t) and y(t) on the training steps, as `worker eval --seed seed` does.
    Fit {
        /// The regression settings.
        config: RegressionConfig,
        /// The seed `worker eval --seed` would be given.
        seed: u64,
    },
    /// Take the equations from an `evaluation.json` that `worker eval` wrote.
    File(PathBuf),
}

/// What to replay and how densely.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// Steps to simulate (the training steps of the fit).
    pub steps: usize,
    /// Record every `every`-th step (and the last).
    pub every: usize,
    /// Where the predicted path comes from.
    pub equations: Equations,
}

/// What `worker replay` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySummary {
    /// Rows of `poses.csv` (recorded steps).
    pub rows: usize,
    /// Bytes of `replay.html`.
    pub page_bytes: usize,
    /// Torso x at the last step, metres.
    pub efficacy: f64,
    /// Mean R^2 of the equations on the training steps, when there are equations.
    pub predictability: Option<f64>,
}

/// The equations of an `evaluation.json`, evaluated at the recorded steps.
fn equations_from_file(path: &Path, steps: &[usize]) -> Result<Predicted, ReplayError> {
    let text = fs::read_to_string(path).map_err(|source| ReplayError::ReadEvaluation {
        path: path.to_owned(),
        source,
    })?;
    let bad = |reason: String| ReplayError::Evaluation {
        path: path.to_owned(),
        reason,
    };
    let v: Value = serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let equation = |field: &str| -> Result<(String, Vec<f64>), ReplayError> {
        let infix = v[field]["infix"].as_str().ok_or_else(|| {
            bad(format!(
                "{field}.infix is missing (was it written with --no-regression?)"
            ))
        })?;
        let expr = regression::parse(infix).map_err(|e| bad(format!("{field}.infix: {e}")))?;
        let t: Vec<f64> = steps.iter().map(|&s| s as f64).collect();
        Ok((infix.to_owned(), expr.eval_all(&t)))
    };
    let (eq_x, x) = equation("eq_x")?;
    let (eq_y, y) = equation("eq_y")?;
    Ok(Predicted {
        eq_x,
        eq_y,
        r2_x: v["r2_x"].as_f64(),
        r2_y: v["r2_y"].as_f64(),
        predictability: v["predictability"].as_f64(),
        source: format!(
            "from {}",
            path.file_name().unwrap_or_default().to_string_lossy()
        ),
        x,
        y,
    })
}

/// Check the options' ranges; the error names the flag and its value.
pub fn validate(options: &ReplayOptions) -> Result<(), ReplayError> {
    let bad = |flag, value: usize, reason| ReplayError::Option {
        flag,
        value: value.to_string(),
        reason,
    };
    if options.steps == 0 {
        return Err(bad("--steps", options.steps, "must be at least 1"));
    }
    if options.steps > MAX_STEPS {
        return Err(bad("--steps", options.steps, "must be at most 1000000"));
    }
    if options.every == 0 {
        return Err(bad("--every", options.every, "must be at least 1"));
    }
    if options.every > options.steps {
        return Err(bad(
            "--every",
            options.every,
            "must be at most --steps (one frame per `every` steps)",
        ));
    }
    if let Equations::Fit { config, .. } = &options.equations {
        sim_core::evaluate::validate_regression(config).map_err(|e| ReplayError::Option {
            flag: "--regression",
            value: config.budget.to_string(),
            reason: match e {
                sim_core::EvaluationError::Regression { reason, .. } => reason,
                sim_core::EvaluationError::Episode(_) => "is invalid",
            },
        })?;
    }
    Ok(())
}

/// Replay the genome in `genome_file`: write `poses.csv` and `replay.html` into `out` (created).
///
/// Inputs are checked and `out` created before the simulation runs, so a bad flag or an
/// unwritable directory fails at once.
pub fn run(
    genome_file: &Path,
    options: &ReplayOptions,
    out: &Path,
) -> Result<ReplaySummary, ReplayError> {
    validate(options)?;
    let genome: Genome = read_genome(genome_file)?;
    if let Equations::File(path) = &options.equations {
        // Read it now so a bad file fails before the simulation; evaluated below.
        equations_from_file(path, &[])?;
    }
    fs::create_dir_all(out).map_err(|source| ReplayError::Write {
        path: out.to_owned(),
        source,
    })?;
    let config = EpisodeConfig {
        steps: options.steps,
        ..EpisodeConfig::default()
    };
    let recording = pose::record(&genome, &config, options.every)?;
    let steps: Vec<usize> = recording.poses.iter().map(|p| p.step).collect();
    let predicted = match &options.equations {
        Equations::None => None,
        Equations::File(path) => Some(equations_from_file(path, &steps)?),
        Equations::Fit { config: rc, seed } => {
            let t = &recording.trajectory;
            // As sim_core::evaluate does for `worker eval --seed seed`.
            let fit = regression::fit_path_holdout(
                &t.x,
                &t.y,
                config.steps,
                rc,
                Seed::root(*seed).label("eval"),
            );
            Some(Predicted {
                eq_x: fit.x.infix.clone(),
                eq_y: fit.y.infix.clone(),
                r2_x: Some(fit.r2_x),
                r2_y: Some(fit.r2_y),
                predictability: Some(fit.predictability),
                source: format!("{} fit, seed {seed}", rc.budget),
                x: steps.iter().map(|&s| fit.predicted_x[s]).collect(),
                y: steps.iter().map(|&s| fit.predicted_y[s]).collect(),
            })
        }
    };
    let title = format!(
        "{} ({} preset), {} steps",
        genome_file
            .file_name()
            .unwrap_or_default()
            .to_string_lossy(),
        genome.preset(),
        options.steps
    );
    let html = page(&title, &recording, &config, predicted.as_ref());
    let write = |name: &str, text: &str| {
        let path = out.join(name);
        fs::write(&path, text).map_err(|source| ReplayError::Write { path, source })
    };
    write("poses.csv", &poses_csv(&recording, config.dt))?;
    write("replay.html", &html)?;
    Ok(ReplaySummary {
        rows: recording.poses.len(),
        page_bytes: html.len(),
        efficacy: recording.trajectory.efficacy(),
        predictability: predicted.and_then(|p| p.predictability),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::{EvaluationConfig, Preset};

    fn genome() -> Genome {
        Genome::from_seed(Preset::Paper, Seed::root(11))
    }

    fn rows(csv: &str) -> Vec<Vec<&str>> {
        csv.lines().map(|l| l.split(',').collect()).collect()
    }

    #[test]
    fn poses_csv_rows_quaternions_and_torso_match_worker_eval() {
        let config = EpisodeConfig {
            steps: 301,
            ..Default::default()
        };
        let recording = pose::record(&genome(), &config, 20).unwrap();
        let csv = poses_csv(&recording, config.dt);
        let table = rows(&csv);
        assert_eq!(table[0].len(), replay::poses_header().len());
        // Steps 0, 20, ..., 300: 16 rows, the last step being a multiple already.
        assert_eq!(table.len(), 1 + 16);
        assert!(table[1..].iter().all(|r| r.len() == table[0].len()));
        for r in &table[1..] {
            for link in 0..9 {
                let q: Vec<f64> = (0..4)
                    .map(|k| r[2 + 7 * link + 3 + k].parse().unwrap())
                    .collect();
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!(
                    (n - 1.0).abs() < 1e-5,
                    "step {} link {link}: |q| = {n}",
                    r[0]
                );
            }
        }
        // The torso columns are the text `worker eval` writes in trajectory.csv for that step.
        let eval = sim_core::evaluate(
            &genome(),
            &EvaluationConfig {
                episode: config.clone(),
                regression: None,
            },
            Seed::root(0).label("eval"),
        )
        .unwrap();
        let trajectory = crate::eval::trajectory_csv(&eval);
        let path = rows(&trajectory);
        for r in &table[1..] {
            let step: usize = r[0].parse().unwrap();
            assert_eq!(&r[2..5], &path[1 + step][1..4], "step {step}");
        }
    }

    #[test]
    fn bad_options_name_the_flag() {
        let opts = |steps, every| ReplayOptions {
            steps,
            every,
            equations: Equations::None,
        };
        for (o, text) in [
            (opts(0, 1), "--steps = 0"),
            (opts(2_000_000, 1), "--steps = 2000000"),
            (opts(100, 0), "--every = 0"),
            (opts(100, 101), "--every = 101"),
        ] {
            let err = validate(&o).unwrap_err().to_string();
            assert!(err.contains(text), "{err}");
        }
        assert!(validate(&opts(100, 100)).is_ok());
    }
}
