//! Re-issue: once nothing else is queued (near the end of a generation), copies of tasks leased
//! for longer than a straggler's time go to idle workers; the first valid answer wins.

use std::time::{Duration, Instant};

use super::{Scheduler, State, WorkerId};

impl<P: Send + Sync + 'static, R: Send + 'static> Scheduler<P, R> {
    pub(super) fn straggler_threshold(&self, st: &State<P, R>) -> Duration {
        let by_mean = st
            .mean_task_secs
            .map(|m| Duration::from_secs_f64((m * self.config.straggler_factor).min(1e6)))
            .unwrap_or_default();
        by_mean.max(self.config.straggler_min)
    }

    pub(super) fn reissue(&self, st: &mut State<P, R>, now: Instant, dead: &mut Vec<WorkerId>) {
        let threshold = self.straggler_threshold(st);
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
            if e.holders.len() >= self.config.max_copies {
                continue;
            }
            let pick = st.idle.iter().position(|wid| {
                st.workers
                    .get(wid)
                    .is_some_and(|w| Self::may_take(e, *wid, w, now))
            });
            let Some(i) = pick else {
                // The idle workers all refused it already, and nobody else connected may take
                // it, or nobody did for twice a straggler's time (a verified task whose other
                // holder hoards it, next to workers that hoard too): widen, then try again.
                let stuck = now.duration_since(at) >= threshold * 2;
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
