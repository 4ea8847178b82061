//! TEST-ONLY no-op evaluation (feature `noop`; `worker --connect ... --noop`, hidden): answers
//! every task at once with a well-formed result of the right shape (a robot that never moves),
//! without simulating. It exists to measure the dispatch path (coordinator, wire, scheduler) apart
//! from physics; its results are meaningless, so the binaries ship without it.

use precog_proto::convert;
use precog_proto::v1::{Task, TaskResult};
use sim_core::regression::{Equation, Fit};
use sim_core::robot::TOUCH_SENSORS;
use sim_core::{Evaluation, Trajectory};

/// The fixed result for `task`: zeros of the right lengths, a fit when the task asks for one.
pub fn evaluate(task: &Task) -> Result<TaskResult, String> {
    let (_, config, _) = convert::task_inputs(task).map_err(|e| e.to_string())?;
    let steps = config.episode.steps;
    let n = config.episode.simulated_steps();
    let zero = || Equation {
        infix: "0".to_string(),
        complexity: 1,
        length: 1,
    };
    let holdout = (n > steps).then_some(0.0);
    let evaluation = Evaluation {
        efficacy: 0.0,
        fit: config.regression.as_ref().map(|_| Fit {
            x: zero(),
            y: zero(),
            r2_x: 0.0,
            r2_y: 0.0,
            predictability: 0.0,
            timed_out: false,
            predicted_x: vec![0.0; n],
            predicted_y: vec![0.0; n],
            holdout_r2_x: holdout,
            holdout_r2_y: holdout,
            holdout_predictability: holdout,
        }),
        trajectory: Trajectory {
            x: vec![0.0; n],
            y: vec![0.0; n],
            z: vec![0.0; n],
            touch: vec![[-1; TOUCH_SENSORS]; n],
            steps,
        },
        diverged: false,
        sim_seconds: 0.0,
        regression_seconds: 0.0,
    };
    Ok(convert::answer(task, &evaluation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::episode::EpisodeConfig;
    use sim_core::regression::RegressionConfig;
    use sim_core::{EvaluationConfig, Genome, Preset, Seed};

    fn task(horizon: Option<usize>, fit: bool) -> (Task, EvaluationConfig) {
        let config = EvaluationConfig {
            episode: EpisodeConfig {
                steps: 5,
                horizon,
                ..EpisodeConfig::default()
            },
            regression: fit.then(RegressionConfig::default),
        };
        let json = convert::config_json(&config).unwrap();
        let genome = Genome::zeros(Preset::Paper);
        let task = convert::task_message(7, Default::default(), &genome, json, Seed(1), true);
        (task, config)
    }

    #[test]
    fn noop_results_have_the_shape_the_coordinator_accepts() {
        for (horizon, fit) in [(None, false), (Some(8), true), (None, true)] {
            let (task, config) = task(horizon, fit);
            let r = evaluate(&task).unwrap();
            assert_eq!(r.key, 7);
            let e = convert::evaluation(r, &config, true).unwrap().evaluation;
            assert_eq!(e.trajectory.len(), horizon.unwrap_or(5));
            assert_eq!(e.fit.is_some(), fit);
            let summary = Task {
                paths: false,
                ..task.clone()
            };
            let s = convert::evaluation(evaluate(&summary).unwrap(), &config, false).unwrap();
            assert_eq!(s.evaluation, convert::without_paths(&e));
        }
        assert!(evaluate(&Task::default()).unwrap_err().contains("preset"));
    }
}
