//! The files of a run, written by one writer per trial in a fixed order (generation, then id),
//! never in the order results arrived. Appended files grow one generation at a time; their byte
//! lengths go into the checkpoint so that a resumed run can cut off a half-written generation.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sim_core::Genome;

use crate::evaluator::Method;
use sim_core::Trajectory;
use sim_core::regression::Fit;

/// Header of `evaluations.csv` and `front.csv`.
pub const EVALUATIONS_HEADER: &str = "id,parent_id,generation,age,efficacy,predictability,r2_x,r2_y,eq_x,eq_y,complexity_x,length_x,complexity_y,length_y,holdout_predictability";
/// Header of `timings.csv`.
pub const TIMINGS_HEADER: &str = "id,worker,sim_seconds,regression_seconds";
/// Header of `generations.csv`.
pub const GENERATIONS_HEADER: &str = "generation,id,efficacy,predictability,age";

/// The fitted equations of one robot as the results keep them (no per-step predictions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// Mean of the two R^2.
    pub predictability: f64,
    /// R^2 of x(t).
    pub r2_x: f64,
    /// R^2 of y(t).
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
    #[serde(default)]
    pub holdout_predictability: Option<f64>,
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
    pub efficacy: f64,
    /// The fit, when regression ran (PRECOG).
    pub fit: Option<FitSummary>,
}

/// A surviving parent after a generation: a row of `generations.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurvivorRow {
    /// The generation just selected.
    pub generation: u32,
    /// Robot id.
    pub id: u64,
    /// Task efficacy.
    pub efficacy: f64,
    /// Predictability (PRECOG), empty for AFPO.
    pub predictability: Option<f64>,
    /// Its age at this selection.
    pub age: u32,
}

/// Wall-clock facts of one evaluation: a row of `timings.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingRow {
    /// Robot id.
    pub id: u64,
    /// Who evaluated it.
    pub worker: String,
    /// Seconds of physics.
    pub sim_seconds: f64,
    /// Seconds of regression.
    pub regression_seconds: f64,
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
}

/// The robot kneedle picked: `knee.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KneeRecord {
    /// Robot id.
    pub id: u64,
    /// Task efficacy.
    pub efficacy: f64,
    /// Predictability (for AFPO fitted after evolution).
    pub predictability: Option<f64>,
    /// R^2 of x(t).
    pub r2_x: Option<f64>,
    /// R^2 of y(t).
    pub r2_y: Option<f64>,
    /// Equation for x(t).
    pub eq_x: Option<String>,
    /// Equation for y(t).
    pub eq_y: Option<String>,
    /// Its age in the final population.
    pub age: u32,
    /// False when kneedle found no knee and the highest-efficacy robot was taken.
    pub found_knee: bool,
    /// Its age in the final population is 0: for AFPO, the final generation's random newcomer,
    /// never selected before the knee step.
    #[serde(default)]
    pub newborn: bool,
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

/// The byte lengths of a trial's deterministic appended files after a generation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileLengths {
    /// `evaluations.csv`.
    pub evaluations: u64,
    /// `genomes.jsonl`.
    pub genomes: u64,
    /// `generations.csv`.
    pub generations: u64,
}

/// A float as results write it: shortest text that reads back to the same bits (`-inf`, `NaN`).
pub fn float(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        format!("{v:?}")
    }
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

fn csv_line(fields: &[String]) -> String {
    let mut line = fields
        .iter()
        .map(|f| {
            if f.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", f.replace('"', "\"\""))
            } else {
                f.clone()
            }
        })
        .collect::<Vec<_>>()
        .join(",");
    line.push('\n');
    line
}

impl EvaluationRow {
    /// The row as CSV text (with its newline).
    pub fn to_csv(&self) -> String {
        let f = self.fit.as_ref();
        csv_line(&[
            self.id.to_string(),
            opt(self.parent_id),
            self.generation.to_string(),
            self.age.to_string(),
            float(self.efficacy),
            opt(f.map(|f| float(f.predictability))),
            opt(f.map(|f| float(f.r2_x))),
            opt(f.map(|f| float(f.r2_y))),
            opt(f.map(|f| f.eq_x.clone())),
            opt(f.map(|f| f.eq_y.clone())),
            opt(f.map(|f| f.complexity_x)),
            opt(f.map(|f| f.length_x)),
            opt(f.map(|f| f.complexity_y)),
            opt(f.map(|f| f.length_y)),
            opt(f.and_then(|f| f.holdout_predictability).map(float)),
        ])
    }
}

impl SurvivorRow {
    /// The row as CSV text.
    pub fn to_csv(&self) -> String {
        csv_line(&[
            self.generation.to_string(),
            self.id.to_string(),
            float(self.efficacy),
            opt(self.predictability.map(float)),
            self.age.to_string(),
        ])
    }
}

impl TimingRow {
    /// The row as CSV text.
    pub fn to_csv(&self) -> String {
        csv_line(&[
            self.id.to_string(),
            self.worker.clone(),
            float(self.sim_seconds),
            float(self.regression_seconds),
        ])
    }
}

/// One line of `genomes.jsonl`.
#[derive(Serialize)]
struct GenomeLine<'a> {
    id: u64,
    #[serde(flatten)]
    genome: &'a Genome,
}

/// The directory of one trial's files.
pub fn trial_dir(run: &Path, method: Method, trial: u32) -> PathBuf {
    run.join(method.name()).join(format!("trial-{trial:02}"))
}

/// Write `bytes` to `path` atomically: a temporary file beside it, fsync, rename, fsync the
/// directory. A crash leaves either the old file or the new one, never a torn one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map_or_else(Default::default, |n| n.to_string_lossy());
    let tmp = dir.join(format!(".{name}.tmp"));
    {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    fs::rename(&tmp, path)?;
    File::open(dir)?.sync_all()
}

/// The appended files of one trial, open for the trial's single writer.
#[derive(Debug)]
pub struct TrialFiles {
    dir: PathBuf,
    evaluations: File,
    genomes: File,
    generations: File,
    timings: File,
}

fn open_append(path: &Path, header: Option<&str>) -> io::Result<File> {
    let mut f = OpenOptions::new().create(true).append(true).open(path)?;
    if let Some(h) = header
        && f.metadata()?.len() == 0
    {
        writeln!(f, "{h}")?;
    }
    Ok(f)
}

fn cut(path: &Path, len: u64) -> io::Result<()> {
    let f = OpenOptions::new().write(true).open(path)?;
    f.set_len(len)?;
    f.sync_all()
}

impl TrialFiles {
    /// Create a fresh trial's files (headers only).
    pub fn create(dir: &Path) -> io::Result<Self> {
        fs::create_dir_all(dir)?;
        Self::open(dir)
    }

    fn open(dir: &Path) -> io::Result<Self> {
        Ok(TrialFiles {
            dir: dir.to_path_buf(),
            evaluations: open_append(&dir.join("evaluations.csv"), Some(EVALUATIONS_HEADER))?,
            genomes: open_append(&dir.join("genomes.jsonl"), None)?,
            generations: open_append(&dir.join("generations.csv"), Some(GENERATIONS_HEADER))?,
            timings: open_append(&dir.join("timings.csv"), Some(TIMINGS_HEADER))?,
        })
    }

    /// Reopen a checkpointed trial's files, cutting off whatever was appended after the
    /// checkpoint: the deterministic files to their recorded lengths, `timings.csv` to the
    /// complete rows of robots below `next_id`.
    pub fn resume(dir: &Path, lengths: FileLengths, next_id: u64) -> io::Result<Self> {
        cut(&dir.join("evaluations.csv"), lengths.evaluations)?;
        cut(&dir.join("genomes.jsonl"), lengths.genomes)?;
        cut(&dir.join("generations.csv"), lengths.generations)?;
        let timings = dir.join("timings.csv");
        let mut kept = String::new();
        if let Ok(f) = File::open(&timings) {
            let mut reader = BufReader::new(f);
            let mut line = String::new();
            while reader.read_line(&mut line)? > 0 {
                let complete = line.ends_with('\n');
                let row_id = line.split(',').next().and_then(|id| id.parse::<u64>().ok());
                if complete && (kept.is_empty() || row_id.is_some_and(|id| id < next_id)) {
                    kept.push_str(&line);
                }
                line.clear();
            }
        }
        if kept.is_empty() {
            kept = format!("{TIMINGS_HEADER}\n");
        }
        write_atomic(&timings, kept.as_bytes())?;
        Self::open(dir)
    }

    /// Check that the files are at least as long as a checkpoint says (else it does not belong
    /// to them).
    pub fn check_lengths(dir: &Path, lengths: FileLengths) -> Result<(), String> {
        for (name, len) in [
            ("evaluations.csv", lengths.evaluations),
            ("genomes.jsonl", lengths.genomes),
            ("generations.csv", lengths.generations),
        ] {
            let path = dir.join(name);
            let actual = fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            if actual < len {
                return Err(format!(
                    "{} is {actual} bytes, shorter than the {len} the checkpoint recorded",
                    path.display()
                ));
            }
        }
        Ok(())
    }

    /// Append one generation and flush it to disk.
    pub fn append(&mut self, record: &GenerationRecord) -> io::Result<()> {
        let mut text = String::new();
        for r in &record.evaluations {
            text.push_str(&r.to_csv());
        }
        self.evaluations.write_all(text.as_bytes())?;
        let mut text = String::new();
        for (id, genome) in &record.genomes {
            text.push_str(
                &serde_json::to_string(&GenomeLine { id: *id, genome })
                    .map_err(io::Error::other)?,
            );
            text.push('\n');
        }
        self.genomes.write_all(text.as_bytes())?;
        let text: String = record.survivors.iter().map(SurvivorRow::to_csv).collect();
        self.generations.write_all(text.as_bytes())?;
        let text: String = record.timings.iter().map(TimingRow::to_csv).collect();
        self.timings.write_all(text.as_bytes())?;
        for f in [
            &self.evaluations,
            &self.genomes,
            &self.generations,
            &self.timings,
        ] {
            f.sync_data()?;
        }
        Ok(())
    }

    /// The current lengths of the deterministic files.
    pub fn lengths(&self) -> io::Result<FileLengths> {
        Ok(FileLengths {
            evaluations: self.evaluations.metadata()?.len(),
            genomes: self.genomes.metadata()?.len(),
            generations: self.generations.metadata()?.len(),
        })
    }

    /// Write the final files: `front.csv` (whose `age` column is each robot's age in the final
    /// population, as the knee step saw it), `knee.json`, `trajectories/<id>.csv`,
    /// `predicted/<id>.csv`. Each is written whole and atomically, so redoing it is safe.
    pub fn write_final(
        &self,
        front: &[EvaluationRow],
        knee: &KneeRecord,
        paths: &[RobotPaths],
    ) -> io::Result<()> {
        let mut text = format!("{EVALUATIONS_HEADER}\n");
        for r in front {
            text.push_str(&r.to_csv());
        }
        write_atomic(&self.dir.join("front.csv"), text.as_bytes())?;
        let mut json = serde_json::to_string_pretty(knee).map_err(io::Error::other)?;
        json.push('\n');
        write_atomic(&self.dir.join("knee.json"), json.as_bytes())?;
        let traj_dir = self.dir.join("trajectories");
        let pred_dir = self.dir.join("predicted");
        fs::create_dir_all(&traj_dir)?;
        fs::create_dir_all(&pred_dir)?;
        for p in paths {
            let t = &p.trajectory;
            let mut text = String::from("step,x,y,z\n");
            for i in 0..t.x.len() {
                text.push_str(&format!(
                    "{i},{},{},{}\n",
                    float(t.x[i]),
                    float(t.y[i]),
                    float(t.z[i])
                ));
            }
            write_atomic(&traj_dir.join(format!("{}.csv", p.id)), text.as_bytes())?;
            if let Some((x, y)) = &p.predicted {
                let mut text = String::from("step,x,y\n");
                for (i, (x, y)) in x.iter().zip(y).enumerate() {
                    text.push_str(&format!("{i},{},{}\n", float(*x), float(*y)));
                }
                write_atomic(&pred_dir.join(format!("{}.csv", p.id)), text.as_bytes())?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::{Preset, Seed};

    fn row(id: u64, fit: bool) -> EvaluationRow {
        EvaluationRow {
            id,
            parent_id: id.checked_sub(1),
            generation: 1,
            age: 2,
            efficacy: 0.1 + id as f64,
            fit: fit.then(|| FitSummary {
                predictability: f64::NEG_INFINITY,
                r2_x: 0.5,
                r2_y: 1e-9,
                eq_x: "sin(t, \"a\")".into(),
                eq_y: "t".into(),
                complexity_x: 3,
                length_x: 4,
                complexity_y: 1,
                length_y: 1,
                holdout_predictability: None,
            }),
        }
    }

    fn record(ids: std::ops::Range<u64>) -> GenerationRecord {
        GenerationRecord {
            evaluations: ids.clone().map(|i| row(i, i % 2 == 0)).collect(),
            genomes: ids
                .clone()
                .map(|i| (i, Genome::from_seed(Preset::Paper, Seed::root(i))))
                .collect(),
            timings: ids
                .clone()
                .map(|i| TimingRow {
                    id: i,
                    worker: "local-0".into(),
                    sim_seconds: 1.5,
                    regression_seconds: 0.0,
                })
                .collect(),
            survivors: ids
                .map(|i| SurvivorRow {
                    generation: 1,
                    id: i,
                    efficacy: 2.0,
                    predictability: None,
                    age: 3,
                })
                .collect(),
        }
    }

    #[test]
    fn rows_are_exact_text() {
        assert_eq!(row(3, false).to_csv(), "3,2,1,2,3.1,,,,,,,,,,\n");
        assert_eq!(
            row(0, true).to_csv(),
            "0,,1,2,0.1,-inf,0.5,1e-9,\"sin(t, \"\"a\"\")\",t,3,4,1,1,\n"
        );
        assert_eq!(float(1.0), "1.0");
        assert_eq!(float(f64::NAN), "NaN");
        assert_eq!("1e-9".parse::<f64>().unwrap(), 1e-9);
    }

    #[test]
    fn append_cut_and_resume_give_the_same_bytes() {
        let base = std::env::temp_dir().join(format!("precog-results-{}", std::process::id()));
        let (a, b) = (base.join("a"), base.join("b"));
        let mut fa = TrialFiles::create(&a).unwrap();
        fa.append(&record(0..4)).unwrap();
        fa.append(&record(4..8)).unwrap();
        drop(fa);
        // b: one generation, a checkpoint, then a half-written second generation, then resume.
        let mut fb = TrialFiles::create(&b).unwrap();
        fb.append(&record(0..4)).unwrap();
        let lengths = fb.lengths().unwrap();
        fb.append(&record(4..6)).unwrap();
        drop(fb);
        let mut half = OpenOptions::new()
            .append(true)
            .open(b.join("timings.csv"))
            .unwrap();
        write!(half, "7,local-1,0.").unwrap();
        drop(half);
        assert!(TrialFiles::check_lengths(&b, lengths).is_ok());
        let mut fb = TrialFiles::resume(&b, lengths, 4).unwrap();
        fb.append(&record(4..8)).unwrap();
        for name in [
            "evaluations.csv",
            "genomes.jsonl",
            "generations.csv",
            "timings.csv",
        ] {
            assert_eq!(
                fs::read(a.join(name)).unwrap(),
                fs::read(b.join(name)).unwrap(),
                "{name}"
            );
        }
        let genomes = fs::read_to_string(a.join("genomes.jsonl")).unwrap();
        assert!(genomes.starts_with("{\"id\":0,\"preset\":\"paper\",\"weights\":[["));
        assert_eq!(genomes.lines().count(), 8);
        let too_long = FileLengths {
            evaluations: 1 << 30,
            ..lengths
        };
        assert!(TrialFiles::check_lengths(&b, too_long).is_err());
        fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn final_files() {
        let dir = std::env::temp_dir().join(format!("precog-final-{}", std::process::id()));
        let f = TrialFiles::create(&dir).unwrap();
        let knee = KneeRecord {
            id: 1,
            efficacy: 2.0,
            predictability: Some(0.9),
            r2_x: Some(0.8),
            r2_y: Some(1.0),
            eq_x: Some("t".into()),
            eq_y: Some("0.5".into()),
            age: 4,
            found_knee: true,
            newborn: false,
        };
        let paths = [RobotPaths {
            id: 1,
            trajectory: Trajectory {
                x: vec![0.0, 0.5],
                y: vec![0.0, -0.25],
                z: vec![1.0, 1.0],
                touch: vec![[1; 4]; 2],
                steps: 2,
            },
            predicted: Some((vec![0.0, 0.5], vec![0.0, 0.0])),
        }];
        f.write_final(&[row(1, true)], &knee, &paths).unwrap();
        assert_eq!(
            fs::read_to_string(dir.join("trajectories/1.csv")).unwrap(),
            "step,x,y,z\n0,0.0,0.0,1.0\n1,0.5,-0.25,1.0\n"
        );
        assert_eq!(
            fs::read_to_string(dir.join("predicted/1.csv")).unwrap(),
            "step,x,y\n0,0.0,0.0\n1,0.5,0.0\n"
        );
        let k: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("knee.json")).unwrap()).unwrap();
        assert_eq!(k["found_knee"], true);
        assert_eq!(k["id"], 1);
        assert!(
            fs::read_to_string(dir.join("front.csv"))
                .unwrap()
                .starts_with(EVALUATIONS_HEADER)
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
