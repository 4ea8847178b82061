//! Undoing what a quarantined worker gave a trial. Results are used (selected on, appended to
//! `evaluations.csv`) as soon as they arrive; only a sample of remote results is verified first.
//! When a worker is caught lying later, every step of a trial that used one of its results is
//! redone from the trial's state before that step: the files are cut back to where they stood then
//! (as a resume from a checkpoint would), the state is restored, and the step's tasks run again on
//! the workers still trusted. Evaluation is deterministic, so the redone steps give the true values
//! and the files come out as if the liar had never joined.
//!
//! A trial keeps its state before each of its recent steps and a thinning set of older ones (all
//! of the last [`RECENT`], then ever sparser, about `4 log2(generations)` in all), plus the names of
//! the workers whose results each step used. A rollback goes to the newest kept state at or before
//! the first step the liar touched.

use std::collections::{BTreeMap, BTreeSet};

use results::FileMark;

use crate::experiment::trial::{Step, TrialState};

/// Steps whose state before them is always kept.
pub const RECENT: u32 = 8;

/// The state of a trial before one step, and where its files stood then.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The trial's checkpointable state.
    pub state: TrialState,
    /// Where the trial's appended files stood.
    pub files: FileMark,
}

/// What a trial needs to undo steps: kept states and who contributed to each step.
#[derive(Debug, Default)]
pub struct History {
    snapshots: BTreeMap<u32, Snapshot>,
    workers: BTreeMap<u32, BTreeSet<String>>,
}

/// The ordinal of a step: generations by number, the final front after all of them.
pub fn ordinal(step: Step) -> Option<u32> {
    match step {
        Step::Generation(g) => Some(g),
        Step::Final => Some(u32::MAX),
        Step::Done => None,
    }
}

impl History {
    /// Record that the step `at` (see [`ordinal`]), started from `before`, used results of
    /// `workers`.
    pub fn record(&mut self, at: u32, before: Snapshot, workers: impl IntoIterator<Item = String>) {
        self.snapshots.insert(at, before);
        self.workers.insert(at, workers.into_iter().collect());
        self.thin(at);
    }

    /// Keep every snapshot of the last [`RECENT`] steps, then one in 2, 4, 8, ... as they age,
    /// and always the first.
    fn thin(&mut self, now: u32) {
        if now == u32::MAX {
            return;
        }
        let first = self.snapshots.keys().next().copied();
        self.snapshots.retain(|&k, _| {
            let age = now.saturating_sub(k);
            if Some(k) == first || k == u32::MAX || age <= RECENT {
                return true;
            }
            let spacing = (age / RECENT).next_power_of_two();
            k.is_multiple_of(spacing)
        });
    }

    /// Steps kept to undo (for tests and logs).
    pub fn kept(&self) -> usize {
        self.snapshots.len()
    }

    /// If a step used a result of a worker `distrusted` says must not stand, the state to go back
    /// to (the newest kept one at or before the first such step), forgetting everything after it.
    pub fn rewind(&mut self, distrusted: impl Fn(&str) -> bool) -> Option<(u32, Snapshot)> {
        let first = self
            .workers
            .iter()
            .find(|(_, names)| names.iter().any(|n| distrusted(n)))
            .map(|(&at, _)| at)?;
        let (&at, _) = self.snapshots.range(..=first).next_back()?;
        let snapshot = self.snapshots.remove(&at)?;
        self.snapshots.split_off(&at);
        self.workers.split_off(&at);
        Some((at, snapshot))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::settings::Experiment;
    use crate::experiment::trial::{EvaluationConfigs, Trial};
    use results::Method;

    fn snapshot(next_id: u64) -> Snapshot {
        let experiment = Experiment::default();
        let trial = Trial::new(
            &experiment,
            Method::Precog,
            0,
            EvaluationConfigs::new(&experiment),
        );
        let mut state = trial.state().clone();
        state.next_id = next_id;
        Snapshot {
            state,
            files: FileMark::default(),
        }
    }

    #[test]
    fn rewinds_to_the_first_step_a_distrusted_worker_touched() {
        let mut h = History::default();
        for g in 0..5 {
            let who = if g == 2 { "liar" } else { "honest" };
            h.record(g, snapshot(u64::from(g)), [who.to_string()]);
        }
        assert!(h.rewind(|n| n == "nobody").is_none());
        let (at, s) = h.rewind(|n| n == "liar").expect("a rewind");
        assert_eq!((at, s.state.next_id), (2, 2));
        // Everything from step 2 on is forgotten; the earlier steps stay.
        assert!(h.rewind(|n| n == "liar").is_none());
        assert_eq!(h.kept(), 2);
        let (at, _) = h.rewind(|n| n == "honest").expect("a rewind");
        assert_eq!(at, 0);
    }

    #[test]
    fn old_snapshots_thin_out_and_a_rewind_goes_to_an_earlier_one() {
        let mut h = History::default();
        for g in 0..1000 {
            let who = if g == 500 { "liar" } else { "honest" };
            h.record(g, snapshot(u64::from(g)), [who.to_string()]);
        }
        assert!(h.kept() < 60, "{} snapshots kept", h.kept());
        let (at, s) = h.rewind(|n| n == "liar").expect("a rewind");
        assert!(at <= 500 && at > 250, "rewound to {at}");
        assert_eq!(s.state.next_id, u64::from(at));
    }

    #[test]
    fn the_final_step_is_undone_too() {
        let mut h = History::default();
        h.record(0, snapshot(0), ["honest".to_string()]);
        h.record(u32::MAX, snapshot(9), ["liar".to_string()]);
        let (at, s) = h.rewind(|n| n == "liar").expect("a rewind");
        assert_eq!((at, s.state.next_id), (u32::MAX, 9));
    }
}
