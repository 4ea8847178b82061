//! The replay of a recorded episode: `poses.csv` (every recorded step, full precision) and
//! `replay.html`, a self-contained page that plays the robot in 3D offline (the renderer is plain
//! JavaScript in the page, the episode JSON embedded in it; nothing is fetched).
//!
//! `worker replay` and the report's replays both write their pages here, from a
//! [`sim_core::pose::Recording`]; this crate only makes text, the callers write the files.

use std::fmt::Write as _;

use serde::Serialize;
use serde_json::Value;
use sim_core::episode::EpisodeConfig;
use sim_core::float;
use sim_core::pose::Recording;
use sim_core::regression;
use sim_core::robot::{JOINTS, LEG_NAMES, Robot};

/// The page template; `@REPLAY_DATA@` is replaced by the episode as JSON.
const TEMPLATE: &str = include_str!("../assets/replay.html");
/// The template's placeholder for the data.
const PLACEHOLDER: &str = "@REPLAY_DATA@";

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

impl Predicted {
    /// The path of the equations `eq_x` and `eq_y` (infix, as fitted) at the recorded `steps`;
    /// the error names the equation that does not parse.
    pub fn from_infix(
        eq_x: &str,
        eq_y: &str,
        steps: &[usize],
        source: String,
    ) -> Result<Predicted, String> {
        let t: Vec<f64> = steps.iter().map(|&s| s as f64).collect();
        let eval = |field: &str, infix: &str| {
            regression::parse(infix)
                .map(|e| e.eval_all(&t))
                .map_err(|e| format!("{field} {infix:?}: {e}"))
        };
        Ok(Predicted {
            eq_x: eq_x.to_owned(),
            eq_y: eq_y.to_owned(),
            r2_x: None,
            r2_y: None,
            predictability: None,
            source,
            x: eval("eq_x", eq_x)?,
            y: eval("eq_y", eq_y)?,
        })
    }
}

/// The torso path a run recorded for the robot (its `trajectories/<id>.csv`), drawn beside a
/// replay that was simulated on other physics than the run's, so the difference shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunPath {
    /// Where the path came from, for the page's legend.
    pub source: String,
    /// The run's torso x at the replay's recorded steps.
    pub x: Vec<f64>,
    /// The run's torso y at the same steps.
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

/// `poses.csv`: one row per recorded step, full precision in the one float policy of
/// [`sim_core::float`] (see [`poses_header`]).
pub fn poses_csv(recording: &Recording, dt: f64) -> String {
    let mut out = poses_header().join(",");
    out.push('\n');
    let float = |out: &mut String, v: f64| {
        out.push(',');
        out.push_str(&float::text(v));
    };
    for p in &recording.poses {
        let _ = write!(out, "{}", p.step);
        float(&mut out, p.step as f64 * dt);
        for (pos, q) in p.positions.iter().zip(&p.rotations) {
            for v in pos.iter().chain(q) {
                float(&mut out, *v);
            }
        }
        for v in p.joint_angles {
            float(&mut out, v);
        }
        for v in p.touch {
            let _ = write!(out, ",{v}");
        }
        for v in p.motors {
            float(&mut out, v);
        }
        out.push('\n');
    }
    out
}

/// Round to 4 decimals for the page (0.1 mm, 1e-4 of a unit quaternion): keeps it small.
fn r4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// The page's data: the robot, the recorded frames, the predicted path, the run's own path
/// when given, and the physics that simulated the frames ([`sim_core::PHYSICS`]: a recording is
/// made in this process).
fn page_data(
    title: &str,
    recording: &Recording,
    config: &EpisodeConfig,
    predicted: Option<&Predicted>,
    run_path: Option<&RunPath>,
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
    let run_path = run_path.map(|p| {
        serde_json::json!({
            "source": p.source,
            "x": p.x.iter().map(|v| r4(*v)).collect::<Vec<_>>(),
            "y": p.y.iter().map(|v| r4(*v)).collect::<Vec<_>>(),
        })
    });
    serde_json::json!({
        "title": title,
        "physics": sim_core::PHYSICS,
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
        "run_path": run_path,
    })
}

/// `replay.html`: the template with the data embedded (`</` escaped so it cannot end the script).
pub fn page(
    title: &str,
    recording: &Recording,
    config: &EpisodeConfig,
    predicted: Option<&Predicted>,
) -> String {
    page_beside(title, recording, config, predicted, None)
}

/// [`page`] with the run's own torso path drawn beside the replayed one (`run_path`).
pub fn page_beside(
    title: &str,
    recording: &Recording,
    config: &EpisodeConfig,
    predicted: Option<&Predicted>,
    run_path: Option<&RunPath>,
) -> String {
    let json = page_data(title, recording, config, predicted, run_path)
        .to_string()
        .replace("</", "<\\/");
    TEMPLATE.replacen(PLACEHOLDER, &json, 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::pose;
    use sim_core::{Genome, Preset, Seed};

    fn genome() -> Genome {
        Genome::from_seed(Preset::Paper, Seed::root(11))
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
        assert!(data["run_path"].is_null());
        assert_eq!(data["physics"], sim_core::PHYSICS);
        let run = RunPath {
            source: "trajectories/7.csv".into(),
            x: vec![0.0, 0.123_456],
            y: vec![0.0, -1.0],
        };
        let html = page_beside("t", &recording, &config, None, Some(&run));
        let start = html.find("id=\"replay-data\">").unwrap() + 17;
        let end = start + html[start..].find("</script>").unwrap();
        let data: Value = serde_json::from_str(&html[start..end]).unwrap();
        assert_eq!(data["run_path"]["x"], serde_json::json!([0.0, 0.1235]));
        assert_eq!(data["run_path"]["source"], "trajectories/7.csv");
    }

    #[test]
    fn equations_are_evaluated_at_the_recorded_steps_or_named() {
        let p = Predicted::from_infix("0.5 * t", "t * t", &[0, 2, 4], "knee".into()).unwrap();
        assert_eq!(p.x, [0.0, 1.0, 2.0]);
        assert_eq!(p.y, [0.0, 4.0, 16.0]);
        let err = Predicted::from_infix("t", "sin(", &[0], "knee".into()).unwrap_err();
        assert!(err.contains("eq_y"), "{err}");
    }
}
