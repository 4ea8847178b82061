//! The writer of a trial's files, one per trial, in a fixed order (generation, then id), never
//! in the order results arrived. Appended files grow one generation at a time; their byte lengths
//! go into the checkpoint so that a resumed run can cut off a half-written generation.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::logbook::LOGBOOK_HEADER;
use crate::names;
use crate::rows::{
    EVALUATIONS_HEADER, EvaluationCells, EvaluationRow, FileLengths, GENERATIONS_HEADER,
    GenerationRecord, KneeRecord, PREDICTED_HEADER, PredictedRow, RobotPaths, TIMINGS_HEADER,
    TRAJECTORY_HEADER, TrajectoryRow,
};

/// CSV text of `rows` (no header), floats by the results' policy.
pub fn csv_text<T: Serialize>(rows: impl IntoIterator<Item = T>) -> io::Result<String> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(io::Error::other)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| io::Error::other(e.to_string()))?;
    String::from_utf8(bytes).map_err(io::Error::other)
}

impl EvaluationRow {
    /// The row as CSV text (with its newline).
    pub fn to_csv(&self) -> io::Result<String> {
        csv_text([EvaluationCells::from(self.clone())])
    }
}

/// One line of `genomes.jsonl` as written (the shape of [`crate::rows::GenomeLine`]).
#[derive(Serialize)]
struct GenomeLineRef<'a> {
    id: u64,
    #[serde(flatten)]
    genome: &'a sim_core::Genome,
}

fn evaluations_text(rows: &[EvaluationRow]) -> io::Result<String> {
    csv_text(rows.iter().cloned().map(EvaluationCells::from))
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
    logbook: File,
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
            evaluations: open_append(&dir.join(names::EVALUATIONS), Some(EVALUATIONS_HEADER))?,
            genomes: open_append(&dir.join(names::GENOMES), None)?,
            generations: open_append(&dir.join(names::GENERATIONS), Some(GENERATIONS_HEADER))?,
            timings: open_append(&dir.join(names::TIMINGS), Some(TIMINGS_HEADER))?,
            logbook: open_append(&dir.join(names::LOGBOOK), Some(LOGBOOK_HEADER))?,
        })
    }

    /// Reopen a checkpointed trial's files, cutting off whatever was appended after the
    /// checkpoint: the deterministic files to their recorded lengths, `timings.csv` to the
    /// complete rows of robots below `next_id`.
    pub fn resume(dir: &Path, lengths: FileLengths, next_id: u64) -> io::Result<Self> {
        cut(&dir.join(names::EVALUATIONS), lengths.evaluations)?;
        cut(&dir.join(names::GENOMES), lengths.genomes)?;
        cut(&dir.join(names::GENERATIONS), lengths.generations)?;
        let logbook = dir.join(names::LOGBOOK);
        if logbook.exists() {
            cut(&logbook, lengths.logbook)?;
        }
        let timings = dir.join(names::TIMINGS);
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
            (names::EVALUATIONS, lengths.evaluations),
            (names::GENOMES, lengths.genomes),
            (names::GENERATIONS, lengths.generations),
            (names::LOGBOOK, lengths.logbook),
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
        self.evaluations
            .write_all(evaluations_text(&record.evaluations)?.as_bytes())?;
        let mut text = String::new();
        for (id, genome) in &record.genomes {
            text.push_str(
                &serde_json::to_string(&GenomeLineRef { id: *id, genome })
                    .map_err(io::Error::other)?,
            );
            text.push('\n');
        }
        self.genomes.write_all(text.as_bytes())?;
        self.generations
            .write_all(csv_text(&record.survivors)?.as_bytes())?;
        self.timings
            .write_all(csv_text(&record.timings)?.as_bytes())?;
        self.logbook
            .write_all(csv_text([&record.logbook])?.as_bytes())?;
        for f in [
            &self.evaluations,
            &self.genomes,
            &self.generations,
            &self.timings,
            &self.logbook,
        ] {
            f.sync_data()?;
        }
        let hall = record.hall_of_fame.to_json().map_err(io::Error::other)?;
        write_atomic(&self.dir.join(names::HALL_OF_FAME), hall.as_bytes())
    }

    /// The current lengths of the deterministic files.
    pub fn lengths(&self) -> io::Result<FileLengths> {
        Ok(FileLengths {
            evaluations: self.evaluations.metadata()?.len(),
            genomes: self.genomes.metadata()?.len(),
            generations: self.generations.metadata()?.len(),
            logbook: self.logbook.metadata()?.len(),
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
        let text = format!("{EVALUATIONS_HEADER}\n{}", evaluations_text(front)?);
        write_atomic(&self.dir.join(names::FRONT), text.as_bytes())?;
        let mut json = serde_json::to_string_pretty(knee).map_err(io::Error::other)?;
        json.push('\n');
        write_atomic(&self.dir.join(names::KNEE), json.as_bytes())?;
        fs::create_dir_all(self.dir.join(names::TRAJECTORIES))?;
        fs::create_dir_all(self.dir.join(names::PREDICTED))?;
        for p in paths {
            let t = &p.trajectory;
            let rows = (0..t.x.len()).map(|i| TrajectoryRow {
                step: i as u64,
                x: t.x[i],
                y: t.y[i],
                z: t.z[i],
            });
            let text = format!("{TRAJECTORY_HEADER}\n{}", csv_text(rows)?);
            write_atomic(&names::trajectory(&self.dir, p.id), text.as_bytes())?;
            if let Some((x, y)) = &p.predicted {
                let rows = x
                    .iter()
                    .zip(y)
                    .enumerate()
                    .map(|(i, (&x, &y))| PredictedRow {
                        step: i as u64,
                        x,
                        y,
                    });
                let text = format!("{PREDICTED_HEADER}\n{}", csv_text(rows)?);
                write_atomic(&names::predicted(&self.dir, p.id), text.as_bytes())?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rows::{FitSummary, SurvivorRow, TimingRow};
    use sim_core::{Genome, Preset, Seed, Trajectory};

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
            diverged: false,
        }
    }

    fn record(ids: std::ops::Range<u64>) -> GenerationRecord {
        let survivors: Vec<SurvivorRow> = ids
            .clone()
            .map(|i| SurvivorRow {
                generation: 1,
                id: i,
                efficacy: 2.0,
                predictability: None,
                age: 3,
            })
            .collect();
        GenerationRecord {
            logbook: crate::logbook_row(crate::Method::Afpo, 1, ids.end, &survivors),
            hall_of_fame: crate::HallOfFame {
                generation: Some(1),
                ..Default::default()
            },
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
            survivors,
        }
    }

    #[test]
    fn rows_are_exact_text() {
        assert_eq!(
            row(3, false).to_csv().unwrap(),
            "3,2,1,2,3.1,,,,,,,,,,,false\n"
        );
        assert_eq!(
            row(0, true).to_csv().unwrap(),
            "0,,1,2,0.1,-inf,0.5,1e-9,\"sin(t, \"\"a\"\")\",t,3,4,1,1,,false\n"
        );
        let diverged = EvaluationRow {
            efficacy: f64::NEG_INFINITY,
            fit: Some(FitSummary::diverged(false)),
            diverged: true,
            ..row(5, false)
        };
        assert_eq!(
            diverged.to_csv().unwrap(),
            "5,4,1,2,-inf,-inf,-inf,-inf,,,,,,,,true\n"
        );
        let survivor = SurvivorRow {
            generation: 4,
            id: 9,
            efficacy: 1e16,
            predictability: Some(f64::NAN),
            age: 2,
        };
        assert_eq!(csv_text([&survivor]).unwrap(), "4,9,1e16,NaN,2\n");
        let timing = TimingRow {
            id: 1,
            worker: "remote a,b".into(),
            sim_seconds: 0.00001,
            regression_seconds: 0.0,
        };
        assert_eq!(csv_text([&timing]).unwrap(), "1,\"remote a,b\",1e-5,0.0\n");
    }

    #[test]
    fn append_cut_and_resume_give_the_same_bytes() {
        let base = tempfile::tempdir().unwrap();
        let (a, b) = (base.path().join("a"), base.path().join("b"));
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
            "logbook.csv",
            "hall-of-fame.json",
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
    }

    #[test]
    fn final_files() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("t");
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
    }
}
