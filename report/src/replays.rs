//! The report's replays: a self-contained page (the `replay` crate's, as `worker replay` writes)
//! for every knee robot and for every front robot of each method's sample trial, under
//! `report/replays/`, and the page's section that links them beside a picture of the robot.
//!
//! A replay must be the episode the run evaluated. Every page records the physics that
//! simulated it (its data's `physics`, [`sim_core::PHYSICS`]). Where a page comes from:
//! - **The run's physics is this build's** (the manifest's `provenance.build.physics`): the robot
//!   is simulated again from its genome (`front-genomes.jsonl`, which a trial writes when it
//!   finishes; else the trial's `genomes.jsonl`) under the manifest's
//!   `evaluation_without_regression.episode`, and the replay's efficacy is checked against the
//!   run's.
//! - **Other physics** (or none recorded: runs made before the record): a page of the run's
//!   previous report (`DIR/report/replays/`) is kept as it is when it shows the run's own
//!   episode ([`is_run_episode`]: its efficacy is the run's, its torso path is the run's saved
//!   one, and the physics it records, if any, is the run's). Only a robot without such a page
//!   is simulated again, on this build's physics: its page says so in its title and draws the
//!   run's own torso path (`trajectories/<id>.csv`, when the run kept it) beside the replayed
//!   one, and the section says so ([`physics_notice`]).
//!
//! The predicted path is that of the robot's fitted equations (the knee's in `knee.json`, the
//! others' in `evaluations.csv`), evaluated at the recorded steps.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::Path;

use replay::{Predicted, RunPath};
use results::{Method, Track, names, read};
use serde_json::Value;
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
    /// Pages kept from the run's previous report, made on the run's physics.
    pub kept: usize,
    /// Pages simulated again on other physics than the run's (each says so).
    pub other_physics: usize,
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

/// Most steps a replayed episode may simulate: more than any run the coordinator accepts (a
/// worker's result of 44 bytes per simulated step must fit its 16 MiB message limit with 64 KiB
/// to spare: 379,811 steps). A manifest asking for more is not a run's, and simulating it would
/// allocate its whole path first.
pub const MAX_STEPS: usize = 400_000;

/// The episode settings the run evaluated with, from its manifest.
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
    let run = match super::load::recorded_physics(manifest) {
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

impl Wanted {
    /// The page's file name inside [`DIR`].
    fn file_name(&self) -> String {
        format!(
            "{}-{}-robot-{}.html",
            self.method.name(),
            names::trial_dir_name(self.trial),
            self.id
        )
    }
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
        let recorder = Recorder {
            trial,
            other_physics: notice.is_some(),
            run_physics: run.physics().map(str::to_string),
            previous: run.dir.join(names::REPORT).join(DIR),
            config: &config,
            every,
            dir: &dir,
        };
        rows.push_str(&recorder.trial_rows(&robots, &mut out)?);
    }
    out.section.html.push_str(&origins(&out, notice.as_deref()));
    if let (Some(n), true) = (&notice, out.other_physics > 0) {
        out.section
            .missing
            .push(format!("{} of the replays: {n}", out.other_physics));
    }
    if !rows.is_empty() {
        out.section.html.push_str(&format!(
            "<p>Recorded every {every} steps of {} simulated.</p><table><tr><th>method</th>\
             <th>trial</th><th>robot</th><th></th><th>efficacy (m)</th><th>predictability \
             (R²)</th><th>page</th><th>made on</th></tr>{rows}</table>\n",
            config.simulated_steps()
        ));
    }
    Ok(out)
}

/// The section's sentences on where its pages come from: kept from the run's previous report,
/// or simulated again on other physics (with `notice`, also a note of the report).
fn origins(out: &Replays, notice: Option<&str>) -> String {
    let mut html = String::new();
    if out.kept > 0 {
        html.push_str(&format!(
            "<p>{} of these replays were made on the run's physics and are kept unchanged from \
             the run's previous report: each is the run's own episode (its efficacy and torso \
             path are the run's), though this build's physics is {}.</p>\n",
            out.kept,
            esc(sim_core::PHYSICS)
        ));
    }
    if let (Some(n), true) = (notice, out.other_physics > 0) {
        html.push_str(&format!(
            "<p><strong>Not the run's physics:</strong> {} of these replays: {}. Their pages \
             draw the run's own torso path beside the replayed one where the run kept it.</p>\n",
            out.other_physics,
            esc(n)
        ));
    }
    html
}

/// The data a replay page embeds; `None` when `html` is no replay page.
pub fn page_data(html: &str) -> Option<Value> {
    let tag = "id=\"replay-data\">";
    let start = html.find(tag)? + tag.len();
    let end = start + html[start..].find("</script>")?;
    serde_json::from_str(&html[start..end]).ok()
}

/// Whether the page whose data is `data` shows the run's own episode of a robot: the physics it
/// records (pages made before the record have none) is `run_physics`, it does not say it was
/// simulated on other physics, its efficacy is `recorded` (the run's, to 1e-9 relative), and,
/// when the run kept the robot's torso path (`track`), every frame's torso x and y is the run's
/// at that step (to the page's 0.1 mm rounding).
pub fn is_run_episode(
    data: &Value,
    run_physics: Option<&str>,
    recorded: Option<f64>,
    track: Option<&Track>,
) -> bool {
    let physics = data.get("physics").and_then(Value::as_str);
    let title = data.get("title").and_then(Value::as_str).unwrap_or("");
    if physics.is_some_and(|p| Some(p) != run_physics) || title.contains("not the run's physics") {
        return false;
    }
    let (Some(e), Some(page)) = (recorded, data.get("efficacy").and_then(Value::as_f64)) else {
        return false;
    };
    if (e - page).abs() > 1e-9 * e.abs().max(1.0) {
        return false;
    }
    track.is_none_or(|t| frames_follow(data, t))
}

/// A saved torso path's (x, y) by step, for looking frames up by their step.
fn by_step(track: &Track) -> BTreeMap<u64, (f64, f64)> {
    track
        .step
        .iter()
        .zip(track.x.iter().zip(&track.y))
        .map(|(s, (x, y))| (*s as u64, (*x, *y)))
        .collect()
}

/// Whether every frame's torso (x, y) in a page's `data` is `track`'s at the frame's step.
fn frames_follow(data: &Value, track: &Track) -> bool {
    let at = by_step(track);
    let frames = &data["frames"];
    let (Some(steps), Some(pose)) = (frames["step"].as_array(), frames["pose"].as_array()) else {
        return false;
    };
    let stride = pose.len() / steps.len().max(1);
    let close = |page: Option<f64>, run: f64| {
        page.is_some_and(|p| (p - (run * 1e4).round() / 1e4).abs() <= 1e-9)
    };
    !steps.is_empty()
        && steps.iter().enumerate().all(|(k, s)| {
            let run = s.as_u64().and_then(|s| at.get(&s));
            run.is_some_and(|&(x, y)| {
                close(pose.get(k * stride).and_then(Value::as_f64), x)
                    && close(pose.get(k * stride + 1).and_then(Value::as_f64), y)
            })
        })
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
             200 kB; the page interpolates between frames. Each page records the physics \
             that made it; when this build's physics is not the run's, the run's own pages \
             from its previous report are kept, and a robot without one is simulated again \
             with a notice and the run's own torso path drawn in purple beside it."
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
    /// This build's physics is not the run's ([`physics_notice`]).
    other_physics: bool,
    /// The physics the run's manifest records.
    run_physics: Option<String>,
    /// The replays' directory of the run's previous report.
    previous: std::path::PathBuf,
    config: &'a EpisodeConfig,
    every: usize,
    dir: &'a Path,
}

/// A replay page to write, and what its row shows.
struct Page {
    html: String,
    efficacy: f64,
    predictability: Option<f64>,
    /// Which physics made it, for its row.
    made_on: &'static str,
}

impl Recorder<'_> {
    /// The rows of `robots` (all of this trial), their pages written; what could not be done
    /// is noted in `out`'s section.
    fn trial_rows(&self, robots: &[&Wanted], out: &mut Replays) -> Result<String, ReportError> {
        let (method, number) = (self.trial.method, self.trial.number);
        let mut kept = BTreeSet::new();
        let mut pages = BTreeMap::new();
        if self.other_physics {
            for w in robots {
                if let Some(page) = self.previous_page(w)? {
                    kept.insert(w.id);
                    pages.insert(w.id, page);
                }
            }
        }
        let ids: BTreeSet<u64> = robots
            .iter()
            .map(|w| w.id)
            .filter(|id| !kept.contains(id))
            .collect();
        // `None`: the trial's genome file is missing (noted once here, not per robot).
        let genomes = if ids.is_empty() {
            Some(BTreeMap::new())
        } else {
            genomes(self.trial, &ids)
                .map_err(|reason| {
                    out.section
                        .missing
                        .push(format!("{method} trial {number}: no replays, {reason}"));
                })
                .ok()
        };
        let mut rows = String::new();
        for w in robots {
            let page = match pages.remove(&w.id) {
                Some(p) => {
                    out.kept += 1;
                    Some(p)
                }
                None => match &genomes {
                    Some(g) => self.simulated(w, g.get(&w.id), out)?,
                    None => None,
                },
            };
            if let Some(page) = page {
                rows.push_str(&self.write(w, &page, out)?);
            }
        }
        Ok(rows)
    }

    /// The page of `w` in the run's previous report, when it shows the run's own episode.
    fn previous_page(&self, w: &Wanted) -> Result<Option<Page>, ReportError> {
        let Ok(html) = fs::read_to_string(self.previous.join(w.file_name())) else {
            return Ok(None);
        };
        let Some(data) = page_data(&html) else {
            return Ok(None);
        };
        let track = match self.trial.trajectory_file(w.id) {
            Some(f) => Some(crate::load::read_path(&f)?),
            None => None,
        };
        let recorded = self.trial.evaluations.get(&w.id).map(|r| r.efficacy);
        if !is_run_episode(&data, self.run_physics.as_deref(), recorded, track.as_ref()) {
            return Ok(None);
        }
        Ok(Some(Page {
            efficacy: data["efficacy"].as_f64().unwrap_or(f64::NAN),
            predictability: data["predicted"]["predictability"].as_f64(),
            made_on: "the run's physics (kept)",
            html,
        }))
    }

    /// `w` simulated again from `genome` on this build's physics; `None` (noted in `out`) when
    /// it has no genome or the episode fails.
    fn simulated(
        &self,
        w: &Wanted,
        genome: Option<&Genome>,
        out: &mut Replays,
    ) -> Result<Option<Page>, ReportError> {
        let (trial, config) = (self.trial, self.config);
        let (method, number) = (w.method, w.trial);
        let Some(genome) = genome else {
            out.section.missing.push(format!(
                "{method} trial {number} robot {}: its genome is not in the trial's files",
                w.id
            ));
            return Ok(None);
        };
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
        let replayed = recording.trajectory.efficacy();
        let recorded = trial.evaluations.get(&w.id).map(|r| r.efficacy);
        if let Some(e) = recorded.filter(|e| (e - replayed).abs() > 1e-9 * e.abs().max(1.0)) {
            out.section.missing.push(format!(
                "{method} trial {number} robot {}: the replay walks {replayed:.4} m, the run \
                 recorded {e:.4} m (the physics differs from the run's)",
                w.id
            ));
        }
        let run_path = if self.other_physics {
            out.other_physics += 1;
            self.run_path(w.id, &steps)?
        } else {
            None
        };
        let html = replay::page_beside(
            &self.title(w),
            &recording,
            config,
            predicted.as_ref(),
            run_path.as_ref(),
        );
        Ok(Some(Page {
            html,
            efficacy: replayed,
            predictability: predicted.as_ref().and_then(|p| p.predictability),
            made_on: if self.other_physics {
                "other physics (this build's)"
            } else {
                "the run's physics"
            },
        }))
    }

    /// The run's own torso path of robot `id` at the recorded `steps`, when the run kept it.
    fn run_path(&self, id: u64, steps: &[usize]) -> Result<Option<RunPath>, ReportError> {
        let Some(file) = self.trial.trajectory_file(id) else {
            return Ok(None);
        };
        let track = crate::load::read_path(&file)?;
        let at = by_step(&track);
        let (x, y) = steps
            .iter()
            .filter_map(|s| at.get(&(*s as u64)))
            .copied()
            .unzip();
        Ok(Some(RunPath {
            source: format!(
                "{}/{}/trajectories/{id}.csv",
                self.trial.method.name(),
                names::trial_dir_name(self.trial.number)
            ),
            x,
            y,
        }))
    }

    /// The title of `w`'s page, saying when it is not the run's physics.
    fn title(&self, w: &Wanted) -> String {
        let role = if w.knee { "knee robot" } else { "front robot" };
        let physics = if self.other_physics {
            format!(
                ", re-simulated on {}, not the run's physics",
                sim_core::PHYSICS
            )
        } else {
            String::new()
        };
        format!(
            "{} trial {}, robot {} ({role}), {} steps{physics}",
            w.method.label(),
            w.trial,
            w.id,
            self.config.steps
        )
    }

    /// Writes `page` for `w` and returns its row of the section's table.
    fn write(&self, w: &Wanted, page: &Page, out: &mut Replays) -> Result<String, ReportError> {
        let name = w.file_name();
        fs::create_dir_all(self.dir).map_err(io(self.dir))?;
        let path = self.dir.join(&name);
        fs::write(&path, &page.html).map_err(io(&path))?;
        let href = format!("{DIR}/{name}");
        let role = if w.knee { "knee robot" } else { "front robot" };
        let row = format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{role}</td><td>{:.3}</td><td>{}</td>\
             <td><a href=\"{}\">replay</a> ({} kB)</td><td>{}</td></tr>",
            w.method.label(),
            w.trial,
            w.id,
            page.efficacy,
            page.predictability
                .map_or("-".into(), |p| format!("{p:.4}")),
            esc(&href),
            page.html.len().div_ceil(1000),
            page.made_on
        );
        out.pages.insert((w.method, w.trial, w.id), href);
        Ok(row)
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
