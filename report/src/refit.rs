//! Fitting robots the run never fitted: AFPO evolves without regression and fits only its knee
//! robot after evolution, so a knee picked again under another setting ([`crate::repick`]) or
//! the highest-efficacy robot the report shows (Figure 6) has no equations in the run's files.
//!
//! Each robot is simulated again from its genome (`front-genomes.jsonl`) and fitted as the run
//! would have fitted it: the manifest's `evaluation_with_regression` settings and the seed of
//! the robot's own evaluation stream, (run seed, method, trial, "evaluation", robot id), which is
//! the stream the run's final task of that robot uses. The evaluations run in this process,
//! spread over the machine's cores.
//!
//! A fit is the run's only when the episode simulated again is the run's: its efficacy has the
//! bits the run recorded ([`Refit::run_episode`]). On other physics than the run's it is not,
//! and the fit of AFPO's highest-efficacy robot is left out with a note, in the page, Figure 6's
//! CSV (its role says so) and `summary.json` (`physics.refits_left_out`), rather than shown as
//! the robot's.

use std::collections::{BTreeMap, BTreeSet};

use evolution::Streams;
use rayon::prelude::*;
use results::{FitSummary, KneeRecord, Method, Track, names};
use sim_core::{EvaluationConfig, Genome};

use crate::ReportError;
use crate::load::{Run, Trial};

/// A robot fitted by the report, not by the run.
#[derive(Debug, Clone, PartialEq)]
pub struct Refit {
    /// The efficacy of the episode simulated again (the run's, unless the physics changed).
    pub efficacy: f64,
    /// The fit; `None` when the episode diverged (the run would have had none either).
    pub fit: Option<FitSummary>,
    /// The predicted path at every step (step, x, y), as `predicted/<id>.csv` would hold it.
    pub predicted: Option<Track>,
    /// The episode is the run's: `efficacy` has the bits of the run's recorded efficacy of the
    /// robot (its front row, else its evaluation). `false` on other physics than the run's.
    pub run_episode: bool,
}

impl Refit {
    /// The knee record of front robot `row` with this fit (as `Trial::finish` writes it).
    pub fn knee_record(&self, row: &results::EvaluationRow, found_knee: bool) -> KneeRecord {
        KneeRecord::new(row.id, row.efficacy, row.age, self.fit.as_ref(), found_knee)
    }
}

/// One robot to fit: its method, trial number and id.
pub type Wanted = (Method, u32, u64);

/// The evaluation settings with regression and the run seed, from the run's manifest.
fn settings(run: &Run) -> Result<(EvaluationConfig, u64), ReportError> {
    let path = run.dir.join(names::MANIFEST);
    let bad = |reason: String| ReportError::BadFile {
        path: path.clone(),
        reason,
    };
    let manifest = run.manifest_json.as_ref().ok_or_else(|| {
        bad("missing or not valid JSON: the run's fit settings are unknown".into())
    })?;
    let config = manifest
        .get("evaluation_with_regression")
        .ok_or_else(|| bad("no evaluation_with_regression: the run's fit settings".into()))?;
    let config: EvaluationConfig = serde::Deserialize::deserialize(config)
        .map_err(|e| bad(format!("evaluation_with_regression: {e}")))?;
    if config.regression.is_none() {
        return Err(bad("evaluation_with_regression.regression is null".into()));
    }
    for (field, n) in [
        ("steps", Some(config.episode.steps)),
        ("horizon", config.episode.horizon),
    ] {
        if let Some(n) = n.filter(|&n| n > crate::replays::MAX_STEPS) {
            return Err(bad(format!(
                "evaluation_with_regression.episode.{field} = {n} is more than any run simulates \
                 (at most {})",
                crate::replays::MAX_STEPS
            )));
        }
    }
    let seed = run
        .settings()
        .and_then(|s| s.number("seed"))
        .ok_or_else(|| bad("experiment.seed is missing".into()))?;
    Ok((config, seed))
}

/// The trial `(method, number)` of `run`.
fn trial(run: &Run, method: Method, number: u32) -> Option<&Trial> {
    run.trials_of(method).iter().find(|t| t.number == number)
}

/// Simulates and fits every robot of `wanted` (in that order) as the run would have; an error
/// names the file or robot that made it impossible.
pub fn fit(run: &Run, wanted: &[Wanted]) -> Result<Vec<Refit>, ReportError> {
    if wanted.is_empty() {
        return Ok(Vec::new());
    }
    let (config, seed) = settings(run)?;
    let mut jobs: Vec<(Genome, sim_core::Seed)> = Vec::with_capacity(wanted.len());
    let mut genomes: BTreeMap<(Method, u32), BTreeMap<u64, Genome>> = BTreeMap::new();
    for &(method, number, id) in wanted {
        let t = trial(run, method, number).ok_or_else(|| ReportError::BadFile {
            path: run.dir.join(method.name()),
            reason: format!("no trial {number} to fit robot {id} of"),
        })?;
        let found = match genomes.entry((method, number)) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let ids: BTreeSet<u64> = wanted
                    .iter()
                    .filter(|w| (w.0, w.1) == (method, number))
                    .map(|w| w.2)
                    .collect();
                e.insert(crate::replays::genomes(t, &ids).map_err(|reason| {
                    ReportError::BadFile {
                        path: t.dir.join(names::FRONT_GENOMES),
                        reason,
                    }
                })?)
            }
        };
        let genome = found
            .get(&id)
            .ok_or_else(|| ReportError::BadFile {
                path: t.dir.join(names::FRONT_GENOMES),
                reason: format!("no genome of robot {id}"),
            })?
            .clone();
        jobs.push((genome, Streams::new(seed, method, number).evaluation(id)));
    }
    // In job order, spread over the machine's cores.
    let outcomes: Vec<_> = jobs
        .par_iter()
        .map(|(genome, seed)| sim_core::evaluate(genome, &config, *seed))
        .collect();
    outcomes
        .into_iter()
        .zip(wanted)
        .map(|(o, &(method, number, id))| {
            let e = o.map_err(|e| ReportError::BadFile {
                path: run.dir.join(names::MANIFEST),
                reason: format!("{method} trial {number} robot {id} cannot be evaluated: {e}"),
            })?;
            let recorded = trial(run, method, number).and_then(|t| {
                t.front
                    .iter()
                    .find(|r| r.id == id)
                    .or_else(|| t.evaluations.get(&id))
                    .map(|r| r.efficacy)
            });
            let predicted = e.fit.as_ref().map(|f| Track {
                step: (0..f.predicted_x.len()).map(|i| i as f64).collect(),
                x: f.predicted_x.clone(),
                y: f.predicted_y.clone(),
            });
            Ok(Refit {
                efficacy: e.efficacy,
                fit: e.fit.as_ref().map(FitSummary::from),
                predicted,
                run_episode: recorded.map(f64::to_bits) == Some(e.efficacy.to_bits()),
            })
        })
        .collect()
}

/// Fits the highest-efficacy robot of AFPO's sample trial (Figure 6) when the run did not:
/// one evaluation, stored in the trial's [`Trial::refits`]. A robot that cannot be fitted (no
/// genome, no fit settings) is a note in the returned list, not an error.
pub fn sample_best(run: &mut Run) -> Vec<String> {
    let method = Method::Afpo;
    let Some(t) = crate::figure::sample_trial(run, method) else {
        return Vec::new();
    };
    let Some(best) = t
        .front
        .iter()
        .max_by(|a, b| a.efficacy.total_cmp(&b.efficacy))
    else {
        return Vec::new();
    };
    let (number, id) = (t.number, best.id);
    let fitted = best.fit.is_some()
        || t.refits.contains_key(&id)
        || t.knee.as_ref().is_some_and(|k| k.id == id);
    if fitted || t.knee.is_none() {
        return Vec::new();
    }
    match fit(run, &[(method, number, id)]) {
        Ok(mut r) => {
            let mut refit = r.remove(0);
            let mut notes = Vec::new();
            if !refit.run_episode {
                let run_physics = run.physics().unwrap_or("not recorded");
                notes.push(format!(
                    "{method} trial {number}: its highest-efficacy robot {id} is not fitted: \
                     simulated again on {} it walks {} m where the run recorded {} m (the run's \
                     physics: {run_physics}), so its episode is not the run's and a fit would be \
                     of another",
                    sim_core::PHYSICS,
                    refit.efficacy,
                    best.efficacy
                ));
                refit.fit = None;
                refit.predicted = None;
            }
            if let Some(t) = run
                .trials
                .get_mut(&method)
                .and_then(|ts| ts.iter_mut().find(|t| t.number == number))
            {
                t.refits.insert(id, refit);
            }
            notes
        }
        Err(e) => vec![format!(
            "{method} trial {number}: its highest-efficacy robot {id} could not be fitted by \
             the report ({e})"
        )],
    }
}
