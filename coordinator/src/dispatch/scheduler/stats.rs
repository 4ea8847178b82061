//! The queue's statistics: counters and gauges for the logs and `/metrics`.

use super::{Refusal, Scheduler};

/// Counters and gauges of the queue, for logs and `/metrics`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    /// Connected worker sessions (local pools count as one each).
    pub workers: usize,
    /// Evaluation slots the connected workers announced.
    pub threads: usize,
    /// Tasks waiting for a worker.
    pub queued: usize,
    /// Tasks leased to at least one worker.
    pub leased: usize,
    /// Tasks ever submitted.
    pub submitted: u64,
    /// Tasks answered with a valid result.
    pub completed: u64,
    /// Results refused by validation (bad content, unknown or foreign key).
    pub rejected: u64,
    /// Valid results that came after the first one.
    pub duplicates: u64,
    /// Leases returned to the queue (disconnect, silence, hand-back, rejection, failure).
    pub requeued: u64,
    /// Copies of slow tasks given to idle workers.
    pub reissued: u64,
    /// Failures reported by workers.
    pub failures: u64,
    /// Tasks given up (a trusted worker's evaluation failed).
    pub failed: u64,
    /// Remote results held back and checked against a second evaluation.
    pub verified: u64,
    /// Results that disagreed with another evaluation of the same task.
    pub disagreements: u64,
    /// Workers quarantined for a result a trusted evaluation contradicted.
    pub quarantined: u64,
    /// Times a worker was benched for too many hand-backs and failure reports.
    pub benched: u64,
    /// Remote summary results received (tasks that asked for no paths), valid or not.
    pub summary_results: u64,
    /// Their encoded bytes in total.
    pub summary_bytes: u64,
    /// The largest of them, in bytes.
    pub summary_bytes_max: u64,
    /// Remote results with full paths received.
    pub path_results: u64,
    /// Their encoded bytes in total.
    pub path_bytes: u64,
}

impl<P: Send + Sync + 'static, R: Send + 'static> Scheduler<P, R> {
    /// Count an answer refused before it reached [`Scheduler::complete`]: a late duplicate for
    /// [`Refusal::AlreadyDone`], a rejection otherwise.
    pub fn count_refused(&self, why: Refusal) {
        let mut st = self.lock();
        match why {
            Refusal::AlreadyDone => st.stats.duplicates += 1,
            Refusal::Unknown | Refusal::NotLeased => st.stats.rejected += 1,
        }
    }

    /// Count one remote result of `bytes` encoded bytes, a full one when `paths`.
    pub fn count_result_bytes(&self, bytes: usize, paths: bool) {
        let bytes = bytes as u64;
        let mut st = self.lock();
        let s = &mut st.stats;
        if paths {
            s.path_results += 1;
            s.path_bytes += bytes;
        } else {
            s.summary_results += 1;
            s.summary_bytes += bytes;
            s.summary_bytes_max = s.summary_bytes_max.max(bytes);
        }
    }

    /// A snapshot of the counters and gauges.
    pub fn stats(&self) -> Stats {
        let st = self.lock();
        let mut s = st.stats.clone();
        s.workers = st.workers.len();
        s.threads = st.workers.values().map(|w| w.threads).sum();
        s.queued = st.queue.len();
        s.leased = st.tasks.len() - st.queue.len();
        s
    }
}
