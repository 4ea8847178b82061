//! `manifest.json` as a reader of a run needs it: what the run was configured to hold.
//!
//! The coordinator writes the full file (its `checkpoint::Manifest`, built from its typed
//! experiment config, which it also reads back strictly to resume). A reader such as the report
//! must also read manifests of older formats and partial ones, so every field here is optional,
//! unknown fields are ignored, and a missing field is `None` rather than an error.
//!
//! [`Provenance`] is shared by writer and reader: the coordinator records it in `manifest.json`
//! (the session that created the run) and in every session of `run.json`.

use serde::{Deserialize, Deserializer, Serialize};

/// The experiment settings of `manifest.json` (`experiment.*`), each `None` when absent.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(default)]
pub struct ExperimentSettings {
    /// Trials per method.
    pub trials: Option<u64>,
    /// The methods evolved: `precog`, `afpo` or `both`.
    pub method: Option<String>,
    /// Generations per trial.
    pub generations: Option<u64>,
    /// Population size.
    pub population: Option<u64>,
    /// The run seed.
    pub seed: Option<u64>,
    /// The physics preset.
    pub preset: Option<String>,
    /// The symbolic-regression budget.
    pub regression: Option<String>,
    /// Physics steps per training episode.
    pub steps: Option<u64>,
    /// Steps simulated: `None` when the manifest does not say (formats before the key existed),
    /// `Some(None)` when it says `null` (exactly `steps`).
    #[serde(deserialize_with = "present")]
    pub horizon: Option<Option<u64>>,
    /// PRECOG's second objective (`predictability` or `holdout`).
    pub objective: Option<String>,
}

/// `manifest.json`, tolerant of older and partial files.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(default)]
pub struct Manifest {
    /// The program that wrote it.
    pub program: Option<String>,
    /// The layout version.
    pub format: Option<u32>,
    /// The experiment.
    pub experiment: ExperimentSettings,
    /// Which program, built how, ran where (absent before the key existed).
    pub provenance: Option<Provenance>,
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
}

/// Facts of the session that ran: `None` where the operating system does not tell.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Host {
    /// The command line, program first.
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

/// A field that is present (even as `null`) is `Some`; an absent one takes the default `None`.
fn present<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(d).map(Some)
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
        assert_eq!(m.format, Some(1));
        assert_eq!(m.experiment.trials, Some(5));
        assert_eq!(m.experiment.method.as_deref(), Some("both"));
        assert_eq!(m.experiment.horizon, None);
        assert_eq!(m.experiment.objective, None);
    }

    #[test]
    fn tells_a_null_horizon_from_an_absent_one() {
        let m: Manifest =
            serde_json::from_str(r#"{"experiment":{"horizon":null,"objective":"holdout"}}"#)
                .unwrap();
        assert_eq!(m.experiment.horizon, Some(None));
        assert_eq!(m.experiment.objective.as_deref(), Some("holdout"));
        let m: Manifest = serde_json::from_str(r#"{"experiment":{"horizon":3000}}"#).unwrap();
        assert_eq!(m.experiment.horizon, Some(Some(3000)));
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
        assert!(serde_json::from_str::<Manifest>(r#"{"experiment":{"trials":"five"}}"#).is_err());
    }
}
