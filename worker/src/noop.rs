//! TEST-ONLY no-op evaluation (`worker --noop`, hidden): answers every task at once with a fixed,
//! well-formed result of the right shape, without simulating. It exists to measure the dispatch
//! path (coordinator, wire, scheduler) apart from physics; its results are meaningless.

use precog_proto::v1::{Equation, Fit, Task, TaskResult, Trajectory};

/// Steps of the trajectory the task's config asks for: `episode.horizon`, else `episode.steps`.
fn trajectory_len(config: &serde_json::Value) -> Result<usize, String> {
    let episode = config
        .get("episode")
        .ok_or("config_json: no \"episode\" object")?;
    let field = |name: &str| episode.get(name).and_then(serde_json::Value::as_u64);
    let steps = field("horizon")
        .or_else(|| field("steps"))
        .ok_or("config_json: episode.steps missing or not an integer")?;
    usize::try_from(steps).map_err(|_| format!("config_json: episode.steps = {steps} too large"))
}

/// The fixed result for `task`: zeros of the right lengths, a fit when the task asks for one.
pub fn evaluate(task: &Task) -> Result<TaskResult, String> {
    let config: serde_json::Value = serde_json::from_str(&task.config_json)
        .map_err(|e| format!("config_json: {e}"))?;
    let n = trajectory_len(&config)?;
    let fitted = config
        .get("regression")
        .is_some_and(|r| !r.is_null());
    let zero = || Equation {
        infix: "0".to_string(),
        complexity: 1,
        length: 1,
    };
    Ok(TaskResult {
        key: task.key,
        id: task.id.clone(),
        efficacy: 0.0,
        fit: fitted.then(|| Fit {
            x: Some(zero()),
            y: Some(zero()),
            r2_x: 0.0,
            r2_y: 0.0,
            predictability: 0.0,
            timed_out: false,
            predicted_x: vec![0.0; n],
            predicted_y: vec![0.0; n],
        }),
        trajectory: Some(Trajectory {
            x: vec![0.0; n],
            y: vec![0.0; n],
            z: vec![0.0; n],
            touch: vec![0; 4 * n],
        }),
        sim_seconds: 0.0,
        regression_seconds: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_follows_the_config() {
        let task = Task {
            key: 7,
            config_json: r#"{"episode":{"steps":5},"regression":null}"#.into(),
            ..Default::default()
        };
        let r = evaluate(&task).unwrap();
        assert_eq!((r.key, r.trajectory.as_ref().unwrap().x.len()), (7, 5));
        assert!(r.fit.is_none());
        let task = Task {
            config_json: r#"{"episode":{"steps":5,"horizon":8},"regression":{}}"#.into(),
            ..Default::default()
        };
        let r = evaluate(&task).unwrap();
        assert_eq!(r.trajectory.unwrap().touch.len(), 32);
        assert!(r.fit.is_some());
        assert!(evaluate(&Task::default()).unwrap_err().contains("config_json"));
    }
}
