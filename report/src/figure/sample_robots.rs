//! Figure 6: the highest-efficacy, knee and most predictable robots of the sample trial's final
//! front.

use super::trajectories::{self, Shown, Trajectories};
use super::{Out, Section, sample_trial, stem};
use crate::ReportError;
use crate::load::Run;
use results::EvaluationRow;

/// What the figure draws.
#[derive(Debug, Clone, Default)]
pub struct SampleRobots {
    /// Per method, the shown robots of its sample trial.
    pub methods: Vec<Trajectories>,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// The three robots of each method's sample trial, with their paths read.
pub fn data(run: &Run) -> Result<SampleRobots, ReportError> {
    let mut out = SampleRobots::default();
    for method in run.methods() {
        let Some(trial) = sample_trial(run, method) else {
            continue;
        };
        let Some(knee) = &trial.knee else {
            out.missing.push(format!(
                "{method} trial {}: not finished (no knee.json)",
                trial.number
            ));
            continue;
        };
        let best = trial
            .front
            .iter()
            .max_by(|a, b| a.efficacy.total_cmp(&b.efficacy));
        let predictable = trial
            .front
            .iter()
            .filter(|e| e.predictability().is_some_and(|p| !p.is_nan()))
            .max_by(|a, b| {
                a.predictability()
                    .unwrap_or(f64::NEG_INFINITY)
                    .total_cmp(&b.predictability().unwrap_or(f64::NEG_INFINITY))
            });
        if trial.front.is_empty() {
            out.missing
                .push(format!("{method} trial {}: no front.csv", trial.number));
        }
        let from_eval = |role: &str, e: &EvaluationRow| Shown {
            role: role.into(),
            trial,
            id: e.id,
            efficacy: e.efficacy,
            predictability: e.predictability(),
            eq_x: e.eq_x().map(str::to_string),
            eq_y: e.eq_y().map(str::to_string),
        };
        let mut shown = Vec::new();
        if let Some(b) = best {
            // AFPO's best robot is fitted by the report when the run did not (`crate::refit`).
            // When it is the knee, the knee's fit is its own.
            let refit = trial.refits.get(&b.id);
            let mut robot = from_eval("highest efficacy", b);
            if b.fit.is_none() && b.id == knee.id {
                robot.predictability = knee.predictability;
                robot.eq_x = knee.eq_x.clone();
                robot.eq_y = knee.eq_y.clone();
            } else if refit.is_some_and(|f| !f.run_episode) && b.fit.is_none() {
                robot.role =
                    "highest efficacy (not fitted: simulated again, not the run's episode)".into();
            } else if let Some(f) = refit
                .and_then(|f| f.fit.as_ref())
                .filter(|_| b.fit.is_none())
            {
                robot.role = "highest efficacy (fitted by the report)".into();
                robot.predictability = Some(f.predictability);
                robot.eq_x = Some(f.eq_x.clone());
                robot.eq_y = Some(f.eq_y.clone());
            }
            shown.push(robot);
        }
        shown.push(Shown {
            role: "knee".into(),
            trial,
            id: knee.id,
            efficacy: knee.efficacy,
            predictability: knee.predictability,
            eq_x: knee.eq_x.clone(),
            eq_y: knee.eq_y.clone(),
        });
        if let Some(p) = predictable {
            shown.push(from_eval("most predictable", p));
        }
        let robots = trajectories::read(run, &shown, &mut out.missing)?;
        out.methods.push(Trajectories { method, robots });
    }
    Ok(out)
}

/// Writes `sample-robots-<method>.csv` and draws `sample-robots-<method>.svg`.
pub fn draw(sample: SampleRobots, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "sample-robots".into(),
        title: "Highest-efficacy, knee and most predictable robots of one trial (paper Figure 6)"
            .into(),
        caption: "From the final Pareto front (front.csv) of the sample trial: the robot with the \
                  highest efficacy, the knee robot (knee.json) and the robot with the highest \
                  predictability; simulated (solid) and predicted (dashed) paths and their \
                  equations. AFPO fits only its knee robot, after evolution; the report fits AFPO's \
                  highest-efficacy robot itself in the same way (simulated again from its genome \
                  with the run's fit settings and the robot's own evaluation stream), so only \
                  AFPO's other robots have no prediction. When the episode simulated again is not \
                  the run's (other physics than the run's), the robot is left unfitted and its \
                  role says so."
            .into(),
        missing: sample.missing,
        ..Section::default()
    };
    for m in &sample.methods {
        trajectories::draw(
            m.method,
            &stem::sample_robots(m.method),
            &m.robots,
            out,
            &mut s,
        )?;
    }
    Ok(s)
}
