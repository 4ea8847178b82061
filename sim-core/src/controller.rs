//! The neural controller: sensor values in, joint target angles out (`SPEC.md`, "Controller").
//!
//! Updated once per step, after the physics step: the episode senses, calls [`Controller::think`],
//! and applies the returned targets to the joint motors before the next physics step.

use crate::genome::{Genome, Preset};
use crate::robot::{JOINTS, TOUCH_SENSORS};

/// What the robot senses after a physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Senses {
    /// +1 when that lower leg (back, front, left, right) touches anything, else -1.
    pub touch: [f64; TOUCH_SENSORS],
    /// The torso's x, metres.
    pub x: f64,
}

/// A controller bound to one genome, holding its motor neurons' current values.
#[derive(Debug, Clone)]
pub struct Controller {
    preset: Preset,
    /// `weights[source * cols + target]`, copied from the genome.
    weights: Vec<f64>,
    cols: usize,
    amplitude: f64,
    /// Current value of each motor neuron in joint order (back, front, left, right hip, then knees).
    motors: [f64; JOINTS],
}

impl Controller {
    /// A controller for `genome`, every motor neuron starting at 0 (all joints held at angle 0).
    pub fn new(genome: &Genome) -> Self {
        let preset = genome.preset();
        Controller {
            preset,
            weights: genome.flat(),
            cols: preset.cols(),
            amplitude: preset.amplitude(),
            motors: [0.0; JOINTS],
        }
    }

    /// The preset this controller implements.
    pub fn preset(&self) -> Preset {
        self.preset
    }

    /// Current motor neuron values in joint order, each in [-1, 1].
    pub fn motor_values(&self) -> [f64; JOINTS] {
        self.motors
    }

    /// Target angle of every joint for the current motor values, radians.
    pub fn targets(&self) -> [f64; JOINTS] {
        self.motors.map(|v| self.amplitude * v)
    }

    /// Update the motor neurons from `senses` and return the joints' new target angles.
    pub fn think(&mut self, senses: &Senses) -> [f64; JOINTS] {
        match self.preset {
            Preset::Paper => self.think_paper(senses),
            Preset::Original => self.think_original(senses),
        }
        self.targets()
    }

    /// `paper`: 5 sensor neurons (4 touch, x) fully connected to 8 motor neurons.
    fn think_paper(&mut self, senses: &Senses) {
        let sources = [
            senses.touch[0],
            senses.touch[1],
            senses.touch[2],
            senses.touch[3],
            senses.x,
        ];
        for target in 0..JOINTS {
            let mut sum = 0.0;
            for (source, value) in sources.iter().enumerate() {
                sum += self.weights[source * self.cols + target] * value;
            }
            self.motors[target] = sum.tanh();
        }
    }

    /// `original`: sources are 4 touch, x and hip motors 0..2; target column 0 is the position
    /// neuron (overwritten by its sensor, so ignored) and columns 1..=4 the hip motors, updated in
    /// order, each reading the values the others hold at that moment. The knees stay at 0.
    fn think_original(&mut self, senses: &Senses) {
        for hip in 0..4 {
            let target = hip + 1;
            let sources = [
                senses.touch[0],
                senses.touch[1],
                senses.touch[2],
                senses.touch[3],
                senses.x,
                self.motors[0],
                self.motors[1],
                self.motors[2],
            ];
            let mut sum = 0.0;
            for (source, value) in sources.iter().enumerate() {
                sum += self.weights[source * self.cols + target] * value;
            }
            self.motors[hip] = sum.tanh();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn senses(touch: [f64; 4], x: f64) -> Senses {
        Senses { touch, x }
    }

    #[test]
    fn zero_weights_hold_every_joint_at_zero() {
        for preset in [Preset::Paper, Preset::Original] {
            let mut c = Controller::new(&Genome::zeros(preset));
            let t = c.think(&senses([1.0, -1.0, 1.0, 1.0], 3.0));
            assert_eq!(t, [0.0; JOINTS]);
        }
    }

    #[test]
    fn paper_is_tanh_of_weighted_sum_times_half_pi() {
        let mut w = vec![vec![0.0; 8]; 5];
        w[0][3] = 0.5; // back touch -> right hip
        w[4][6] = -1.0; // x -> left knee
        let g = Genome::new(Preset::Paper, w).unwrap();
        let mut c = Controller::new(&g);
        let t = c.think(&senses([1.0, -1.0, -1.0, -1.0], 0.25));
        let half_pi = std::f64::consts::FRAC_PI_2;
        assert_eq!(t[3], half_pi * 0.5f64.tanh());
        assert_eq!(t[6], half_pi * (-0.25f64).tanh());
        assert!(
            t.iter()
                .enumerate()
                .all(|(j, &v)| j == 3 || j == 6 || v == 0.0)
        );
    }

    #[test]
    fn original_updates_hips_in_order_with_self_feedback_and_knees_fixed() {
        let mut w = vec![vec![0.0; 5]; 8];
        w[0][1] = 1.0; // back touch -> back hip (column 1)
        w[5][1] = 0.5; // back hip's own last value -> back hip
        w[5][2] = 1.0; // back hip (fresh this step) -> front hip (column 2)
        w[6][4] = 1.0; // front hip (fresh) -> right hip (column 4)
        w[4][0] = 1.0; // x -> position neuron: no effect
        let g = Genome::new(Preset::Original, w).unwrap();
        let mut c = Controller::new(&g);
        let s = senses([1.0, -1.0, -1.0, -1.0], 5.0);

        c.think(&s);
        let back1 = 1.0f64.tanh();
        let front1 = back1.tanh();
        let right1 = front1.tanh();
        assert_eq!(c.motor_values()[0], back1);
        assert_eq!(c.motor_values()[1], front1);
        assert_eq!(c.motor_values()[2], 0.0);
        assert_eq!(c.motor_values()[3], right1);
        assert_eq!(&c.motor_values()[4..], &[0.0; 4]);

        let t = c.think(&s);
        let back2 = (1.0 + 0.5 * back1).tanh();
        assert_eq!(c.motor_values()[0], back2);
        assert_eq!(c.motor_values()[1], back2.tanh());
        assert_eq!(t[0], back2, "amplitude 1 rad");
        assert_eq!(&t[4..], &[0.0; 4]);
    }
}
