//! Every file name of a run directory, and the paths built from them. Nothing else in the
//! workspace spells these names.
//!
//! ```text
//! DIR/manifest.json            what the run is (its experiment and seeds)
//! DIR/run.json                 the wall-clock facts of every session
//! DIR/<method>/trial-NN/       one trial:
//!     evaluations.csv genomes.jsonl generations.csv timings.csv   appended per generation
//!     logbook.csv                                                 appended per generation
//!     checkpoint.json timings.digest.json hall-of-fame.json       after every generation
//!     front.csv knee.json trajectories/<id>.csv predicted/<id>.csv   when the trial finishes
//!     front-genomes.jsonl                                         (the front's genomes, for replays)
//! DIR/report/                  the report
//! ```

use std::path::{Path, PathBuf};

use crate::Method;

/// The run's manifest.
pub const MANIFEST: &str = "manifest.json";
/// The run's sessions.
pub const RUN_INFO: &str = "run.json";
/// Every evaluated robot of a trial.
pub const EVALUATIONS: &str = "evaluations.csv";
/// Every evaluated robot's genome, one JSON object a line.
pub const GENOMES: &str = "genomes.jsonl";
/// The surviving parents after every generation.
pub const GENERATIONS: &str = "generations.csv";
/// The wall-clock facts of every evaluation.
pub const TIMINGS: &str = "timings.csv";
/// One row per generation describing the parents (`results::logbook`).
pub const LOGBOOK: &str = "logbook.csv";
/// The best robot ever evaluated on each objective (`results::hall_of_fame`).
pub const HALL_OF_FAME: &str = "hall-of-fame.json";
/// A trial's checkpoint.
pub const CHECKPOINT: &str = "checkpoint.json";
/// The length and checksum of `timings.csv` at the trial's last checkpoints (wall-clock facts,
/// so not in the checkpoint, which is a pure function of the config).
pub const TIMINGS_DIGEST: &str = "timings.digest.json";
/// The final Pareto front.
pub const FRONT: &str = "front.csv";
/// The robot kneedle picked.
pub const KNEE: &str = "knee.json";
/// The genomes of the final front's robots (the knee among them), one JSON object a line as in
/// [`GENOMES`]: what the report's replays need, small enough to keep where `genomes.jsonl` is not.
pub const FRONT_GENOMES: &str = "front-genomes.jsonl";
/// The directory of the front robots' simulated paths.
pub const TRAJECTORIES: &str = "trajectories";
/// The directory of the fitted robots' predicted paths.
pub const PREDICTED: &str = "predicted";
/// The report's directory.
pub const REPORT: &str = "report";
/// Where a report is built before it replaces [`REPORT`].
pub const REPORT_STAGING: &str = "report.partial";

/// The directory of one trial's files.
pub fn trial_dir(run: &Path, method: Method, trial: u32) -> PathBuf {
    run.join(method.name()).join(trial_dir_name(trial))
}

/// The name of a trial's directory, `trial-NN`.
pub fn trial_dir_name(trial: u32) -> String {
    format!("trial-{trial:02}")
}

/// The trial number of a directory named `trial-NN`.
pub fn parse_trial_dir_name(name: &str) -> Option<u32> {
    name.strip_prefix("trial-")?.parse().ok()
}

/// A robot's simulated path in a trial directory.
pub fn trajectory(trial_dir: &Path, id: u64) -> PathBuf {
    trial_dir.join(TRAJECTORIES).join(format!("{id}.csv"))
}

/// A robot's predicted path in a trial directory.
pub fn predicted(trial_dir: &Path, id: u64) -> PathBuf {
    trial_dir.join(PREDICTED).join(format!("{id}.csv"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trial_paths() {
        let d = trial_dir(Path::new("run"), Method::Afpo, 3);
        assert_eq!(d, Path::new("run/afpo/trial-03"));
        assert_eq!(parse_trial_dir_name("trial-03"), Some(3));
        assert_eq!(parse_trial_dir_name("trial-x"), None);
        assert_eq!(
            trajectory(&d, 7),
            Path::new("run/afpo/trial-03/trajectories/7.csv")
        );
        assert_eq!(
            predicted(&d, 7),
            Path::new("run/afpo/trial-03/predicted/7.csv")
        );
    }
}
