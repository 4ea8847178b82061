//! Exact conversion between the wire messages and `sim-core`'s types, and the checks a worker's
//! result must pass before a coordinator believes it.
//!
//! Every f64 travels as a protobuf `double`, i.e. the same 64 bits; the evaluation config travels
//! as JSON written by serde_json with `float_roundtrip`, which restores every f64 exactly too. A
//! result that went over the wire is therefore bit-identical to the one the worker computed.
//!
//! A task that does not ask for paths is answered with a summary ([`summary_message`]): scores,
//! equations and timings, with the paths replaced by their [`PathDigest`].

use sim_core::fitness::predictability;
use sim_core::regression::{Equation, Fit};
use sim_core::robot::TOUCH_SENSORS;
use sim_core::{Evaluation, EvaluationConfig, Genome, Preset, Seed, Trajectory};

use crate::digest::{self, DIGEST_BYTES, Digest, PathDigest};
use crate::v1;

/// Longest equation text a result may carry.
pub const MAX_EQUATION_CHARS: usize = 4096;

/// The fastest the torso moves over the ground, m/s: [`sim_core::TORSO_TOP_SPEED`], the one
/// place that names it (the physics tests check it). An efficacy (the torso's x at the episode's
/// end) is at most this times the episode's duration, plus [`START_MARGIN`]. (It was 20 m/s, the
/// bound on every body's speed, which let 84 m through in 1,000 steps.)
pub const TOP_SPEED: f64 = sim_core::TORSO_TOP_SPEED;

/// Slack on the efficacy bound, m: the torso's distance from the origin at the start and the
/// body's size, well over both.
pub const START_MARGIN: f64 = 1.0;

/// The largest efficacy (in absolute value, m) an honest worker can report for an episode of
/// `config`: [`TOP_SPEED`] times its duration plus [`START_MARGIN`]. Anything beyond is refused
/// at the wire as physically impossible.
pub fn efficacy_bound(config: &EvaluationConfig) -> f64 {
    let episode = &config.episode;
    TOP_SPEED * episode.dt * episode.steps as f64 + START_MARGIN
}

/// A message whose content is not acceptable: which field, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct WireError {
    /// The offending field, as a path into the message (`trajectory.x`).
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

fn bad<T>(field: &'static str, reason: impl Into<String>) -> Result<T, WireError> {
    Err(WireError {
        field,
        reason: reason.into(),
    })
}

/// The evaluation config as it travels in [`v1::Task::config_json`].
pub fn config_json(config: &EvaluationConfig) -> Result<String, WireError> {
    serde_json::to_string(config).map_err(|e| WireError {
        field: "config_json",
        reason: e.to_string(),
    })
}

/// The task message for `genome` under the coordinator's `key`; `paths` asks for the full paths
/// in the result instead of their digests only.
pub fn task_message(
    key: u64,
    id: v1::TaskId,
    genome: &Genome,
    config_json: String,
    seed: Seed,
    paths: bool,
) -> v1::Task {
    v1::Task {
        key,
        id: Some(id),
        preset: genome.preset().name().to_string(),
        weights: genome.flat(),
        config_json,
        seed: seed.0,
        paths,
    }
}

/// What a worker evaluates for `task`: its genome, config and seed, validated.
pub fn task_inputs(task: &v1::Task) -> Result<(Genome, EvaluationConfig, Seed), WireError> {
    let preset: Preset = match task.preset.parse() {
        Ok(p) => p,
        Err(_) => return bad("preset", format!("unknown preset {:?}", task.preset)),
    };
    let genome = Genome::from_flat(preset, &task.weights).map_err(|e| WireError {
        field: "weights",
        reason: e.to_string(),
    })?;
    let config: EvaluationConfig =
        serde_json::from_str(&task.config_json).map_err(|e| WireError {
            field: "config_json",
            reason: e.to_string(),
        })?;
    Ok((genome, config, Seed(task.seed)))
}

fn equation_message(e: &Equation) -> v1::Equation {
    v1::Equation {
        infix: e.infix.clone(),
        complexity: e.complexity,
        length: e.length,
    }
}

/// The answer to `task`: the full [`result_message`] when it asked for paths, else the
/// [`summary_message`].
pub fn answer(task: &v1::Task, evaluation: &Evaluation) -> v1::TaskResult {
    if task.paths {
        result_message(task.key, task.id.clone(), evaluation)
    } else {
        summary_message(task.key, task.id.clone(), evaluation)
    }
}

/// The summary of `evaluation` for the task `key` / `id`: everything but the paths, which only
/// their digests stand for.
pub fn summary_message(
    key: u64,
    id: Option<v1::TaskId>,
    evaluation: &Evaluation,
) -> v1::TaskResult {
    let d = PathDigest::of(evaluation);
    v1::TaskResult {
        key,
        id,
        efficacy: evaluation.efficacy,
        fit: evaluation.fit.as_ref().map(|f| fit_message(f, false)),
        trajectory: None,
        sim_seconds: evaluation.sim_seconds,
        regression_seconds: evaluation.regression_seconds,
        trajectory_digest: d.trajectory.to_vec(),
        predicted_digest: d.predicted.map_or_else(Vec::new, |p| p.to_vec()),
        diverged: diverged(evaluation),
    }
}

/// The message of `fit`, with its predicted series when `paths` (a full result) and without them
/// otherwise (a summary).
fn fit_message(f: &Fit, paths: bool) -> v1::Fit {
    let series = |s: &[f64]| if paths { s.to_vec() } else { Vec::new() };
    v1::Fit {
        x: Some(equation_message(&f.x)),
        y: Some(equation_message(&f.y)),
        r2_x: f.r2_x,
        r2_y: f.r2_y,
        predictability: f.predictability,
        timed_out: f.timed_out,
        predicted_x: series(&f.predicted_x),
        predicted_y: series(&f.predicted_y),
        holdout_r2_x: f.holdout_r2_x,
        holdout_r2_y: f.holdout_r2_y,
        holdout_predictability: f.holdout_predictability,
    }
}

/// Whether `evaluation` is of a robot whose simulation diverged (its efficacy is then -inf).
pub fn diverged(evaluation: &Evaluation) -> bool {
    evaluation.diverged
}

/// `evaluation` without its paths (the trajectory's and the predicted series' values), as a
/// summary result stands for it: scores, equations, timings and the number of training steps.
pub fn without_paths(evaluation: &Evaluation) -> Evaluation {
    Evaluation {
        efficacy: evaluation.efficacy,
        diverged: evaluation.diverged,
        fit: evaluation.fit.as_ref().map(|f| Fit {
            x: f.x.clone(),
            y: f.y.clone(),
            predicted_x: Vec::new(),
            predicted_y: Vec::new(),
            ..*f
        }),
        trajectory: Trajectory {
            x: Vec::new(),
            y: Vec::new(),
            z: Vec::new(),
            touch: Vec::new(),
            steps: evaluation.trajectory.steps,
        },
        sim_seconds: evaluation.sim_seconds,
        regression_seconds: evaluation.regression_seconds,
    }
}

/// The full result message of `evaluation` (paths included) for the task `key` / `id`.
pub fn result_message(key: u64, id: Option<v1::TaskId>, evaluation: &Evaluation) -> v1::TaskResult {
    let d = PathDigest::of(evaluation);
    let t = &evaluation.trajectory;
    let touch = t
        .touch
        .iter()
        .flat_map(|feet| feet.iter().map(|&v| v as u8))
        .collect();
    v1::TaskResult {
        key,
        id,
        efficacy: evaluation.efficacy,
        fit: evaluation.fit.as_ref().map(|f| fit_message(f, true)),
        trajectory: Some(v1::Trajectory {
            x: t.x.clone(),
            y: t.y.clone(),
            z: t.z.clone(),
            touch,
            steps: t.steps as u64,
        }),
        sim_seconds: evaluation.sim_seconds,
        regression_seconds: evaluation.regression_seconds,
        trajectory_digest: d.trajectory.to_vec(),
        predicted_digest: d.predicted.map_or_else(Vec::new, |p| p.to_vec()),
        diverged: evaluation.diverged,
    }
}

fn finite_all(field: &'static str, values: &[f64]) -> Result<(), WireError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => bad(
            field,
            format!("value {} at step {i} is not finite", values[i]),
        ),
        None => Ok(()),
    }
}

fn length(field: &'static str, got: usize, want: usize) -> Result<(), WireError> {
    if got == want {
        Ok(())
    } else {
        bad(field, format!("{got} values, the task needs {want}"))
    }
}

/// An R^2 is at most 1, or `-inf` (a fit that is not finite somewhere); never NaN.
fn r2_value(field: &'static str, v: f64) -> Result<f64, WireError> {
    if v == f64::NEG_INFINITY || (v.is_finite() && v <= 1.0) {
        Ok(v)
    } else {
        bad(field, format!("{v} is not an R^2 (at most 1, or -inf)"))
    }
}

fn same_bits(field: &'static str, got: f64, want: f64) -> Result<(), WireError> {
    if got.to_bits() == want.to_bits() {
        Ok(())
    } else {
        bad(
            field,
            format!("{got} disagrees with the rest of the result ({want})"),
        )
    }
}

fn equation(field: &'static str, e: Option<v1::Equation>) -> Result<Equation, WireError> {
    let Some(e) = e else {
        return bad(field, "missing");
    };
    if e.infix.is_empty() || e.infix.chars().count() > MAX_EQUATION_CHARS {
        return bad(
            field,
            format!("equation text must be 1 to {MAX_EQUATION_CHARS} characters"),
        );
    }
    Ok(Equation {
        infix: e.infix,
        complexity: e.complexity,
        length: e.length,
    })
}

/// Predicted values are finite except where the fit they belong to scored -inf (an equation that
/// is not finite somewhere).
fn predicted_series(
    field: &'static str,
    values: &[f64],
    r2: f64,
    holdout_r2: Option<f64>,
) -> Result<(), WireError> {
    let unfittable = r2 == f64::NEG_INFINITY || holdout_r2 == Some(f64::NEG_INFINITY);
    if unfittable {
        Ok(())
    } else {
        finite_all(field, values)
    }
}

/// `paths`: the task asked for the full paths, so the predicted series must be there (`n`
/// values each); otherwise they must be absent.
fn fit(f: v1::Fit, n: usize, steps: usize, paths: bool) -> Result<Fit, WireError> {
    let r2_x = r2_value("fit.r2_x", f.r2_x)?;
    let r2_y = r2_value("fit.r2_y", f.r2_y)?;
    same_bits(
        "fit.predictability",
        f.predictability,
        predictability(r2_x, r2_y),
    )?;
    let want = if paths { n } else { 0 };
    length("fit.predicted_x", f.predicted_x.len(), want)?;
    length("fit.predicted_y", f.predicted_y.len(), want)?;
    let holdout = [f.holdout_r2_x, f.holdout_r2_y, f.holdout_predictability];
    if n > steps {
        let (Some(hx), Some(hy), Some(hp)) = (holdout[0], holdout[1], holdout[2]) else {
            return bad(
                "fit.holdout_r2_x",
                "missing: the episode ran past the training steps",
            );
        };
        r2_value("fit.holdout_r2_x", hx)?;
        r2_value("fit.holdout_r2_y", hy)?;
        same_bits("fit.holdout_predictability", hp, predictability(hx, hy))?;
    } else if holdout.iter().any(Option::is_some) {
        return bad(
            "fit.holdout_r2_x",
            "present, but the task has no holdout steps",
        );
    }
    predicted_series("fit.predicted_x", &f.predicted_x, r2_x, f.holdout_r2_x)?;
    predicted_series("fit.predicted_y", &f.predicted_y, r2_y, f.holdout_r2_y)?;
    Ok(Fit {
        x: equation("fit.x", f.x)?,
        y: equation("fit.y", f.y)?,
        r2_x,
        r2_y,
        predictability: f.predictability,
        timed_out: f.timed_out,
        predicted_x: f.predicted_x,
        predicted_y: f.predicted_y,
        holdout_r2_x: f.holdout_r2_x,
        holdout_r2_y: f.holdout_r2_y,
        holdout_predictability: f.holdout_predictability,
    })
}

fn digest_bytes(field: &'static str, bytes: &[u8]) -> Result<Digest, WireError> {
    Digest::try_from(bytes).or_else(|_| {
        bad(
            field,
            format!("{} bytes, a digest has {DIGEST_BYTES}", bytes.len()),
        )
    })
}

fn trajectory(t: v1::Trajectory, n: usize, steps: usize) -> Result<Trajectory, WireError> {
    length("trajectory.x", t.x.len(), n)?;
    length("trajectory.y", t.y.len(), n)?;
    length("trajectory.z", t.z.len(), n)?;
    length("trajectory.touch", t.touch.len(), n * TOUCH_SENSORS)?;
    if t.steps != steps as u64 {
        return bad(
            "trajectory.steps",
            format!("{}, the task trains on {steps}", t.steps),
        );
    }
    finite_all("trajectory.x", &t.x)?;
    finite_all("trajectory.y", &t.y)?;
    finite_all("trajectory.z", &t.z)?;
    let mut touch = Vec::with_capacity(n);
    for (step, feet) in t.touch.chunks_exact(TOUCH_SENSORS).enumerate() {
        let mut row = [0i8; TOUCH_SENSORS];
        for (slot, &byte) in row.iter_mut().zip(feet) {
            *slot = byte as i8;
            if *slot != 1 && *slot != -1 {
                return bad(
                    "trajectory.touch",
                    format!("value {} at step {step} is not +1 or -1", *slot),
                );
            }
        }
        touch.push(row);
    }
    Ok(Trajectory {
        x: t.x,
        y: t.y,
        z: t.z,
        touch,
        steps,
    })
}

/// A worker's result, checked and converted.
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    /// The evaluation; without its paths (see [`without_paths`]) when the task asked for none.
    pub evaluation: Evaluation,
    /// The digests of the paths, as the worker sent them (and, with paths, as they hash).
    pub digest: PathDigest,
}

/// The trajectory of a result: `n` steps when the task asked for `paths` (fewer for a diverged
/// episode, whose path ends before the step that diverged), none when it did not.
fn received_trajectory(
    t: Option<v1::Trajectory>,
    diverged: bool,
    paths: bool,
    n: usize,
    steps: usize,
) -> Result<Trajectory, WireError> {
    match (t, paths) {
        (Some(t), true) if diverged => {
            if t.x.len() >= n {
                return bad(
                    "trajectory.x",
                    format!(
                        "{} values, a diverged episode has fewer than {n}",
                        t.x.len()
                    ),
                );
            }
            let len = t.x.len();
            trajectory(t, len, steps)
        }
        (Some(t), true) => trajectory(t, n, steps),
        (None, false) => Ok(Trajectory {
            x: Vec::new(),
            y: Vec::new(),
            z: Vec::new(),
            touch: Vec::new(),
            steps,
        }),
        (None, true) => bad("trajectory", "missing, but the task asked for paths"),
        (Some(_), false) => bad(
            "trajectory",
            "present, but the task asked for a summary only",
        ),
    }
}

/// A result's efficacy: `-inf` exactly when the episode diverged, else finite and within what
/// the robot can travel in the task's episode.
fn check_efficacy(
    diverged: bool,
    efficacy: f64,
    config: &EvaluationConfig,
) -> Result<(), WireError> {
    match (diverged, efficacy) {
        (true, e) if e == f64::NEG_INFINITY => Ok(()),
        (true, e) => bad(
            "diverged",
            format!("set, but the efficacy is {e}, not -inf"),
        ),
        (false, e) if e.is_finite() && e.abs() > efficacy_bound(config) => bad(
            "efficacy",
            format!(
                "{e} m is physically impossible: the robot cannot travel more than {} m in {} steps of {} s at the torso's top speed of {TOP_SPEED} m/s",
                efficacy_bound(config),
                config.episode.steps,
                config.episode.dt
            ),
        ),
        (false, e) if e.is_finite() => Ok(()),
        (false, e) => bad(
            "efficacy",
            format!("{e} is not finite (only a diverged robot's is -inf, with diverged set)"),
        ),
    }
}

/// The digests a worker sent against those of the paths it sent.
fn check_digests(evaluation: &Evaluation, digest: &PathDigest) -> Result<(), WireError> {
    let actual = PathDigest::of(evaluation);
    if actual.trajectory != digest.trajectory {
        return bad(
            "trajectory_digest",
            format!(
                "{} does not match the trajectory sent ({})",
                digest::hex(&digest.trajectory),
                actual.trajectory_hex()
            ),
        );
    }
    if actual.predicted != digest.predicted {
        return bad(
            "predicted_digest",
            "does not match the predicted series sent",
        );
    }
    Ok(())
}

/// Check a worker's result against the `config` of its task and convert it; `paths` says
/// whether the task asked for the full paths.
///
/// Refused: a trajectory and predicted series present when the task asked for none, or missing
/// when it did; a fit the config did not ask for (or a missing one it did); arrays of the wrong
/// length; touch values other than +1 / -1; non-finite positions, efficacy or timings; predicted
/// values that are not finite although their R^2 is; an R^2 that is NaN or above 1; an efficacy
/// or predictability that disagrees with the trajectory or the R^2 it derives from; oversize
/// equation text; digests of the wrong size, or that do not match the paths sent.
pub fn evaluation(
    result: v1::TaskResult,
    config: &EvaluationConfig,
    paths: bool,
) -> Result<Received, WireError> {
    let steps = config.episode.steps;
    let n = config.episode.simulated_steps();
    let trajectory = received_trajectory(result.trajectory, result.diverged, paths, n, steps)?;
    check_efficacy(result.diverged, result.efficacy, config)?;
    if paths && !result.diverged {
        same_bits("efficacy", result.efficacy, trajectory.efficacy())?;
    }
    for (field, v) in [
        ("sim_seconds", result.sim_seconds),
        ("regression_seconds", result.regression_seconds),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(field, format!("{v} is not a duration in seconds"));
        }
    }
    let fit = match (result.fit, &config.regression) {
        (Some(_), _) if result.diverged => return bad("fit", "present, but the episode diverged"),
        (None, Some(_)) if result.diverged => None,
        (Some(f), Some(_)) => Some(fit(f, n, steps, paths)?),
        (None, None) => None,
        (Some(_), None) => return bad("fit", "present, but the task asked for no fit"),
        (None, Some(_)) => return bad("fit", "missing, but the task asked for a fit"),
    };
    let digest = PathDigest {
        trajectory: digest_bytes("trajectory_digest", &result.trajectory_digest)?,
        predicted: match (&fit, result.predicted_digest.is_empty()) {
            (Some(_), _) => Some(digest_bytes("predicted_digest", &result.predicted_digest)?),
            (None, true) => None,
            (None, false) => return bad("predicted_digest", "present, but there is no fit"),
        },
    };
    let evaluation = Evaluation {
        efficacy: result.efficacy,
        fit,
        trajectory,
        diverged: result.diverged,
        sim_seconds: result.sim_seconds,
        regression_seconds: result.regression_seconds,
    };
    if paths {
        check_digests(&evaluation, &digest)?;
    }
    Ok(Received { evaluation, digest })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::episode::EpisodeConfig;
    use sim_core::regression::RegressionConfig;

    fn config(horizon: Option<usize>) -> EvaluationConfig {
        EvaluationConfig {
            episode: EpisodeConfig {
                steps: 120,
                horizon,
                ..EpisodeConfig::default()
            },
            regression: Some(RegressionConfig::default()),
        }
    }

    fn real(config: &EvaluationConfig) -> Evaluation {
        let genome = Genome::from_seed(Preset::Paper, Seed::root(5));
        sim_core::evaluate(&genome, config, Seed::root(9)).unwrap()
    }

    fn roundtrip(e: &Evaluation, config: &EvaluationConfig) -> Result<Evaluation, WireError> {
        use prost::Message;
        let bytes = result_message(3, None, e).encode_to_vec();
        let back = evaluation(
            v1::TaskResult::decode(bytes.as_slice()).unwrap(),
            config,
            true,
        )?;
        assert_eq!(back.digest, PathDigest::of(e));
        Ok(back.evaluation)
    }

    #[test]
    fn physically_impossible_scores_are_refused() {
        let mut c = config(None);
        c.episode.steps = 1000;
        let e = real(&config(None));
        let honest = summary_message(3, None, &e);
        assert!(evaluation(honest.clone(), &c, false).is_ok());
        // 1,000 steps of 1/240 s at 6 m/s: at most 26 m, so issue 32's 50 m is refused.
        assert!((efficacy_bound(&c) - (6.0 * 1000.0 / 240.0 + 1.0)).abs() < 1e-9);
        // The paper's 10,000 steps: 251 m, far above the paper run's best robot (20.2 m).
        let paper = EvaluationConfig {
            episode: EpisodeConfig {
                steps: 10_000,
                ..c.episode.clone()
            },
            ..c.clone()
        };
        assert!(efficacy_bound(&paper) > 10.0 * 20.22);
        for (steps, lie) in [(1000, 50.0), (1000, -50.0), (400, 30.0), (400, f64::MAX)] {
            let c = EvaluationConfig {
                episode: EpisodeConfig {
                    steps,
                    ..c.episode.clone()
                },
                ..c.clone()
            };
            let mut m = honest.clone();
            m.efficacy = lie;
            let err = evaluation(m, &c, false).unwrap_err();
            assert_eq!(err.field, "efficacy", "{lie}: {err}");
            assert!(err.reason.contains("physically impossible"), "{err}");
        }
        let mut m = honest.clone();
        m.efficacy = f64::MAX;
        assert_eq!(evaluation(m, &c, false).unwrap_err().field, "efficacy");
        let mut m = honest;
        if let Some(f) = m.fit.as_mut() {
            f.r2_x = 1.5;
        }
        assert!(evaluation(m, &c, false).is_err());
    }

    #[test]
    fn summaries_carry_scores_and_digests_but_no_paths() {
        use prost::Message;
        for horizon in [None, Some(150)] {
            let c = config(horizon);
            let e = real(&c);
            let full = result_message(3, None, &e);
            let summary = summary_message(3, None, &e);
            assert!(summary.trajectory.is_none());
            let (small, big) = (summary.encoded_len(), full.encoded_len());
            assert!(small < 1024 && big > 10 * small, "{small} vs {big} bytes");
            let bytes = summary.encode_to_vec();
            let back =
                evaluation(v1::TaskResult::decode(bytes.as_slice()).unwrap(), &c, false).unwrap();
            assert_eq!(back.evaluation, without_paths(&e));
            assert_eq!(back.digest, PathDigest::of(&e));
            // The shape must be the one the task asked for.
            let err = evaluation(summary.clone(), &c, true).unwrap_err();
            assert_eq!(err.field, "trajectory");
            assert_eq!(
                evaluation(full.clone(), &c, false).unwrap_err().field,
                "trajectory"
            );
            let mut short = summary.clone();
            short.trajectory_digest.pop();
            assert_eq!(
                evaluation(short, &c, false).unwrap_err().field,
                "trajectory_digest"
            );
            let mut none = summary.clone();
            none.predicted_digest.clear();
            assert_eq!(
                evaluation(none, &c, false).unwrap_err().field,
                "predicted_digest"
            );
            // A full result whose digest is not its paths' is refused.
            let mut forged = full;
            forged.trajectory_digest[0] ^= 1;
            assert_eq!(
                evaluation(forged, &c, true).unwrap_err().field,
                "trajectory_digest"
            );
        }
    }

    #[test]
    fn answers_follow_the_task() {
        let c = config(None);
        let e = real(&c);
        let genome = Genome::from_seed(Preset::Paper, Seed::root(5));
        let id = v1::TaskId::default();
        let json = config_json(&c).unwrap();
        let summary_task = task_message(4, id.clone(), &genome, json.clone(), Seed(9), false);
        let paths_task = task_message(4, id, &genome, json, Seed(9), true);
        assert!(answer(&summary_task, &e).trajectory.is_none());
        assert_eq!(
            answer(&paths_task, &e),
            result_message(4, paths_task.id.clone(), &e)
        );
    }

    #[test]
    fn evaluations_round_trip_bit_exactly() {
        for horizon in [None, Some(150)] {
            let c = config(horizon);
            let e = real(&c);
            let back = roundtrip(&e, &c).unwrap();
            assert_eq!(
                serde_json::to_string(&back).unwrap(),
                serde_json::to_string(&e).unwrap()
            );
            assert_eq!(back, e);
            assert_eq!(
                back.fit.as_ref().unwrap().holdout_r2_x.is_some(),
                horizon.is_some()
            );
        }
        let mut c = config(None);
        c.regression = None;
        let e = real(&c);
        assert_eq!(roundtrip(&e, &c).unwrap(), e);
    }

    #[test]
    fn a_diverged_evaluation_round_trips_and_its_lies_are_refused() {
        let c = config(None);
        let mut t = real(&c).trajectory;
        for v in [&mut t.x, &mut t.y, &mut t.z] {
            v.truncate(40);
        }
        t.touch.truncate(40);
        let e = Evaluation::diverged(t, 0.5);
        assert_eq!(roundtrip(&e, &c).unwrap(), e);
        let good = result_message(1, None, &e);
        let mut finite = good.clone();
        finite.efficacy = 1.0;
        assert_eq!(evaluation(finite, &c, true).unwrap_err().field, "diverged");
        let mut fitted = good.clone();
        fitted.fit = result_message(1, None, &real(&c)).fit;
        assert_eq!(evaluation(fitted, &c, true).unwrap_err().field, "fit");
        let whole = result_message(1, None, &real(&c));
        let mut full = whole.clone();
        full.diverged = true;
        full.fit = None;
        full.efficacy = f64::NEG_INFINITY;
        assert_eq!(
            evaluation(full, &c, true).unwrap_err().field,
            "trajectory.x"
        );
        let mut not_marked = good;
        not_marked.diverged = false;
        assert!(evaluation(not_marked, &c, true).is_err());
    }

    #[test]
    fn tasks_round_trip_bit_exactly() {
        let genome = Genome::from_seed(Preset::Original, Seed::root(77));
        let mut c = config(Some(130));
        c.episode.dt = 1.0 / 240.0;
        c.episode.friction = 0.1 + 0.2;
        let json = config_json(&c).unwrap();
        let id = v1::TaskId {
            method: "afpo".into(),
            trial: 2,
            robot: 40,
        };
        let task = task_message(8, id, &genome, json, Seed(u64::MAX), true);
        let (g, back, seed) = task_inputs(&task).unwrap();
        assert_eq!((g, back, seed), (genome, c, Seed(u64::MAX)));
        let bad_preset = v1::Task {
            preset: "other".into(),
            ..task.clone()
        };
        assert_eq!(task_inputs(&bad_preset).unwrap_err().field, "preset");
        let bad_weight = v1::Task {
            weights: vec![f64::NAN; 40],
            ..task.clone()
        };
        assert_eq!(task_inputs(&bad_weight).unwrap_err().field, "weights");
        let bad_config = v1::Task {
            config_json: "{\"episode\":{\"stepz\":1}}".into(),
            ..task
        };
        assert_eq!(task_inputs(&bad_config).unwrap_err().field, "config_json");
    }

    #[test]
    fn garbage_is_refused_with_the_field_named() {
        let c = config(None);
        let good = result_message(1, None, &real(&c));
        type Spoil = fn(&mut v1::TaskResult);
        let cases: [(&str, Spoil); 19] = [
            ("trajectory", |r| r.trajectory = None),
            ("trajectory.x", |r| {
                r.trajectory.as_mut().unwrap().x.pop();
            }),
            ("trajectory.y", |r| {
                r.trajectory.as_mut().unwrap().y[7] = f64::NAN
            }),
            ("trajectory.z", |r| {
                r.trajectory.as_mut().unwrap().z.push(0.0)
            }),
            ("trajectory.touch", |r| {
                r.trajectory.as_mut().unwrap().touch[3] = 0
            }),
            ("trajectory.steps", |r| {
                r.trajectory.as_mut().unwrap().steps = 7
            }),
            ("efficacy", |r| r.efficacy = f64::NAN),
            ("efficacy", |r| r.efficacy += 1.0),
            ("efficacy", |r| r.efficacy = f64::NEG_INFINITY),
            ("efficacy", |r| r.efficacy = f64::INFINITY),
            // A full path cannot be a diverged one.
            ("trajectory.x", |r| r.diverged = true),
            ("sim_seconds", |r| r.sim_seconds = f64::INFINITY),
            ("fit", |r| r.fit = None),
            ("fit.r2_x", |r| r.fit.as_mut().unwrap().r2_x = f64::NAN),
            ("fit.predictability", |r| {
                r.fit.as_mut().unwrap().predictability = 1.0
            }),
            ("fit.predicted_y", |r| {
                r.fit.as_mut().unwrap().predicted_y.clear()
            }),
            ("fit.x", |r| {
                r.fit.as_mut().unwrap().x.as_mut().unwrap().infix = "t".repeat(5000)
            }),
            ("fit.predicted_x", |r| {
                r.fit.as_mut().unwrap().predicted_x[4] = f64::NAN
            }),
            ("fit.predicted_y", |r| {
                r.fit.as_mut().unwrap().predicted_y[0] = f64::INFINITY
            }),
        ];
        for (field, spoil) in cases {
            let mut r = good.clone();
            spoil(&mut r);
            let err = evaluation(r, &c, true).unwrap_err();
            assert_eq!(err.field, field, "{err}");
        }
        let mut holdout = good.clone();
        holdout.fit.as_mut().unwrap().holdout_r2_x = Some(0.5);
        assert_eq!(
            evaluation(holdout, &c, true).unwrap_err().field,
            "fit.holdout_r2_x"
        );
        // A fit that scored -inf may predict non-finite values.
        let mut unfittable = good.clone();
        let f = unfittable.fit.as_mut().unwrap();
        f.r2_x = f64::NEG_INFINITY;
        f.predictability = predictability(f.r2_x, f.r2_y);
        f.predicted_x[4] = f64::NAN;
        let mut e = real(&c);
        let ef = e.fit.as_mut().unwrap();
        ef.predicted_x[4] = f64::NAN;
        unfittable.predicted_digest = digest::predicted(&ef.predicted_x, &ef.predicted_y).to_vec();
        assert!(evaluation(unfittable, &c, true).is_ok());
        // A diverged robot's -inf efficacy comes with its flag.
        let mut diverged = summary_message(1, None, &real(&c));
        diverged.efficacy = f64::NEG_INFINITY;
        diverged.diverged = true;
        diverged.fit = None;
        diverged.predicted_digest.clear();
        assert!(evaluation(diverged.clone(), &c, false).is_ok());
        // ... and with no fit: a diverged episode is never fitted.
        diverged.fit = summary_message(1, None, &real(&c)).fit;
        assert_eq!(evaluation(diverged, &c, false).unwrap_err().field, "fit");
        assert!(evaluation(good, &c, true).is_ok());
    }
}
