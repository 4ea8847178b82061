//! The PRECOG quadruped as plain data: its links, joints and sensors (`docs/model.md`, "The robot").
//!
//! The body is the same for both presets. Nothing here knows about Rapier; `episode` turns this
//! description into a physics world.

/// Number of links: torso, four upper legs, four lower legs.
pub const LINKS: usize = 9;
/// Number of revolute joints: four hips then four knees.
pub const JOINTS: usize = 8;
/// Number of touch sensors, one per lower leg.
pub const TOUCH_SENSORS: usize = 4;

/// The angle limit of every joint, radians: the authors' URDF gives `lower="-3.14159"
/// upper="3.14159"` on each joint (not exactly pi).
#[allow(clippy::approx_constant)] // deliberately the URDF's rounded value, 2.65e-6 short of pi
pub const JOINT_LIMIT: f64 = 3.14159;

/// Index of the torso in [`Robot::links`].
pub const TORSO: usize = 0;

/// The four legs, in the order used everywhere (joints, sensors, motor neurons).
pub const LEG_NAMES: [&str; 4] = ["back", "front", "left", "right"];

/// One rigid link: a solid box of uniform density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// Human-readable name, e.g. `"front upper leg"`.
    pub name: &'static str,
    /// Centre of the box in the standing pose, metres.
    pub centre: [f64; 3],
    /// Full edge lengths of the box along x, y, z, metres.
    pub size: [f64; 3],
    /// Mass in kg; the inertia is the solid box's own.
    pub mass: f64,
}

/// One revolute joint between a parent and a child link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// Human-readable name, e.g. `"back hip"`.
    pub name: &'static str,
    /// Index of the parent link in [`Robot::links`].
    pub parent: usize,
    /// Index of the child link in [`Robot::links`].
    pub child: usize,
    /// The joint's anchor in world coordinates in the standing pose.
    pub anchor: [f64; 3],
    /// The hinge axis in world coordinates in the standing pose, normalised.
    pub axis: [f64; 3],
}

/// The whole body: links, joints and which links carry touch sensors.
///
/// Order is fixed and meaningful: joints are back, front, left, right hip, then back, front, left,
/// right knee (the controller's motor neurons follow it); touch sensors are the back, front, left,
/// right lower legs.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// The links; index 0 is the torso.
    pub links: [Link; LINKS],
    /// The joints: hips 0..4 then knees 4..8.
    pub joints: [Joint; JOINTS],
    /// Link index of each touch sensor's lower leg.
    pub touch_links: [usize; TOUCH_SENSORS],
    /// Lower and upper angle limits of every joint, radians (the authors' URDF: +-3.14159).
    pub joint_range: [f64; 2],
    /// Largest torque a joint motor may apply, N*m.
    pub max_motor_torque: f64,
}

impl Default for Robot {
    fn default() -> Self {
        Robot::quadruped()
    }
}

impl Robot {
    /// The PRECOG quadruped of `docs/model.md`, standing with its lower legs' feet at z = 0.
    pub fn quadruped() -> Self {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // Hip axes: the original's (1, 0, 1) for front/back and (0, 1, 1) for left/right, normalised.
        let axis_fb = [s, 0.0, s];
        let axis_lr = [0.0, s, s];
        let link = |name, centre, size| Link {
            name,
            centre,
            size,
            mass: 1.0,
        };
        let links = [
            link("torso", [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]),
            link("back upper leg", [0.0, -1.0, 1.0], [0.2, 1.0, 0.2]),
            link("front upper leg", [0.0, 1.0, 1.0], [0.2, 1.0, 0.2]),
            link("left upper leg", [-1.0, 0.0, 1.0], [1.0, 0.2, 0.2]),
            link("right upper leg", [1.0, 0.0, 1.0], [1.0, 0.2, 0.2]),
            link("back lower leg", [0.0, -1.5, 0.5], [0.2, 0.2, 1.0]),
            link("front lower leg", [0.0, 1.5, 0.5], [0.2, 0.2, 1.0]),
            link("left lower leg", [-1.5, 0.0, 0.5], [0.2, 0.2, 1.0]),
            link("right lower leg", [1.5, 0.0, 0.5], [0.2, 0.2, 1.0]),
        ];
        let joint = |name, parent, child, anchor, axis| Joint {
            name,
            parent,
            child,
            anchor,
            axis,
        };
        let joints = [
            joint("back hip", TORSO, 1, [0.0, -0.5, 1.0], axis_fb),
            joint("front hip", TORSO, 2, [0.0, 0.5, 1.0], axis_fb),
            joint("left hip", TORSO, 3, [-0.5, 0.0, 1.0], axis_lr),
            joint("right hip", TORSO, 4, [0.5, 0.0, 1.0], axis_lr),
            joint("back knee", 1, 5, [0.0, -1.5, 1.0], axis_fb),
            joint("front knee", 2, 6, [0.0, 1.5, 1.0], axis_fb),
            joint("left knee", 3, 7, [-1.5, 0.0, 1.0], axis_lr),
            joint("right knee", 4, 8, [1.5, 0.0, 1.0], axis_lr),
        ];
        Robot {
            links,
            joints,
            touch_links: [5, 6, 7, 8],
            joint_range: [-JOINT_LIMIT, JOINT_LIMIT],
            max_motor_torque: 30.0,
        }
    }

    /// Total mass of the robot, kg.
    pub fn mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }

    /// The lowest point of any link in the standing pose (0 for the quadruped: its feet).
    pub fn lowest_point(&self) -> f64 {
        self.links
            .iter()
            .map(|l| l.centre[2] - l.size[2] / 2.0)
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn norm(v: [f64; 3]) -> f64 {
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    }

    #[test]
    fn feet_on_the_ground_and_axes_normalised() {
        let r = Robot::quadruped();
        assert_eq!(r.lowest_point(), 0.0);
        assert_eq!(r.mass(), 9.0);
        for j in &r.joints {
            assert!((norm(j.axis) - 1.0).abs() < 1e-12, "{}", j.name);
        }
        for &l in &r.touch_links {
            assert!(r.links[l].name.ends_with("lower leg"));
            assert_eq!(r.links[l].centre[2] - r.links[l].size[2] / 2.0, 0.0);
        }
    }

    #[test]
    fn every_anchor_lies_on_both_of_its_links() {
        // A joint anchor sits on the surface (or edge) of both boxes it connects.
        let r = Robot::quadruped();
        for j in &r.joints {
            for &l in &[j.parent, j.child] {
                let link = &r.links[l];
                let inside = (0..3)
                    .all(|k| (j.anchor[k] - link.centre[k]).abs() <= link.size[k] / 2.0 + 1e-12);
                assert!(inside, "{} not on {}", j.name, link.name);
            }
        }
    }
}
