//! One trial as a state machine: which evaluations it needs next (a generation of newborns, or
//! the final re-evaluation of its Pareto front), and what their outcomes do (selection, ages, the
//! rows for the results files). Pure: no I/O, no clock, every random choice from its [`Streams`].

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use sim_core::Genome;

use crate::experiment::evaluator::{Method, Outcome, Task, TaskId};
use crate::experiment::evolution::{
    AfpoCurve, Curve, FrontPoint, KneedVersion, Newborn, Objectives, Parent, Streams, breed,
    non_dominated, pick, random_individual, select,
};
use crate::experiment::settings::{Experiment, Objective};
use results::{
    EvaluationRow, FitSummary, GenerationRecord, GenerationView, HallOfFame, KneeRecord,
    RobotPaths, SurvivorRow, TimingRow, logbook_row,
};
use results::{KneeDirection, MethodSpec, SecondObjective};
use sim_core::EvaluationConfig;

/// A member of the population: its row as evaluated, its current age and its controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// The evaluation row (birth generation, age at birth, scores, equations).
    pub row: EvaluationRow,
    /// Its age now (grows by one every generation it survives into).
    pub age: u32,
    /// Its controller.
    pub genome: Genome,
}

impl Member {
    /// Predictability when fitted.
    pub fn predictability(&self) -> Option<f64> {
        self.row.fit.as_ref().map(|f| f.predictability)
    }
}

/// The checkpointable state of a trial: everything needed to continue it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialState {
    /// Its method.
    pub method: Method,
    /// Its number within the method.
    pub trial: u32,
    /// Generations completed (generation 0, the initial population, is the first).
    pub generations_done: u32,
    /// The next free robot id.
    pub next_id: u64,
    /// The surviving parents, by id.
    pub parents: Vec<Member>,
    /// The final files are written.
    pub finished: bool,
    /// The best robots ever evaluated (`hall-of-fame.json`).
    #[serde(default)]
    pub hall_of_fame: HallOfFame,
}

/// The two evaluation settings a trial uses, shared by all trials of a run.
#[derive(Debug, Clone)]
pub struct EvaluationConfigs {
    /// Physics and symbolic regression (PRECOG; AFPO's knee after evolution).
    pub fit: Arc<EvaluationConfig>,
    /// Physics only (AFPO during evolution, AFPO front trajectories).
    pub no_fit: Arc<EvaluationConfig>,
}

impl EvaluationConfigs {
    /// The configs of an experiment.
    pub fn new(experiment: &Experiment) -> Self {
        EvaluationConfigs {
            fit: Arc::new(experiment.evaluation_config(true)),
            no_fit: Arc::new(experiment.evaluation_config(false)),
        }
    }
}

/// What a trial needs next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Evaluate the newborns of this generation.
    Generation(u32),
    /// Re-evaluate the final front for its paths (and AFPO's knee with regression).
    Final,
    /// Nothing: the trial is complete.
    Done,
}

/// The final results of a trial.
#[derive(Debug, Clone)]
pub struct FinalRecord {
    /// The Pareto front's rows, by id, each with the age the front was computed on (its age in
    /// the final population, not at birth).
    pub front: Vec<EvaluationRow>,
    /// The robot kneedle picked.
    pub knee: KneeRecord,
    /// Paths of the front robots (and predicted paths of the fitted ones).
    pub paths: Vec<RobotPaths>,
    /// The front robots' genomes, by id (`front-genomes.jsonl`, for replays).
    pub genomes: Vec<(u64, sim_core::Genome)>,
}

/// A trial: its state plus what it derives from the experiment.
#[derive(Debug, Clone)]
pub struct Trial {
    state: TrialState,
    generations: u32,
    population: u32,
    preset: sim_core::Preset,
    objective: Objective,
    knee: KneedVersion,
    afpo_knee: AfpoCurve,
    streams: Streams,
    configs: EvaluationConfigs,
}

/// Why outcomes could not be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrialError {
    /// The outcomes do not match the tasks handed out.
    #[error("{method} trial {trial}: expected {expected} outcomes, got {got}")]
    Mismatch {
        /// The method.
        method: Method,
        /// The trial.
        trial: u32,
        /// Tasks handed out.
        expected: usize,
        /// Outcomes received.
        got: usize,
    },
}

/// A generation's newborns as the files record them.
struct Born {
    evaluations: Vec<EvaluationRow>,
    genomes: Vec<(u64, Genome)>,
    timings: Vec<TimingRow>,
}

impl Trial {
    /// A new trial, nothing evaluated yet.
    pub fn new(
        experiment: &Experiment,
        method: Method,
        trial: u32,
        configs: EvaluationConfigs,
    ) -> Self {
        let state = TrialState {
            method,
            trial,
            generations_done: 0,
            next_id: 0,
            parents: Vec::new(),
            finished: false,
            hall_of_fame: HallOfFame::default(),
        };
        Self::from_state(experiment, state, configs)
    }

    /// A trial continued from a checkpointed state.
    pub fn from_state(
        experiment: &Experiment,
        state: TrialState,
        configs: EvaluationConfigs,
    ) -> Self {
        Trial {
            streams: Streams::new(experiment.seed, state.method, state.trial),
            state,
            generations: experiment.generations,
            population: experiment.population,
            preset: experiment.preset,
            objective: experiment.objective,
            knee: experiment.knee,
            afpo_knee: experiment.afpo_knee,
            configs,
        }
    }

    /// The checkpointable state.
    pub fn state(&self) -> &TrialState {
        &self.state
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.state.method
    }

    /// The trial number.
    pub fn number(&self) -> u32 {
        self.state.trial
    }

    /// What is needed next.
    pub fn step(&self) -> Step {
        if self.state.finished {
            Step::Done
        } else if self.state.generations_done <= self.generations {
            Step::Generation(self.state.generations_done)
        } else {
            Step::Final
        }
    }

    /// The robots to evaluate in `generation`: the random initial population, or one child per
    /// parent (plus AFPO's newcomer). Parents age by one as the generation starts.
    pub fn newborns(&self, generation: u32) -> Vec<Newborn> {
        if generation == 0 {
            return (0..u64::from(self.population))
                .map(|id| random_individual(id, self.preset, &self.streams))
                .collect();
        }
        let parents: Vec<Parent<'_>> = self
            .state
            .parents
            .iter()
            .map(|m| Parent {
                id: m.row.id,
                age: m.age + 1,
                genome: &m.genome,
            })
            .collect();
        breed(
            &parents,
            self.spec().newcomers,
            self.state.next_id,
            &self.streams,
        )
    }

    fn task(&self, robot: u64, genome: &Genome, fit: bool) -> Task {
        Task {
            id: TaskId {
                method: self.state.method,
                trial: self.state.trial,
                robot,
            },
            genome: genome.clone(),
            config: if fit {
                Arc::clone(&self.configs.fit)
            } else {
                Arc::clone(&self.configs.no_fit)
            },
            seed: self.streams.evaluation(robot),
            paths: false,
        }
    }

    /// The tasks evaluating `newborns`: fitted when the method fits during evolution (PRECOG
    /// fits every robot, AFPO none).
    pub fn tasks(&self, newborns: &[Newborn]) -> Vec<Task> {
        let fit = self.spec().fits_during_evolution;
        newborns
            .iter()
            .map(|n| self.task(n.id, &n.genome, fit))
            .collect()
    }

    /// What differs between the methods.
    pub fn spec(&self) -> MethodSpec {
        self.state.method.spec()
    }

    fn objectives(&self, m: &Member) -> Objectives {
        match self.spec().second {
            SecondObjective::Predictability => Objectives::new(
                m.row.id,
                m.row.efficacy,
                self.score(m).unwrap_or(f64::NEG_INFINITY),
            ),
            SecondObjective::Age => Objectives::new(m.row.id, m.row.efficacy, -f64::from(m.age)),
        }
    }

    fn check(&self, expected: usize, got: usize) -> Result<(), TrialError> {
        if expected == got {
            Ok(())
        } else {
            Err(TrialError::Mismatch {
                method: self.state.method,
                trial: self.state.trial,
                expected,
                got,
            })
        }
    }

    /// Apply a generation's outcomes (in the order of [`Trial::tasks`]): record the newborns,
    /// select the survivors from parents and newborns, update the hall of fame, and return the
    /// rows for the files (the logbook's row computed from the survivors). A diverged newborn is
    /// recorded with efficacy `-inf` (and predictability `-inf` where the method fits) and takes
    /// part in selection as the worst.
    pub fn complete(
        &mut self,
        generation: u32,
        newborns: Vec<Newborn>,
        outcomes: Vec<Outcome>,
    ) -> Result<GenerationRecord, TrialError> {
        self.check(newborns.len(), outcomes.len())?;
        let mut pool = std::mem::take(&mut self.state.parents);
        if generation > 0 {
            for p in &mut pool {
                p.age += 1;
            }
        }
        let born = self.record_newborns(generation, newborns, outcomes, &mut pool);
        let non_dominated_ids = self.select_survivors(generation, pool);
        let survivors: Vec<SurvivorRow> = self
            .state
            .parents
            .iter()
            .map(|m| SurvivorRow {
                generation,
                id: m.row.id,
                efficacy: m.row.efficacy,
                predictability: m.predictability(),
                age: m.age,
            })
            .collect();
        self.update_hall_of_fame(generation, &born, &non_dominated_ids, &survivors);
        Ok(GenerationRecord {
            logbook: logbook_row(
                self.state.method,
                generation,
                self.state.next_id,
                &survivors,
            ),
            hall_of_fame: self.state.hall_of_fame.clone(),
            evaluations: born.evaluations,
            genomes: born.genomes,
            timings: born.timings,
            survivors,
        })
    }

    /// The rows of a generation's newborns from their outcomes, each newborn added to `pool`
    /// (a diverged one with the scores of [`FitSummary::diverged`]).
    fn record_newborns(
        &mut self,
        generation: u32,
        newborns: Vec<Newborn>,
        outcomes: Vec<Outcome>,
        pool: &mut Vec<Member>,
    ) -> Born {
        let mut born = Born {
            evaluations: Vec::with_capacity(newborns.len()),
            genomes: Vec::with_capacity(newborns.len()),
            timings: Vec::with_capacity(newborns.len()),
        };
        let fits = self.spec().fits_during_evolution;
        let episode = &self.configs.fit.episode;
        let holdout = episode.simulated_steps() > episode.steps;
        for (n, o) in newborns.into_iter().zip(outcomes) {
            let e = &o.evaluation;
            let fit = if e.diverged {
                fits.then(|| FitSummary::diverged(holdout))
            } else {
                e.fit.as_ref().map(FitSummary::from)
            };
            let row = EvaluationRow {
                id: n.id,
                parent_id: n.parent_id,
                generation,
                age: n.age,
                efficacy: e.efficacy,
                fit,
                diverged: e.diverged,
            };
            born.timings.push(TimingRow {
                id: n.id,
                worker: o.worker,
                sim_seconds: e.sim_seconds,
                regression_seconds: e.regression_seconds,
            });
            born.evaluations.push(row.clone());
            born.genomes.push((n.id, n.genome.clone()));
            self.state.next_id = self.state.next_id.max(n.id + 1);
            pool.push(Member {
                row,
                age: n.age,
                genome: n.genome,
            });
        }
        born
    }

    /// Keep the survivors of `pool` (parents and newborns) as the next parents; the ids of the
    /// pool's non-dominated members, for the hall of fame.
    fn select_survivors(&mut self, generation: u32, mut pool: Vec<Member>) -> Vec<u64> {
        pool.sort_by_key(|m| m.row.id);
        let points: Vec<Objectives> = pool.iter().map(|m| self.objectives(m)).collect();
        let non_dominated_ids: Vec<u64> = non_dominated(&points)
            .into_iter()
            .map(|i| points[i].id)
            .collect();
        let mut rng = self.streams.selection(generation).rng();
        let keep = select(&points, self.population as usize, &mut rng);
        let mut keep = keep.into_iter().peekable();
        self.state.parents = pool
            .into_iter()
            .enumerate()
            .filter(|(i, _)| keep.next_if_eq(i).is_some())
            .map(|(_, m)| m)
            .collect();
        self.state.generations_done = generation + 1;
        non_dominated_ids
    }

    /// Let the generation's newborns, non-dominated members and survivors into the hall of fame.
    fn update_hall_of_fame(
        &mut self,
        generation: u32,
        born: &Born,
        non_dominated_ids: &[u64],
        survivors: &[SurvivorRow],
    ) {
        let newborns: Vec<(EvaluationRow, Genome)> = born
            .evaluations
            .iter()
            .cloned()
            .zip(born.genomes.iter().map(|(_, g)| g.clone()))
            .collect();
        let survivor_ids: Vec<u64> = survivors.iter().map(|s| s.id).collect();
        let mut hall = std::mem::take(&mut self.state.hall_of_fame);
        let second = |r: &EvaluationRow| self.row_score(r);
        hall.update(
            GenerationView {
                generation,
                newborns: &newborns,
                non_dominated: non_dominated_ids,
                survivors: &survivor_ids,
            },
            (self.spec().second == SecondObjective::Predictability)
                .then_some(&second as &dyn Fn(&EvaluationRow) -> Option<f64>),
        );
        self.state.hall_of_fame = hall;
    }

    /// The final population's Pareto front, by id, as the authors' analysis computes it: PRECOG
    /// robots whose score is NaN are left out before dominance is judged (a missing score counts
    /// as -infinity, as in selection; if every score is NaN, none is left out); equal points
    /// keep the newer robot. Diverged robots are left out too (an AFPO newcomer that diverged
    /// is never dominated on age, but it is no walking robot), unless every robot is one.
    pub fn front(&self) -> Vec<&Member> {
        let parents = &self.state.parents;
        let mut members: Vec<&Member> = parents
            .iter()
            .filter(|m| !self.score(m).is_some_and(f64::is_nan) && !m.row.diverged)
            .collect();
        if members.is_empty() {
            members = parents.iter().collect();
        }
        let points: Vec<Objectives> = members.iter().map(|m| self.objectives(m)).collect();
        non_dominated(&points)
            .into_iter()
            .map(|i| members[i])
            .collect()
    }

    /// PRECOG's second objective of `m` (`None` when not fitted, and always for methods whose
    /// second objective is age).
    fn score(&self, m: &Member) -> Option<f64> {
        self.row_score(&m.row)
    }

    /// [`Trial::score`] of an evaluation row.
    fn row_score(&self, row: &EvaluationRow) -> Option<f64> {
        let fit = row
            .fit
            .as_ref()
            .filter(|_| self.spec().second == SecondObjective::Predictability)?;
        match self.objective {
            Objective::Predictability => Some(fit.predictability),
            Objective::Holdout => fit.holdout_predictability,
        }
    }

    /// The id of the robot the knee step picks on the front (PRECOG: predictability along
    /// efficacy, decreasing; AFPO: efficacy and age now, increasing, in the order the
    /// experiment's `afpo_knee` says; see [`pick`]), and whether kneedle found a knee; without
    /// a knee, the highest-efficacy robot.
    pub fn knee(&self) -> (u64, bool) {
        let curve = match self.spec().knee_direction {
            KneeDirection::Decreasing => Curve::Precog,
            KneeDirection::Increasing => Curve::Afpo(self.afpo_knee),
        };
        let front: Vec<FrontPoint> = self
            .front()
            .into_iter()
            .map(|m| FrontPoint {
                id: m.row.id,
                efficacy: m.row.efficacy,
                y: match self.spec().second {
                    SecondObjective::Predictability => {
                        m.predictability().unwrap_or(f64::NEG_INFINITY)
                    }
                    SecondObjective::Age => f64::from(m.age),
                },
            })
            .collect();
        pick(&front, curve, self.knee).map_or((0, false), |k| (k.id, k.found))
    }

    /// The final tasks: every front robot again, for its path; PRECOG's with regression, AFPO's
    /// with regression for the knee robot only (its predictability, fitted after evolution).
    pub fn final_tasks(&self) -> Vec<Task> {
        let (knee, _) = self.knee();
        self.front()
            .into_iter()
            .map(|m| {
                let fit = self.spec().fits_during_evolution || m.row.id == knee;
                Task {
                    paths: true,
                    ..self.task(m.row.id, &m.genome, fit)
                }
            })
            .collect()
    }

    /// Apply the final outcomes (in the order of [`Trial::final_tasks`]) and mark the trial done.
    pub fn finish(&mut self, outcomes: Vec<Outcome>) -> Result<FinalRecord, TrialError> {
        let (knee_id, found_knee) = self.knee();
        let front: Vec<Member> = self.front().into_iter().cloned().collect();
        self.check(front.len(), outcomes.len())?;
        let mut knee = None;
        let mut paths = Vec::with_capacity(front.len());
        for (m, o) in front.iter().zip(outcomes) {
            let e = o.evaluation;
            if m.row.id == knee_id {
                // A method fitted during evolution keeps the fit it was selected with; otherwise
                // (AFPO) the knee's fit is the one made now.
                let fit = if self.spec().fits_during_evolution {
                    m.row.fit.clone()
                } else {
                    e.fit.as_ref().map(FitSummary::from)
                };
                knee = Some(KneeRecord::new(
                    m.row.id,
                    m.row.efficacy,
                    m.age,
                    fit.as_ref(),
                    found_knee,
                ));
            }
            paths.push(RobotPaths {
                id: m.row.id,
                predicted: e.fit.map(|f| (f.predicted_x, f.predicted_y)),
                trajectory: e.trajectory,
            });
        }
        self.state.finished = true;
        let genomes = front.iter().map(|m| (m.row.id, m.genome.clone())).collect();
        Ok(FinalRecord {
            genomes,
            front: front
                .into_iter()
                .map(|m| EvaluationRow {
                    age: m.age,
                    ..m.row
                })
                .collect(),
            knee: knee.expect("the knee is a member of the front"),
            paths,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use sim_core::regression::{Equation, Fit};
    use sim_core::{Evaluation, Trajectory};

    /// A deterministic stand-in for `sim_core::evaluate`: scores are a hash of the genome and the
    /// seed, so a wrong seed or genome shows up as a different result.
    pub(crate) fn fake_evaluate(task: &Task) -> Evaluation {
        let w = task.genome.flat();
        let efficacy = w
            .iter()
            .enumerate()
            .map(|(i, v)| v * (i as f64 + 1.0).sin())
            .sum::<f64>();
        let steps = task.config.episode.steps.min(20);
        let x: Vec<f64> = (0..steps)
            .map(|t| efficacy * t as f64 / steps as f64)
            .collect();
        let y: Vec<f64> = (0..steps).map(|t| w[0] * t as f64).collect();
        let fit = task.config.regression.as_ref().map(|_| {
            let p = ((task.seed.0 % 1000) as f64 / 1000.0 + w[1].abs()) / 2.0;
            Fit {
                x: Equation {
                    infix: format!("{efficacy:.3} * t"),
                    complexity: 3,
                    length: 3,
                },
                y: Equation {
                    infix: "t".into(),
                    complexity: 1,
                    length: 1,
                },
                r2_x: p,
                r2_y: p,
                predictability: p,
                timed_out: false,
                predicted_x: x.clone(),
                predicted_y: y.clone(),
                holdout_r2_x: None,
                holdout_r2_y: None,
                holdout_predictability: None,
            }
        });
        Evaluation {
            efficacy,
            fit,
            trajectory: Trajectory {
                z: vec![1.0; steps],
                touch: vec![[1; 4]; steps],
                x,
                y,
                steps,
            },
            diverged: false,
            sim_seconds: 0.0,
            regression_seconds: 0.0,
        }
    }

    fn outcomes(tasks: &[Task]) -> Vec<Outcome> {
        tasks
            .iter()
            .map(|t| crate::experiment::evaluator::outcome(t, fake_evaluate(t), "test"))
            .collect()
    }

    fn experiment() -> Experiment {
        Experiment {
            trials: 1,
            generations: 4,
            population: 6,
            steps: 30,
            ..Experiment::default()
        }
    }

    fn run(method: Method) -> (Trial, Vec<GenerationRecord>, FinalRecord) {
        let e = experiment();
        let mut trial = Trial::new(&e, method, 0, EvaluationConfigs::new(&e));
        let mut records = Vec::new();
        while let Step::Generation(g) = trial.step() {
            let born = trial.newborns(g);
            let tasks = trial.tasks(&born);
            records.push(trial.complete(g, born, outcomes(&tasks)).unwrap());
        }
        assert_eq!(trial.step(), Step::Final);
        let tasks = trial.final_tasks();
        let fin = trial.finish(outcomes(&tasks)).unwrap();
        assert_eq!(trial.step(), Step::Done);
        (trial, records, fin)
    }

    #[test]
    fn precog_trial_keeps_the_population_and_fits_everyone() {
        let (trial, records, fin) = run(Method::Precog);
        assert_eq!(records.len(), 5);
        assert_eq!(records[0].evaluations.len(), 6);
        for r in &records {
            assert_eq!(r.survivors.len(), 6);
            assert!(r.evaluations.iter().all(|e| e.fit.is_some()));
            assert!(r.evaluations.windows(2).all(|w| w[0].id < w[1].id));
        }
        // 6 initial + 4 generations x 6 children: ids 0..30.
        assert_eq!(trial.state().next_id, 30);
        assert!(fin.paths.iter().all(|p| p.predicted.is_some()));
        assert!(fin.front.iter().any(|r| r.id == fin.knee.id));
        assert!(fin.knee.predictability.is_some());
    }

    #[test]
    fn afpo_ages_newcomers_and_knee_fit_after_evolution() {
        let (trial, records, fin) = run(Method::Afpo);
        // Generation 0: 6 random robots of age 0; later: 6 children + 1 newcomer each.
        assert!(records[0].survivors.iter().all(|s| s.age == 0));
        for (g, r) in records.iter().enumerate().skip(1) {
            assert_eq!(r.evaluations.len(), 7);
            let newcomer = r.evaluations.last().unwrap();
            assert_eq!(newcomer.parent_id, None);
            assert_eq!(newcomer.age, 0);
            assert!(
                r.evaluations.iter().all(|e| e.fit.is_none()),
                "no regression during AFPO"
            );
            // Children are one older than their parent was in the previous generation.
            let prev = &records[g - 1].survivors;
            for child in &r.evaluations[..6] {
                let parent = prev.iter().find(|s| Some(s.id) == child.parent_id).unwrap();
                assert_eq!(child.age, parent.age + 1);
            }
            // Survivors that were parents aged by one.
            for s in &r.survivors {
                if let Some(p) = prev.iter().find(|p| p.id == s.id) {
                    assert_eq!(s.age, p.age + 1);
                }
            }
        }
        // Only the knee robot is fitted, after evolution.
        let fitted: Vec<u64> = fin
            .paths
            .iter()
            .filter(|p| p.predicted.is_some())
            .map(|p| p.id)
            .collect();
        assert_eq!(fitted, vec![fin.knee.id]);
        assert!(fin.knee.predictability.is_some());
        assert_eq!(trial.state().next_id, 6 + 4 * 7);
    }

    #[test]
    fn the_knee_sees_the_final_population_with_its_ages_now() {
        for method in Method::ALL {
            let (trial, records, fin) = run(method);
            let last = records.last().unwrap();
            // front.csv holds each robot's age in the final population (as generations.csv's
            // last survivors have it), not its age at birth, and knee.json agrees.
            for row in &fin.front {
                let s = last.survivors.iter().find(|s| s.id == row.id).unwrap();
                assert_eq!(row.age, s.age, "{method} robot {}", row.id);
            }
            let knee_row = fin.front.iter().find(|r| r.id == fin.knee.id).unwrap();
            assert_eq!(knee_row.age, fin.knee.age);
            assert_eq!(fin.knee.newborn, fin.knee.age == 0);
            let ids: Vec<u64> = trial.front().iter().map(|m| m.row.id).collect();
            assert_eq!(ids, fin.front.iter().map(|r| r.id).collect::<Vec<_>>());
            if method == Method::Afpo {
                // The final generation's random newcomer (age 0, never dominated on age) is in
                // the final population and on the front the knee is read from.
                let newcomer = last.evaluations.last().unwrap();
                assert_eq!(newcomer.parent_id, None);
                let row = fin.front.iter().find(|r| r.id == newcomer.id).unwrap();
                assert_eq!(row.age, 0);
                // Every other front robot is older than at its birth by the generations it
                // survived.
                for row in fin.front.iter().filter(|r| r.id != newcomer.id) {
                    let born = records
                        .iter()
                        .flat_map(|r| &r.evaluations)
                        .find(|e| e.id == row.id)
                        .unwrap();
                    let survived = 4 - born.generation;
                    assert_eq!(row.age, born.age + survived, "robot {}", row.id);
                }
            }
        }
    }

    #[test]
    fn the_afpo_knee_follows_the_configured_curve() {
        // The two AFPO curves read the same front; where they differ, the result follows the
        // experiment's setting (so the setting is really used).
        let mut differ = 0;
        for seed in 0..12 {
            let knees: Vec<(u64, bool)> = AfpoCurve::ALL
                .into_iter()
                .map(|afpo_knee| {
                    let e = Experiment {
                        seed,
                        afpo_knee,
                        ..experiment()
                    };
                    let mut trial = Trial::new(&e, Method::Afpo, 0, EvaluationConfigs::new(&e));
                    while let Step::Generation(g) = trial.step() {
                        let born = trial.newborns(g);
                        let tasks = trial.tasks(&born);
                        trial.complete(g, born, outcomes(&tasks)).unwrap();
                    }
                    let front: Vec<FrontPoint> = trial
                        .front()
                        .iter()
                        .map(|m| FrontPoint {
                            id: m.row.id,
                            efficacy: m.row.efficacy,
                            y: f64::from(m.age),
                        })
                        .collect();
                    let want = pick(&front, Curve::Afpo(afpo_knee), e.knee).unwrap();
                    assert_eq!(trial.knee(), (want.id, want.found));
                    trial.knee()
                })
                .collect();
            differ += usize::from(knees[0] != knees[1]);
        }
        assert!(differ > 0, "the two curves never disagreed");
    }

    #[test]
    fn state_round_trip_continues_identically() {
        let e = experiment();
        let (_, whole, _) = run(Method::Afpo);
        let mut trial = Trial::new(&e, Method::Afpo, 0, EvaluationConfigs::new(&e));
        let mut records = Vec::new();
        for _ in 0..2 {
            let Step::Generation(g) = trial.step() else {
                panic!()
            };
            let born = trial.newborns(g);
            let tasks = trial.tasks(&born);
            records.push(trial.complete(g, born, outcomes(&tasks)).unwrap());
        }
        let text = serde_json::to_string(trial.state()).unwrap();
        let state: TrialState = serde_json::from_str(&text).unwrap();
        assert_eq!(&state, trial.state());
        let mut resumed = Trial::from_state(&e, state, EvaluationConfigs::new(&e));
        while let Step::Generation(g) = resumed.step() {
            let born = resumed.newborns(g);
            let tasks = resumed.tasks(&born);
            records.push(resumed.complete(g, born, outcomes(&tasks)).unwrap());
        }
        for (a, b) in whole.iter().zip(&records) {
            assert_eq!(a.evaluations, b.evaluations);
            assert_eq!(a.survivors, b.survivors);
            assert_eq!(a.logbook, b.logbook);
            assert_eq!(a.hall_of_fame, b.hall_of_fame);
        }
    }

    /// Real evaluations (`sim_core::evaluate`) of `tasks`.
    fn evaluate_for_real(tasks: &[Task]) -> Vec<Outcome> {
        tasks
            .iter()
            .map(|t| {
                let evaluation = sim_core::evaluate(&t.genome, &t.config, t.seed).unwrap();
                Outcome {
                    digest: precog_proto::digest::PathDigest::of(&evaluation),
                    evaluation,
                    worker: "test".into(),
                }
            })
            .collect()
    }

    #[test]
    fn a_trial_survives_robots_whose_physics_diverges() {
        // Real Rapier physics with motors far too strong: most random robots are thrown beyond
        // the 1000 m bound within a few steps, some are not.
        let e = Experiment {
            trials: 1,
            generations: 2,
            population: 4,
            steps: 60,
            ..Experiment::default()
        };
        for method in Method::ALL {
            let mut configs = EvaluationConfigs::new(&e);
            for c in [&mut configs.fit, &mut configs.no_fit] {
                let c = Arc::make_mut(c);
                c.episode.motor_max_torque = 1e30;
                c.episode.motor_gain = 1e6;
            }
            let dir = tempfile::tempdir().unwrap();
            let mut files = results::TrialFiles::create(dir.path()).unwrap();
            let mut trial = Trial::new(&e, method, 0, configs);
            while let Step::Generation(g) = trial.step() {
                let born = trial.newborns(g);
                let tasks = trial.tasks(&born);
                let record = trial.complete(g, born, evaluate_for_real(&tasks)).unwrap();
                files.append(&record).unwrap();
            }
            let fin = trial
                .finish(evaluate_for_real(&trial.final_tasks()))
                .unwrap();
            files
                .write_final(&fin.front, &fin.knee, &fin.paths)
                .unwrap();
            assert_eq!(trial.step(), Step::Done);
            let rows = results::read::evaluations(&dir.path().join("evaluations.csv")).unwrap();
            let diverged: Vec<&EvaluationRow> = rows.iter().filter(|r| r.diverged).collect();
            assert!(
                !diverged.is_empty() && diverged.len() < rows.len(),
                "{method}: {} of {} diverged",
                diverged.len(),
                rows.len()
            );
            for r in &diverged {
                assert_eq!(r.efficacy, f64::NEG_INFINITY);
                match method {
                    Method::Precog => assert_eq!(r.predictability(), Some(f64::NEG_INFINITY)),
                    Method::Afpo => assert_eq!(r.predictability(), None),
                }
            }
            let text = std::fs::read_to_string(dir.path().join("evaluations.csv")).unwrap();
            assert!(text.lines().next().unwrap().ends_with(",diverged"));
            assert!(text.lines().any(|l| l.ends_with(",true")));
            // The knee is read from a front of robots that walked.
            assert!(fin.front.iter().all(|r| !r.diverged));
            assert!(fin.knee.efficacy.is_finite());
            let logbook = results::read::logbook(&dir.path().join("logbook.csv")).unwrap();
            assert_eq!(logbook.len(), 3);
            assert_eq!(logbook[2].evaluations, trial.state().next_id);
        }
    }

    #[test]
    fn the_logbook_and_hall_of_fame_follow_the_generations() {
        for method in Method::ALL {
            let (trial, records, _) = run(method);
            for r in &records {
                let g = r.logbook.generation;
                assert_eq!(
                    r.logbook,
                    logbook_row(method, g, r.logbook.evaluations, &r.survivors)
                );
                assert_eq!(r.hall_of_fame.generation, Some(g));
            }
            let born: Vec<&EvaluationRow> = records.iter().flat_map(|r| &r.evaluations).collect();
            let best = born
                .iter()
                .copied()
                .reduce(|a, b| if b.efficacy > a.efficacy { b } else { a })
                .unwrap();
            let hall = &trial.state().hall_of_fame;
            let entry = hall.efficacy.as_ref().unwrap();
            assert_eq!(entry.row.id, best.id);
            let alive = trial.state().parents.iter().any(|m| m.row.id == best.id);
            assert_eq!(entry.lost_in_generation.is_none(), alive);
            assert_eq!(
                hall.predictability.is_some(),
                method == Method::Precog,
                "{method}"
            );
            let recomputed = results::logbook(
                method,
                &records
                    .iter()
                    .flat_map(|r| r.survivors.clone())
                    .collect::<Vec<_>>(),
                &born.iter().map(|e| e.generation).collect::<Vec<_>>(),
            );
            let written: Vec<_> = records.iter().map(|r| r.logbook.clone()).collect();
            assert_eq!(
                recomputed, written,
                "the report recomputes what was written"
            );
        }
    }

    #[test]
    fn wrong_outcome_count_is_an_error() {
        let e = experiment();
        let mut trial = Trial::new(&e, Method::Precog, 0, EvaluationConfigs::new(&e));
        let born = trial.newborns(0);
        let err = trial.complete(0, born, Vec::new()).unwrap_err();
        assert!(err.to_string().contains("expected 6 outcomes, got 0"));
    }
}
