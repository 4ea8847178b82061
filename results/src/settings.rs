//! The experiment's settings by name: one list of every key of `manifest.json`'s `experiment`
//! (each also a flag and `--config` key of `coordinator run`, spelled with `-` for `_`), what it
//! means and the paper's value. The coordinator's help text comes from it and a test holds its
//! typed settings to it; the report reads the manifest generically and shows its rows in this
//! order, so a setting that changes results is shown wherever it is recorded.

/// One setting of the experiment: it changes a run's results, so it is recorded in the manifest
/// and every checkpoint, and a resume refuses to change it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Setting {
    /// Its key in `manifest.json` (`afpo_knee`).
    pub key: &'static str,
    /// What it sets, one line (the flag's help text before its default).
    pub about: &'static str,
    /// Its value in the paper's experiment, as the report shows it.
    pub paper: &'static str,
}

impl Setting {
    /// Its name as a flag and a `--config` key (`afpo-knee`).
    pub fn flag(&self) -> String {
        self.key.replace('_', "-")
    }
}

/// Every setting of the experiment, in the order the report shows them.
pub const EXPERIMENT: [Setting; 12] = [
    Setting {
        key: "method",
        about: "Which methods to evolve",
        paper: "both",
    },
    Setting {
        key: "trials",
        about: "Independent trials per method",
        paper: "30",
    },
    Setting {
        key: "generations",
        about: "Generations after the initial population",
        paper: "50",
    },
    Setting {
        key: "population",
        about: "Parents kept each generation",
        paper: "25",
    },
    Setting {
        key: "steps",
        about: "Physics steps per training episode",
        paper: "10000",
    },
    Setting {
        key: "horizon",
        about: "Steps simulated, at least --steps; the fit scores the steps after --steps as a \
                holdout (column holdout_predictability)",
        paper: "none (no holdout)",
    },
    Setting {
        key: "objective",
        about: "PRECOG's second objective: predictability (the paper) or holdout (needs \
                --horizon)",
        paper: "predictability",
    },
    Setting {
        key: "preset",
        about: "Robot preset: paper or original",
        paper: "paper",
    },
    Setting {
        key: "regression",
        about: "Symbolic-regression budget: fast (beam search), skeleton (its seed engine alone) \
                or paper (PySR as the paper ran it)",
        paper: "PySR",
    },
    Setting {
        key: "knee",
        about: "The kneed release the knee step follows: kneed-0.8.5 (the authors') or kneed-0.9",
        paper: "kneed-0.8.5",
    },
    Setting {
        key: "afpo_knee",
        about: "The curve of AFPO's knee: efficacy-over-age (x = age) or age-over-efficacy \
                (x = efficacy, the order of the authors' call)",
        paper: "age-over-efficacy",
    },
    Setting {
        key: "seed",
        about: "The run seed every random stream derives from",
        paper: "-",
    },
];

/// The setting of `key`, if it is one.
pub fn setting(key: &str) -> Option<&'static Setting> {
    EXPERIMENT.iter().find(|s| s.key == key)
}

/// What the setting of `key` sets; the key itself for one that is not in [`EXPERIMENT`] (a test
/// of the coordinator holds every key of its settings to the list).
pub fn about(key: &'static str) -> &'static str {
    setting(key).map_or(key, |s| s.about)
}

/// A value of the experiment as a page shows it: a string without its quotes, `null` as `none`
/// (an unset optional setting such as `horizon`), anything else as JSON.
pub fn show(value: &serde_json::Value) -> String {
    match value {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Null => "none".to_string(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_unique_and_flags_are_kebab_case() {
        let mut keys: Vec<&str> = EXPERIMENT.iter().map(|s| s.key).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), EXPERIMENT.len());
        assert_eq!(
            setting("afpo_knee").map(Setting::flag),
            Some("afpo-knee".into())
        );
        assert_eq!(about("nonesuch"), "nonesuch");
        assert_eq!(show(&serde_json::Value::Null), "none");
        assert_eq!(show(&serde_json::json!("paper")), "paper");
        assert_eq!(show(&serde_json::json!(2000)), "2000");
    }
}
