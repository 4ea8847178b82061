//! The queue itself: handing queued tasks to workers with credit (who may take what), leasing,
//! releasing a lease back to the front of the queue, dropping a worker, and widening who may take
//! a task nobody it was left to will take.

use std::sync::Arc;
use std::time::Instant;

use super::{Entry, Lease, Scheduler, State, TaskKey, Worker, WorkerId, WorkerKind};

impl<P: Send + Sync + 'static, R: Send + 'static> Scheduler<P, R> {
    /// Remove `worker`'s lease on `key`; re-queue the task (at the front) if nobody holds it.
    pub(super) fn release(st: &mut State<P, R>, worker: WorkerId, key: TaskKey) {
        if let Some(w) = st.workers.get_mut(&worker) {
            w.held.remove(&key);
        }
        let Some(e) = st.tasks.get_mut(&key) else {
            return;
        };
        let before = e.holders.len();
        e.holders.retain(|&(w, _)| w != worker);
        if e.holders.len() < before && e.holders.is_empty() && !e.queued {
            e.queued = true;
            e.since = Instant::now();
            st.queue.push_front(key);
            st.stats.requeued += 1;
        } else if e.holders.len() < before {
            // The others' leases may have left the re-issue log while the task had its most
            // copies: make them eligible for a copy again.
            for &(w, at) in e.holders.iter().rev() {
                st.lease_log.push_front((at, key, w));
            }
        }
    }

    pub(super) fn drop_worker(st: &mut State<P, R>, worker: WorkerId) {
        let Some(w) = st.workers.remove(&worker) else {
            return;
        };
        let mut held: Vec<TaskKey> = w.held.into_iter().collect();
        // Re-queue in key order (oldest first at the front) whatever the set's order.
        held.sort_unstable_by(|a, b| b.cmp(a));
        for key in held {
            Self::release(st, worker, key);
        }
        st.idle.retain(|&w| w != worker);
    }

    /// Whether `wid` may take `entry` now (credit aside).
    pub(super) fn may_take(
        entry: &Entry<P, R>,
        wid: WorkerId,
        w: &Worker<P>,
        now: Instant,
    ) -> bool {
        if w.benched_until.is_some_and(|t| t > now) {
            return false;
        }
        match w.kind {
            WorkerKind::Verifier => entry.trusted_only,
            WorkerKind::Local => true,
            WorkerKind::Remote => {
                !entry.trusted_only
                    && !entry.avoid.contains(&wid)
                    && !entry.holders.iter().any(|&(h, _)| h == wid)
            }
        }
    }

    /// Hand queued tasks to workers with credit; then copy stragglers to idle workers.
    pub(super) fn dispatch(&self, st: &mut State<P, R>) {
        let now = Instant::now();
        let threshold = self.straggler_threshold(st);
        let mut dead = Vec::new();
        let mut skipped: Vec<TaskKey> = Vec::new();
        while !st.queue.is_empty() && !st.idle.is_empty() {
            let Some(key) = st.queue.pop_front() else {
                break;
            };
            let Some(entry) = st.tasks.get(&key) else {
                continue;
            };
            let pick = st.idle.iter().position(|wid| {
                st.workers
                    .get(wid)
                    .is_some_and(|w| Self::may_take(entry, *wid, w, now))
            });
            let Some(i) = pick else {
                // A worker that may take it but never has a free slot (it hoards them) must not
                // keep it waiting: after a straggler's time, a trusted worker takes it, or with
                // none connected, the workers that refused it already may take it again.
                let stuck = now.duration_since(entry.since) >= threshold;
                if (stuck || !Self::someone_may_take(st, entry)) && Self::widen(st, key) {
                    st.queue.push_front(key);
                    continue;
                }
                skipped.push(key);
                continue;
            };
            let wid = st.idle[i];
            if !self.lease_to(st, key, wid, now, &mut dead) {
                st.queue.push_front(key);
            }
        }
        for key in skipped.into_iter().rev() {
            st.queue.push_front(key);
        }
        // Idle workers left now can take none of the queued tasks: give them copies of slow ones.
        if !st.idle.is_empty() && self.config.max_copies > 1 {
            self.reissue(st, now, &mut dead);
        }
        for w in dead {
            Self::drop_worker(st, w);
        }
    }

    /// Lease `key` to `wid` (which is on the idle list); false if the worker is gone.
    pub(super) fn lease_to(
        &self,
        st: &mut State<P, R>,
        key: TaskKey,
        wid: WorkerId,
        now: Instant,
        dead: &mut Vec<WorkerId>,
    ) -> bool {
        let Some(entry) = st.tasks.get_mut(&key) else {
            return true;
        };
        let Some(w) = st.workers.get_mut(&wid) else {
            st.idle.retain(|&x| x != wid);
            return false;
        };
        let lease = Lease {
            key,
            payload: Arc::clone(&entry.payload),
        };
        if w.lane.send(lease).is_err() {
            st.idle.retain(|&x| x != wid);
            if let Some(w) = st.workers.get_mut(&wid) {
                w.listed = false;
            }
            dead.push(wid);
            return false;
        }
        entry.queued = false;
        entry.holders.push((wid, now));
        w.held.insert(key);
        w.credit -= 1;
        if w.credit == 0 {
            w.listed = false;
            st.idle.retain(|&x| x != wid);
        }
        st.lease_log.push_back((now, key, wid));
        true
    }

    /// Whether some connected worker other than its holders may ever take `entry` (credit and
    /// benches aside).
    pub(super) fn someone_may_take(st: &State<P, R>, entry: &Entry<P, R>) -> bool {
        st.workers.iter().any(|(wid, w)| match w.kind {
            WorkerKind::Local => true,
            WorkerKind::Verifier => entry.trusted_only,
            WorkerKind::Remote => {
                !entry.trusted_only
                    && !entry.avoid.contains(wid)
                    && !entry.holders.iter().any(|&(h, _)| h == *wid)
            }
        })
    }

    /// Widen who may take `key` once the workers it was left to refused it (they failed, handed
    /// it back or answered it already): a trusted worker if one is connected, else everyone
    /// again. False if nothing could be widened.
    pub(super) fn widen(st: &mut State<P, R>, key: TaskKey) -> bool {
        let trusted = st.workers.values().any(|w| w.kind != WorkerKind::Remote);
        let Some(e) = st.tasks.get_mut(&key) else {
            return false;
        };
        if e.trusted_only || (e.avoid.is_empty() && e.answers.is_empty()) {
            return false;
        }
        if trusted {
            e.trusted_only = true;
            true
        } else if !e.avoid.is_empty() {
            // No trusted worker to ask: start over with everyone.
            e.avoid.clear();
            true
        } else {
            false
        }
    }
}
