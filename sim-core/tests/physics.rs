//! Physics tests that fail when the robot, its motors or the episode loop are wrong (issue 2,
//! "What it must show").

use sim_core::episode::{self, EpisodeConfig, JointModel, Placement, Simulation, Trajectory};
use sim_core::{Genome, Preset, Seed};

const STEPS: usize = 10_000;
/// One second of simulated time: the robot has settled after it.
const SETTLE: usize = 240;

fn zero(preset: Preset) -> Genome {
    Genome::zeros(preset)
}

#[test]
fn zero_weights_stand_still() {
    for preset in [Preset::Paper, Preset::Original] {
        let t = episode::run(&zero(preset), &EpisodeConfig::default()).unwrap();
        assert_eq!(t.len(), STEPS);
        let last = STEPS - 1;
        assert!(
            t.x[last].abs() <= 0.02,
            "{preset}: x drifted to {}",
            t.x[last]
        );
        assert!(
            t.y[last].abs() <= 0.02,
            "{preset}: y drifted to {}",
            t.y[last]
        );
        let z0 = t.z[SETTLE];
        assert!((z0 - 1.0).abs() < 0.01, "{preset}: settled torso z {z0}");
        for step in SETTLE..STEPS {
            assert!(
                (t.z[step] - z0).abs() < 0.002,
                "{preset}: z moved to {} at step {step}",
                t.z[step]
            );
            assert_eq!(t.touch[step], [1; 4], "{preset}: touch at step {step}");
        }
    }
}

#[test]
fn dropped_from_two_metres_lands_when_free_fall_says() {
    let config = EpisodeConfig::default();
    let lift = 2.0;
    let placement = Placement {
        lift,
        pinned: false,
    };
    let mut sim = Simulation::with_placement(&zero(Preset::Paper), &config, placement).unwrap();
    let g = -config.gravity;
    let predicted = (2.0 * lift / g).sqrt() / config.dt; // in steps
    let mut landed = None;
    for step in 0..400 {
        sim.step();
        if sim.touch().contains(&1) {
            landed = Some(step + 1);
            break;
        }
        // In the air the torso follows z = 1 + lift - g t^2 / 2.
        let t = (step + 1) as f64 * config.dt;
        let expected = 1.0 + lift - 0.5 * g * t * t;
        let z = sim.torso_position()[2];
        assert!(
            (z - expected).abs() < 0.01,
            "step {step}: z {z}, free fall {expected}"
        );
        assert!(sim.touch().iter().all(|&s| s == -1));
    }
    let landed = landed.expect("never landed") as f64;
    assert!(
        (landed - predicted).abs() <= 3.0,
        "landed after {landed} steps, free fall predicts {predicted:.1}"
    );
}

/// Moment of inertia of a solid box (mass 1, full sizes `size`) about the axis `axis` through
/// `pivot`, its centre at `centre`.
fn box_inertia_about(size: [f64; 3], centre: [f64; 3], pivot: [f64; 3], axis: [f64; 3]) -> f64 {
    let i = [
        (size[1].powi(2) + size[2].powi(2)) / 12.0,
        (size[0].powi(2) + size[2].powi(2)) / 12.0,
        (size[0].powi(2) + size[1].powi(2)) / 12.0,
    ];
    let own: f64 = (0..3).map(|k| i[k] * axis[k] * axis[k]).sum();
    let r: Vec<f64> = (0..3).map(|k| centre[k] - pivot[k]).collect();
    let r2: f64 = r.iter().map(|v| v * v).sum();
    let along: f64 = (0..3).map(|k| r[k] * axis[k]).sum();
    own + r2 - along * along
}

struct StepResponse {
    angles: Vec<f64>,
    max_torque: Option<f64>,
}

/// Pin the torso 3 m up, give joint `j` a constant target and record its angle for 0.5 s.
///
/// Gravity is off on this rig: hanging from a pinned torso, a hip must lift the whole 2 kg leg,
/// whose weight alone is half the motor's 30 N*m, which tests the rig rather than the motor.
fn step_response(model: JointModel, j: usize, target: f64) -> StepResponse {
    let config = EpisodeConfig {
        joint_model: model,
        gravity: 0.0,
        ..Default::default()
    };
    let placement = Placement {
        lift: 3.0,
        pinned: true,
    };
    let mut sim = Simulation::with_placement(&zero(Preset::Paper), &config, placement).unwrap();
    sim.set_joint_target(j, target);
    let mut angles = Vec::new();
    let mut max_torque: Option<f64> = None;
    for _ in 0..120 {
        sim.physics_step();
        angles.push(sim.joint_angle(j));
        for k in 0..8 {
            if let Some(torque) = sim.motor_torque(k) {
                max_torque = Some(max_torque.unwrap_or(0.0).max(torque.abs()));
            }
        }
    }
    StepResponse { angles, max_torque }
}

#[test]
fn joint_reaches_constant_target_fast_without_overshoot_or_excess_torque() {
    let robot = sim_core::Robot::quadruped();
    let dt = EpisodeConfig::default().dt;
    let within = (0.2 / dt).round() as usize; // 0.2 s
    for model in [JointModel::Multibody, JointModel::Impulse] {
        for j in 0..8 {
            // Small steps keep the motor below its torque cap, where a servo must not overshoot;
            // on the large ones the cap lets the 1.4 kg*m^2 leg coast past the target (as
            // PyBullet's motor does), so those check speed, settling and the cap instead.
            for target in [0.05, -0.05, 0.3, -0.3] {
                let r = step_response(model, j, target);
                let name = robot.joints[j].name;
                let peak = r
                    .angles
                    .iter()
                    .map(|a| a * target.signum())
                    .fold(0.0, f64::max);
                assert!(
                    target.abs() > 0.1 || peak <= 1.1 * target.abs(),
                    "{model:?} {name}: overshoot to {peak} for target {target}"
                );
                let reached = r
                    .angles
                    .iter()
                    .position(|a| (a - target).abs() <= 0.05 * target.abs());
                assert!(
                    reached.is_some_and(|step| step < within),
                    "{model:?} {name}: within 5% of {target} only at step {reached:?}"
                );
                let last = r.angles[r.angles.len() - 1];
                assert!(
                    (last - target).abs() <= 0.02 * target.abs(),
                    "{model:?} {name}: settled at {last}, target {target}"
                );
                if let Some(torque) = r.max_torque {
                    assert!(torque <= 30.0 + 1e-3, "{model:?} {name}: torque {torque}");
                    assert!(
                        torque > 5.0,
                        "{model:?} {name}: motor barely worked ({torque})"
                    );
                }
                if model == JointModel::Impulse {
                    assert!(r.max_torque.is_some());
                }

                // Independent of what Rapier reports: the joint's angular acceleration is bounded
                // by (30 N*m + gravity's torque) / the moving links' inertia about the axis.
                let joint = &robot.joints[j];
                let moving: Vec<usize> = if j < 4 {
                    vec![joint.child, robot.joints[j + 4].child]
                } else {
                    vec![joint.child]
                };
                let inertia: f64 = moving
                    .iter()
                    .map(|&l| {
                        let link = &robot.links[l];
                        box_inertia_about(link.size, link.centre, joint.anchor, joint.axis)
                    })
                    .sum();
                let gravity_torque: f64 = moving
                    .iter()
                    .map(|&l| {
                        let c = robot.links[l].centre;
                        let lever = ((c[0] - joint.anchor[0]).powi(2)
                            + (c[1] - joint.anchor[1]).powi(2)
                            + (c[2] - joint.anchor[2]).powi(2))
                        .sqrt();
                        9.8 * lever
                    })
                    .sum();
                let bound = (30.0 + gravity_torque) / inertia;
                let max_accel = r
                    .angles
                    .windows(3)
                    .map(|w| ((w[2] - 2.0 * w[1] + w[0]) / (dt * dt)).abs())
                    .fold(0.0, f64::max);
                assert!(
                    max_accel <= 1.05 * bound,
                    "{model:?} {name}: angular acceleration {max_accel} above torque bound {bound}"
                );
            }
        }
    }
}

/// Largest anchor gap and body speed over a whole episode, and whether everything stayed finite.
fn stress(genome: &Genome, config: &EpisodeConfig) -> (f64, f64, Trajectory) {
    let mut gap: f64 = 0.0;
    let mut speed: f64 = 0.0;
    let t = episode::run_observed(genome, config, &mut |sim: &Simulation| {
        for j in 0..8 {
            let g = sim.anchor_gap(j);
            gap = if g.is_nan() {
                f64::INFINITY
            } else {
                gap.max(g)
            };
        }
        for i in 0..9 {
            let s = sim.link_speed(i);
            speed = if s.is_nan() {
                f64::INFINITY
            } else {
                speed.max(s)
            };
        }
    })
    .expect("episode ran");
    (gap, speed, t)
}

fn random_genomes_stay_sane(count: u64) {
    let config = EpisodeConfig::default();
    let check = |i: u64| {
        let preset = if i.is_multiple_of(2) {
            Preset::Paper
        } else {
            Preset::Original
        };
        let genome = Genome::from_seed(preset, Seed::root(i).label("physics-test"));
        let (gap, speed, t) = stress(&genome, &config);
        assert_eq!(t.len(), STEPS);
        let finite = t.x.iter().chain(&t.y).chain(&t.z).all(|v| v.is_finite());
        assert!(finite, "genome {i}: non-finite trajectory");
        assert!(gap <= 1e-3, "genome {i}: anchor gap {gap}");
        assert!(speed <= 20.0, "genome {i}: body speed {speed}");
        // The torso's speed over the ground bounds the efficacy the wire accepts.
        let torso =
            t.x.windows(2)
                .zip(t.y.windows(2))
                .map(|(x, y)| (x[1] - x[0]).hypot(y[1] - y[0]) / config.dt)
                .fold(0.0, f64::max);
        assert!(
            torso <= sim_core::TORSO_TOP_SPEED,
            "genome {i}: torso speed over the ground {torso} m/s"
        );
    };
    // Two threads in the test only: sim-core itself never spawns any.
    std::thread::scope(|s| {
        let evens = s.spawn(|| (0..count).step_by(2).for_each(check));
        (1..count).step_by(2).for_each(check);
        evens.join().expect("even genomes");
    });
}

#[test]
fn hundred_random_genomes_no_nan_no_gaps_no_flying() {
    random_genomes_stay_sane(100);
}

#[test]
#[ignore = "heavy: 1,000 episodes of 10,000 steps (about 10 minutes on 2 cores)"]
fn thousand_random_genomes_no_nan_no_gaps_no_flying() {
    random_genomes_stay_sane(1000);
}

const CHILD_ENV: &str = "PRECOG_PHYSICS_DETERMINISM_OUT";
const DETERMINISM_STEPS: usize = 3_000;

fn determinism_genome() -> Genome {
    Genome::from_seed(Preset::Paper, Seed::root(7).label("determinism"))
}

fn trajectory_bytes(t: &Trajectory) -> Vec<u8> {
    let mut out = Vec::new();
    for i in 0..t.len() {
        for v in [t.x[i], t.y[i], t.z[i]] {
            out.extend_from_slice(&v.to_bits().to_le_bytes());
        }
        out.extend(t.touch[i].iter().map(|&s| s as u8));
    }
    out
}

fn determinism_run() -> Vec<u8> {
    let config = EpisodeConfig {
        steps: DETERMINISM_STEPS,
        ..Default::default()
    };
    trajectory_bytes(&episode::run(&determinism_genome(), &config).unwrap())
}

/// The child half of the determinism test: only does something when re-executed by it.
#[test]
fn determinism_child() {
    if let Ok(path) = std::env::var(CHILD_ENV) {
        std::fs::write(path, determinism_run()).unwrap();
    }
}

#[test]
fn same_genome_gives_byte_identical_trajectories_here_and_in_a_child_process() {
    let first = determinism_run();
    let second = determinism_run();
    assert_eq!(first.len(), DETERMINISM_STEPS * 28);
    assert!(first == second, "two runs in one process differ");

    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("trajectory.bin");
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "determinism_child", "--test-threads", "1"])
        .env(CHILD_ENV, &out)
        .status()
        .unwrap();
    assert!(status.success());
    let child = std::fs::read(&out).unwrap();
    assert!(child == first, "the child process's trajectory differs");
}

/// Drive joint `j` of the pinned rig (gravity off) toward `target` for two seconds and return the
/// angles it went through.
fn driven_angles(model: JointModel, j: usize, target: f64) -> Vec<f64> {
    let config = EpisodeConfig {
        joint_model: model,
        gravity: 0.0,
        ..Default::default()
    };
    let placement = Placement {
        lift: 3.0,
        pinned: true,
    };
    let mut sim = Simulation::with_placement(&zero(Preset::Paper), &config, placement).unwrap();
    sim.set_joint_target(j, target);
    (0..480)
        .map(|_| {
            sim.physics_step();
            sim.joint_angle(j)
        })
        .collect()
}

/// `angles` (each in (-pi, pi]) made continuous: a turn through +-pi keeps counting.
fn unwrapped(angles: &[f64]) -> Vec<f64> {
    let tau = std::f64::consts::TAU;
    let mut out: Vec<f64> = Vec::with_capacity(angles.len());
    for &a in angles {
        let next = match out.last() {
            Some(&prev) => {
                prev + (a - prev + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI
            }
            None => a,
        };
        out.push(next);
    }
    out
}

#[test]
fn every_joint_stops_at_its_limit_of_3_14159_rad() {
    let limit = sim_core::robot::JOINT_LIMIT;
    assert_eq!(sim_core::Robot::quadruped().joint_range, [-limit, limit]);
    // Multibody joints only: an impulse joint measures its angle on the circle, where a
    // +-3.14159 range leaves a gap of 5e-6 rad that a moving leg crosses within one step, so
    // Rapier cannot hold that limit on impulse joints (docs/physics.md).
    let model = JointModel::Multibody;
    for j in 0..8 {
        for side in [1.0, -1.0] {
            // A target past the limit: without the limit the joint would turn on to 4 rad.
            let angles = unwrapped(&driven_angles(model, j, side * 4.0));
            let last = angles[angles.len() - 1];
            assert!(
                (last - side * limit).abs() < 0.02,
                "{model:?} joint {j}: held at {last}, limit {}",
                side * limit
            );
            // The leg arrives at about 12 rad/s, 0.05 rad per step: the limit may be passed
            // by at most that one step's travel before it pushes the leg back.
            let furthest = angles.iter().map(|a| a * side).fold(f64::MIN, f64::max);
            assert!(
                furthest <= limit + 0.05,
                "{model:?} joint {j}: turned to {furthest} past the limit {limit}"
            );
        }
    }
}
