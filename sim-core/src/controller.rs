//! The neural controller: sensor values in, joint target angles out (`docs/model.md`, "The controller").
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

    /// `original`, as pyrosim computes it. Source rows 0..3 are the touch sensors in the authors'
    /// order (right, left, front, back lower leg), row 4 the torso's x, rows 5..7 the back, front
    /// and left hip motors; target column 0 is the position neuron (overwritten by its sensor, so
    /// ignored) and columns 1..=4 the hip motors. The hips update in name order (back, front,
    /// left, right), so a later hip reads an earlier one's new value. Each starts from 0 and adds
    /// its synapses one by one in row order; a self-synapse adds `weight * partial sum`, so it
    /// scales what the rows before it summed and is no memory of the last step. The knees stay
    /// at 0.
    fn think_original(&mut self, senses: &Senses) {
        let sensors = [
            senses.touch[3],
            senses.touch[2],
            senses.touch[1],
            senses.touch[0],
            senses.x,
        ];
        for hip in 0..4 {
            let target = hip + 1;
            let mut sum = 0.0;
            for (source, value) in sensors.iter().enumerate() {
                sum += self.weights[source * self.cols + target] * value;
            }
            for (motor, &last) in self.motors[..3].iter().enumerate() {
                let source = sensors.len() + motor;
                let value = if motor == hip { sum } else { last };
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
    fn original_sums_in_synapse_order_with_self_synapse_scaling_the_partial_sum() {
        let mut w = vec![vec![0.0; 5]; 8];
        w[3][1] = 1.0; // row 3, the back lower leg's touch -> back hip (column 1)
        w[5][1] = 0.5; // back hip's self-synapse: scales the partial sum by 1.5
        w[5][2] = 1.0; // back hip (fresh this step) -> front hip (column 2)
        w[6][2] = -0.5; // front hip's self-synapse, after the back hip's row
        w[0][3] = 1.0; // row 0, the right lower leg's touch -> left hip (column 3)
        w[6][4] = 1.0; // front hip (fresh) -> right hip (column 4)
        w[4][0] = 1.0; // x -> position neuron: no effect
        let g = Genome::new(Preset::Original, w).unwrap();
        let mut c = Controller::new(&g);
        // Robot order: back touches, front, left and right do not.
        let s = senses([1.0, -1.0, -1.0, -1.0], 5.0);

        c.think(&s);
        let back = 1.5f64.tanh();
        let front = (back + -0.5 * back).tanh();
        let left = (-1.0f64).tanh();
        let right = front.tanh();
        assert_eq!(c.motor_values()[..4], [back, front, left, right]);
        assert_eq!(&c.motor_values()[4..], &[0.0; 4]);

        // No memory of the last step: the same senses give the same values.
        let t = c.think(&s);
        assert_eq!(c.motor_values()[..4], [back, front, left, right]);
        assert_eq!(t[0], back, "amplitude 1 rad");
        assert_eq!(&t[4..], &[0.0; 4]);
    }

    #[test]
    fn original_later_hip_reads_earlier_hips_new_value_and_later_hips_old_value() {
        let mut w = vec![vec![0.0; 5]; 8];
        w[4][1] = 1.0; // x -> back hip
        w[7][1] = 1.0; // left hip (not yet updated: last step's value) -> back hip
        w[4][3] = -1.0; // x -> left hip
        let g = Genome::new(Preset::Original, w).unwrap();
        let mut c = Controller::new(&g);
        let s = senses([-1.0; 4], 0.5);
        c.think(&s);
        let left1 = (-0.5f64).tanh();
        assert_eq!(c.motor_values()[0], 0.5f64.tanh());
        assert_eq!(c.motor_values()[2], left1);
        c.think(&s);
        assert_eq!(c.motor_values()[0], (0.5 + left1).tanh());
    }

    /// Replay a fixture recorded from the PyBullet peer (`tests/data/peer_neurons.py`): feed its
    /// sensor values step by step and compare every hip motor neuron with the peer's.
    fn replay_peer_fixture(text: &str) {
        let mut weights = Vec::new();
        let mut rows = Vec::new();
        for line in text.lines().filter(|l| !l.starts_with('#')) {
            let mut fields = line.split(',');
            let kind = fields.next().unwrap();
            let values: Vec<f64> = fields.map(|v| v.parse().unwrap()).collect();
            match kind {
                "w" => weights.push(values),
                "n" => rows.push(values),
                other => panic!("unknown fixture row {other:?}"),
            }
        }
        assert_eq!(rows.len(), 400);
        let mut c = Controller::new(&Genome::new(Preset::Original, weights).unwrap());
        for (step, n) in rows.iter().enumerate() {
            // The peer's sensors are right, left, front, back; precog's senses back, front, left,
            // right.
            let s = senses([n[3], n[2], n[1], n[0]], n[4]);
            let targets = c.think(&s);
            assert_eq!(
                c.motor_values()[..4],
                n[5..9],
                "step {step}: precog vs peer"
            );
            assert_eq!(targets[..4], n[5..9], "step {step}: amplitude 1 rad");
            assert_eq!(&targets[4..], &[0.0; 4]);
        }
    }

    #[test]
    fn original_matches_the_pybullet_peer_neuron_by_neuron_on_a_pinned_robot() {
        replay_peer_fixture(include_str!("../tests/data/neurons_seed3_pinned.csv"));
    }

    #[test]
    fn original_matches_the_pybullet_peer_neuron_by_neuron_on_a_free_robot() {
        replay_peer_fixture(include_str!("../tests/data/neurons_seed5_free.csv"));
    }
}
