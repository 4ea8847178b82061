//! Reading a finished run under other knee settings (`coordinator report DIR --knee ...
//! --afpo-knee ...`): which robot is a trial's knee depends on the `kneed` release and on the
//! curve AFPO's front is read on (`docs/knee.md`), but not on anything else of the run, so the
//! knee step is done again on every trial's saved final front (`front.csv`) without running
//! anything again, and the run directory is only read.
//!
//! A new PRECOG knee keeps the fit it was selected with (in `front.csv`). A new AFPO knee was
//! never fitted (AFPO fits only its knee, after evolution): it is simulated again and fitted
//! ([`crate::refit`]) with the run's settings and the robot's own evaluation stream, which is
//! what the run's final task of that robot would have computed. The re-picked report is then the
//! report a run made with these settings from the start would have had.

use std::fmt;
use std::path::{Path, PathBuf};

use evolution::{AfpoCurve, Curve, FrontPoint, KneedVersion, pick};
use results::{KneeDirection, KneeRecord, Method, SecondObjective, names};
use serde::{Deserialize, Serialize};

use crate::ReportError;
use crate::load::{self, Run, Trial};
use crate::refit::{self, Refit, Wanted};

/// The file of a re-picked report that says what it is (beside `index.html`).
pub const RECORD: &str = "repicked.json";

/// The two knee settings: one reading of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Variant {
    /// The `kneed` release.
    pub knee: KneedVersion,
    /// The curve AFPO's front is read on.
    pub afpo_knee: AfpoCurve,
}

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}, AFPO {}", self.knee, self.afpo_knee.name())
    }
}

impl Variant {
    /// The settings `run` was made with (its manifest; the defaults where it predates them).
    pub fn of(run: &Run) -> Result<Variant, ReportError> {
        let bad = |field: &str, value: &str, e: &dyn fmt::Display| ReportError::BadFile {
            path: run.dir.join(names::MANIFEST),
            reason: format!("experiment.{field} = {value:?}: {e}"),
        };
        let s = run.settings().cloned().unwrap_or_default();
        let d = Variant::default();
        Ok(Variant {
            knee: match s.text("knee") {
                Some(v) => v.parse().map_err(|e| bad("knee", v, &e))?,
                None => d.knee,
            },
            afpo_knee: match s.text("afpo_knee") {
                Some(v) => v.parse().map_err(|e| bad("afpo_knee", v, &e))?,
                None => d.afpo_knee,
            },
        })
    }
}

/// One trial's knee under the new reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialKnee {
    /// The method.
    pub method: Method,
    /// The trial.
    pub trial: u32,
    /// The run's knee robot.
    pub run_knee: u64,
    /// The knee robot now.
    pub knee: KneeRecord,
    /// The report fitted it (it was never fitted by the run).
    pub refitted: bool,
}

/// What a re-picked report is: `repicked.json`, and (without the knees) `summary.json`'s
/// `repicked`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Repicked {
    /// The run directory read, as given.
    pub from: PathBuf,
    /// The settings the run was made with.
    pub run: Variant,
    /// The settings the knees were picked again with.
    pub variant: Variant,
    /// Trials whose knee robot changed.
    pub changed_knees: usize,
    /// Knee robots the report simulated and fitted again.
    pub refitted_knees: usize,
    /// Every finished trial's knee (`repicked.json` only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub knees: Vec<TrialKnee>,
}

/// The knee robot of a finished `t` under `variant`, with whether kneedle found a knee: the
/// knee step of `Trial::knee` on the saved front (PRECOG's predictability, -inf when missing;
/// AFPO's age in the final population). `None` for a trial without a front.
fn knee_of(t: &Trial, variant: Variant) -> Option<(&results::EvaluationRow, bool)> {
    let spec = t.method.spec();
    let curve = match spec.knee_direction {
        KneeDirection::Decreasing => Curve::Precog,
        KneeDirection::Increasing => Curve::Afpo(variant.afpo_knee),
    };
    let front: Vec<FrontPoint> = t
        .front
        .iter()
        .map(|r| FrontPoint {
            id: r.id,
            efficacy: r.efficacy,
            y: match spec.second {
                SecondObjective::Predictability => r.predictability().unwrap_or(f64::NEG_INFINITY),
                SecondObjective::Age => f64::from(r.age),
            },
        })
        .collect();
    let k = pick(&front, curve, variant.knee)?;
    t.front.iter().find(|r| r.id == k.id).map(|r| (r, k.found))
}

/// The knee record of front robot `row` with the fit it was selected with (PRECOG).
fn fitted_record(row: &results::EvaluationRow, found_knee: bool) -> KneeRecord {
    Refit {
        efficacy: row.efficacy,
        fit: row.fit.clone(),
        predicted: None,
        run_episode: true,
    }
    .knee_record(row, found_knee)
}

/// Picks every finished trial's knee of `run` again under `variant`, fitting the new AFPO knees,
/// and returns the run as a run made with `variant` would read (its manifest's knee settings
/// included) with the record of what changed.
pub fn repick(mut run: Run, variant: Variant) -> Result<(Run, Repicked), ReportError> {
    let run_variant = Variant::of(&run)?;
    let mut knees: Vec<TrialKnee> = Vec::new();
    let mut wanted: Vec<Wanted> = Vec::new();
    for method in run.methods() {
        for t in run.trials_of(method) {
            let Some(old) = &t.knee else { continue };
            let Some((row, found)) = knee_of(t, variant) else {
                continue;
            };
            let refitted = !method.spec().fits_during_evolution && row.id != old.id;
            let knee = if row.id == old.id {
                KneeRecord {
                    found_knee: found,
                    ..old.clone()
                }
            } else {
                fitted_record(row, found)
            };
            if refitted {
                wanted.push((method, t.number, row.id));
            }
            knees.push(TrialKnee {
                method,
                trial: t.number,
                run_knee: old.id,
                knee,
                refitted,
            });
        }
    }
    let refits = refit::fit(&run, &wanted)?;
    let mut notes = Vec::new();
    for (k, refit) in knees.iter_mut().filter(|k| k.refitted).zip(refits) {
        let t = trial_mut(&mut run, k.method, k.trial);
        let row = t
            .front
            .iter()
            .find(|r| r.id == k.knee.id)
            .expect("the knee is on the front");
        if refit.efficacy.to_bits() != row.efficacy.to_bits() {
            notes.push(format!(
                "{} trial {} robot {}: simulated again it walks {} m, the run recorded {} m (the \
                 physics differs from the run's), so its fit is not the one the run would have made",
                k.method, k.trial, k.knee.id, refit.efficacy, row.efficacy
            ));
        }
        k.knee = refit.knee_record(row, k.knee.found_knee);
        t.refits.insert(k.knee.id, refit);
    }
    run.missing.append(&mut notes);
    for k in &knees {
        trial_mut(&mut run, k.method, k.trial).knee = Some(k.knee.clone());
    }
    set_manifest(&mut run, variant);
    let record = Repicked {
        from: run.dir.clone(),
        run: run_variant,
        variant,
        changed_knees: knees.iter().filter(|k| k.knee.id != k.run_knee).count(),
        refitted_knees: knees.iter().filter(|k| k.refitted).count(),
        knees,
    };
    run.repicked = Some(Repicked {
        knees: Vec::new(),
        ..record.clone()
    });
    Ok((run, record))
}

fn trial_mut(run: &mut Run, method: Method, number: u32) -> &mut Trial {
    run.trials
        .get_mut(&method)
        .and_then(|ts| ts.iter_mut().find(|t| t.number == number))
        .expect("a trial of the run")
}

/// The manifest as a run made with `variant` would have written it.
fn set_manifest(run: &mut Run, variant: Variant) {
    if let Some(m) = &mut run.manifest {
        m.experiment
            .0
            .insert("knee".into(), variant.knee.name().into());
        m.experiment
            .0
            .insert("afpo_knee".into(), variant.afpo_knee.name().into());
    }
    if let Some(e) = run
        .manifest_json
        .as_mut()
        .and_then(|m| m.get_mut("experiment"))
        .and_then(|e| e.as_object_mut())
    {
        e.insert("knee".into(), variant.knee.name().into());
        e.insert("afpo_knee".into(), variant.afpo_knee.name().into());
    }
}

/// A re-picked report directory read back for a comparison: the run it came from with the knees
/// of its `repicked.json` (no evaluation); `None` when `dir` is no re-picked report.
pub fn load_report(dir: &Path) -> Result<Option<Run>, ReportError> {
    let path = dir.join(RECORD);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    let record: Repicked = serde_json::from_str(&text).map_err(|e| ReportError::BadFile {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    let mut run = load::load(&record.from).map_err(|e| ReportError::BadFile {
        path: path.clone(),
        reason: format!("the run it was picked from cannot be read: {e}"),
    })?;
    for k in &record.knees {
        let t = run
            .trials
            .get_mut(&k.method)
            .and_then(|ts| ts.iter_mut().find(|t| t.number == k.trial))
            .ok_or_else(|| ReportError::BadFile {
                path: path.clone(),
                reason: format!(
                    "{} trial {} is not in {}",
                    k.method,
                    k.trial,
                    record.from.display()
                ),
            })?;
        t.knee = Some(k.knee.clone());
    }
    set_manifest(&mut run, record.variant);
    run.repicked = Some(Repicked {
        knees: Vec::new(),
        ..record
    });
    Ok(Some(run))
}

/// The page's section on the re-pick: the reading, the run it came from, the knees that changed.
pub fn section(r: &Repicked, knees: &[TrialKnee]) -> crate::figure::Section {
    use std::fmt::Write as _;
    let esc = crate::figure::esc;
    let mut html = format!(
        "<p>The knees of <code>{}</code> (made with {}) picked again under <b>{}</b> from every \
         trial's saved final front, nothing of the run re-run: {} knee robot(s) changed, {} of \
         them (AFPO's, never fitted by the run) simulated again and fitted with the run's \
         settings and their own evaluation streams. The run directory was only read.</p>",
        esc(&r.from.display().to_string()),
        esc(&r.run.to_string()),
        esc(&r.variant.to_string()),
        r.changed_knees,
        r.refitted_knees
    );
    let changed: Vec<&TrialKnee> = knees.iter().filter(|k| k.knee.id != k.run_knee).collect();
    if !changed.is_empty() {
        html.push_str(
            "<table><tr><th>method</th><th>trial</th><th>run's knee</th><th>knee now</th>\
             <th>efficacy (m)</th><th>predictability</th><th>age</th><th>kneedle found a knee</th></tr>",
        );
        for k in changed {
            let _ = write!(
                html,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2}</td><td>{}</td>\
                 <td>{}</td><td>{}</td></tr>",
                k.method,
                k.trial,
                k.run_knee,
                k.knee.id,
                k.knee.efficacy,
                k.knee
                    .predictability
                    .map_or_else(|| "-".to_string(), |p| format!("{p:.4}")),
                k.knee.age,
                if k.knee.found_knee { "yes" } else { "no" }
            );
        }
        html.push_str("</table>\n");
    }
    crate::figure::Section {
        id: "repicked".into(),
        title: format!("Knees picked again: {}", r.variant),
        caption: String::new(),
        html,
        ..crate::figure::Section::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_run() -> Run {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/sample-run");
        load::load(&dir).expect("the committed sample run")
    }

    #[test]
    fn the_runs_own_settings_pick_the_runs_own_knees() {
        let run = sample_run();
        let own = Variant::of(&run).unwrap();
        assert_eq!(own, Variant::default());
        let mut n = 0;
        for method in run.methods() {
            for t in run.trials_of(method) {
                let knee = t.knee.as_ref().unwrap();
                let (row, found) = knee_of(t, own).unwrap();
                assert_eq!(
                    (row.id, found),
                    (knee.id, knee.found_knee),
                    "{method} {}",
                    t.number
                );
                assert_eq!(row.age, knee.age);
                n += 1;
            }
        }
        assert_eq!(n, 10);
        // Re-picking under the run's own settings changes nothing and fits nothing.
        let (again, record) = repick(run.clone(), own).unwrap();
        assert_eq!((record.changed_knees, record.refitted_knees), (0, 0));
        for method in run.methods() {
            for (a, b) in run.trials_of(method).iter().zip(again.trials_of(method)) {
                assert_eq!(a.knee, b.knee);
            }
        }
    }

    #[test]
    fn other_settings_change_knees_and_the_manifest_says_so() {
        let run = sample_run();
        let variant = Variant {
            knee: KneedVersion::Kneed09,
            afpo_knee: AfpoCurve::EfficacyOverAge,
        };
        // kneed 0.9 moves PRECOG knees only (AFPO's would need fitting): no evaluation here.
        let changed: Vec<u32> = run
            .trials_of(Method::Precog)
            .iter()
            .filter(|t| knee_of(t, variant).unwrap().0.id != t.knee.as_ref().unwrap().id)
            .map(|t| t.number)
            .collect();
        assert!(
            !changed.is_empty(),
            "kneed 0.9 changes no PRECOG knee of the sample run"
        );
        let afpo_same = run
            .trials_of(Method::Afpo)
            .iter()
            .all(|t| knee_of(t, variant).unwrap().0.id == t.knee.as_ref().unwrap().id);
        if afpo_same {
            let (again, record) = repick(run, variant).unwrap();
            assert_eq!(record.changed_knees, changed.len());
            assert_eq!(record.refitted_knees, 0);
            assert_eq!(Variant::of(&again).unwrap(), variant);
            let e = &again.manifest_json.as_ref().unwrap()["experiment"];
            assert_eq!(e["knee"], "kneed-0.9");
            for t in again.trials_of(Method::Precog) {
                let k = t.knee.as_ref().unwrap();
                let row = t.front.iter().find(|r| r.id == k.id).unwrap();
                // A PRECOG knee keeps the fit it was selected with.
                assert_eq!(k.predictability, row.predictability());
                assert_eq!(k.eq_x.as_deref(), row.eq_x());
            }
        }
    }
}
