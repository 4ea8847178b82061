//! The rows of a trial's files, as the coordinator writes them and the report reads them: one
//! type per file, its CSV or JSON shape derived from it, floats by the policy of [`crate::float`].

use serde::{Deserialize, Serialize};
use sim_core::Genome;
use sim_core::Trajectory;
use sim_core::regression::Fit;

use crate::float;
use crate::hall_of_fame::HallOfFame;
use crate::logbook::LogbookRow;

/// Header of `evaluations.csv` and `front.csv`.
pub const EVALUATIONS_HEADER: &str = "id,parent_id,generation,age,efficacy,predictability,r2_x,r2_y,eq_x,eq_y,complexity_x,length_x,complexity_y,length_y,holdout_predictability,diverged";
/// Header of `timings.csv`.
pub const TIMINGS_HEADER: &str = "id,worker,sim_seconds,regression_seconds";
/// Header of `generations.csv`.
pub const GENERATIONS_HEADER: &str = "generation,id,efficacy,predictability,age";
/// Header of `trajectories/<id>.csv`.
pub const TRAJECTORY_HEADER: &str = "step,x,y,z";
/// Header of `predicted/<id>.csv`.
pub const PREDICTED_HEADER: &str = "step,x,y";

/// The fitted equations of one robot as the results keep them (no per-step predictions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// Mean of the two R^2.
    #[serde(with = "float::json")]
    pub predictability: f64,
    /// R^2 of x(t).
    #[serde(with = "float::json")]
    pub r2_x: f64,
    /// R^2 of y(t).
    #[serde(with = "float::json")]
    pub r2_y: f64,
    /// Equation for x(t), infix.
    pub eq_x: String,
    /// Equation for y(t), infix.
    pub eq_y: String,
    /// Complexity of the x equation.
    pub complexity_x: u32,
    /// Pre-order length of the x equation.
    pub length_x: u32,
    /// Complexity of the y equation.
    pub complexity_y: u32,
    /// Pre-order length of the y equation.
    pub length_y: u32,
    /// Mean R^2 on the steps after the training steps (runs with a `horizon` only).
    #[serde(default, with = "float::json::option")]
    pub holdout_predictability: Option<f64>,
}

impl FitSummary {
    /// The scores of a robot whose episode diverged before anything could be fitted: both R^2
    /// and the predictability `-inf` (as for a fit that is not finite), no equations.
    /// `holdout` says whether the run scores holdout steps (its holdout predictability is then
    /// `-inf` too).
    pub fn diverged(holdout: bool) -> Self {
        FitSummary {
            predictability: f64::NEG_INFINITY,
            r2_x: f64::NEG_INFINITY,
            r2_y: f64::NEG_INFINITY,
            eq_x: String::new(),
            eq_y: String::new(),
            complexity_x: 0,
            length_x: 0,
            complexity_y: 0,
            length_y: 0,
            holdout_predictability: holdout.then_some(f64::NEG_INFINITY),
        }
    }
}

impl From<&Fit> for FitSummary {
    fn from(f: &Fit) -> Self {
        FitSummary {
            predictability: f.predictability,
            r2_x: f.r2_x,
            r2_y: f.r2_y,
            eq_x: f.x.infix.clone(),
            eq_y: f.y.infix.clone(),
            complexity_x: f.x.complexity,
            length_x: f.x.length,
            complexity_y: f.y.complexity,
            length_y: f.y.length,
            holdout_predictability: f.holdout_predictability,
        }
    }
}

/// One evaluated robot: a row of `evaluations.csv` (and of `front.csv`).
///
/// Its JSON shape (in checkpoints) nests the fit; its CSV row has one cell per field of the fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluationRow {
    /// Robot id.
    pub id: u64,
    /// Parent id; `None` for a random individual.
    pub parent_id: Option<u64>,
    /// The generation it was born in (0 = initial population).
    pub generation: u32,
    /// Its age at birth.
    pub age: u32,
    /// Task efficacy.
    #[serde(with = "float::json")]
    pub efficacy: f64,
    /// The fit, when regression ran (PRECOG); for a diverged PRECOG robot
    /// [`FitSummary::diverged`].
    pub fit: Option<FitSummary>,
    /// Its episode's physics diverged: efficacy is `-inf`, and so is its predictability where
    /// the method fits (false in runs written before the column existed).
    #[serde(default)]
    pub diverged: bool,
}

impl EvaluationRow {
    /// Predictability, where fitted.
    pub fn predictability(&self) -> Option<f64> {
        self.fit.as_ref().map(|f| f.predictability)
    }

    /// The fitted x(t), infix.
    pub fn eq_x(&self) -> Option<&str> {
        self.fit.as_ref().map(|f| f.eq_x.as_str())
    }

    /// The fitted y(t), infix.
    pub fn eq_y(&self) -> Option<&str> {
        self.fit.as_ref().map(|f| f.eq_y.as_str())
    }
}

/// The flat cells of an [`EvaluationRow`]: one row of `evaluations.csv`, in the column order of
/// [`EVALUATIONS_HEADER`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct EvaluationCells {
    id: u64,
    parent_id: Option<u64>,
    generation: u32,
    #[serde(default)]
    age: u32,
    #[serde(serialize_with = "float::cell::serialize")]
    efficacy: f64,
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    predictability: Option<f64>,
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    r2_x: Option<f64>,
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    r2_y: Option<f64>,
    #[serde(default)]
    eq_x: Option<String>,
    #[serde(default)]
    eq_y: Option<String>,
    #[serde(default)]
    complexity_x: Option<u32>,
    #[serde(default)]
    length_x: Option<u32>,
    #[serde(default)]
    complexity_y: Option<u32>,
    #[serde(default)]
    length_y: Option<u32>,
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    holdout_predictability: Option<f64>,
    #[serde(default)]
    diverged: bool,
}

impl From<EvaluationRow> for EvaluationCells {
    fn from(r: EvaluationRow) -> Self {
        // A diverged robot has no equations: their cells stay empty.
        let f = r.fit;
        let eq = f.as_ref().filter(|_| !r.diverged);
        EvaluationCells {
            id: r.id,
            parent_id: r.parent_id,
            generation: r.generation,
            age: r.age,
            efficacy: r.efficacy,
            predictability: f.as_ref().map(|f| f.predictability),
            r2_x: f.as_ref().map(|f| f.r2_x),
            r2_y: f.as_ref().map(|f| f.r2_y),
            complexity_x: eq.map(|f| f.complexity_x),
            length_x: eq.map(|f| f.length_x),
            complexity_y: eq.map(|f| f.complexity_y),
            length_y: eq.map(|f| f.length_y),
            eq_x: eq.map(|f| f.eq_x.clone()),
            eq_y: eq.map(|f| f.eq_y.clone()),
            holdout_predictability: f.and_then(|f| f.holdout_predictability),
            diverged: r.diverged,
        }
    }
}

impl TryFrom<EvaluationCells> for EvaluationRow {
    type Error = String;

    fn try_from(c: EvaluationCells) -> Result<Self, String> {
        let fit = match c.predictability {
            None => None,
            Some(predictability) => {
                let diverged = c.diverged;
                let need = |v: Option<u32>, name: &str| match v {
                    Some(v) => Ok(v),
                    None if diverged => Ok(0),
                    None => Err(format!("robot {}: predictability without {name}", c.id)),
                };
                let needf = |v: Option<f64>, name: &str| {
                    v.ok_or_else(|| format!("robot {}: predictability without {name}", c.id))
                };
                Some(FitSummary {
                    predictability,
                    r2_x: needf(c.r2_x, "r2_x")?,
                    r2_y: needf(c.r2_y, "r2_y")?,
                    eq_x: c.eq_x.clone().unwrap_or_default(),
                    eq_y: c.eq_y.clone().unwrap_or_default(),
                    complexity_x: need(c.complexity_x, "complexity_x")?,
                    length_x: need(c.length_x, "length_x")?,
                    complexity_y: need(c.complexity_y, "complexity_y")?,
                    length_y: need(c.length_y, "length_y")?,
                    holdout_predictability: c.holdout_predictability,
                })
            }
        };
        Ok(EvaluationRow {
            id: c.id,
            parent_id: c.parent_id,
            generation: c.generation,
            age: c.age,
            efficacy: c.efficacy,
            fit,
            diverged: c.diverged,
        })
    }
}

/// A surviving parent after a generation: a row of `generations.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurvivorRow {
    /// The generation just selected.
    pub generation: u32,
    /// Robot id.
    pub id: u64,
    /// Task efficacy.
    #[serde(serialize_with = "float::cell::serialize")]
    pub efficacy: f64,
    /// Predictability (PRECOG), empty for AFPO.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub predictability: Option<f64>,
    /// Its age at this selection.
    pub age: u32,
}

/// Wall-clock facts of one evaluation: a row of `timings.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingRow {
    /// Robot id.
    pub id: u64,
    /// Who evaluated it.
    #[serde(default)]
    pub worker: String,
    /// Seconds of physics.
    #[serde(serialize_with = "float::cell::serialize")]
    pub sim_seconds: f64,
    /// Seconds of regression (0 where nothing was fitted).
    #[serde(default, serialize_with = "float::cell::serialize")]
    pub regression_seconds: f64,
}

/// One line of `genomes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenomeLine {
    /// Robot id.
    pub id: u64,
    /// Its controller.
    #[serde(flatten)]
    pub genome: Genome,
}

/// Everything one generation of one trial adds to its files, already in file order.
#[derive(Debug, Clone)]
pub struct GenerationRecord {
    /// The newborns' rows, by id.
    pub evaluations: Vec<EvaluationRow>,
    /// Their genomes, by id.
    pub genomes: Vec<(u64, Genome)>,
    /// Their timings, by id.
    pub timings: Vec<TimingRow>,
    /// The survivors after selection, by id.
    pub survivors: Vec<SurvivorRow>,
    /// The generation's row of `logbook.csv`.
    pub logbook: LogbookRow,
    /// The trial's hall of fame after this generation (`hall-of-fame.json`, rewritten whole).
    pub hall_of_fame: HallOfFame,
}

/// The robot kneedle picked: `knee.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KneeRecord {
    /// Robot id.
    pub id: u64,
    /// Task efficacy.
    #[serde(with = "float::json")]
    pub efficacy: f64,
    /// Predictability (for AFPO fitted after evolution); `-inf` for a failed fit.
    #[serde(default, with = "float::json::option")]
    pub predictability: Option<f64>,
    /// R^2 of x(t).
    #[serde(default, with = "float::json::option")]
    pub r2_x: Option<f64>,
    /// R^2 of y(t).
    #[serde(default, with = "float::json::option")]
    pub r2_y: Option<f64>,
    /// Equation for x(t).
    #[serde(default)]
    pub eq_x: Option<String>,
    /// Equation for y(t).
    #[serde(default)]
    pub eq_y: Option<String>,
    /// Its age in the final population.
    pub age: u32,
    /// False when kneedle found no knee and the highest-efficacy robot was taken.
    pub found_knee: bool,
    /// Its age in the final population is 0: for AFPO, the final generation's random newcomer,
    /// never selected before the knee step (false in runs written before the field existed).
    #[serde(default)]
    pub newborn: bool,
}

impl KneeRecord {
    /// The record of the knee robot `id` (with its efficacy and age in the final population)
    /// and the fit it is reported with, if any.
    pub fn new(
        id: u64,
        efficacy: f64,
        age: u32,
        fit: Option<&FitSummary>,
        found_knee: bool,
    ) -> Self {
        KneeRecord {
            id,
            efficacy,
            predictability: fit.map(|f| f.predictability),
            r2_x: fit.map(|f| f.r2_x),
            r2_y: fit.map(|f| f.r2_y),
            eq_x: fit.map(|f| f.eq_x.clone()),
            eq_y: fit.map(|f| f.eq_y.clone()),
            age,
            found_knee,
            newborn: age == 0,
        }
    }
}

/// The path of one final robot, and its predicted path when it was fitted.
#[derive(Debug, Clone)]
pub struct RobotPaths {
    /// Robot id.
    pub id: u64,
    /// The simulated path.
    pub trajectory: Trajectory,
    /// The fitted path `(x, y)` per step.
    pub predicted: Option<(Vec<f64>, Vec<f64>)>,
}

/// One row of `trajectories/<id>.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRow {
    /// Step index.
    pub step: u64,
    /// Torso x.
    #[serde(serialize_with = "float::cell::serialize")]
    pub x: f64,
    /// Torso y.
    #[serde(serialize_with = "float::cell::serialize")]
    pub y: f64,
    /// Torso z.
    #[serde(serialize_with = "float::cell::serialize")]
    pub z: f64,
}

/// One row of `predicted/<id>.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PredictedRow {
    /// Step index.
    pub step: u64,
    /// Predicted torso x.
    #[serde(serialize_with = "float::cell::serialize")]
    pub x: f64,
    /// Predicted torso y.
    #[serde(serialize_with = "float::cell::serialize")]
    pub y: f64,
}

/// A simulated or predicted path as read back (`z` is not kept).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Track {
    /// Step index of every point.
    pub step: Vec<f64>,
    /// Torso x.
    pub x: Vec<f64>,
    /// Torso y.
    pub y: Vec<f64>,
}
