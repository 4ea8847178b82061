//! A recorded episode for replays: every link's pose, the joint angles, the touch sensors and the
//! motor neurons at every k-th step, beside the torso's full path.
//!
//! Recording only observes: the episode is the one [`episode::run`] simulates, so the torso's path
//! here is bit for bit the path an evaluation of the same genome and config sees.

use crate::episode::{self, EpisodeConfig, EpisodeError, Simulation, Trajectory};
use crate::genome::Genome;
use crate::robot::{JOINTS, LINKS, TOUCH_SENSORS};

/// The robot's state after one step (physics, then sense, think and act).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// The step's index, 0-based, as in [`Trajectory`].
    pub step: usize,
    /// Centre of every link (see [`crate::Robot::links`]; 0 is the torso), metres.
    pub positions: [[f64; 3]; LINKS],
    /// Orientation of every link as a unit quaternion `[w, x, y, z]`, relative to the standing pose.
    pub rotations: [[f64; 4]; LINKS],
    /// Angle of every joint (hips then knees), radians.
    pub joint_angles: [f64; JOINTS],
    /// Touch sensors (back, front, left, right lower leg): +1 touching, -1 not.
    pub touch: [i8; TOUCH_SENSORS],
    /// Motor neuron values in joint order after this step's update, each in [-1, 1].
    pub motors: [f64; JOINTS],
}

impl Pose {
    /// The pose `sim` is in now.
    pub fn of(sim: &Simulation) -> Pose {
        Pose {
            step: sim.steps_taken().saturating_sub(1),
            positions: std::array::from_fn(|i| sim.link_position(i)),
            rotations: std::array::from_fn(|i| sim.link_rotation(i)),
            joint_angles: std::array::from_fn(|j| sim.joint_angle(j)),
            touch: sim.touch(),
            motors: sim.motor_values(),
        }
    }
}

/// An episode's torso path (every step) and the robot's poses (every `every`-th step and the last).
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The torso's path and touch sensors at every simulated step.
    pub trajectory: Trajectory,
    /// Poses at steps 0, `every`, 2 `every`, ... and the last step.
    pub poses: Vec<Pose>,
    /// The sampling interval, in steps.
    pub every: usize,
}

/// Whether step `step` of an `n`-step episode is recorded when sampling every `every` steps.
pub fn is_recorded(step: usize, n: usize, every: usize) -> bool {
    step.is_multiple_of(every) || step + 1 == n
}

/// Simulate `genome` under `config`, keeping the pose at every `every`-th step and the last one.
pub fn record(
    genome: &Genome,
    config: &EpisodeConfig,
    every: usize,
) -> Result<Recording, EpisodeError> {
    if every == 0 {
        return Err(EpisodeError::Config {
            field: "every",
            value: every.to_string(),
            reason: "must be at least 1",
        });
    }
    let n = config.simulated_steps();
    let mut poses = Vec::with_capacity(n / every + 2);
    let trajectory = episode::run_observed(genome, config, &mut |sim: &Simulation| {
        let step = sim.steps_taken() - 1;
        if is_recorded(step, n, every) {
            poses.push(Pose::of(sim));
        }
    })?;
    Ok(Recording {
        trajectory,
        poses,
        every,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::genome::Preset;
    use crate::seed::Seed;

    fn config(steps: usize) -> EpisodeConfig {
        EpisodeConfig {
            steps,
            ..Default::default()
        }
    }

    #[test]
    fn records_every_kth_step_and_the_last() {
        let g = Genome::from_seed(Preset::Paper, Seed::root(2));
        let r = record(&g, &config(103), 10).unwrap();
        let steps: Vec<usize> = r.poses.iter().map(|p| p.step).collect();
        assert_eq!(steps, [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 102]);
        assert_eq!(r.trajectory.len(), 103);
        let every_step = record(&g, &config(103), 1).unwrap();
        assert_eq!(every_step.poses.len(), 103);
    }

    #[test]
    fn torso_pose_is_the_evaluated_path_and_quaternions_are_unit() {
        let g = Genome::from_seed(Preset::Paper, Seed::root(4));
        let r = record(&g, &config(400), 7).unwrap();
        assert_eq!(r.trajectory, episode::run(&g, &config(400)).unwrap());
        for p in &r.poses {
            let t = &r.trajectory;
            assert_eq!(p.positions[0], [t.x[p.step], t.y[p.step], t.z[p.step]]);
            assert_eq!(p.touch, t.touch[p.step]);
            for q in &p.rotations {
                let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!((norm - 1.0).abs() < 1e-5, "step {}: |q| = {norm}", p.step);
            }
            assert!(p.motors.iter().all(|m| (-1.0..=1.0).contains(m)));
            assert!(p.joint_angles.iter().all(|a| a.is_finite()));
        }
        // A random controller moves the legs: some joint leaves 0 and the pose changes.
        let last = r.poses.last().unwrap();
        assert!(last.joint_angles.iter().any(|a| a.abs() > 0.05));
        assert_ne!(r.poses[0].rotations, last.rotations);
    }

    #[test]
    fn quaternions_put_every_joint_anchor_on_both_of_its_links() {
        // Each link's rotation, applied to the anchor's offset in the standing pose, must bring
        // parent and child to the same point: this checks the [w, x, y, z] order and the frames.
        fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
            let [w, x, y, z] = q;
            let t = [
                2.0 * (y * v[2] - z * v[1]),
                2.0 * (z * v[0] - x * v[2]),
                2.0 * (x * v[1] - y * v[0]),
            ];
            [
                v[0] + w * t[0] + (y * t[2] - z * t[1]),
                v[1] + w * t[1] + (z * t[0] - x * t[2]),
                v[2] + w * t[2] + (x * t[1] - y * t[0]),
            ]
        }
        let robot = crate::Robot::quadruped();
        let g = Genome::from_seed(Preset::Paper, Seed::root(9));
        let r = record(&g, &config(600), 50).unwrap();
        let mut turned = 0.0f64;
        for p in &r.poses {
            for j in &robot.joints {
                let at = |l: usize| {
                    let link = &robot.links[l];
                    let local = std::array::from_fn(|k| j.anchor[k] - link.centre[k]);
                    let o = rotate(p.rotations[l], local);
                    [0, 1, 2].map(|k| p.positions[l][k] + o[k])
                };
                let (a, b) = (at(j.parent), at(j.child));
                let gap = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
                assert!(gap < 5e-3, "step {} {}: gap {gap} m", p.step, j.name);
            }
            turned = turned.max(1.0 - p.rotations[1][0].abs());
        }
        assert!(turned > 1e-3, "the legs turn, so the check is not trivial");
    }

    #[test]
    fn every_zero_is_refused_by_name() {
        let err = record(&Genome::zeros(Preset::Paper), &config(10), 0).unwrap_err();
        assert!(err.to_string().contains("every = 0"), "{err}");
    }
}
