//! One episode: the quadruped in a Rapier world, stepped with its controller, giving the torso's
//! path.
//!
//! Each step is: physics step, then sense (touch, torso x), think (controller), act (set the joint
//! motors' targets for the next physics step), as in the original code. The result is a pure
//! function of the genome and the [`EpisodeConfig`]: Rapier is built with `enhanced-determinism`,
//! nothing iterates a hash map and nothing reads a clock.

use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::controller::{Controller, Senses};
use crate::genome::Genome;
use crate::robot::{JOINTS, LINKS, Robot, TORSO, TOUCH_SENSORS};

/// How the robot's joints are modelled in Rapier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointModel {
    /// Impulse joints: each link a free body, joints solved as constraints. Faster per solver
    /// iteration, but under 30 N*m motors their anchors drift apart by millimetres unless given
    /// about 16 iterations (`docs/physics.md`).
    Impulse,
    /// Reduced-coordinate multibody rooted at the torso (like PyBullet's Featherstone bodies):
    /// anchors cannot drift apart. The default.
    #[default]
    Multibody,
}

/// Everything that fixes an episode's physics. `Default` is the model's values (`docs/model.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Training steps: efficacy is the torso's x at step `steps - 1` (10,000).
    pub steps: usize,
    /// Steps simulated, at least `steps`; `None` simulates exactly `steps`.
    pub horizon: Option<usize>,
    /// Physics time step, seconds (1/240).
    pub dt: f64,
    /// Gravity's z component, m/s^2 (-9.8).
    pub gravity: f64,
    /// Friction coefficient of every collider, combined by average (0.5, PyBullet's default).
    pub friction: f64,
    /// Restitution of every collider (0: no bounce).
    pub restitution: f64,
    /// Rapier solver iterations (substeps) per step.
    pub solver_iterations: usize,
    /// Velocity (PGS) iterations inside each substep (Rapier's `num_internal_pgs_iterations`).
    pub internal_iterations: usize,
    /// Warm-start impulse joints with last step's impulses (Rapier's `warmstart_joints`; no
    /// effect on multibody joints).
    pub warmstart_joints: bool,
    /// Impulse or multibody joints.
    pub joint_model: JointModel,
    /// Largest torque a joint motor applies, N*m (30).
    pub motor_max_torque: f64,
    /// Motor stiffness / damping: the joint speed asked per radian of error, 1/s (24, PyBullet's
    /// position gain 0.1 per 1/240 s step).
    pub motor_gain: f64,
    /// Motor damping (Rapier's acceleration-based units); large, so the motor is a stiff velocity
    /// servo toward `motor_gain * error` until it hits the torque cap.
    pub motor_damping: f64,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        EpisodeConfig {
            steps: 10_000,
            horizon: None,
            dt: 1.0 / 240.0,
            gravity: -9.8,
            friction: 0.5,
            restitution: 0.0,
            solver_iterations: 2,
            internal_iterations: 1,
            warmstart_joints: false,
            joint_model: JointModel::Multibody,
            motor_max_torque: 30.0,
            motor_gain: 24.0,
            motor_damping: 1.0e5,
        }
    }
}

/// Why an episode could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EpisodeError {
    /// A config field is out of its range.
    #[error("episode config: {field} = {value} is invalid: {reason}")]
    Config {
        /// The field's name, as in the serialized config.
        field: &'static str,
        /// The offending value, printed.
        value: String,
        /// What the field must be.
        reason: &'static str,
    },
    /// The simulation diverged (see [`Divergence`]).
    #[error("simulation diverged at step {}: {}", .0.step, .0.cause)]
    Diverged(Divergence),
}

/// Farthest any body's centre may be from the origin along any axis, metres, before the episode
/// counts as diverged. A robot walking 1,000 m in a 10,000-step (41.7 s) episode would average
/// 24 m/s; nothing the motors can do comes near it, while a body the solver has thrown away, or
/// one falling through the ground, passes it within seconds.
pub const BODY_BOUND: f64 = 1.0e3;

/// What made an episode diverge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DivergenceCause {
    /// A body's position is NaN or infinite.
    NonFinite,
    /// A body's centre is more than [`BODY_BOUND`] from the origin along some axis.
    OutOfBounds,
    /// Rapier quarantined a body or a joint (it found a non-finite value in its solver).
    Quarantined,
}

impl std::fmt::Display for DivergenceCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DivergenceCause::NonFinite => "a body's position is not finite",
            DivergenceCause::OutOfBounds => "a body is beyond the bound of 1000 m from the origin",
            DivergenceCause::Quarantined => "the physics engine quarantined a body",
        })
    }
}

/// Where and why an episode's physics diverged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Divergence {
    /// The first step whose state was out of bounds; the steps before it are the trajectory.
    pub step: usize,
    /// What was out of bounds.
    pub cause: DivergenceCause,
}

/// An episode as simulated: its path, and where it stopped if the physics diverged.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The path up to the end, or up to (not including) the step that diverged.
    pub trajectory: Trajectory,
    /// Why the episode stopped early, if it did.
    pub divergence: Option<Divergence>,
}

impl EpisodeConfig {
    /// Steps simulated: `horizon`, or `steps` when there is none.
    pub fn simulated_steps(&self) -> usize {
        self.horizon.unwrap_or(self.steps)
    }

    /// Check every field; the error names the first bad one and its value.
    pub fn validate(&self) -> Result<(), EpisodeError> {
        fn bad(field: &'static str, value: impl ToString, reason: &'static str) -> EpisodeError {
            EpisodeError::Config {
                field,
                value: value.to_string(),
                reason,
            }
        }
        if self.steps == 0 {
            return Err(bad("steps", self.steps, "must be at least 1"));
        }
        if let Some(h) = self.horizon
            && h < self.steps
        {
            return Err(bad("horizon", h, "must be at least steps"));
        }
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.1) {
            return Err(bad("dt", self.dt, "must be in (0, 0.1] seconds"));
        }
        if !(self.gravity.is_finite() && self.gravity.abs() <= 1000.0) {
            return Err(bad("gravity", self.gravity, "must be finite, |g| <= 1000"));
        }
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return Err(bad("friction", self.friction, "must be finite and >= 0"));
        }
        if !(self.restitution.is_finite() && (0.0..=1.0).contains(&self.restitution)) {
            return Err(bad("restitution", self.restitution, "must be in [0, 1]"));
        }
        if !(1..=64).contains(&self.solver_iterations) {
            return Err(bad(
                "solver_iterations",
                self.solver_iterations,
                "must be in 1..=64",
            ));
        }
        if !(1..=64).contains(&self.internal_iterations) {
            return Err(bad(
                "internal_iterations",
                self.internal_iterations,
                "must be in 1..=64",
            ));
        }
        if !(self.motor_max_torque.is_finite() && self.motor_max_torque > 0.0) {
            return Err(bad(
                "motor_max_torque",
                self.motor_max_torque,
                "must be finite and > 0",
            ));
        }
        if !(self.motor_gain.is_finite() && self.motor_gain > 0.0) {
            return Err(bad("motor_gain", self.motor_gain, "must be finite and > 0"));
        }
        if !(self.motor_damping.is_finite() && self.motor_damping > 0.0) {
            return Err(bad(
                "motor_damping",
                self.motor_damping,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// The torso's path and the touch sensors, one entry per simulated step t = 0..N-1 (recorded after
/// that step's physics).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Trajectory {
    /// Torso x per step, metres.
    pub x: Vec<f64>,
    /// Torso y per step, metres.
    pub y: Vec<f64>,
    /// Torso z per step, metres.
    pub z: Vec<f64>,
    /// Touch sensors (back, front, left, right lower leg) per step: +1 touching, -1 not.
    pub touch: Vec<[i8; TOUCH_SENSORS]>,
    /// Training steps: efficacy is read at step `steps - 1`.
    pub steps: usize,
}

impl Trajectory {
    /// Number of recorded steps.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when no step was recorded.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Task efficacy: the torso's x at the last training step (`steps - 1`), metres.
    pub fn efficacy(&self) -> f64 {
        let last = self.steps.min(self.len());
        if last == 0 {
            return 0.0;
        }
        self.x[last - 1]
    }
}

/// Where the robot starts, for tests and probes; episodes use the default.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Placement {
    /// Height added to the standing pose, metres (0: feet on the ground).
    pub lift: f64,
    /// Fix the torso in place (a test rig for the joints).
    pub pinned: bool,
}

/// Rapier handles of the robot's joints.
#[derive(Debug, Clone, Copy)]
enum JointHandles {
    Impulse([ImpulseJointHandle; JOINTS]),
    Multibody([MultibodyJointHandle; JOINTS]),
}

/// A running episode: the Rapier world, the robot's handles and its controller.
///
/// [`run`] is the usual way in; `Simulation` exposes single steps and diagnostics (joint angles,
/// anchor gaps, motor torques, body speeds) that cost nothing unless asked for.
pub struct Simulation {
    world: PhysicsWorld,
    links: [RigidBodyHandle; LINKS],
    colliders: [ColliderHandle; LINKS],
    ground: ColliderHandle,
    joints: JointHandles,
    touch_links: [usize; TOUCH_SENSORS],
    controller: Controller,
    stiffness: f32,
    damping: f32,
    /// Target last given to each motor (f32, as Rapier holds it).
    applied: [f32; JOINTS],
    touch: [i8; TOUCH_SENSORS],
    step: usize,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("step", &self.step)
            .field("torso", &self.torso_position())
            .field("touch", &self.touch)
            .finish_non_exhaustive()
    }
}

fn v3(a: [f64; 3]) -> Vector {
    Vector::new(a[0] as Real, a[1] as Real, a[2] as Real)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// An empty world with the episode's gravity, time step and solver settings.
fn world(config: &EpisodeConfig) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, config.gravity as Real);
    world.integration_parameters.dt = config.dt as Real;
    world.integration_parameters.num_solver_iterations = config.solver_iterations;
    world.integration_parameters.num_internal_pgs_iterations = config.internal_iterations;
    world.integration_parameters.warmstart_joints = config.warmstart_joints;
    // Friction also in the biased pass: without it a robot standing still creeps by
    // centimetres over an episode (docs/physics.md).
    world.integration_parameters.friction_in_bias_pass = true;
    world
}

/// The ground: a fixed half-space below z = 0, inserted before the robot.
fn insert_ground(
    world: &mut PhysicsWorld,
    config: &EpisodeConfig,
    groups: InteractionGroups,
) -> ColliderHandle {
    let ground_body = world.insert_body(RigidBodyBuilder::fixed());
    world.insert_collider(
        ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
            .friction(config.friction as Real)
            .restitution(config.restitution as Real)
            .collision_groups(groups),
        Some(ground_body),
    )
}

/// The robot's links as bodies with box colliders, in the robot's link order.
fn insert_links(
    world: &mut PhysicsWorld,
    robot: &Robot,
    config: &EpisodeConfig,
    placement: Placement,
    groups: InteractionGroups,
) -> [(RigidBodyHandle, ColliderHandle); LINKS] {
    let friction = config.friction as Real;
    let restitution = config.restitution as Real;
    std::array::from_fn(|i| {
        let link = &robot.links[i];
        let centre = [
            link.centre[0],
            link.centre[1],
            link.centre[2] + placement.lift,
        ];
        let builder = if i == TORSO && placement.pinned {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        };
        let body = builder.translation(v3(centre)).can_sleep(false);
        let collider = ColliderBuilder::cuboid(
            (link.size[0] / 2.0) as Real,
            (link.size[1] / 2.0) as Real,
            (link.size[2] / 2.0) as Real,
        )
        .mass(link.mass as Real)
        .friction(friction)
        .restitution(restitution)
        .collision_groups(groups);
        world.insert(body, collider)
    })
}

/// The robot's revolute joints with their limits and position motors, in joint order, as the
/// configured joint model.
fn insert_joints(
    world: &mut PhysicsWorld,
    robot: &Robot,
    config: &EpisodeConfig,
    links: &[(RigidBodyHandle, ColliderHandle); LINKS],
) -> JointHandles {
    let stiffness = (config.motor_gain * config.motor_damping) as Real;
    let damping = config.motor_damping as Real;
    let max_torque = config.motor_max_torque as Real;
    let limits = robot.joint_range.map(|a| a as Real);
    let make_joint = |j: usize| {
        let joint = &robot.joints[j];
        let parent = &robot.links[joint.parent];
        let child = &robot.links[joint.child];
        RevoluteJointBuilder::new(v3(joint.axis))
            .local_anchor1(v3(sub(joint.anchor, parent.centre)))
            .local_anchor2(v3(sub(joint.anchor, child.centre)))
            .contacts_enabled(false)
            .limits(limits)
            .motor_model(MotorModel::AccelerationBased)
            .motor_position(0.0, stiffness, damping)
            .motor_max_force(max_torque)
    };
    match config.joint_model {
        JointModel::Impulse => JointHandles::Impulse(std::array::from_fn(|j| {
            let joint = &robot.joints[j];
            world.insert_impulse_joint(links[joint.parent].0, links[joint.child].0, make_joint(j))
        })),
        JointModel::Multibody => {
            let mut handles = Vec::with_capacity(JOINTS);
            for j in 0..JOINTS {
                let joint = &robot.joints[j];
                let handle = world
                    .insert_multibody_joint(
                        links[joint.parent].0,
                        links[joint.child].0,
                        make_joint(j),
                    )
                    .expect("the quadruped is a tree, so every multibody joint is accepted");
                handles.push(handle);
            }
            JointHandles::Multibody(std::array::from_fn(|j| handles[j]))
        }
    }
}

impl Simulation {
    /// A new episode for `genome` with the robot standing on the ground.
    pub fn new(genome: &Genome, config: &EpisodeConfig) -> Result<Self, EpisodeError> {
        Simulation::with_placement(genome, config, Placement::default())
    }

    /// A new episode with the robot placed as `placement` says.
    pub fn with_placement(
        genome: &Genome,
        config: &EpisodeConfig,
        placement: Placement,
    ) -> Result<Self, EpisodeError> {
        config.validate()?;
        if !placement.lift.is_finite() {
            return Err(EpisodeError::Config {
                field: "lift",
                value: placement.lift.to_string(),
                reason: "must be finite",
            });
        }
        let robot = Robot::quadruped();
        let mut world = world(config);
        // The robot's links collide with the ground only (PyBullet's loadURDF default: no
        // self-collision); the ground collides with the robot.
        let robot_groups =
            InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, Default::default());
        let ground_groups =
            InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, Default::default());
        let ground = insert_ground(&mut world, config, ground_groups);
        let links = insert_links(&mut world, &robot, config, placement, robot_groups);
        let stiffness = (config.motor_gain * config.motor_damping) as Real;
        let damping = config.motor_damping as Real;
        let joints = insert_joints(&mut world, &robot, config, &links);

        Ok(Simulation {
            world,
            links: links.map(|(b, _)| b),
            colliders: links.map(|(_, c)| c),
            ground,
            joints,
            touch_links: robot.touch_links,
            controller: Controller::new(genome),
            stiffness,
            damping,
            applied: [0.0; JOINTS],
            touch: [-1; TOUCH_SENSORS],
            step: 0,
        })
    }

    /// One full step: physics, then sense, think and act.
    pub fn step(&mut self) {
        self.physics_step();
        let targets = self.think();
        self.act(&targets);
    }

    /// Only the physics step and the touch sensors, leaving the motor targets as they are.
    pub fn physics_step(&mut self) {
        self.advance();
        self.read_touch();
    }

    /// Rapier's step alone (no sensing), for profiling the stages of [`Simulation::step`].
    pub fn advance(&mut self) {
        self.world.step();
        self.step += 1;
    }

    /// Read the touch sensors from the contacts of the last physics step.
    ///
    /// A lower leg touches the ground when one of its contact points lies at zero or negative
    /// distance. Rapier also keeps speculative points up to its prediction distance (2 cm) apart,
    /// and counts them as "active" contacts; those are not touches (docs/physics.md, "Touch").
    pub fn read_touch(&mut self) {
        for (k, &link) in self.touch_links.iter().enumerate() {
            let touching = self
                .world
                .narrow_phase
                .contact_pair(self.colliders[link], self.ground)
                .is_some_and(|pair| {
                    pair.manifolds()
                        .iter()
                        .any(|m| m.points.iter().any(|p| p.dist <= 0.0))
                });
            self.touch[k] = if touching { 1 } else { -1 };
        }
    }

    /// Sense (touch as last read, torso x) and update the controller: the joints' new targets.
    pub fn think(&mut self) -> [f64; JOINTS] {
        let x = f64::from(self.world.bodies[self.links[TORSO]].translation().x);
        let senses = Senses {
            touch: self.touch.map(f64::from),
            x,
        };
        self.controller.think(&senses)
    }

    /// Give every joint its new target (hips 0..4, knees 4..8), radians.
    pub fn act(&mut self, targets: &[f64; JOINTS]) {
        for (j, target) in targets.iter().enumerate() {
            self.set_joint_target(j, *target);
        }
    }

    /// Give joint `j` (hips 0..4, knees 4..8) a new target angle, radians.
    pub fn set_joint_target(&mut self, j: usize, target: f64) {
        let target = target as Real;
        // Touching a joint makes Rapier rebuild its constraint assembly: skip unchanged targets.
        if target.to_bits() == self.applied[j].to_bits() {
            return;
        }
        self.applied[j] = target;
        let (k, d) = (self.stiffness, self.damping);
        match &self.joints {
            JointHandles::Impulse(h) => {
                if let Some(joint) = self.world.impulse_joints.get_mut(h[j], false) {
                    joint.data.set_motor_position(JointAxis::AngX, target, k, d);
                }
            }
            JointHandles::Multibody(h) => {
                if let Some((mb, link)) = self.world.multibody_joints.get_mut(h[j])
                    && let Some(link) = mb.link_mut(link)
                {
                    link.joint
                        .data
                        .set_motor_position(JointAxis::AngX, target, k, d);
                }
            }
        }
    }

    /// Steps taken so far.
    pub fn steps_taken(&self) -> usize {
        self.step
    }

    /// The torso's centre, metres.
    pub fn torso_position(&self) -> [f64; 3] {
        self.link_position(TORSO)
    }

    /// Centre of link `i` (see [`Robot::links`]), metres.
    pub fn link_position(&self, i: usize) -> [f64; 3] {
        let t = self.world.bodies[self.links[i]].translation();
        [f64::from(t.x), f64::from(t.y), f64::from(t.z)]
    }

    /// Touch sensors read after the last physics step: +1 touching, -1 not.
    pub fn touch(&self) -> [i8; TOUCH_SENSORS] {
        self.touch
    }

    /// The controller's current joint targets, radians.
    pub fn targets(&self) -> [f64; JOINTS] {
        self.controller.targets()
    }

    /// Linear speed of link `i`'s centre of mass, m/s.
    pub fn link_speed(&self, i: usize) -> f64 {
        let body = &self.world.bodies[self.links[i]];
        f64::from(body.linvel().length())
    }

    /// Angular speed of link `i`, rad/s.
    pub fn link_angular_speed(&self, i: usize) -> f64 {
        f64::from(self.world.bodies[self.links[i]].angvel().length())
    }

    fn joint_data(&self, j: usize) -> Option<&GenericJoint> {
        match &self.joints {
            JointHandles::Impulse(h) => self.world.impulse_joints.get(h[j]).map(|jt| &jt.data),
            JointHandles::Multibody(h) => {
                let (mb, link) = self.world.multibody_joints.get(h[j])?;
                mb.link(link).map(|l| &l.joint.data)
            }
        }
    }

    fn joint_bodies(&self, j: usize) -> (RigidBodyHandle, RigidBodyHandle) {
        let joint = &Robot::quadruped().joints[j];
        (self.links[joint.parent], self.links[joint.child])
    }

    /// Angle of joint `j`: the child's rotation about the axis relative to the parent, radians.
    pub fn joint_angle(&self, j: usize) -> f64 {
        let (b1, b2) = self.joint_bodies(j);
        let Some(data) = self.joint_data(j) else {
            return f64::NAN;
        };
        let r1 = self.world.bodies[b1].rotation() * data.local_frame1.rotation;
        let r2 = self.world.bodies[b2].rotation() * data.local_frame2.rotation;
        let err = r1.inverse() * r2;
        let half = f64::from(err.x.clamp(-1.0, 1.0)).asin();
        if r1.dot(r2) < 0.0 {
            -2.0 * half
        } else {
            2.0 * half
        }
    }

    /// Distance between joint `j`'s anchor as seen from its parent and from its child, metres
    /// (0 for a perfect joint).
    pub fn anchor_gap(&self, j: usize) -> f64 {
        let (b1, b2) = self.joint_bodies(j);
        let Some(data) = self.joint_data(j) else {
            return f64::NAN;
        };
        let a1 = self.world.bodies[b1]
            .position()
            .transform_point(data.local_frame1.translation);
        let a2 = self.world.bodies[b2]
            .position()
            .transform_point(data.local_frame2.translation);
        f64::from((a1 - a2).length())
    }

    /// Torque joint `j`'s motor applied in the last solver substep, N*m (impulse joints only;
    /// `None` for multibody joints, whose motor impulses Rapier does not report).
    pub fn motor_torque(&self, j: usize) -> Option<f64> {
        match &self.joints {
            JointHandles::Impulse(h) => {
                let joint = self.world.impulse_joints.get(h[j])?;
                let impulse = joint.data.motors[JointAxis::AngX as usize].impulse;
                let params = &self.world.integration_parameters;
                let substep = params.dt / params.num_solver_iterations as Real;
                Some(f64::from(impulse / substep))
            }
            JointHandles::Multibody(_) => None,
        }
    }

    /// Turn on Rapier's per-stage timers (they only measure when rapier3d's `profiler` feature
    /// is on: sim-core's `profile` feature).
    pub fn enable_counters(&mut self) {
        self.world.physics_pipeline.counters.enable();
    }

    /// Rapier's counters for the last physics step (zero unless enabled).
    pub fn counters(&self) -> &rapier3d::counters::Counters {
        &self.world.physics_pipeline.counters
    }

    /// Orientation of link `i` as a unit quaternion `[w, x, y, z]` (identity in the standing pose).
    pub fn link_rotation(&self, i: usize) -> [f64; 4] {
        let q = self.world.bodies[self.links[i]].rotation();
        [q.w, q.x, q.y, q.z].map(f64::from)
    }

    /// The controller's motor neuron values in joint order, each in [-1, 1].
    pub fn motor_values(&self) -> [f64; JOINTS] {
        self.controller.motor_values()
    }
}

/// Run an episode of `config.simulated_steps()` steps and return the torso's path; a diverged
/// episode is an error.
pub fn run(genome: &Genome, config: &EpisodeConfig) -> Result<Trajectory, EpisodeError> {
    run_observed(genome, config, &mut |_: &Simulation| {})
}

/// [`run`], calling `observe` after every step (for diagnostics; the closure is inlined away when
/// empty).
pub fn run_observed<F: FnMut(&Simulation)>(
    genome: &Genome,
    config: &EpisodeConfig,
    observe: &mut F,
) -> Result<Trajectory, EpisodeError> {
    let episode = simulate_observed(genome, config, observe)?;
    match episode.divergence {
        Some(d) => Err(EpisodeError::Diverged(d)),
        None => Ok(episode.trajectory),
    }
}

/// Run an episode, stopping at the first step whose state diverged (a body's position not
/// finite or beyond [`BODY_BOUND`], or a body quarantined by Rapier): the [`Episode`] holds the
/// path up to there. Errors only on a bad config.
pub fn simulate(genome: &Genome, config: &EpisodeConfig) -> Result<Episode, EpisodeError> {
    simulate_observed(genome, config, &mut |_: &Simulation| {})
}

/// The state of step `step` is out of bounds: why, if it is.
fn divergence(sim: &Simulation, step: usize) -> Option<Divergence> {
    let mut cause = None;
    for i in 0..LINKS {
        let p = sim.link_position(i);
        if p.iter().any(|c| !c.is_finite()) {
            cause = Some(DivergenceCause::NonFinite);
            break;
        }
        if p.iter().any(|c| c.abs() > BODY_BOUND) {
            cause = Some(DivergenceCause::OutOfBounds);
        }
    }
    if cause.is_none() && !sim.world.quarantine().is_empty() {
        cause = Some(DivergenceCause::Quarantined);
    }
    cause.map(|cause| Divergence { step, cause })
}

/// [`simulate`], calling `observe` after every step that did not diverge.
pub fn simulate_observed<F: FnMut(&Simulation)>(
    genome: &Genome,
    config: &EpisodeConfig,
    observe: &mut F,
) -> Result<Episode, EpisodeError> {
    let mut sim = Simulation::new(genome, config)?;
    let n = config.simulated_steps();
    let mut trajectory = Trajectory {
        x: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        z: Vec::with_capacity(n),
        touch: Vec::with_capacity(n),
        steps: config.steps,
    };
    for step in 0..n {
        sim.step();
        if let Some(d) = divergence(&sim, step) {
            return Ok(Episode {
                trajectory,
                divergence: Some(d),
            });
        }
        let [x, y, z] = sim.torso_position();
        trajectory.x.push(x);
        trajectory.y.push(y);
        trajectory.z.push(z);
        trajectory.touch.push(sim.touch());
        observe(&sim);
    }
    Ok(Episode {
        trajectory,
        divergence: None,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::genome::Preset;

    #[test]
    fn config_validation_names_the_field() {
        assert!(EpisodeConfig::default().validate().is_ok());
        let cases: Vec<(EpisodeConfig, &str)> = vec![
            (
                EpisodeConfig {
                    steps: 0,
                    ..Default::default()
                },
                "steps",
            ),
            (
                EpisodeConfig {
                    steps: 10,
                    horizon: Some(5),
                    ..Default::default()
                },
                "horizon",
            ),
            (
                EpisodeConfig {
                    dt: f64::NAN,
                    ..Default::default()
                },
                "dt",
            ),
            (
                EpisodeConfig {
                    friction: -1.0,
                    ..Default::default()
                },
                "friction",
            ),
            (
                EpisodeConfig {
                    solver_iterations: 0,
                    ..Default::default()
                },
                "solver_iterations",
            ),
            (
                EpisodeConfig {
                    internal_iterations: 0,
                    ..Default::default()
                },
                "internal_iterations",
            ),
            (
                EpisodeConfig {
                    motor_max_torque: 0.0,
                    ..Default::default()
                },
                "motor_max_torque",
            ),
        ];
        for (config, field) in cases {
            let err = config.validate().unwrap_err();
            assert!(err.to_string().contains(field), "{err}");
            assert!(run(&Genome::zeros(Preset::Paper), &config).is_err());
        }
    }

    /// Motors a billion billion billion times too strong: real Rapier explosions within a few
    /// steps for most random genomes (and not for all).
    pub(crate) fn exploding(steps: usize) -> EpisodeConfig {
        EpisodeConfig {
            steps,
            motor_max_torque: 1e30,
            motor_gain: 1e6,
            ..Default::default()
        }
    }

    #[test]
    fn an_exploding_episode_stops_where_it_diverged() {
        let g = Genome::from_seed(Preset::Paper, crate::Seed::root(2));
        let e = simulate(&g, &exploding(60)).unwrap();
        let d = e.divergence.expect("these motors throw the robot away");
        assert!(d.step < 60);
        assert_eq!(d.cause, DivergenceCause::OutOfBounds);
        assert_eq!(e.trajectory.len(), d.step);
        assert!(e.trajectory.x.iter().all(|v| v.is_finite()));
        let err = run(&g, &exploding(60)).unwrap_err();
        assert_eq!(err, EpisodeError::Diverged(d));
        assert!(
            err.to_string().contains("beyond the bound of 1000 m"),
            "{err}"
        );
        // The default physics keeps the same robot within bounds.
        let calm = simulate(
            &g,
            &EpisodeConfig {
                steps: 60,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(calm.divergence, None);
        assert_eq!(calm.trajectory.len(), 60);
    }

    #[test]
    fn config_round_trips_and_refuses_unknown_fields() {
        let c = EpisodeConfig {
            horizon: Some(12_000),
            ..Default::default()
        };
        let text = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<EpisodeConfig>(&text).unwrap(), c);
        assert!(serde_json::from_str::<EpisodeConfig>(r#"{"stepz": 3}"#).is_err());
        let partial: EpisodeConfig = serde_json::from_str(r#"{"steps": 3}"#).unwrap();
        assert_eq!(partial.steps, 3);
        assert_eq!(partial.dt, 1.0 / 240.0);
    }

    #[test]
    fn horizon_extends_the_trajectory_but_not_the_efficacy() {
        let g = Genome::from_seed(Preset::Paper, crate::Seed::root(1));
        let short = run(
            &g,
            &EpisodeConfig {
                steps: 200,
                ..Default::default()
            },
        )
        .unwrap();
        let long = run(
            &g,
            &EpisodeConfig {
                steps: 200,
                horizon: Some(300),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(short.len(), 200);
        assert_eq!(long.len(), 300);
        assert_eq!(short.x[..], long.x[..200]);
        assert_eq!(short.efficacy(), long.efficacy());
        assert_eq!(long.efficacy(), long.x[199]);
    }
}
