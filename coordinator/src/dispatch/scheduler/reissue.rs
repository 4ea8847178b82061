//! Re-issue: once nothing else is queued (near the end of a generation), copies of tasks leased
//! for longer than a straggler's time go to idle workers; the first valid answer wins.
//!
//! An idle local thread does not wait that long: it copies a task leased to a remote worker as
//! soon as the lease is older than the mean task time, whatever the number of copies already
//! out. It is trusted and has nothing else to do, so remote workers that take tasks and never
//! answer (hoarders, however many sessions they open) cost the run their share of the leases,
//! never a wait for a straggler's time on every task they hold.

use std::time::{Duration, Instant};

use super::{Entry, Scheduler, State, Worker, WorkerId, WorkerKind};

impl<P: Send + Sync + 'static, R: Send + 'static> Scheduler<P, R> {
    pub(super) fn straggler_threshold(&self, st: &State<P, R>) -> Duration {
        let by_mean = st
            .mean_task_secs
            .map(|m| Duration::from_secs_f64((m * self.config.straggler_factor).min(1e6)))
            .unwrap_or_default();
        by_mean.max(self.config.straggler_min)
    }

    /// How old a remote lease must be before an idle local thread copies it: the mean task
    /// time (a lease older than that is late), never more than a straggler's time, and a
    /// straggler's time before any task was timed.
    pub(super) fn trusted_threshold(&self, st: &State<P, R>) -> Duration {
        let straggler = self.straggler_threshold(st);
        st.mean_task_secs
            .map_or(straggler, |m| Duration::from_secs_f64(m.min(1e6)))
            .min(straggler)
    }

    /// Whether idle `w` (`wid`) may take a copy of `e`, a lease `age` old: never its own task
    /// again; a remote worker only past a straggler's time and while the task has fewer than
    /// `max_copies` holders; a local thread past `trusted_threshold` of a task no trusted worker
    /// holds yet.
    fn may_copy(
        &self,
        e: &Entry<P, R>,
        wid: WorkerId,
        w: &Worker<P>,
        late: (bool, bool),
        now: Instant,
    ) -> bool {
        let (late_for_trusted, late_for_all) = late;
        if e.holders.iter().any(|&(h, _)| h == wid) || !Self::may_take(e, wid, w, now) {
            return false;
        }
        match w.kind {
            WorkerKind::Remote => late_for_all && e.holders.len() < self.config.max_copies,
            WorkerKind::Local | WorkerKind::Verifier => late_for_trusted,
        }
    }

    pub(super) fn reissue(&self, st: &mut State<P, R>, now: Instant, dead: &mut Vec<WorkerId>) {
        let straggler = self.straggler_threshold(st);
        // Trusted workers are at the front of the idle list (see `grant`).
        let kind = |wid: &WorkerId| st.workers.get(wid).map(|w| w.kind);
        let trusted_idle = st
            .idle
            .iter()
            .take_while(|wid| kind(wid).is_some_and(|k| k != WorkerKind::Remote))
            .any(|wid| kind(wid) == Some(WorkerKind::Local));
        let threshold = if trusted_idle {
            self.trusted_threshold(st)
        } else {
            straggler
        };
        let mut skipped = Vec::new();
        while let Some(&(at, key, holder)) = st.lease_log.front() {
            if st.idle.is_empty() {
                break;
            }
            let live = st.tasks.get(&key).is_some_and(|e| {
                !e.queued && e.holders.iter().any(|&(w, t)| w == holder && t == at)
            });
            if !live {
                st.lease_log.pop_front();
                continue;
            }
            if now.duration_since(at) < threshold {
                break;
            }
            st.lease_log.pop_front();
            let Some(e) = st.tasks.get(&key) else {
                continue;
            };
            let trusted_holds = e.holders.iter().any(|(h, _)| {
                st.workers
                    .get(h)
                    .is_some_and(|w| w.kind != WorkerKind::Remote)
            });
            let age = now.duration_since(at);
            let late = (!trusted_holds, age >= straggler);
            // At its most copies, only a local thread may still copy it: none to wait for.
            if e.holders.len() >= self.config.max_copies
                && (trusted_holds || !st.workers.values().any(|w| w.kind == WorkerKind::Local))
            {
                continue;
            }
            let pick = st.idle.iter().position(|wid| {
                st.workers
                    .get(wid)
                    .is_some_and(|w| self.may_copy(e, *wid, w, late, now))
            });
            let Some(i) = pick else {
                // The idle workers all refused it already, and nobody else connected may take
                // it, or nobody did for twice a straggler's time (a verified task whose other
                // holder hoards it, next to workers that hoard too): widen, then try again.
                let stuck = age >= straggler * 2;
                if (stuck || !Self::someone_may_take(st, e)) && Self::widen(st, key) {
                    st.lease_log.push_front((at, key, holder));
                    continue;
                }
                // No suitable idle worker now; keep the task eligible for a later tick, and
                // look at the leases behind it (a bounded number, so that a tick stays cheap).
                skipped.push((at, key, holder));
                if skipped.len() >= MAX_SKIPPED_LEASES {
                    break;
                }
                continue;
            };
            let wid = st.idle[i];
            if self.lease_to(st, key, wid, now, dead) {
                st.stats.reissued += 1;
                // Keep the original lease eligible too in case the copy's worker vanishes.
                st.lease_log.push_back((at, key, holder));
            }
        }
        for lease in skipped.into_iter().rev() {
            st.lease_log.push_front(lease);
        }
    }
}

/// Most slow leases one pass of re-issue passes over because no idle worker may copy them.
const MAX_SKIPPED_LEASES: usize = 64;
