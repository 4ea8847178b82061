//! The genome: a controller's weight matrix for one of the two presets, validated on construction.

use std::fmt;
use std::str::FromStr;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::seed::Seed;

/// Which robot controller the genome drives (`docs/model.md`, "The controller").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The paper's text: 5 sensors fully connected to 8 motors, amplitude pi/2, all joints move.
    #[default]
    Paper,
    /// The authors' code: 8 x 5 matrix, hips only, hip motors feed each other, amplitude 1 rad.
    Original,
}

impl Preset {
    /// Rows of the weight matrix (source neurons).
    pub const fn rows(self) -> usize {
        match self {
            Preset::Paper => 5,
            Preset::Original => 8,
        }
    }

    /// Columns of the weight matrix (target neurons).
    pub const fn cols(self) -> usize {
        match self {
            Preset::Paper => 8,
            Preset::Original => 5,
        }
    }

    /// Target angle of a motor neuron at value 1, in radians.
    pub fn amplitude(self) -> f64 {
        match self {
            Preset::Paper => std::f64::consts::FRAC_PI_2,
            Preset::Original => 1.0,
        }
    }

    /// The preset's name as used in files and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Original => "original",
        }
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Preset {
    type Err = GenomeError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Preset::Paper),
            "original" => Ok(Preset::Original),
            other => Err(GenomeError::UnknownPreset(other.to_string())),
        }
    }
}

/// Why a genome was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenomeError {
    /// The preset name is not `paper` or `original`.
    #[error("unknown preset {0:?} (expected \"paper\" or \"original\")")]
    UnknownPreset(String),
    /// The matrix has the wrong number of rows for its preset.
    #[error("weights: preset {preset} needs {expected} rows, got {got}")]
    Rows {
        preset: Preset,
        expected: usize,
        got: usize,
    },
    /// One row has the wrong number of entries for its preset.
    #[error("weights[{row}]: preset {preset} needs {expected} columns, got {got}")]
    Cols {
        preset: Preset,
        row: usize,
        expected: usize,
        got: usize,
    },
    /// A weight is NaN, infinite or outside [-1, 1].
    #[error("weights[{row}][{col}] = {value}: every weight must be finite and in [-1, 1]")]
    Weight { row: usize, col: usize, value: f64 },
}

/// A validated weight matrix: `weights[source][target]`, shape fixed by the preset, every entry
/// finite and in [-1, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawGenome", into = "RawGenome")]
pub struct Genome {
    preset: Preset,
    weights: Vec<Vec<f64>>,
}

/// The genome as it stands in a file: `{"preset": "paper", "weights": [[...], ...]}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RawGenome {
    #[serde(default)]
    preset: Preset,
    weights: Vec<Vec<f64>>,
}

impl TryFrom<RawGenome> for Genome {
    type Error = GenomeError;

    fn try_from(raw: RawGenome) -> Result<Self, Self::Error> {
        Genome::new(raw.preset, raw.weights)
    }
}

impl From<Genome> for RawGenome {
    fn from(g: Genome) -> Self {
        RawGenome {
            preset: g.preset,
            weights: g.weights,
        }
    }
}

impl Genome {
    /// Validate a weight matrix for `preset`.
    pub fn new(preset: Preset, weights: Vec<Vec<f64>>) -> Result<Self, GenomeError> {
        if weights.len() != preset.rows() {
            return Err(GenomeError::Rows {
                preset,
                expected: preset.rows(),
                got: weights.len(),
            });
        }
        for (row, r) in weights.iter().enumerate() {
            if r.len() != preset.cols() {
                return Err(GenomeError::Cols {
                    preset,
                    row,
                    expected: preset.cols(),
                    got: r.len(),
                });
            }
            for (col, &value) in r.iter().enumerate() {
                if !value.is_finite() || !(-1.0..=1.0).contains(&value) {
                    return Err(GenomeError::Weight { row, col, value });
                }
            }
        }
        Ok(Genome { preset, weights })
    }

    /// A genome with every weight drawn uniformly from [-1, 1].
    pub fn random<R: Rng + ?Sized>(preset: Preset, rng: &mut R) -> Self {
        let weights = (0..preset.rows())
            .map(|_| {
                (0..preset.cols())
                    .map(|_| rng.random_range(-1.0..=1.0))
                    .collect()
            })
            .collect();
        Genome { preset, weights }
    }

    /// A random genome from a seed: the same seed always gives the same genome.
    pub fn from_seed(preset: Preset, seed: Seed) -> Self {
        Genome::random(preset, &mut seed.rng())
    }

    /// All weights zero: the robot holds every joint at angle 0.
    pub fn zeros(preset: Preset) -> Self {
        Genome {
            preset,
            weights: vec![vec![0.0; preset.cols()]; preset.rows()],
        }
    }

    /// The child of one-weight mutation: one entry, chosen uniformly, replaced by a new uniform
    /// draw from [-1, 1]. Returns the child and the (row, col) that changed.
    pub fn mutate<R: Rng + ?Sized>(&self, rng: &mut R) -> (Genome, (usize, usize)) {
        let row = rng.random_range(0..self.preset.rows());
        let col = rng.random_range(0..self.preset.cols());
        let mut child = self.clone();
        child.weights[row][col] = rng.random_range(-1.0..=1.0);
        (child, (row, col))
    }

    /// The preset this genome is shaped for.
    pub fn preset(&self) -> Preset {
        self.preset
    }

    /// The weight matrix, `weights()[source][target]`.
    pub fn weights(&self) -> &[Vec<f64>] {
        &self.weights
    }

    /// Weight from source neuron `row` to target neuron `col`.
    pub fn weight(&self, row: usize, col: usize) -> f64 {
        self.weights[row][col]
    }

    /// Row-major copy of the weights (for the wire format).
    pub fn flat(&self) -> Vec<f64> {
        self.weights.iter().flatten().copied().collect()
    }

    /// Rebuild from a row-major list of weights, validated like [`Genome::new`].
    pub fn from_flat(preset: Preset, flat: &[f64]) -> Result<Self, GenomeError> {
        if flat.len() != preset.rows() * preset.cols() {
            return Err(GenomeError::Rows {
                preset,
                expected: preset.rows(),
                got: flat.len() / preset.cols().max(1),
            });
        }
        Genome::new(
            preset,
            flat.chunks(preset.cols()).map(<[f64]>::to_vec).collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_per_preset() {
        assert_eq!(Genome::zeros(Preset::Paper).weights().len(), 5);
        assert_eq!(Genome::zeros(Preset::Paper).weights()[0].len(), 8);
        assert_eq!(Genome::zeros(Preset::Original).weights().len(), 8);
        assert_eq!(Genome::zeros(Preset::Original).weights()[0].len(), 5);
    }

    #[test]
    fn refuses_wrong_shape_and_bad_weights_naming_the_entry() {
        let err = Genome::new(Preset::Paper, vec![vec![0.0; 8]; 4]).unwrap_err();
        assert_eq!(
            err,
            GenomeError::Rows {
                preset: Preset::Paper,
                expected: 5,
                got: 4
            }
        );
        let mut w = vec![vec![0.0; 8]; 5];
        w[2] = vec![0.0; 7];
        assert!(matches!(
            Genome::new(Preset::Paper, w).unwrap_err(),
            GenomeError::Cols { row: 2, .. }
        ));
        for bad in [f64::NAN, f64::INFINITY, 1.5, -1.01] {
            let mut w = vec![vec![0.0; 5]; 8];
            w[6][3] = bad;
            let err = Genome::new(Preset::Original, w).unwrap_err();
            assert!(
                matches!(err, GenomeError::Weight { row: 6, col: 3, .. }),
                "{err}"
            );
            assert!(err.to_string().contains("weights[6][3]"));
        }
    }

    #[test]
    fn json_round_trip_and_validation() {
        let g = Genome::from_seed(Preset::Paper, Seed::root(1));
        let text = serde_json::to_string(&g).unwrap();
        assert!(text.starts_with("{\"preset\":\"paper\",\"weights\":[["));
        let back: Genome = serde_json::from_str(&text).unwrap();
        assert_eq!(back, g);
        let err = serde_json::from_str::<Genome>(r#"{"preset":"paper","weights":[[2.0]]}"#);
        assert!(err.unwrap_err().to_string().contains("5 rows"));
        let err = serde_json::from_str::<Genome>(r#"{"preset":"fancy","weights":[]}"#);
        assert!(err.is_err());
    }

    #[test]
    fn random_is_in_range_and_seeded() {
        let a = Genome::from_seed(Preset::Original, Seed::root(3));
        assert_eq!(a, Genome::from_seed(Preset::Original, Seed::root(3)));
        assert_ne!(a, Genome::from_seed(Preset::Original, Seed::root(4)));
        assert!(a.flat().iter().all(|w| (-1.0..=1.0).contains(w)));
    }

    #[test]
    fn mutation_changes_exactly_one_weight() {
        let g = Genome::from_seed(Preset::Paper, Seed::root(9));
        let mut rng = Seed::root(10).rng();
        for _ in 0..100 {
            let (child, (r, c)) = g.mutate(&mut rng);
            let changed: Vec<_> = (0..5)
                .flat_map(|i| (0..8).map(move |j| (i, j)))
                .filter(|&(i, j)| child.weight(i, j) != g.weight(i, j))
                .collect();
            assert!(changed.is_empty() || changed == vec![(r, c)]);
            assert!((-1.0..=1.0).contains(&child.weight(r, c)));
        }
    }

    #[test]
    fn flat_round_trip() {
        let g = Genome::from_seed(Preset::Original, Seed::root(5));
        assert_eq!(Genome::from_flat(Preset::Original, &g.flat()).unwrap(), g);
        assert!(Genome::from_flat(Preset::Original, &[0.0; 39]).is_err());
    }
}
