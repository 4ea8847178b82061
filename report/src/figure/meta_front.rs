//! Figure 5: simulated vs predicted paths of the meta-Pareto front of the knee robots over all
//! trials (per method).

use super::trajectories::{self, Shown, Trajectories};
use super::{Out, Section, pareto_front, spread, stem};
use crate::ReportError;
use crate::load::{Run, Trial};
use results::KneeRecord;

/// At most this many robots of a front are shown.
const SHOWN: usize = 6;

/// What the figure draws.
#[derive(Debug, Clone, Default)]
pub struct MetaFront {
    /// Per method, the shown robots of its meta-front, in decreasing efficacy.
    pub methods: Vec<Trajectories>,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// The knee robots of each method not dominated in (efficacy, predictability) by another,
/// at most `SHOWN` of them spread along the front, with their paths read.
pub fn data(run: &Run) -> Result<MetaFront, ReportError> {
    let mut out = MetaFront::default();
    for method in run.methods() {
        let knees: Vec<(&Trial, &KneeRecord)> = run
            .trials_of(method)
            .iter()
            .filter_map(|t| t.knee.as_ref().map(|k| (t, k)))
            .filter(|(_, k)| k.predictability.is_some_and(f64::is_finite))
            .collect();
        if knees.is_empty() {
            out.missing.push(format!("no fitted {method} knee robots"));
            continue;
        }
        let ided: Vec<(u64, f64, f64)> = knees
            .iter()
            .map(|(_, k)| (k.id, k.efficacy, k.predictability.unwrap_or(f64::NAN)))
            .collect();
        let mut front = pareto_front(&ided);
        front.sort_by(|&a, &b| ided[b].1.total_cmp(&ided[a].1));
        let shown: Vec<Shown> = spread(front.len(), SHOWN)
            .into_iter()
            .enumerate()
            .map(|(rank, i)| {
                let (t, k) = knees[front[i]];
                Shown {
                    role: format!("meta-front #{}", rank + 1),
                    trial: t,
                    id: k.id,
                    efficacy: k.efficacy,
                    predictability: k.predictability,
                    eq_x: k.eq_x.clone(),
                    eq_y: k.eq_y.clone(),
                }
            })
            .collect();
        let robots = trajectories::read(run, &shown, &mut out.missing)?;
        out.methods.push(Trajectories { method, robots });
    }
    Ok(out)
}

/// Writes `meta-front-<method>.csv` and draws `meta-front-<method>.svg`.
pub fn draw(meta: MetaFront, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "meta-front".into(),
        title: "Meta-Pareto front of the knee robots over all trials (paper Figure 5)".into(),
        caption: "The knee robots not dominated in (efficacy, predictability) by another knee \
                  robot of the same method, at most six of them spread along the front: simulated \
                  (solid) and predicted (dashed) x(t) in green and y(t) in blue, and the \
                  equations."
            .into(),
        missing: meta.missing,
        ..Section::default()
    };
    for m in &meta.methods {
        trajectories::draw(
            m.method,
            &stem::meta_front(m.method),
            &m.robots,
            out,
            &mut s,
        )?;
    }
    Ok(s)
}
