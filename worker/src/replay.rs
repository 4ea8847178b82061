//! `worker replay`: simulate one genome, record every link's pose, and write `poses.csv` and a
//! self-contained `replay.html` that plays the robot in 3D offline.
//!
//! The episode is the one `worker eval` simulates for the same genome and steps, and the fitted
//! equations are the ones `worker eval --seed S` fits (or those of an `evaluation.json` given).

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::Value;
use sim_core::episode::EpisodeConfig;
use sim_core::pose::{self, Recording};
use sim_core::regression::{self, RegressionConfig};
use sim_core::robot::{JOINTS, LEG_NAMES, Robot};
use sim_core::{Genome, Seed};
use thiserror::Error;

use crate::eval::{EvalError, read_genome};

/// The page template; `@REPLAY_DATA@` is replaced by the episode as JSON.
const TEMPLATE: &str = include_str!("../assets/replay.html");
/// The template's placeholder for the data.
const PLACEHOLDER: &str = "@REPLAY_DATA@";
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

/// The predicted path at the recorded steps and the equations behind it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Predicted {
    /// x(t), as fitted.
    pub eq_x: String,
    /// y(t), as fitted.
    pub eq_y: String,
    /// R^2 of x on the training steps (`null` when the file has none).
    pub r2_x: Option<f64>,
    /// R^2 of y on the training steps.
    pub r2_y: Option<f64>,
    /// Mean of the two.
    pub predictability: Option<f64>,
    /// Where the equations came from, for the page.
    pub source: String,
    /// x(t) at each recorded step.
    pub x: Vec<f64>,
    /// y(t) at each recorded step.
    pub y: Vec<f64>,
}

/// Column names of `poses.csv`, in order.
pub fn poses_header() -> Vec<String> {
    let robot = Robot::quadruped();
    let mut columns = vec!["step".to_owned(), "time".to_owned()];
    for link in &robot.links {
        let name = link.name.replace(' ', "_");
        for c in ["x", "y", "z", "qw", "qx", "qy", "qz"] {
            columns.push(format!("{name}_{c}"));
        }
    }
    for joint in &robot.joints {
        columns.push(format!("{}_angle", joint.name.replace(' ', "_")));
    }
    for leg in LEG_NAMES {
        columns.push(format!("touch_{leg}"));
    }
    for joint in &robot.joints {
        columns.push(format!("motor_{}", joint.name.replace(' ', "_")));
    }
    columns
}

/// `poses.csv`: one row per recorded step, full precision (see [`poses_header`]).
pub fn poses_csv(recording: &Recording, dt: f64) -> String {
    let mut out = poses_header().join(",");
    out.push('\n');
    for p in &recording.poses {
        let _ = write!(out, "{},{}", p.step, p.step as f64 * dt);
        for (pos, q) in p.positions.iter().zip(&p.rotations) {
            for v in pos.iter().chain(q) {
                let _ = write!(out, ",{v}");
            }
        }
        for v in p.joint_angles {
            let _ = write!(out, ",{v}");
        }
        for v in p.touch {
            let _ = write!(out, ",{v}");
        }
        for v in p.motors {
            let _ = write!(out, ",{v}");
        }
        out.push('\n');
    }
    out
}

/// Round to 4 decimals for the page (0.1 mm, 1e-4 of a unit quaternion): keeps it small.
fn r4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// The page's data: the robot, the recorded frames, and the predicted path.
fn page_data(
    title: &str,
    recording: &Recording,
    config: &EpisodeConfig,
    predicted: Option<&Predicted>,
) -> Value {
    let robot = Robot::quadruped();
    let links: Vec<Value> = robot
        .links
        .iter()
        .map(|l| serde_json::json!({ "name": l.name, "size": l.size }))
        .collect();
    let poses = &recording.poses;
    let mut flat = Vec::with_capacity(poses.len() * 63);
    let mut touch = Vec::with_capacity(poses.len() * 4);
    for p in poses {
        for (pos, q) in p.positions.iter().zip(&p.rotations) {
            flat.extend(pos.iter().chain(q).map(|v| r4(*v)));
        }
        touch.extend(p.touch);
    }
    let predicted = predicted.map(|p| {
        serde_json::json!({
            "eq_x": p.eq_x, "eq_y": p.eq_y, "r2_x": p.r2_x, "r2_y": p.r2_y,
            "predictability": p.predictability, "source": p.source,
            "x": p.x.iter().map(|v| r4(*v)).collect::<Vec<_>>(),
            "y": p.y.iter().map(|v| r4(*v)).collect::<Vec<_>>(),
        })
    });
    serde_json::json!({
        "title": title,
        "dt": config.dt,
        "every": recording.every,
        "training_steps": config.steps,
        "efficacy": recording.trajectory.efficacy(),
        "robot": { "links": links, "touch_links": robot.touch_links, "joints": JOINTS },
        "frames": {
            "step": poses.iter().map(|p| p.step).collect::<Vec<_>>(),
            "pose": flat,
            "touch": touch,
        },
        "predicted": predicted,
    })
}

/// `replay.html`: the template with the data embedded (`</` escaped so it cannot end the script).
pub fn page(
    title: &str,
    recording: &Recording,
    config: &EpisodeConfig,
    predicted: Option<&Predicted>,
) -> String {
    let json = page_data(title, recording, config, predicted)
        .to_string()
        .replace("</", "<\\/");
    TEMPLATE.replacen(PLACEHOLDER, &json, 1)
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
    fn header_names_every_link_joint_sensor_and_neuron() {
        let h = poses_header();
        assert_eq!(h.len(), 2 + 9 * 7 + 8 + 4 + 8);
        assert_eq!(&h[..5], ["step", "time", "torso_x", "torso_y", "torso_z"]);
        assert_eq!(h[8], "torso_qz");
        assert!(h.contains(&"right_lower_leg_qw".to_owned()));
        assert!(h.contains(&"front_knee_angle".to_owned()));
        assert!(h.contains(&"touch_left".to_owned()));
        assert_eq!(h.last().unwrap(), "motor_right_knee");
        let unique: std::collections::BTreeSet<_> = h.iter().collect();
        assert_eq!(unique.len(), h.len());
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
        assert_eq!(table[0].len(), poses_header().len());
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
    fn page_embeds_the_data_and_loads_nothing() {
        let config = EpisodeConfig {
            steps: 50,
            ..Default::default()
        };
        let recording = pose::record(&genome(), &config, 10).unwrap();
        let html = page("a </script> title", &recording, &config, None);
        assert!(!html.contains(PLACEHOLDER));
        assert!(
            !html.contains("a </script>"),
            "the title cannot end the script"
        );
        for remote in ["http://", "https://", "src=", "@import", "url("] {
            assert!(!html.contains(remote), "page refers to {remote}");
        }
        let start = html.find("id=\"replay-data\">").unwrap() + 17;
        let end = start + html[start..].find("</script>").unwrap();
        let data: Value = serde_json::from_str(&html[start..end]).unwrap();
        assert_eq!(data["frames"]["step"].as_array().unwrap().len(), 6);
        assert_eq!(data["frames"]["pose"].as_array().unwrap().len(), 6 * 63);
        assert_eq!(
            data["robot"]["links"][0]["size"],
            serde_json::json!([1.0, 1.0, 1.0])
        );
        assert!(data["predicted"].is_null());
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
