//! The writer of a trial's files, one per trial, in a fixed order (generation, then id), never
//! in the order results arrived. Appended files grow one generation at a time; their byte lengths
//! and checksums ([`FileDigests`]) go into the checkpoint so that a resumed run can cut off a
//! half-written generation and refuses files whose recorded bytes changed.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::checksum::Fnv1a64;
use crate::logbook::LOGBOOK_HEADER;
use crate::names;
use crate::rows::{
    EVALUATIONS_HEADER, EvaluationCells, EvaluationRow, GENERATIONS_HEADER, GenerationRecord,
    KneeRecord, PREDICTED_HEADER, PredictedRow, RobotPaths, TIMINGS_HEADER, TRAJECTORY_HEADER,
    TrajectoryRow,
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

/// Why a trial's file could not be written or reopened: the file and the error.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct StoreError {
    /// The file or directory.
    pub path: PathBuf,
    /// The error.
    #[source]
    pub source: io::Error,
}

fn at(path: &Path) -> impl FnOnce(io::Error) -> StoreError + '_ {
    move |source| StoreError {
        path: path.to_path_buf(),
        source,
    }
}

/// Why a trial's appended files do not match the checkpoint that recorded them.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// A file could not be read.
    #[error(transparent)]
    Io(#[from] StoreError),
    /// A file is missing, shorter than recorded, or its recorded bytes changed.
    #[error("{}: {reason}", path.display())]
    Altered {
        /// The file.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
}

/// The length of an appended file and the FNV-1a 64 checksum of those bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileDigest {
    /// Bytes.
    pub len: u64,
    /// The checksum of the first `len` bytes, as 16 hex digits in files.
    #[serde(with = "hex")]
    pub fnv1a64: u64,
}

impl Default for FileDigest {
    fn default() -> Self {
        FileDigest::of(b"")
    }
}

impl FileDigest {
    /// The digest of `bytes`.
    pub fn of(bytes: &[u8]) -> Self {
        FileDigest {
            len: bytes.len() as u64,
            fnv1a64: Fnv1a64::of(bytes),
        }
    }

    /// The digest after `bytes` are appended.
    fn add(&mut self, bytes: &[u8]) {
        let mut h = Fnv1a64::resume(self.fnv1a64);
        h.update(bytes);
        self.fnv1a64 = h.value();
        self.len += bytes.len() as u64;
    }
}

mod hex {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(value: &u64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format!("{value:016x}"))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        let text = String::deserialize(d)?;
        u64::from_str_radix(&text, 16).map_err(serde::de::Error::custom)
    }
}

/// The length and checksum of every deterministic appended file of a trial when a checkpoint
/// was taken, so that a resume cuts each file back to it and refuses a file whose recorded bytes
/// changed. (`timings.csv` holds wall-clock facts, so its digest is kept beside the checkpoint,
/// in `timings.digest.json`, and the checkpoint stays a pure function of the config.)
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileDigests {
    /// `evaluations.csv`.
    pub evaluations: FileDigest,
    /// `genomes.jsonl`.
    pub genomes: FileDigest,
    /// `generations.csv`.
    pub generations: FileDigest,
    /// `logbook.csv`.
    pub logbook: FileDigest,
}

impl FileDigests {
    /// Each deterministic appended file's name and digest.
    pub fn files(&self) -> [(&'static str, FileDigest); 4] {
        [
            (names::EVALUATIONS, self.evaluations),
            (names::GENOMES, self.genomes),
            (names::GENERATIONS, self.generations),
            (names::LOGBOOK, self.logbook),
        ]
    }
}

/// Where a trial's appended files stood at one moment (see [`TrialFiles::mark`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FileMark {
    /// The deterministic files.
    pub digests: FileDigests,
    /// `timings.csv`.
    pub timings: FileDigest,
}

/// The digest of `timings.csv` at a checkpoint, by the checkpoint's next robot id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TimingsEntry {
    next_id: u64,
    digest: FileDigest,
}

/// `timings.digest.json`: the digests of `timings.csv` at the trial's last two checkpoints. It
/// is written just before each checkpoint, so whichever checkpoint a stop leaves, its entry is
/// there.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TimingsDigests {
    entries: Vec<TimingsEntry>,
}

/// The header line (with its newline) an appended file starts with; empty for `genomes.jsonl`.
fn header(name: &str) -> String {
    match name {
        names::EVALUATIONS => format!("{EVALUATIONS_HEADER}\n"),
        names::GENERATIONS => format!("{GENERATIONS_HEADER}\n"),
        names::TIMINGS => format!("{TIMINGS_HEADER}\n"),
        names::LOGBOOK => format!("{LOGBOOK_HEADER}\n"),
        _ => String::new(),
    }
}

/// The writer of one trial's appended files. It holds no file open between writes (each append
/// opens, writes, syncs and closes), so the number of trials of a run is not bounded by the
/// descriptor limit, and it keeps the running length and checksum of every file for the
/// checkpoint.
#[derive(Debug)]
pub struct TrialFiles {
    dir: PathBuf,
    digests: FileDigests,
    timings: FileDigest,
    timings_saved: Option<TimingsEntry>,
}

fn append_to(path: &Path, bytes: &[u8], digest: &mut FileDigest) -> Result<(), StoreError> {
    let mut f = OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(at(path))?;
    f.write_all(bytes).map_err(at(path))?;
    f.sync_data().map_err(at(path))?;
    digest.add(bytes);
    Ok(())
}

fn cut(path: &Path, len: u64) -> Result<(), StoreError> {
    let f = OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(at(path))?;
    f.set_len(len).map_err(at(path))?;
    f.sync_all().map_err(at(path))
}

/// The digest of the first `len` bytes of `path`, or why it has not got them.
fn digest_prefix(path: &Path, len: u64) -> Result<Result<FileDigest, String>, StoreError> {
    let f = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Ok(Err(format!(
                "missing; the checkpoint recorded {len} bytes of it"
            )));
        }
        Err(e) => return Err(at(path)(e)),
    };
    let actual = f.metadata().map_err(at(path))?.len();
    if actual < len {
        return Ok(Err(format!(
            "is {actual} bytes, shorter than the {len} the checkpoint recorded"
        )));
    }
    let mut reader = BufReader::with_capacity(1 << 16, f.take(len));
    let mut h = Fnv1a64::new();
    loop {
        let chunk = reader.fill_buf().map_err(at(path))?;
        if chunk.is_empty() {
            break;
        }
        let n = chunk.len();
        h.update(chunk);
        reader.consume(n);
    }
    Ok(Ok(FileDigest {
        len,
        fnv1a64: h.value(),
    }))
}

impl TrialFiles {
    /// Create a fresh trial's files (headers only), replacing any there.
    pub fn create(dir: &Path) -> Result<Self, StoreError> {
        fs::create_dir_all(dir).map_err(at(dir))?;
        let mut digests = FileDigests::default();
        let mut timings = FileDigest::default();
        for (name, digest) in [
            (names::EVALUATIONS, &mut digests.evaluations),
            (names::GENOMES, &mut digests.genomes),
            (names::GENERATIONS, &mut digests.generations),
            (names::LOGBOOK, &mut digests.logbook),
            (names::TIMINGS, &mut timings),
        ] {
            let path = dir.join(name);
            let text = header(name);
            fs::write(&path, text.as_bytes()).map_err(at(&path))?;
            *digest = FileDigest::of(text.as_bytes());
        }
        Ok(TrialFiles {
            dir: dir.to_path_buf(),
            digests,
            timings,
            timings_saved: None,
        })
    }

    /// The digest of `timings.csv` that `timings.digest.json` holds for the checkpoint whose
    /// next robot id is `next_id`.
    fn timings_entry(dir: &Path, next_id: u64) -> Result<FileDigest, VerifyError> {
        let path = dir.join(names::TIMINGS_DIGEST);
        let altered = |reason: String| VerifyError::Altered {
            path: path.clone(),
            reason,
        };
        let text = match fs::read(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(altered("missing".into()));
            }
            Err(e) => return Err(at(&path)(e).into()),
        };
        let saved: TimingsDigests =
            serde_json::from_slice(&text).map_err(|e| altered(format!("unreadable: {e}")))?;
        saved
            .entries
            .iter()
            .find(|e| e.next_id == next_id)
            .map(|e| e.digest)
            .ok_or_else(|| {
                altered(format!(
                    "records no digest of timings.csv for the checkpoint (next robot {next_id})"
                ))
            })
    }

    /// Write `timings.digest.json` for the checkpoint about to be taken (whose next robot id is
    /// `next_id`), keeping the previous checkpoint's entry.
    pub fn save_timings_digest(&mut self, next_id: u64) -> Result<(), StoreError> {
        let entry = TimingsEntry {
            next_id,
            digest: self.timings,
        };
        let mut saved = TimingsDigests::default();
        saved
            .entries
            .extend(self.timings_saved.filter(|e| e.next_id != next_id));
        saved.entries.push(entry);
        let path = self.dir.join(names::TIMINGS_DIGEST);
        let json = serde_json::to_string(&saved).map_err(|e| at(&path)(io::Error::other(e)))?;
        write_atomic(&path, json.as_bytes()).map_err(at(&path))?;
        self.timings_saved = Some(entry);
        Ok(())
    }

    /// Check that every appended file of the trial in `dir` still starts with the bytes its
    /// checkpoint recorded (`digests`; `timings.csv` by `timings.digest.json`'s entry for the
    /// checkpoint's `next_id`); nothing is changed.
    pub fn verify(dir: &Path, digests: &FileDigests, next_id: u64) -> Result<(), VerifyError> {
        let timings = Self::timings_entry(dir, next_id)?;
        for (name, want) in digests
            .files()
            .into_iter()
            .chain([(names::TIMINGS, timings)])
        {
            let path = dir.join(name);
            let got = digest_prefix(&path, want.len)?.map_err(|reason| VerifyError::Altered {
                path: path.clone(),
                reason,
            })?;
            if got != want {
                return Err(VerifyError::Altered {
                    path,
                    reason: format!(
                        "its first {} bytes are not the ones the checkpoint recorded (checksum \
                         fnv1a64 {:016x}, recorded {:016x}): the file was changed after it was written",
                        want.len, got.fnv1a64, want.fnv1a64
                    ),
                });
            }
        }
        Ok(())
    }

    /// Continue a checkpointed trial's files (already [`TrialFiles::verify`]-ed against
    /// `digests` and `next_id`), cutting off whatever was appended after the checkpoint.
    pub fn resume(dir: &Path, digests: FileDigests, next_id: u64) -> Result<Self, VerifyError> {
        let timings = Self::timings_entry(dir, next_id)?;
        for (name, d) in digests
            .files()
            .into_iter()
            .chain([(names::TIMINGS, timings)])
        {
            cut(&dir.join(name), d.len)?;
        }
        Ok(TrialFiles {
            dir: dir.to_path_buf(),
            digests,
            timings,
            timings_saved: Some(TimingsEntry {
                next_id,
                digest: timings,
            }),
        })
    }

    /// Where every appended file of the trial stands now, `timings.csv` included: what
    /// [`TrialFiles::rewind`] cuts them back to when later steps are undone.
    pub fn mark(&self) -> FileMark {
        FileMark {
            digests: self.digests,
            timings: self.timings,
        }
    }

    /// Cut the trial's files in `dir` back to `mark` (taken by [`TrialFiles::mark`] earlier in
    /// this session), for a trial whose later steps are undone and done again.
    pub fn rewind(dir: &Path, mark: FileMark) -> Result<Self, StoreError> {
        for (name, d) in mark
            .digests
            .files()
            .into_iter()
            .chain([(names::TIMINGS, mark.timings)])
        {
            cut(&dir.join(name), d.len)?;
        }
        Ok(TrialFiles {
            dir: dir.to_path_buf(),
            digests: mark.digests,
            timings: mark.timings,
            timings_saved: None,
        })
    }

    /// The first file of the trial in `dir` that holds results (an appended file with more
    /// than its header, or a final file), if any: a trial directory without a checkpoint may
    /// only be replaced when this is `None`.
    pub fn holds_results(dir: &Path) -> Result<Option<PathBuf>, StoreError> {
        for name in [
            names::EVALUATIONS,
            names::GENOMES,
            names::GENERATIONS,
            names::TIMINGS,
            names::FRONT,
            names::KNEE,
        ] {
            let path = dir.join(name);
            let len = match fs::metadata(&path) {
                Ok(m) => m.len(),
                Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                Err(e) => return Err(at(&path)(e)),
            };
            if len > header(name).len() as u64 || matches!(name, names::FRONT | names::KNEE) {
                return Ok(Some(path));
            }
        }
        Ok(None)
    }

    /// Append one generation and flush it to disk; an error names the file that failed.
    pub fn append(&mut self, record: &GenerationRecord) -> Result<(), StoreError> {
        let fail = |e: io::Error| at(&self.dir)(e);
        let mut genomes = String::new();
        for (id, genome) in &record.genomes {
            genomes.push_str(
                &serde_json::to_string(&GenomeLineRef { id: *id, genome })
                    .map_err(|e| fail(io::Error::other(e)))?,
            );
            genomes.push('\n');
        }
        let texts = [
            evaluations_text(&record.evaluations).map_err(fail)?,
            genomes,
            csv_text(&record.survivors).map_err(fail)?,
            csv_text(&record.timings).map_err(fail)?,
            csv_text([&record.logbook]).map_err(fail)?,
        ];
        let d = &mut self.digests;
        for ((name, digest), text) in [
            (names::EVALUATIONS, &mut d.evaluations),
            (names::GENOMES, &mut d.genomes),
            (names::GENERATIONS, &mut d.generations),
            (names::TIMINGS, &mut self.timings),
            (names::LOGBOOK, &mut d.logbook),
        ]
        .into_iter()
        .zip(texts)
        {
            append_to(&self.dir.join(name), text.as_bytes(), digest)?;
        }
        let path = self.dir.join(names::HALL_OF_FAME);
        let hall = record
            .hall_of_fame
            .to_json()
            .map_err(|e| at(&path)(io::Error::other(e)))?;
        write_atomic(&path, hall.as_bytes()).map_err(at(&path))
    }

    /// The length and checksum of every deterministic appended file as written so far.
    pub fn digests(&self) -> FileDigests {
        self.digests
    }

    /// Write the final files: `front.csv` (whose `age` column is each robot's age in the final
    /// population, as the knee step saw it), `knee.json`, `trajectories/<id>.csv`,
    /// `predicted/<id>.csv`. Each is written whole and atomically, so redoing it is safe.
    pub fn write_final(
        &self,
        front: &[EvaluationRow],
        knee: &KneeRecord,
        paths: &[RobotPaths],
    ) -> Result<(), StoreError> {
        let write = |path: PathBuf, text: io::Result<String>| -> Result<(), StoreError> {
            let text = text.map_err(at(&path))?;
            write_atomic(&path, text.as_bytes()).map_err(at(&path))
        };
        write(
            self.dir.join(names::FRONT),
            evaluations_text(front).map(|rows| format!("{EVALUATIONS_HEADER}\n{rows}")),
        )?;
        write(
            self.dir.join(names::KNEE),
            serde_json::to_string_pretty(knee)
                .map(|json| json + "\n")
                .map_err(io::Error::other),
        )?;
        for sub in [names::TRAJECTORIES, names::PREDICTED] {
            let d = self.dir.join(sub);
            fs::create_dir_all(&d).map_err(at(&d))?;
        }
        for p in paths {
            let t = &p.trajectory;
            let rows = (0..t.x.len()).map(|i| TrajectoryRow {
                step: i as u64,
                x: t.x[i],
                y: t.y[i],
                z: t.z[i],
            });
            write(
                names::trajectory(&self.dir, p.id),
                csv_text(rows).map(|rows| format!("{TRAJECTORY_HEADER}\n{rows}")),
            )?;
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
                write(
                    names::predicted(&self.dir, p.id),
                    csv_text(rows).map(|rows| format!("{PREDICTED_HEADER}\n{rows}")),
                )?;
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
        // The running digests are those of the bytes on disk.
        for (name, d) in fa.digests().files() {
            assert_eq!(
                d,
                FileDigest::of(&fs::read(a.join(name)).unwrap()),
                "{name}"
            );
        }
        assert_eq!(
            fa.timings,
            FileDigest::of(&fs::read(a.join("timings.csv")).unwrap())
        );
        drop(fa);
        // b: one generation, a checkpoint, then a half-written second generation, then resume.
        let mut fb = TrialFiles::create(&b).unwrap();
        fb.append(&record(0..4)).unwrap();
        fb.save_timings_digest(4).unwrap();
        let digests = fb.digests();
        fb.append(&record(4..6)).unwrap();
        // The next checkpoint's digest was written, the checkpoint itself not.
        fb.save_timings_digest(6).unwrap();
        drop(fb);
        let mut half = OpenOptions::new()
            .append(true)
            .open(b.join("timings.csv"))
            .unwrap();
        write!(half, "7,local-1,0.").unwrap();
        drop(half);
        TrialFiles::verify(&b, &digests, 4).unwrap();
        assert_eq!(
            TrialFiles::holds_results(&b).unwrap(),
            Some(b.join("evaluations.csv"))
        );
        let mut fb = TrialFiles::resume(&b, digests, 4).unwrap();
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
    }

    #[test]
    fn verify_names_the_file_that_changed() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("t");
        assert_eq!(TrialFiles::holds_results(&dir).unwrap(), None);
        let mut f = TrialFiles::create(&dir).unwrap();
        assert_eq!(
            TrialFiles::holds_results(&dir).unwrap(),
            None,
            "headers only"
        );
        f.append(&record(0..3)).unwrap();
        f.save_timings_digest(3).unwrap();
        let digests = f.digests();
        let json = serde_json::to_string(&digests).unwrap();
        assert!(json.contains("\"fnv1a64\":\""), "{json}");
        assert_eq!(serde_json::from_str::<FileDigests>(&json).unwrap(), digests);
        TrialFiles::verify(&dir, &digests, 3).unwrap();
        let refused_at = |r: Result<(), VerifyError>| {
            let err = r.unwrap_err();
            assert!(matches!(err, VerifyError::Altered { .. }), "{err}");
            let text = err.to_string();
            assert!(text.contains("timings.digest.json"), "{text}");
            text
        };
        let refused = |name: &str| {
            let err = TrialFiles::verify(&dir, &digests, 3).unwrap_err();
            assert!(matches!(err, VerifyError::Altered { .. }), "{err}");
            let text = err.to_string();
            assert!(
                text.contains(&dir.join(name).display().to_string()),
                "{text}"
            );
            text
        };
        for name in [
            "evaluations.csv",
            "genomes.jsonl",
            "generations.csv",
            "timings.csv",
        ] {
            let path = dir.join(name);
            let good = fs::read(&path).unwrap();
            // A flipped byte inside the recorded bytes.
            let mut bad = good.clone();
            bad[good.len() / 2] ^= 1;
            fs::write(&path, &bad).unwrap();
            assert!(refused(name).contains("changed"));
            // Cut short.
            fs::write(&path, &good[..good.len() - 1]).unwrap();
            assert!(refused(name).contains("shorter"));
            // Gone.
            fs::remove_file(&path).unwrap();
            assert!(refused(name).contains("missing"));
            fs::write(&path, &good).unwrap();
            TrialFiles::verify(&dir, &digests, 3).unwrap();
        }
        // The digest of timings.csv: another checkpoint's, or gone.
        assert!(refused_at(TrialFiles::verify(&dir, &digests, 4)).contains("records no digest"));
        fs::remove_file(dir.join("timings.digest.json")).unwrap();
        assert!(refused_at(TrialFiles::verify(&dir, &digests, 3)).contains("missing"));
    }

    #[test]
    fn an_append_error_names_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("t");
        let mut f = TrialFiles::create(&dir).unwrap();
        fs::remove_file(dir.join("genomes.jsonl")).unwrap();
        let err = f.append(&record(0..2)).unwrap_err();
        assert_eq!(err.path, dir.join("genomes.jsonl"));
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
