//! How far a worker's answer is trusted, top to bottom: which tasks are verified (a sample of
//! remote results, and every task submitted with [`Scheduler::submit_verified`]), how a held-back
//! answer is settled by a second evaluation (agreeing, disagreeing, a trusted one deciding), the
//! quarantine of a worker a trusted evaluation contradicted, and the strikes that bench a worker
//! for too many hand-backs and failure reports. A remote failure report never fails a task: only
//! a trusted worker's can. What a quarantine means for results already used (the trials' steps
//! that used them are undone and redone) is the experiment's: `experiment::rollback`, asked
//! through `Evaluator::distrusted`.

use std::time::Instant;

use super::{Completion, Refusal, Scheduler, State, TaskError, TaskKey, WorkerId, WorkerKind};

impl<P: Send + Sync + 'static, R: Send + 'static> Scheduler<P, R> {
    /// A valid result from `worker`: the first one answers the task, later ones are refused as
    /// [`Refusal::AlreadyDone`] (and counted as duplicates).
    pub fn complete(
        &self,
        worker: WorkerId,
        key: TaskKey,
        result: R,
    ) -> Result<Completion, Refusal> {
        let mut guard = self.lock();
        let st = &mut *guard;
        let leased_at = match st.tasks.get(&key) {
            Some(e) => match e.holders.iter().find(|&&(w, _)| w == worker) {
                Some(&(_, at)) => at,
                None => return Err(Refusal::NotLeased),
            },
            None if key > 0 && key < st.next_key => {
                st.stats.duplicates += 1;
                return Err(Refusal::AlreadyDone);
            }
            None => return Err(Refusal::Unknown),
        };
        let kind = st
            .workers
            .get(&worker)
            .map_or(WorkerKind::Remote, |w| w.kind);
        let trusted = kind != WorkerKind::Remote;
        let Some(entry) = st.tasks.get_mut(&key) else {
            return Err(Refusal::Unknown);
        };
        // A result that cannot be compared is delivered as it is: never held, never counted as
        // verified or as a disagreement, and it quarantines nobody. (The worker service turns a
        // remote one into a failure report before it gets here, so only a trusted worker's is.)
        let verifiable = &self.verifiable;
        let comparable = verifiable(&result) && entry.answers.iter().all(|(_, r)| verifiable(r));
        if comparable && (!entry.answers.is_empty() || (!trusted && entry.verify)) {
            let agree = &self.agree;
            let disagreeing: Vec<WorkerId> = entry
                .answers
                .iter()
                .filter(|(_, r)| !agree(r, &result))
                .map(|&(w, _)| w)
                .collect();
            if !entry.answers.is_empty() {
                st.stats.verified += 1;
            }
            if trusted {
                // A trusted evaluation settles it: whoever said otherwise lied.
                for w in disagreeing {
                    st.stats.disagreements += 1;
                    self.quarantine(st, w, "a trusted evaluation contradicted its result");
                }
            } else if entry.answers.is_empty() || !disagreeing.is_empty() {
                if !disagreeing.is_empty() {
                    st.stats.disagreements += 1;
                    entry.trusted_only = true;
                }
                entry.answers.push((worker, result));
                if !entry.avoid.contains(&worker) {
                    entry.avoid.push(worker);
                }
                Self::release(st, worker, key);
                self.dispatch(st);
                return Ok(Completion::Held);
            }
        }
        let Some(mut entry) = st.tasks.remove(&key) else {
            return Err(Refusal::Unknown);
        };
        if let Some(w) = st.workers.get_mut(&worker) {
            w.delivered += 1;
        }
        for &(w, _) in &entry.holders {
            if let Some(worker) = st.workers.get_mut(&w) {
                worker.held.remove(&key);
            }
        }
        let secs = leased_at.elapsed().as_secs_f64();
        st.mean_task_secs = Some(match st.mean_task_secs {
            Some(m) => 0.9 * m + 0.1 * secs,
            None => secs,
        });
        st.stats.completed += 1;
        for name in std::mem::take(&mut entry.dodgers) {
            self.quarantine_named(
                st,
                &name,
                "it reported a task that asked for paths as failing, which another evaluation then completed",
            );
        }
        if let Some(reply) = entry.reply.take() {
            // The submitter may have stopped waiting; that is not an error of the worker.
            let _ = reply.send(Ok(result));
        }
        Ok(Completion::Won)
    }

    /// `worker` sent an invalid result for `key`: drop its lease and run the task elsewhere.
    pub fn reject(&self, worker: WorkerId, key: TaskKey) {
        let mut st = self.lock();
        st.stats.rejected += 1;
        if let Some(e) = st.tasks.get_mut(&key)
            && !e.avoid.contains(&worker)
        {
            e.avoid.push(worker);
        }
        Self::release(&mut st, worker, key);
        self.dispatch(&mut st);
    }

    /// Remote `worker` reports that evaluating `key` failed: the task runs elsewhere. A remote
    /// report never fails the task: after `max_failures` reports from different sessions, only a
    /// trusted worker may evaluate it, and its failure ([`Scheduler::fail_now`]) is final.
    pub fn fail(&self, worker: WorkerId, key: TaskKey, _message: &str) {
        let mut st = self.lock();
        st.stats.failures += 1;
        let remote_name = st
            .workers
            .get(&worker)
            .filter(|w| w.kind == WorkerKind::Remote)
            .map(|w| w.name.clone());
        let Some(e) = st.tasks.get_mut(&key) else {
            return;
        };
        if !e.holders.iter().any(|&(w, _)| w == worker) {
            return;
        }
        if !e.failed_on.contains(&worker) {
            e.failed_on.push(worker);
        }
        if e.audited
            && let Some(name) = remote_name
            && !e.dodgers.contains(&name)
        {
            e.dodgers.push(name);
        }
        if !e.avoid.contains(&worker) {
            e.avoid.push(worker);
        }
        if e.failed_on.len() >= self.config.max_failures {
            e.trusted_only = true;
        }
        Self::release(&mut st, worker, key);
        self.strike(&mut st, worker);
        self.dispatch(&mut st);
    }

    /// Count a hand-back or failure report against `worker`; too many within the window bench
    /// it (no new leases) for one window.
    pub(super) fn strike(&self, st: &mut State<P, R>, worker: WorkerId) {
        let now = Instant::now();
        let window = self.config.strike_window;
        let Some(w) = st.workers.get_mut(&worker) else {
            return;
        };
        if w.kind != WorkerKind::Remote {
            return;
        }
        w.strikes.push_back(now);
        while w
            .strikes
            .front()
            .is_some_and(|&t| now.duration_since(t) > window)
        {
            w.strikes.pop_front();
        }
        if w.strikes.len() > self.config.max_strikes {
            w.strikes.clear();
            w.benched_until = Some(now + window);
            st.stats.benched += 1;
            tracing::warn!(
                worker = %w.name,
                window_s = window.as_secs_f64(),
                "too many hand-backs and failure reports: no tasks for this worker for a while"
            );
        }
    }

    /// Drop `worker` for a result a trusted evaluation contradicted: its leases go back to the
    /// queue, its held-back answers are discarded, and its name is refused from now on.
    pub(super) fn quarantine(&self, st: &mut State<P, R>, worker: WorkerId, why: &str) {
        st.stats.quarantined += 1;
        if let Some(w) = st.workers.get(&worker) {
            tracing::error!(
                worker = %w.name,
                results_delivered = w.delivered,
                "worker quarantined: {why}"
            );
            if !w.name.is_empty() {
                let name = w.name.clone();
                st.refused_names.insert(name);
            }
        }
        for e in st.tasks.values_mut() {
            e.answers.retain(|&(w, _)| w != worker);
        }
        Self::drop_worker(st, worker);
    }

    /// Quarantine the remote worker called `name` (every session of it, and the name from now on)
    /// for `why`: a result of it that a verified evaluation contradicted, found after the fact.
    /// False, and nothing done, for an empty name or a trusted worker's.
    pub fn quarantine_name(&self, name: &str, why: &str) -> bool {
        let mut st = self.lock();
        let done = self.quarantine_named(&mut st, name, why);
        self.dispatch(&mut st);
        done
    }

    fn quarantine_named(&self, st: &mut State<P, R>, name: &str, why: &str) -> bool {
        let trusted = st
            .workers
            .values()
            .any(|w| w.kind != WorkerKind::Remote && w.name == name);
        if name.is_empty() || trusted {
            return false;
        }
        if st.refused_names.contains(name) {
            return true;
        }
        let sessions: Vec<WorkerId> = st
            .workers
            .iter()
            .filter(|(_, w)| w.name == name)
            .map(|(&id, _)| id)
            .collect();
        let n = sessions.len() as u64;
        for id in sessions {
            self.quarantine(st, id, why);
        }
        if n == 0 {
            st.stats.quarantined += 1;
            st.refused_names.insert(name.to_string());
            tracing::error!(worker = %name, "worker quarantined: {why}");
        } else {
            // One worker, however many sessions it had open.
            st.stats.quarantined -= n - 1;
        }
        true
    }

    /// A trusted worker (the local pool, whose evaluation is deterministic) reports that
    /// evaluating `key` failed: fail the task at once, retrying cannot help.
    pub fn fail_now(&self, worker: WorkerId, key: TaskKey, message: &str) {
        let mut st = self.lock();
        st.stats.failures += 1;
        if st
            .tasks
            .get(&key)
            .is_some_and(|e| e.holders.iter().any(|&(w, _)| w == worker))
        {
            Self::give_up(&mut st, key, message);
        }
        self.dispatch(&mut st);
    }

    pub(super) fn give_up(st: &mut State<P, R>, key: TaskKey, message: &str) {
        let Some(mut entry) = st.tasks.remove(&key) else {
            return;
        };
        for &(w, _) in &entry.holders {
            if let Some(worker) = st.workers.get_mut(&w) {
                worker.held.remove(&key);
            }
        }
        st.queue.retain(|&k| k != key);
        st.stats.failed += 1;
        if let Some(reply) = entry.reply.take() {
            let _ = reply.send(Err(TaskError::Failed {
                workers: entry.failed_on.len().max(1),
                message: message.to_string(),
            }));
        }
    }

    /// Whether a worker of this name was quarantined in this run.
    pub fn is_refused(&self, name: &str) -> bool {
        self.lock().refused_names.contains(name)
    }
}

/// Whether `evaluation`'s fit ended on its wall-clock safety limit rather than its deterministic
/// budget: the one place that decides it. Such a fit depends on the machine's load, so it can
/// neither confirm nor contradict another evaluation (the dispatcher's `verifiable`), a remote
/// one is never used (the worker service turns it into a failure report), and two fits agree
/// only if both or neither ended so (`same_result`).
pub fn timed_out(evaluation: &sim_core::Evaluation) -> bool {
    evaluation.fit.as_ref().is_some_and(|f| f.timed_out)
}

/// Whether task `key` is in the verified sample: a hash of the key and the run's salt below
/// `fraction` (the choice is unpredictable to workers and changes no result).
pub(super) fn sampled(key: TaskKey, salt: u64, fraction: f64) -> bool {
    if fraction <= 0.0 {
        return false;
    }
    let mut h = (key ^ salt).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    h ^= h >> 31;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64 <= fraction
}
