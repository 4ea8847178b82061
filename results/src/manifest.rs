//! `manifest.json` as a reader of a run needs it: what the run was configured to hold.
//!
//! The coordinator writes the full file (its `checkpoint::Manifest`, built from its typed
//! experiment config, which it also reads back strictly to resume). A reader such as the report
//! must also read manifests of older formats and partial ones, so every field here is optional,
//! unknown fields are ignored, and a missing field is `None` rather than an error.

use serde::{Deserialize, Deserializer};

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
    fn a_partial_manifest_is_all_none() {
        let m: Manifest = serde_json::from_str("{}").unwrap();
        assert_eq!(m, Manifest::default());
        assert!(serde_json::from_str::<Manifest>(r#"{"experiment":{"trials":"five"}}"#).is_err());
    }
}
