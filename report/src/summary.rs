//! `summary.json`: each method's best-performing population (its knee robots), their mean and
//! standard deviation, and the one-sided Mann-Whitney U tests of the paper.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::effect::{self, Effect, Equivalence};
use super::load::{METHODS, Run, Trial};
use super::stats::{self, Alternative, MannWhitney};
use results::Method;

/// The paper's mean knee efficacy: AFPO, PRECOG.
pub const PAPER_EFFICACY: (f64, f64) = (17.21, 14.55);
/// The paper's mean knee predictability (R^2): AFPO, PRECOG.
pub const PAPER_PREDICTABILITY: (f64, f64) = (0.797, 0.972);
/// The significance level of the paper's claims.
pub const ALPHA: f64 = 0.05;
/// Fewest trials of each method for a result to be called a reproduction; with fewer it is a
/// demonstration (the paper ran 30).
pub const REPRODUCTION_TRIALS: usize = 10;

/// One knee robot: the robot kneedle picked from one trial's final front.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KneeRobot {
    /// Trial number.
    pub trial: u32,
    /// Robot id within the trial.
    pub id: u64,
    /// Task efficacy.
    pub efficacy: f64,
    /// Predictability; `null` when not fitted, or not finite (a failed fit scores -infinity,
    /// which JSON cannot hold).
    pub predictability: Option<f64>,
    /// Whether kneedle found a knee; `false` for a fallback (the front's highest-efficacy robot,
    /// taken when there is no knee).
    #[serde(default = "found")]
    pub found_knee: bool,
}

/// Summaries written before `found_knee` existed only held found knees.
fn found() -> bool {
    true
}

/// A value of each objective; `null` where it cannot be computed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Scores {
    /// Of task efficacy.
    pub efficacy: Option<f64>,
    /// Of predictability.
    pub predictability: Option<f64>,
}

/// One method's best-performing population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// Trials of the method in the run, finished or not.
    #[serde(default)]
    pub trials: usize,
    /// Finished trials: the knees the tests compare.
    #[serde(default)]
    pub finished_trials: usize,
    /// Knees that are fallbacks (`found_knee = false`).
    #[serde(default)]
    pub fallback_knees: usize,
    /// The knee robot of every finished trial, in trial order.
    pub knees: Vec<KneeRobot>,
    /// Means over the knees.
    pub mean: Scores,
    /// Sample standard deviations (n - 1) over the knees.
    pub std: Scores,
    /// How many knees had age 0 in their final population (AFPO: the final generation's random
    /// newcomer); knees of runs that did not record it count as not newborn.
    #[serde(default)]
    pub newborn_knees: usize,
}

/// A Mann-Whitney U test result: `u` is PRECOG's U statistic.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UTest {
    /// U of the PRECOG sample.
    pub u: f64,
    /// One-sided p-value.
    pub p: f64,
    /// How large the difference is (absent in summaries written before it existed).
    #[serde(default)]
    pub effect: Option<Effect>,
}

/// The bootstrap seed of the median difference of each objective's test: fixed, so the
/// interval is the same on every build (efficacy 1, predictability 2).
pub const MEDIAN_BOOTSTRAP_SEEDS: [u64; 2] = [1, 2];

/// The two one-sided tests of the paper (`docs/model.md`); `null` when a method has no knees.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Tests {
    /// PRECOG's efficacy less than AFPO's.
    pub efficacy: Option<UTest>,
    /// PRECOG's predictability greater than AFPO's.
    pub predictability: Option<UTest>,
    /// The paper's "equal efficacy" as an equivalence reading of the knees' mean efficacy: the
    /// smallest margin at which TOST at 5% calls the means equivalent (no margin is chosen;
    /// [`effect::EQUIVALENCE_ALPHA`]).
    #[serde(default)]
    pub efficacy_equivalence: Option<Equivalence>,
}

/// The content of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Per method present (`precog`, `afpo`).
    pub methods: BTreeMap<String, MethodSummary>,
    /// The Mann-Whitney U tests.
    pub tests: Tests,
    /// Fewer than [`REPRODUCTION_TRIALS`] finished trials of a method: the result demonstrates
    /// the pipeline but is no reproduction of the paper's finding.
    #[serde(default)]
    pub demonstration: bool,
    /// The knees were picked again under other settings than the run's (`coordinator report
    /// DIR --knee ... --afpo-knee ...`): which, and from which run. Absent for the run's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repicked: Option<crate::repick::Repicked>,
    /// The physics the report simulated on, beside the run's: which replays are the run's own
    /// and which fits were left out. Absent in reports made before the record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<Physics>,
}

/// The physics of a report's replays and fits (`summary.json`'s `physics`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Physics {
    /// The run's, from its manifest (`provenance.build.physics`); `null` in runs made before the
    /// record (on stock rapier3d 0.36.1 or its byte-identical stage-1 patches).
    pub run: Option<String>,
    /// This build's ([`sim_core::PHYSICS`]).
    pub report: String,
    /// Replay pages kept from the run's previous report: the run's own episodes.
    pub replays_kept: usize,
    /// Replay pages simulated again on this build's physics, which is not the run's.
    pub replays_other_physics: usize,
    /// Robots the report would have fitted but left out, since their episode simulated again is
    /// not the run's ("afpo trial 0 robot 12").
    pub refits_left_out: Vec<String>,
    /// Robots fitted by the report on an episode that is not the run's, and used so (the knees
    /// of `coordinator report --knee ...` on other physics; each also a note of the report).
    pub refits_other_physics: Vec<String>,
}

/// The knees and statistics of `run`, plus notes on what could not be counted.
pub fn summarize(run: &Run) -> (Summary, Vec<String>) {
    let mut notes = Vec::new();
    let mut methods = BTreeMap::new();
    let mut raw: BTreeMap<Method, [Vec<f64>; 2]> = BTreeMap::new();
    for method in METHODS {
        let trials = run.trials_of(method);
        if trials.is_empty() {
            continue;
        }
        let (summary, samples) = method_summary(method, trials, &mut notes);
        methods.insert(method.to_string(), summary);
        raw.insert(method, samples);
    }
    let test = |objective: usize, alt| -> Option<UTest> {
        let x = &raw.get(&Method::Precog)?[objective];
        let y = &raw.get(&Method::Afpo)?[objective];
        let effect = effect::effect(x, y, alt, MEDIAN_BOOTSTRAP_SEEDS[objective]);
        stats::mann_whitney_u(x, y, alt).map(|MannWhitney { u, p, .. }| UTest { u, p, effect })
    };
    let equivalence = || {
        let x = &raw.get(&Method::Precog)?[0];
        let y = &raw.get(&Method::Afpo)?[0];
        effect::equivalence_bound(x, y)
    };
    let tests = Tests {
        efficacy: test(0, Alternative::Less),
        predictability: test(1, Alternative::Greater),
        efficacy_equivalence: equivalence(),
    };
    if tests.efficacy.is_none() {
        notes.push(
            "the Mann-Whitney tests need finished trials (knee.json) of both PRECOG and AFPO"
                .to_string(),
        );
    }
    let finished = |m: Method| {
        methods
            .get(m.name())
            .map_or(0, |s: &MethodSummary| s.knees.len())
    };
    let demonstration = finished(Method::Precog).min(finished(Method::Afpo)) < REPRODUCTION_TRIALS;
    (
        Summary {
            methods,
            tests,
            demonstration,
            repicked: run.repicked.clone(),
            physics: None,
        },
        notes,
    )
}

/// One method's knees, their means and deviations, and its knee scores as the tests read them
/// (efficacy, predictability); notes on knees that lack a score.
fn method_summary(
    method: Method,
    trials: &[Trial],
    notes: &mut Vec<String>,
) -> (MethodSummary, [Vec<f64>; 2]) {
    let newborn_knees = trials
        .iter()
        .filter(|t| t.knee.as_ref().is_some_and(|k| k.newborn))
        .count();
    let mut knees = Vec::new();
    let (mut eff, mut pred) = (Vec::new(), Vec::new());
    for t in trials {
        let Some(k) = &t.knee else { continue };
        knees.push(KneeRobot {
            trial: t.number,
            id: k.id,
            efficacy: k.efficacy,
            predictability: k.predictability.filter(|p| p.is_finite()),
            found_knee: k.found_knee,
        });
        eff.push(k.efficacy);
        match k.predictability {
            Some(p) if !p.is_nan() => pred.push(p),
            _ => notes.push(format!(
                "{method} trial {}: the knee robot has no predictability",
                t.number
            )),
        }
    }
    let failed = pred.iter().filter(|p| !p.is_finite()).count();
    if failed > 0 {
        notes.push(format!(
            "{method}: {failed} knee robot(s) have predictability -infinity (a failed fit); \
             they count in the rank test but leave the mean and std undefined"
        ));
    }
    let me = stats::moments(&eff);
    let mp = stats::moments(&pred).filter(|_| failed == 0);
    let fallback_knees = knees.iter().filter(|k| !k.found_knee).count();
    let summary = MethodSummary {
        trials: trials.len(),
        finished_trials: knees.len(),
        fallback_knees,
        newborn_knees,
        knees,
        mean: Scores {
            efficacy: me.map(|m| m.mean),
            predictability: mp.map(|m| m.mean),
        },
        std: Scores {
            efficacy: me.and_then(|m| m.std),
            predictability: mp.and_then(|m| m.std),
        },
    };
    (summary, [eff, pred])
}

/// Whether the paper's finding reproduced, as a plain sentence.
pub fn verdict(summary: &Summary) -> String {
    let (Some(e), Some(p)) = (summary.tests.efficacy, summary.tests.predictability) else {
        return "Cannot tell whether the paper's finding reproduced: the tests need the knee \
                robots of finished trials of both PRECOG and AFPO."
            .to_string();
    };
    let n = |m: &str| summary.methods.get(m).map_or(0, |s| s.knees.len());
    let more_predictable = p.p < ALPHA;
    let not_less_efficacious = e.p >= ALPHA;
    let pred_floor = at_floor(p, n("precog"), n("afpo"));
    let pred_clause = if more_predictable {
        format!(
            "PRECOG's knee robots are significantly more predictable than AFPO's (p = {})",
            fmt_p(p.p)
        )
    } else {
        format!(
            "PRECOG's knee robots are not significantly more predictable than AFPO's (p = {}{})",
            fmt_p(p.p),
            pred_floor
        )
    };
    let (precog, afpo) = (n("precog"), n("afpo"));
    let eff_clause = if not_less_efficacious {
        format!(
            "their efficacy is not significantly lower (p = {}{})",
            fmt_p(e.p),
            at_floor(e, precog, afpo)
        )
    } else {
        format!("their efficacy is significantly lower (p = {})", fmt_p(e.p))
    };
    let head = match (
        summary.demonstration,
        more_predictable && not_less_efficacious,
    ) {
        (false, true) => "The paper's finding reproduced".to_string(),
        (false, false) => "The paper's finding did not reproduce".to_string(),
        (true, agrees) => format!(
            "A demonstration, not a reproduction (fewer than {REPRODUCTION_TRIALS} trials a \
             side); its knees {} the paper's finding",
            if agrees { "agree with" } else { "do not show" }
        ),
    };
    let mut s = format!(
        "{head}: {pred_clause}, and {eff_clause}; one-sided Mann-Whitney U tests at the 0.05 level, \
         {precog} PRECOG and {afpo} AFPO trials."
    );
    let fallbacks: usize = summary.methods.values().map(|m| m.fallback_knees).sum();
    if fallbacks > 0 {
        s.push_str(&format!(
            " {fallbacks} of the knee robots are fallbacks (no knee found), not knees."
        ));
    }
    s
}

/// What the sample sizes allow, when it matters: ", the smallest p N and M trials allow" when a
/// test's p is at the floor of its sample sizes, ", and N and M trials allow no p below F" when
/// that floor is not below [`ALPHA`] (no outcome could be significant), else nothing.
fn at_floor(t: UTest, precog: usize, afpo: usize) -> String {
    match t.effect {
        Some(e) if t.p <= e.smallest_p * (1.0 + 1e-9) => {
            format!(", the smallest p {precog} and {afpo} trials allow")
        }
        Some(e) if e.smallest_p >= ALPHA => format!(
            "; {precog} and {afpo} trials allow no p below {}",
            fmt_p(e.smallest_p)
        ),
        _ => String::new(),
    }
}

/// A p-value for the page: 3 significant digits.
pub fn fmt_p(p: f64) -> String {
    if p < 1e-3 {
        format!("{p:.2e}")
    } else {
        format!("{p:.3}")
    }
}
