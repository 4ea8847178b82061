//! `manifest.json`: what a run is, one type for its writer and its readers.
//!
//! [`Manifest`] is generic over the experiment's settings `E` and the evaluation settings `C`.
//! The coordinator writes and strictly reads back `Manifest<Experiment, EvaluationConfig>` (its
//! typed config, through [`ExperimentConfig`]: [`Manifest::new`], [`Manifest::write`],
//! [`Manifest::read`], which refuses a manifest that is not exactly what its experiment gives in
//! this version). A reader such as the report must also read manifests of older formats and
//! partial ones: it deserializes `Manifest` (`Manifest<ExperimentSettings, serde_json::Value>`),
//! where the experiment's settings are read by name (every key kept, whatever the format), a
//! missing field takes its default (empty, `0` or `None`), and unknown fields are ignored.
//!
//! [`Provenance`] is shared by writer and reader: the coordinator records it in `manifest.json`
//! (the session that created the run) and in every session of `run.json`.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sim_core::EvaluationConfig;

use crate::method::Method;
use crate::names;
use crate::store::write_atomic;

/// The experiment settings of `manifest.json` (`experiment.*`) as a tolerant reader sees them:
/// every key as it is written, read by name (the names and their meanings are
/// [`crate::settings::EXPERIMENT`]), so a reader shows settings of older and newer formats alike
/// and never spells the keys apart from that list.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ExperimentSettings(pub serde_json::Map<String, serde_json::Value>);

impl ExperimentSettings {
    /// The value of `key` as written (`null` included); `None` when absent.
    pub fn get(&self, key: &str) -> Option<&serde_json::Value> {
        self.0.get(key)
    }

    /// The value of `key` when it is a string.
    pub fn text(&self, key: &str) -> Option<&str> {
        self.get(key).and_then(serde_json::Value::as_str)
    }

    /// The value of `key` when it is a whole number.
    pub fn number(&self, key: &str) -> Option<u64> {
        self.get(key).and_then(serde_json::Value::as_u64)
    }

    /// Every key and value, in the file's key order.
    pub fn iter(&self) -> impl Iterator<Item = (&String, &serde_json::Value)> {
        self.0.iter()
    }
}

/// The seed root of one trial, as recorded in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialSeed {
    /// The method.
    pub method: Method,
    /// The trial.
    pub trial: u32,
    /// `Seed::root(seed).label(method).index(trial)`.
    pub seed: u64,
}

/// `manifest.json`: what the run is (apart from its provenance, a pure function of its
/// experiment). The default parameters are the tolerant reader's (see the module docs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(bound(
    serialize = "E: Serialize, C: Serialize",
    deserialize = "E: Deserialize<'de> + Default, C: Deserialize<'de>"
))]
pub struct Manifest<E = ExperimentSettings, C = serde_json::Value> {
    /// The program that wrote it (empty when absent).
    #[serde(default)]
    pub program: String,
    /// The layout version (0 when absent).
    #[serde(default)]
    pub format: u32,
    /// The experiment.
    #[serde(default)]
    pub experiment: E,
    /// The full evaluation settings of tasks with regression.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation_with_regression: Option<C>,
    /// The full evaluation settings of tasks without regression.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation_without_regression: Option<C>,
    /// Every trial's seed root.
    #[serde(default)]
    pub seeds: Vec<TrialSeed>,
    /// The build, machine and command line of the session that created the run (not part of
    /// its results: resuming checks everything but this; absent before the key existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

/// A program's typed experiment config, as its runs' manifests record it.
pub trait ExperimentConfig: Clone + PartialEq + Default + Serialize + DeserializeOwned {
    /// The layout version the program writes (and alone resumes).
    const FORMAT: u32;

    /// The program that writes (and may resume) runs of this config.
    fn program() -> String;

    /// The full evaluation settings of its tasks with (`true`) or without regression.
    fn evaluation_config(&self, regression: bool) -> EvaluationConfig;

    /// Every trial's seed root.
    fn seeds(&self) -> Vec<TrialSeed>;
}

/// Why a manifest cannot be written, or read back to resume its run.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The directory holds no run.
    #[error("{0}: not a precog run (no readable manifest.json)")]
    NotARun(PathBuf),
    /// The file is not a manifest.
    #[error("{path}: corrupted manifest: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The manifest belongs to another program version, or is not what its experiment gives.
    #[error("{path}: {reason}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
    /// Writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
}

impl<E: ExperimentConfig> Manifest<E, EvaluationConfig> {
    /// The manifest of a new run of `experiment`.
    pub fn new(experiment: &E) -> Self {
        Manifest {
            program: E::program(),
            format: E::FORMAT,
            experiment: experiment.clone(),
            evaluation_with_regression: Some(experiment.evaluation_config(true)),
            evaluation_without_regression: Some(experiment.evaluation_config(false)),
            seeds: experiment.seeds(),
            provenance: None,
        }
    }

    /// The same manifest recording `provenance`.
    pub fn with_provenance(self, provenance: Provenance) -> Self {
        Manifest {
            provenance: Some(provenance),
            ..self
        }
    }

    /// Write it atomically into `run`.
    pub fn write(&self, run: &Path) -> Result<(), ManifestError> {
        let path = run.join(names::MANIFEST);
        let io = |source| ManifestError::Io {
            path: path.clone(),
            source,
        };
        let mut text = serde_json::to_string_pretty(self).map_err(|e| io(io::Error::other(e)))?;
        text.push('\n');
        write_atomic(&path, text.as_bytes()).map_err(io)
    }

    /// Read the manifest of a run to resume, and check that this program wrote it and that it
    /// is exactly what its experiment gives in this version (its provenance apart).
    pub fn read(run: &Path) -> Result<Self, ManifestError> {
        let path = run.join(names::MANIFEST);
        let text =
            fs::read_to_string(&path).map_err(|_| ManifestError::NotARun(run.to_path_buf()))?;
        let manifest: Self = serde_json::from_str(&text).map_err(|e| ManifestError::Corrupt {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        if manifest.program != E::program() || manifest.format != E::FORMAT {
            return Err(ManifestError::Mismatch {
                path,
                reason: format!(
                    "written by {} (format {}), this is {} (format {}); resume it with that version",
                    manifest.program,
                    manifest.format,
                    E::program(),
                    E::FORMAT
                ),
            });
        }
        let results_part = Manifest {
            provenance: None,
            ..manifest.clone()
        };
        if results_part != Self::new(&manifest.experiment) {
            return Err(ManifestError::Mismatch {
                path,
                reason: "its evaluation settings or seeds differ from what its experiment gives in this version".into(),
            });
        }
        Ok(manifest)
    }
}

/// Where results came from: the program as built, and the machine and command that ran it.
///
/// Not part of a run's results: two runs of the same config on different machines, or with
/// different `--out` or worker counts, differ here and nowhere else.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Provenance {
    /// The program as built.
    pub build: Build,
    /// The machine and command line of the session.
    pub host: Host,
}

/// Facts fixed when the program was compiled; `None` where the build could not know them (no
/// git checkout, say).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Build {
    /// The program and its version, `precog-coordinator 0.1.0`.
    pub program: Option<String>,
    /// The git commit the program was built from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub commit: Option<String>,
    /// Whether tracked files differed from that commit when it was built.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dirty: Option<bool>,
    /// `rustc --version` of the compiler.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rustc: Option<String>,
    /// The rapier3d version linked in (from `Cargo.lock`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rapier3d: Option<String>,
    /// The symbolic_regression version linked in (from `Cargo.lock`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub symbolic_regression: Option<String>,
    /// The physics of its episodes, `sim_core::PHYSICS` (absent in runs made before the key
    /// existed: stock rapier3d 0.36.1 or its byte-identical stage-1 patches).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub physics: Option<String>,
}

/// Facts of the session that ran: `None` where the operating system does not tell.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Host {
    /// The command line, program first, its secrets redacted (also when read: see
    /// [`crate::redact`]).
    #[serde(deserialize_with = "crate::redact::deserialize_redacted")]
    pub command_line: Vec<String>,
    /// The host name.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hostname: Option<String>,
    /// The operating system, distribution and kernel where known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub os: Option<String>,
    /// The CPU model.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu: Option<String>,
    /// Cores (hardware threads) available to the process.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cores: Option<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_format_1_manifest_without_horizon_or_objective() {
        let m: Manifest = serde_json::from_str(
            r#"{"program":"precog-coordinator 0.1.0","format":1,
                "experiment":{"trials":5,"method":"both","generations":50,"population":10,
                "seed":0,"preset":"paper","regression":"fast","steps":2000},
                "seeds":[{"method":"precog","trial":0,"seed":5417386249924264806}]}"#,
        )
        .unwrap();
        assert_eq!(m.format, 1);
        assert_eq!(m.seeds[0].method, Method::Precog);
        assert_eq!(m.experiment.number("trials"), Some(5));
        assert_eq!(m.experiment.text("method"), Some("both"));
        assert_eq!(m.experiment.get("horizon"), None);
        assert_eq!(m.experiment.text("objective"), None);
    }

    #[test]
    fn tells_a_null_horizon_from_an_absent_one() {
        let m: Manifest =
            serde_json::from_str(r#"{"experiment":{"horizon":null,"objective":"holdout"}}"#)
                .unwrap();
        assert_eq!(m.experiment.get("horizon"), Some(&serde_json::Value::Null));
        assert_eq!(m.experiment.text("objective"), Some("holdout"));
        let m: Manifest = serde_json::from_str(r#"{"experiment":{"horizon":3000}}"#).unwrap();
        assert_eq!(m.experiment.number("horizon"), Some(3000));
    }

    #[test]
    fn reads_provenance_and_tolerates_parts_of_it() {
        let m: Manifest = serde_json::from_str(
            r#"{"provenance":{"build":{"program":"precog-coordinator 0.1.0","commit":"abc",
                "dirty":false,"future":1},"host":{"command_line":["coordinator","--trials","2"],
                "cores":2}}}"#,
        )
        .unwrap();
        let p = m.provenance.unwrap();
        assert_eq!(p.build.commit.as_deref(), Some("abc"));
        assert_eq!(p.build.rustc, None);
        assert_eq!(p.host.command_line, ["coordinator", "--trials", "2"]);
        assert_eq!(p.host.cores, Some(2));
        assert_eq!(p.host.hostname, None);
        let back: Provenance = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn a_partial_manifest_is_all_none() {
        let m: Manifest = serde_json::from_str("{}").unwrap();
        assert_eq!(m, Manifest::default());
        let odd: Manifest = serde_json::from_str(r#"{"experiment":{"trials":"five"}}"#).unwrap();
        assert_eq!(odd.experiment.number("trials"), None);
        assert_eq!(odd.experiment.text("trials"), Some("five"));
        assert!(serde_json::from_str::<Manifest>(r#"{"experiment":[1]}"#).is_err());
    }
}
