//! Atomic snapshots of each trial after every generation, the run's manifest, and the checks that
//! let `--resume` continue a run only from checkpoints that belong to it.
//!
//! A checkpoint file is one header line `precog-checkpoint <format> fnv1a64=<hex>` followed by
//! the JSON body; the hash covers the body bytes, so a torn or altered file is refused.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::experiment::evaluator::Method;
use crate::experiment::evolution::Streams;
use crate::experiment::settings::Experiment;
use crate::experiment::trial::TrialState;
use results::checksum::Fnv1a64;
use results::names::{self, trial_dir};
use results::{
    ExperimentConfig, FileDigests, ManifestError, TrialFiles, TrialSeed, VerifyError, write_atomic,
};
use sim_core::EvaluationConfig;

/// Version of the results layout ([`results::FORMAT`], beside the files it versions).
pub const FORMAT: u32 = results::FORMAT;
/// Name of a trial's checkpoint file inside its directory.
pub const CHECKPOINT_FILE: &str = names::CHECKPOINT;
/// Name of the run's manifest.
pub const MANIFEST_FILE: &str = names::MANIFEST;

/// The program that writes (and may resume) a run.
pub fn program_version() -> String {
    format!("precog-coordinator {}", env!("CARGO_PKG_VERSION"))
}

/// Why a run directory cannot be resumed; nothing in it has been changed.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The run's manifest is missing, damaged, or not this program's.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// A file is damaged.
    #[error("{path}: corrupted checkpoint: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A checkpoint belongs to another program version or config.
    #[error("{path}: {reason}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
    /// A trial's appended file is not what its checkpoint recorded (changed, cut short or
    /// missing), or a trial holds results but no checkpoint.
    #[error("{path}: {reason}; the trial cannot be resumed")]
    Altered {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
}

impl From<VerifyError> for CheckpointError {
    fn from(e: VerifyError) -> Self {
        match e {
            VerifyError::Altered { path, reason } => CheckpointError::Altered { path, reason },
            VerifyError::Io(e) => CheckpointError::Io {
                path: e.path,
                source: e.source,
            },
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// `manifest.json` of a run of this program: the results crate's one manifest type with the
/// typed experiment config (see [`results::manifest`]).
pub type Manifest = results::Manifest<Experiment, EvaluationConfig>;

impl ExperimentConfig for Experiment {
    const FORMAT: u32 = FORMAT;

    fn program() -> String {
        program_version()
    }

    fn evaluation_config(&self, regression: bool) -> EvaluationConfig {
        Experiment::evaluation_config(self, regression)
    }

    fn seeds(&self) -> Vec<TrialSeed> {
        self.method
            .methods()
            .into_iter()
            .flat_map(|method| {
                (0..self.trials).map(move |trial| TrialSeed {
                    method,
                    trial,
                    seed: Streams::new(self.seed, method, trial).root().0,
                })
            })
            .collect()
    }
}

/// A manifest that cannot be written or resumed stops the run as a checkpoint error would.
impl From<ManifestError> for crate::experiment::run::RunError {
    fn from(e: ManifestError) -> Self {
        CheckpointError::from(e).into()
    }
}

/// A trial's snapshot after a generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The program that wrote it.
    pub program: String,
    /// The experiment it belongs to.
    pub experiment: Experiment,
    /// Length and checksum of each of the trial's appended files when it was taken.
    pub files: FileDigests,
    /// The trial.
    pub state: TrialState,
}

impl Checkpoint {
    /// The path of a trial's checkpoint.
    pub fn path(run: &Path, method: Method, trial: u32) -> PathBuf {
        trial_dir(run, method, trial).join(CHECKPOINT_FILE)
    }

    /// Write it atomically beside the trial's files.
    pub fn save(&self, run: &Path) -> Result<(), CheckpointError> {
        let path = Self::path(run, self.state.method, self.state.trial);
        let body = serde_json::to_vec(self).map_err(|e| io_err(&path)(io::Error::other(e)))?;
        let mut bytes = format!(
            "precog-checkpoint {FORMAT} fnv1a64={:016x}\n",
            Fnv1a64::of(&body)
        )
        .into_bytes();
        bytes.extend_from_slice(&body);
        write_atomic(&path, &bytes).map_err(io_err(&path))
    }

    /// Read a trial's checkpoint, if it has one, and check that it belongs to `manifest`.
    pub fn load(
        run: &Path,
        manifest: &Manifest,
        method: Method,
        trial: u32,
    ) -> Result<Option<Self>, CheckpointError> {
        let path = Self::path(run, method, trial);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(&path)(e)),
        };
        let corrupt = |reason: String| CheckpointError::Corrupt {
            path: path.clone(),
            reason,
        };
        let split = bytes
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| corrupt("no header line".into()))?;
        let (header, body) = (
            String::from_utf8_lossy(&bytes[..split]),
            &bytes[split + 1..],
        );
        let hash = header
            .strip_prefix(&format!("precog-checkpoint {FORMAT} fnv1a64="))
            .ok_or_else(|| corrupt(format!("unexpected header {header:?}")))?;
        if hash != format!("{:016x}", Fnv1a64::of(body)) {
            return Err(corrupt("its contents do not match their checksum".into()));
        }
        let cp: Checkpoint = serde_json::from_slice(body).map_err(|e| corrupt(e.to_string()))?;
        let mismatch = |reason: String| CheckpointError::Mismatch {
            path: path.clone(),
            reason,
        };
        if cp.program != manifest.program {
            return Err(mismatch(format!(
                "written by {}, the run is {}",
                cp.program, manifest.program
            )));
        }
        if cp.experiment != manifest.experiment {
            return Err(mismatch(
                "written for a different config than the run's manifest.json".into(),
            ));
        }
        if cp.state.method != method || cp.state.trial != trial {
            return Err(mismatch(format!(
                "holds {} trial {}, not {method} trial {trial}",
                cp.state.method, cp.state.trial
            )));
        }
        TrialFiles::verify(&trial_dir(run, method, trial), &cp.files, cp.state.next_id)?;
        Ok(Some(cp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint of AFPO trial 1 of `e` in `run`, whose (fresh) files it records.
    fn checkpoint(e: &Experiment, run: &Path) -> Checkpoint {
        let mut files = TrialFiles::create(&trial_dir(run, Method::Afpo, 1)).unwrap();
        files.save_timings_digest(13).unwrap();
        Checkpoint {
            program: program_version(),
            experiment: e.clone(),
            files: files.digests(),
            state: TrialState {
                method: Method::Afpo,
                trial: 1,
                generations_done: 2,
                next_id: 13,
                parents: Vec::new(),
                finished: false,
                hall_of_fame: Default::default(),
            },
        }
    }

    #[test]
    fn a_parent_whose_fit_failed_resumes() {
        use crate::experiment::trial::Member;
        use results::{EvaluationRow, FitSummary};
        use sim_core::{Genome, Preset, Seed};
        let run = tempfile::tempdir().unwrap();
        let e = Experiment::default();
        let m = Manifest::new(&e);
        m.write(run.path()).unwrap();
        let failed = FitSummary {
            predictability: f64::NEG_INFINITY,
            r2_x: f64::NEG_INFINITY,
            r2_y: 0.5,
            eq_x: "0.0".into(),
            eq_y: "t".into(),
            complexity_x: 1,
            length_x: 1,
            complexity_y: 1,
            length_y: 1,
            holdout_predictability: Some(f64::NEG_INFINITY),
        };
        let mut cp = checkpoint(&e, run.path());
        cp.state.parents.push(Member {
            row: EvaluationRow {
                id: 4,
                parent_id: Some(1),
                generation: 2,
                age: 1,
                efficacy: 0.25,
                fit: Some(failed),
                diverged: false,
            },
            age: 2,
            genome: Genome::from_seed(Preset::Paper, Seed::root(4)),
        });
        cp.save(run.path()).unwrap();
        let text = fs::read_to_string(Checkpoint::path(run.path(), Method::Afpo, 1)).unwrap();
        assert!(
            !text.contains("\"predictability\":null") && text.contains("\"-inf\""),
            "{text}"
        );
        let back = Checkpoint::load(run.path(), &m, Method::Afpo, 1)
            .unwrap()
            .unwrap();
        assert_eq!(back, cp);
        let p = back.state.parents[0].predictability().unwrap();
        assert_eq!(p, f64::NEG_INFINITY);
    }

    #[test]
    fn round_trip_and_refusals() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path().to_path_buf();
        let e = Experiment {
            trials: 2,
            ..Experiment::default()
        };
        let m = Manifest::new(&e);
        assert_eq!(m.seeds.len(), 4);
        // Provenance is recorded but not checked on resume.
        let recorded = m.clone().with_provenance(results::Provenance {
            build: results::Build {
                program: Some(program_version()),
                ..results::Build::default()
            },
            host: results::Host {
                command_line: vec!["coordinator".into(), "--trials".into(), "2".into()],
                ..results::Host::default()
            },
        });
        recorded.write(&run).unwrap();
        assert_eq!(Manifest::read(&run).unwrap(), recorded);
        m.write(&run).unwrap();
        assert_eq!(Manifest::read(&run).unwrap(), m);
        assert!(
            Checkpoint::load(&run, &m, Method::Afpo, 1)
                .unwrap()
                .is_none()
        );
        let cp = checkpoint(&e, &run);
        cp.save(&run).unwrap();
        assert_eq!(
            Checkpoint::load(&run, &m, Method::Afpo, 1).unwrap(),
            Some(cp.clone())
        );

        // Another trial's file in this place.
        let err = Checkpoint::load(&run, &m, Method::Afpo, 0);
        assert!(err.unwrap().is_none());
        let path = Checkpoint::path(&run, Method::Afpo, 1);
        let good = fs::read(&path).unwrap();

        // A flipped byte.
        let mut bad = good.clone();
        let n = bad.len() - 5;
        bad[n] ^= 1;
        fs::write(&path, &bad).unwrap();
        let err = Checkpoint::load(&run, &m, Method::Afpo, 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains("corrupted checkpoint"), "{err}");

        // Truncated.
        fs::write(&path, &good[..good.len() / 2]).unwrap();
        assert!(Checkpoint::load(&run, &m, Method::Afpo, 1).is_err());

        // A different config.
        let other = Experiment {
            steps: 5,
            ..e.clone()
        };
        checkpoint(&other, &run).save(&run).unwrap();
        let err = Checkpoint::load(&run, &m, Method::Afpo, 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains("different config"), "{err}");

        // Files shorter than the checkpoint says.
        let mut long = checkpoint(&e, &run);
        long.files.evaluations.len = 100_000;
        long.save(&run).unwrap();
        let err = Checkpoint::load(&run, &m, Method::Afpo, 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains("shorter"), "{err}");

        // A manifest of another version.
        let text = fs::read_to_string(run.join(MANIFEST_FILE)).unwrap();
        fs::write(
            run.join(MANIFEST_FILE),
            text.replace(&program_version(), "precog-coordinator 0.0.1"),
        )
        .unwrap();
        let err = Manifest::read(&run).unwrap_err().to_string();
        assert!(err.contains("0.0.1"), "{err}");
        assert!(
            Manifest::read(&run.join("nope"))
                .unwrap_err()
                .to_string()
                .contains("not a precog run")
        );
    }
}
