//! The report's replays: a self-contained page (the `replay` crate's, as `worker replay` writes)
//! for every knee robot and for every front robot of each method's sample trial, under
//! `report/replays/`, and the page's section that links them beside a picture of the robot.
//!
//! The robots are simulated again from their genomes (`front-genomes.jsonl`, which a trial writes
//! when it finishes; else the trial's `genomes.jsonl`) under the physics of the run's manifest
//! (`evaluation_without_regression.episode`), so a replay is the episode the run evaluated: the
//! replay's efficacy is checked against the run's, and a difference is reported. A run whose
//! manifest records other physics than this build's (or none: runs made before the record) gets
//! replays that say so plainly, in the section and in every page's title ([`physics_notice`]),
//! since the episode cannot be simulated again on the physics that made it. The predicted
//! path is that of the robot's fitted equations (the knee's in `knee.json`, the others' in
//! `evaluations.csv`), evaluated at the recorded steps.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::Path;

use replay::Predicted;
use results::{Method, names, read};
use sim_core::Genome;
use sim_core::episode::EpisodeConfig;
use sim_core::pose;

use super::ReportError;
use super::figure::{Section, esc, sample_trial};
use super::load::{Run, Trial};

/// The replays' directory inside the report.
pub const DIR: &str = "replays";
/// Most frames a replay page holds: every k-th step is recorded with k = ceil(steps / 400), so a
/// page is about 200 kB whatever the episode's length.
pub const MAX_FRAMES: usize = 400;
/// The picture of the robot (a still of a replay, as `docs/replay.md` makes it).
const ROBOT_PNG: &[u8] = include_bytes!("../../docs/robot.png");
/// Its name in the report.
pub const ROBOT: &str = "robot.png";

/// The replay pages written, by (method, trial, robot id), and the page's section.
#[derive(Debug, Clone, Default)]
pub struct Replays {
    pages: BTreeMap<(Method, u32, u64), String>,
    /// The section that links them.
    pub section: Section,
}

impl Replays {
    /// The page of a robot, relative to the report directory.
    pub fn link(&self, method: Method, trial: u32, id: u64) -> Option<String> {
        self.pages.get(&(method, trial, id)).cloned()
    }

    /// Every page, relative to the report directory.
    pub fn pages(&self) -> impl Iterator<Item = &String> {
        self.pages.values()
    }
}

/// The recording interval that keeps an `steps`-step episode within [`MAX_FRAMES`] frames.
pub fn every(steps: usize) -> usize {
    steps.div_ceil(MAX_FRAMES).max(1)
}

/// The genomes of `ids` in `trial`: from `front-genomes.jsonl`, else `genomes.jsonl`; `Err`
/// says why there are none.
pub(crate) fn genomes(trial: &Trial, ids: &BTreeSet<u64>) -> Result<BTreeMap<u64, Genome>, String> {
    let front = trial.dir.join(names::FRONT_GENOMES);
    let all = trial.dir.join(names::GENOMES);
    let file = if front.is_file() {
        front
    } else if all.is_file() {
        all
    } else {
        return Err(format!(
            "no {} or {} (a run of an older program, or its genomes were left out)",
            names::FRONT_GENOMES,
            names::GENOMES
        ));
    };
    let lines = read::genomes(&file).map_err(|e| e.to_string())?;
    let found: BTreeMap<u64, Genome> = lines
        .into_iter()
        .filter(|l| ids.contains(&l.id))
        .map(|l| (l.id, l.genome))
        .collect();
    Ok(found)
}

/// The physics the run evaluated with, from its manifest.
/// Most steps a replayed episode may simulate: more than any run the coordinator accepts (a
/// worker's result of 44 bytes per simulated step must fit its 16 MiB message limit with 64 KiB
/// to spare: 379,811 steps). A manifest asking for more is not a run's, and simulating it would
/// allocate its whole path first.
pub const MAX_STEPS: usize = 400_000;

fn episode_config(run: &Run) -> Result<EpisodeConfig, String> {
    let v = run
        .manifest_json
        .as_ref()
        .ok_or("manifest.json is missing")?
        .get("evaluation_without_regression")
        .and_then(|e| e.get("episode"))
        .ok_or("manifest.json has no evaluation_without_regression.episode")?;
    let config: EpisodeConfig = serde::Deserialize::deserialize(v)
        .map_err(|e| format!("manifest.json evaluation_without_regression.episode: {e}"))?;
    for (field, n) in [("steps", Some(config.steps)), ("horizon", config.horizon)] {
        if let Some(n) = n.filter(|&n| n > MAX_STEPS) {
            return Err(format!(
                "manifest.json evaluation_without_regression.episode.{field} = {n} is more than \
                 any run simulates (at most {MAX_STEPS})"
            ));
        }
    }
    Ok(config)
}

/// What the replays must say about their physics when it is not the run's: `None` when the
/// run's manifest records this build's physics ([`sim_core::PHYSICS`]), else the sentence.
/// A run made before the manifest recorded its physics was made on stock rapier3d 0.36.1 (or its
/// byte-identical stage-1 patches), which the current patches no longer reproduce bit for bit.
pub fn physics_notice(manifest: Option<&serde_json::Value>) -> Option<String> {
    let recorded = manifest
        .and_then(|m| m.pointer("/provenance/build/physics"))
        .and_then(|p| p.as_str());
    let run = match recorded {
        Some(p) if p == sim_core::PHYSICS => return None,
        Some(p) => format!("the run was made on {p}"),
        None => "the run's manifest records no physics (it was made before this record, on \
             stock rapier3d 0.36.1 or its byte-identical stage-1 patches)"
            .to_string(),
    };
    Some(format!(
        "these replays were simulated again on other physics than the run's: on {}, while {run}. \
         The robots' paths and efficacies here may therefore differ from the run's own \
         (its trajectories/ and evaluations.csv)",
        sim_core::PHYSICS
    ))
}

/// One robot to replay.
struct Wanted {
    method: Method,
    trial: u32,
    id: u64,
    knee: bool,
}

/// Writes the replays of `run` into `report_dir/replays/` and returns them with their section.
pub fn build(run: &Run, report_dir: &Path) -> Result<Replays, ReportError> {
    let mut out = Replays {
        section: section(),
        ..Replays::default()
    };
    let robot = report_dir.join(ROBOT);
    fs::write(&robot, ROBOT_PNG).map_err(io(&robot))?;
    out.section.html = format!(
        "<figure><img src=\"{ROBOT}\" alt=\"the quadruped\" style=\"max-width:600px\">\
         <figcaption>{ROBOT}: a still of a replay</figcaption></figure>\n"
    );
    let wanted = wanted(run);
    if wanted.is_empty() {
        out.section
            .missing
            .push("no finished trial, so no knee or front robot to replay".into());
        return Ok(out);
    }
    let config = match episode_config(run) {
        Ok(c) => c,
        Err(reason) => {
            out.section
                .missing
                .push(format!("no replays: the physics is unknown ({reason})"));
            return Ok(out);
        }
    };
    let notice = physics_notice(run.manifest_json.as_ref());
    if let Some(n) = &notice {
        out.section.html.push_str(&format!(
            "<p><strong>Not the run's physics:</strong> {}.</p>\n",
            esc(n)
        ));
        out.section.missing.push(n.clone());
    }
    let dir = report_dir.join(DIR);
    let every = every(config.simulated_steps());
    let mut by_trial: BTreeMap<(Method, u32), Vec<&Wanted>> = BTreeMap::new();
    for w in &wanted {
        by_trial.entry((w.method, w.trial)).or_default().push(w);
    }
    let mut rows = String::new();
    for ((method, number), robots) in by_trial {
        let Some(trial) = run.trials_of(method).iter().find(|t| t.number == number) else {
            continue;
        };
        let ids: BTreeSet<u64> = robots.iter().map(|w| w.id).collect();
        let genomes = match genomes(trial, &ids) {
            Ok(g) => g,
            Err(reason) => {
                out.section
                    .missing
                    .push(format!("{method} trial {number}: no replays, {reason}"));
                continue;
            }
        };
        let recorder = Recorder {
            trial,
            other_physics: notice.is_some(),
            config: &config,
            every,
            dir: &dir,
        };
        for w in robots {
            let Some(genome) = genomes.get(&w.id) else {
                out.section.missing.push(format!(
                    "{method} trial {number} robot {}: its genome is not in the trial's files",
                    w.id
                ));
                continue;
            };
            if let Some(row) = recorder.replay(w, genome, &mut out)? {
                rows.push_str(&row);
            }
        }
    }
    if !rows.is_empty() {
        out.section.html.push_str(&format!(
            "<p>Recorded every {every} steps of {} simulated.</p><table><tr><th>method</th>\
             <th>trial</th><th>robot</th><th></th><th>efficacy (m)</th><th>predictability \
             (R²)</th><th>page</th></tr>{rows}</table>\n",
            config.simulated_steps()
        ));
    }
    Ok(out)
}

/// The replays' section before any replay is added: its title and caption.
fn section() -> Section {
    Section {
        id: "replays".into(),
        title: "The robot, and replays of the knee robots".into(),
        caption: format!(
            "The quadruped (torso orange, upper legs blue, lower legs grey, green while \
             touching the ground). Each replay is one self-contained page (no network, no \
             external script) that plays a robot's episode in 3D: the simulated torso path \
             in orange, the path of its fitted equations in blue. The robots are simulated \
             again from their genomes under the run's physics (manifest.json), recording \
             every k-th step with k = ceil(steps / {MAX_FRAMES}) so a page stays near \
             200 kB; the page interpolates between frames."
        ),
        ..Section::default()
    }
}

/// The error of writing `path`.
fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + use<> {
    let path = path.to_path_buf();
    move |source| ReportError::Io { path, source }
}

/// The robots to replay: every trial's knee, and the front of each method's sample trial.
fn wanted(run: &Run) -> Vec<Wanted> {
    let mut wanted = Vec::new();
    for method in run.methods() {
        let sample = sample_trial(run, method).map(|t| t.number);
        for t in run.trials_of(method) {
            let knee = t.knee.as_ref().map(|k| k.id);
            if let Some(id) = knee {
                wanted.push(Wanted {
                    method,
                    trial: t.number,
                    id,
                    knee: true,
                });
            }
            if Some(t.number) == sample {
                for r in t.front.iter().filter(|r| Some(r.id) != knee) {
                    wanted.push(Wanted {
                        method,
                        trial: t.number,
                        id: r.id,
                        knee: false,
                    });
                }
            }
        }
    }
    wanted
}

/// What the replays of one trial share: the trial, the physics, the recording interval and
/// where the pages go.
struct Recorder<'a> {
    trial: &'a Trial,
    /// The replays run on other physics than the run's ([`physics_notice`]).
    other_physics: bool,
    config: &'a EpisodeConfig,
    every: usize,
    dir: &'a Path,
}

impl Recorder<'_> {
    /// Simulate `w` again from `genome`, write its page and return its row of the section's
    /// table; what could not be done (or differs from the run) is noted in `out`'s section.
    fn replay(
        &self,
        w: &Wanted,
        genome: &Genome,
        out: &mut Replays,
    ) -> Result<Option<String>, ReportError> {
        let (trial, config) = (self.trial, self.config);
        let (method, number) = (w.method, w.trial);
        let recording = match pose::record(genome, config, self.every) {
            Ok(r) => r,
            Err(e) => {
                out.section.missing.push(format!(
                    "{method} trial {number} robot {}: the replay failed ({e})",
                    w.id
                ));
                return Ok(None);
            }
        };
        let steps: Vec<usize> = recording.poses.iter().map(|p| p.step).collect();
        let predicted = predicted(trial, w, &steps)
            .map_err(|reason| {
                out.section.missing.push(format!(
                    "{method} trial {number} robot {}: no predicted path ({reason})",
                    w.id
                ));
            })
            .ok()
            .flatten();
        let recorded = trial.evaluations.get(&w.id).map(|r| r.efficacy);
        let replayed = recording.trajectory.efficacy();
        if let Some(e) = recorded.filter(|e| (e - replayed).abs() > 1e-9 * e.abs().max(1.0)) {
            out.section.missing.push(format!(
                "{method} trial {number} robot {}: the replay walks {replayed:.4} m, the run \
                 recorded {e:.4} m (the physics differs from the run's)",
                w.id
            ));
        }
        let role = if w.knee { "knee robot" } else { "front robot" };
        let physics = if self.other_physics {
            format!(
                ", re-simulated on {}, not the run's physics",
                sim_core::PHYSICS
            )
        } else {
            String::new()
        };
        let title = format!(
            "{} trial {number}, robot {} ({role}), {} steps{physics}",
            method.label(),
            w.id,
            config.steps
        );
        let html = replay::page(&title, &recording, config, predicted.as_ref());
        let name = format!(
            "{}-{}-robot-{}.html",
            method.name(),
            names::trial_dir_name(number),
            w.id
        );
        fs::create_dir_all(self.dir).map_err(io(self.dir))?;
        let path = self.dir.join(&name);
        fs::write(&path, &html).map_err(io(&path))?;
        let href = format!("{DIR}/{name}");
        let row = format!(
            "<tr><td>{}</td><td>{number}</td><td>{}</td><td>{role}</td><td>{replayed:.3}</td>\
             <td>{}</td><td><a href=\"{}\">replay</a> ({} kB)</td></tr>",
            method.label(),
            w.id,
            predicted
                .as_ref()
                .and_then(|p| p.predictability)
                .map_or("-".into(), |p| format!("{p:.4}")),
            esc(&href),
            html.len().div_ceil(1000)
        );
        out.pages.insert((method, number, w.id), href);
        Ok(Some(row))
    }
}

/// The predicted path of a robot: the knee's equations from `knee.json`, another robot's from
/// its fit in `evaluations.csv`; `None` when it was not fitted.
fn predicted(trial: &Trial, w: &Wanted, steps: &[usize]) -> Result<Option<Predicted>, String> {
    let knee = trial.knee.as_ref().filter(|k| w.knee && k.id == w.id);
    let (eq_x, eq_y, r2_x, r2_y, p) = if let Some(k) = knee {
        match (&k.eq_x, &k.eq_y) {
            (Some(x), Some(y)) => (x.clone(), y.clone(), k.r2_x, k.r2_y, k.predictability),
            _ => return Ok(None),
        }
    } else if let Some(fit) = trial.evaluations.get(&w.id).and_then(|r| r.fit.as_ref()) {
        (
            fit.eq_x.clone(),
            fit.eq_y.clone(),
            Some(fit.r2_x),
            Some(fit.r2_y),
            Some(fit.predictability),
        )
    } else {
        return Ok(None);
    };
    let source = if knee.is_some() {
        "knee.json"
    } else {
        "evaluations.csv"
    };
    let mut predicted = Predicted::from_infix(&eq_x, &eq_y, steps, format!("from {source}"))?;
    predicted.r2_x = r2_x.filter(|v| v.is_finite());
    predicted.r2_y = r2_y.filter(|v| v.is_finite());
    predicted.predictability = p.filter(|v| v.is_finite());
    Ok(Some(predicted))
}

#[cfg(test)]
mod tests {
    use super::physics_notice;

    #[test]
    fn replays_say_when_they_are_not_the_runs_physics() {
        let same = serde_json::json!({"provenance": {"build": {"physics": sim_core::PHYSICS}}});
        assert_eq!(physics_notice(Some(&same)), None);

        let other = serde_json::json!({"provenance": {"build": {"physics": "rapier3d 0.36.1"}}});
        let n = physics_notice(Some(&other)).expect("other physics is said");
        assert!(n.contains("the run was made on rapier3d 0.36.1"), "{n}");
        assert!(n.contains(sim_core::PHYSICS), "{n}");

        // A run from before the record, as the paper run's manifest has it.
        let old = serde_json::json!({"provenance": {"build": {"rapier3d": "0.36.1"}}});
        let n = physics_notice(Some(&old)).expect("unrecorded physics is said");
        assert!(n.contains("records no physics"), "{n}");
        assert!(physics_notice(None).is_some());
    }
}
