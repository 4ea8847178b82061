//! The scheduler's tests: queue, re-issue, trust and statistics together, as workers see them.

use super::*;

type Sched = Scheduler<u32, u32>;

fn worker(s: &Sched, credit: u32) -> (WorkerId, mpsc::UnboundedReceiver<Lease<u32>>) {
    let (tx, rx) = mpsc::unbounded_channel();
    let id = s.connect(credit as usize, tx);
    s.grant(id, credit);
    (id, rx)
}

fn drain(rx: &mut mpsc::UnboundedReceiver<Lease<u32>>) -> Vec<(TaskKey, u32)> {
    let mut out = Vec::new();
    while let Ok(l) = rx.try_recv() {
        out.push((l.key, *l.payload));
    }
    out
}

fn quiet() -> SchedulerConfig {
    SchedulerConfig {
        straggler_min: Duration::from_secs(3600),
        ..SchedulerConfig::default()
    }
}

#[tokio::test]
async fn leases_respect_credit_and_first_result_wins() {
    let s = Sched::new(quiet());
    let tickets: Vec<_> = (0..5).map(|i| s.submit(i)).collect();
    let (a, mut ra) = worker(&s, 2);
    let got = drain(&mut ra);
    assert_eq!(got.iter().map(|g| g.1).collect::<Vec<_>>(), vec![0, 1]);
    assert_eq!(s.stats().queued, 3);
    assert_eq!(s.complete(a, got[0].0, 100), Ok(Completion::Won));
    assert_eq!(s.complete(a, got[0].0, 101), Err(Refusal::AlreadyDone));
    assert_eq!(s.complete(a, 999, 1), Err(Refusal::Unknown));
    assert_eq!(s.complete(a, tickets[4].key(), 1), Err(Refusal::NotLeased));
    s.grant(a, 1);
    assert_eq!(drain(&mut ra).len(), 1);
    let mut it = tickets.into_iter();
    assert_eq!(it.next().unwrap().await, Ok(100));
    let st = s.stats();
    assert_eq!((st.completed, st.duplicates, st.queued), (1, 1, 2));
}

#[tokio::test]
async fn disconnect_requeues_at_the_front_for_another_worker() {
    let s = Sched::new(quiet());
    let t: Vec<_> = (0..3).map(|i| s.submit(i)).collect();
    let (a, mut ra) = worker(&s, 2);
    assert_eq!(drain(&mut ra).len(), 2);
    s.disconnect(a);
    assert_eq!(s.stats().requeued, 2);
    let (b, mut rb) = worker(&s, 1);
    let got = drain(&mut rb);
    assert_eq!(got[0].1, 0, "the oldest lost task comes first");
    assert_eq!(s.complete(a, t[1].key(), 5), Err(Refusal::NotLeased));
    s.complete(b, got[0].0, 7).unwrap();
    assert_eq!(t.into_iter().next().unwrap().await, Ok(7));
}

#[tokio::test]
async fn rejected_task_goes_to_another_worker() {
    let s = Sched::new(quiet());
    let t = s.submit(9);
    let (bad, mut rbad) = worker(&s, 1);
    let (good, mut rgood) = worker(&s, 1);
    let k = drain(&mut rbad)[0].0;
    s.reject(bad, k);
    s.grant(bad, 1);
    assert!(
        drain(&mut rbad).is_empty(),
        "not back to the worker that failed it"
    );
    assert_eq!(drain(&mut rgood)[0].0, k);
    s.complete(good, k, 1).unwrap();
    assert_eq!(t.await, Ok(1));
    assert_eq!(s.stats().rejected, 1);
}

fn trusted(
    s: &Sched,
    kind: WorkerKind,
    credit: u32,
) -> (WorkerId, mpsc::UnboundedReceiver<Lease<u32>>) {
    let (tx, rx) = mpsc::unbounded_channel();
    let id = s.connect_as(credit as usize, tx, "trusted", kind);
    s.grant(id, credit);
    (id, rx)
}

#[tokio::test]
async fn remote_failures_never_fail_a_task_only_a_trusted_one_does() {
    let s = Sched::new(SchedulerConfig {
        max_failures: 2,
        ..quiet()
    });
    let t = s.submit(1);
    let (a, mut ra) = worker(&s, 1);
    let (b, mut rb) = worker(&s, 1);
    let k = drain(&mut ra)[0].0;
    s.fail(a, k, "boom");
    s.grant(a, 1);
    assert!(
        drain(&mut ra).is_empty(),
        "not back to the worker that failed it"
    );
    // Another session (the same machine could be behind it): still not failed.
    assert_eq!(drain(&mut rb)[0].0, k);
    s.fail(b, k, "boom");
    let (c, mut rc) = worker(&s, 1);
    assert!(
        drain(&mut rc).is_empty(),
        "two reports: trusted workers only"
    );
    let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
    assert_eq!(drain(&mut rv)[0].0, k);
    s.fail_now(v, k, "diverged");
    let err = t.await.unwrap_err();
    assert!(err.to_string().contains("diverged"), "{err}");
    // A verifier takes nothing else.
    let _t = s.submit(2);
    assert!(drain(&mut rv).is_empty());
    assert_eq!(drain(&mut ra).len() + drain(&mut rc).len(), 1);
    let st = s.stats();
    assert_eq!((st.failures, st.failed), (3, 1));
    let _ = c;
}

#[tokio::test]
async fn a_task_no_remote_worker_may_take_goes_to_a_trusted_one() {
    let s = Sched::new(quiet());
    let t = s.submit(5);
    let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
    assert!(
        drain(&mut rv).is_empty(),
        "untouched tasks wait for remote workers"
    );
    let (a, mut ra) = worker(&s, 1);
    let k = drain(&mut ra)[0].0;
    s.hand_back(a, k);
    s.grant(a, 1);
    assert!(drain(&mut ra).is_empty());
    assert_eq!(drain(&mut rv)[0].0, k);
    s.complete(v, k, 50).unwrap();
    assert_eq!(t.await, Ok(50));
}

#[tokio::test]
async fn leases_never_exceed_the_declared_threads() {
    let s = Sched::new(quiet());
    let _t: Vec<_> = (0..10).map(|i| s.submit(i)).collect();
    let (tx, mut rx) = mpsc::unbounded_channel();
    let a = s.connect(2, tx);
    s.grant(a, 1000);
    assert_eq!(drain(&mut rx).len(), 2);
    s.grant(a, 1000);
    assert!(
        drain(&mut rx).is_empty(),
        "credit beyond the threads is ignored"
    );
}

#[tokio::test]
async fn hand_back_loops_are_benched() {
    let s = Sched::new(SchedulerConfig {
        max_strikes: 3,
        strike_window: Duration::from_secs(60),
        ..quiet()
    });
    let _t: Vec<_> = (0..20).map(|i| s.submit(i)).collect();
    let (a, mut ra) = worker(&s, 1);
    let mut handed = 0;
    for _ in 0..10 {
        let Some((k, _)) = drain(&mut ra).pop() else {
            break;
        };
        s.hand_back(a, k);
        handed += 1;
        s.grant(a, 1);
    }
    assert_eq!(handed, 4, "benched after more than 3 strikes");
    assert_eq!(s.stats().benched, 1);
    let (b, mut rb) = worker(&s, 1);
    let got = drain(&mut rb);
    assert_eq!(got.len(), 1, "others still get work");
    let _ = b;
}

fn verifying() -> Sched {
    Sched::with_agreement(
        SchedulerConfig {
            verify_fraction: 1.0,
            ..quiet()
        },
        Arc::new(|a: &u32, b: &u32| a == b),
    )
}

/// Every result verified, and a lease is slow after 20 ms.
fn verifying_with_stragglers() -> Sched {
    Sched::with_agreement(
        SchedulerConfig {
            verify_fraction: 1.0,
            straggler_min: Duration::from_millis(20),
            ..SchedulerConfig::default()
        },
        Arc::new(|a: &u32, b: &u32| a == b),
    )
}

#[tokio::test]
async fn verified_results_are_delivered_when_two_evaluations_agree() {
    let s = verifying();
    let mut t = s.submit(3);
    let (a, mut ra) = worker(&s, 1);
    let (b, mut rb) = worker(&s, 1);
    let k = drain(&mut ra)[0].0;
    assert!(drain(&mut rb).is_empty());
    assert_eq!(s.complete(a, k, 30), Ok(Completion::Held));
    assert!(futures_poll(&mut t).is_none(), "held until confirmed");
    assert_eq!(drain(&mut rb)[0].0, k, "confirmed on another worker");
    assert_eq!(s.complete(b, k, 30), Ok(Completion::Won));
    assert_eq!(t.await, Ok(30));
    assert_eq!(s.stats().verified, 1);
}

#[tokio::test]
async fn results_that_cannot_be_compared_are_delivered_unverified() {
    // Odd results stand for fits stopped by their safety limit.
    let s = verifying().verifying_only(Arc::new(|r: &u32| r.is_multiple_of(2)));
    let t = s.submit(3);
    let (a, mut ra) = worker(&s, 1);
    let (_b, mut rb) = worker(&s, 1);
    let k = drain(&mut ra)[0].0;
    assert_eq!(s.complete(a, k, 31), Ok(Completion::Won), "not held");
    assert!(drain(&mut rb).is_empty(), "nothing to confirm");
    assert_eq!(t.await, Ok(31));
    // A confirmation that cannot be compared delivers itself and blames nobody.
    let s = verifying().verifying_only(Arc::new(|r: &u32| r.is_multiple_of(2)));
    let t = s.submit(4);
    let (a, mut ra) = worker(&s, 1);
    let (b, mut rb) = worker(&s, 1);
    let k = drain(&mut ra)[0].0;
    assert_eq!(s.complete(a, k, 40), Ok(Completion::Held));
    assert_eq!(drain(&mut rb)[0].0, k, "confirmed on another worker");
    assert_eq!(s.complete(b, k, 41), Ok(Completion::Won));
    assert_eq!(t.await, Ok(41));
    let st = s.stats();
    assert_eq!((st.verified, st.disagreements, st.quarantined), (0, 0, 0));
}

/// A task a hoarder took and, after a straggler's time, a copy of it on an honest worker.
struct Hoarded {
    ticket: Ticket<u32>,
    key: TaskKey,
    honest: WorkerId,
    honest_lane: mpsc::UnboundedReceiver<Lease<u32>>,
    /// Kept open: a dropped lane counts as a disconnect.
    hoarder_lane: mpsc::UnboundedReceiver<Lease<u32>>,
}

async fn hoarded_then_copied(s: &Sched) -> Hoarded {
    let ticket = s.submit(3);
    let (_hoarder, mut hoarder_lane) = worker(s, 1);
    let key = drain(&mut hoarder_lane)[0].0;
    let (honest, mut honest_lane) = worker(s, 1);
    tokio::time::sleep(Duration::from_millis(30)).await;
    s.tick();
    assert_eq!(
        drain(&mut honest_lane)[0].0,
        key,
        "copied to the idle worker"
    );
    Hoarded {
        ticket,
        key,
        honest,
        honest_lane,
        hoarder_lane,
    }
}

#[tokio::test]
async fn a_verified_task_a_hoarder_holds_is_confirmed_without_it() {
    let s = verifying_with_stragglers();
    let Hoarded {
        ticket: t,
        key: k,
        honest,
        honest_lane: mut ro,
        hoarder_lane: _rh,
    } = hoarded_then_copied(&s).await;
    assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
    s.grant(honest, 1);
    tokio::time::sleep(Duration::from_millis(30)).await;
    s.tick();
    assert_eq!(
        drain(&mut ro).first().map(|l| l.0),
        Some(k),
        "nobody but the hoarder could confirm it: the honest worker evaluates it again"
    );
    assert_eq!(s.complete(honest, k, 30), Ok(Completion::Won));
    assert_eq!(t.await, Ok(30));
}

#[tokio::test]
async fn a_verified_task_a_hoarder_holds_is_settled_by_the_verifier() {
    let s = verifying_with_stragglers();
    let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
    let Hoarded {
        ticket: t,
        key: k,
        honest,
        honest_lane: _ro,
        hoarder_lane: _rh,
    } = hoarded_then_copied(&s).await;
    assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
    s.tick();
    assert_eq!(
        drain(&mut rv).first().map(|l| l.0),
        Some(k),
        "only the hoarder could confirm it: the verifier settles it"
    );
    assert_eq!(s.complete(v, k, 30), Ok(Completion::Won));
    assert_eq!(t.await, Ok(30));
}

#[tokio::test]
async fn a_hoarded_verification_is_not_left_to_another_hoarder() {
    let s = verifying_with_stragglers();
    let t = s.submit(3);
    let (_hoarder, mut rh) = worker(&s, 1);
    let k = drain(&mut rh)[0].0;
    // A second hoarder, full: it could take the task, but never will.
    let _other = s.submit(4);
    let (_second, mut r2) = worker(&s, 1);
    assert_eq!(drain(&mut r2).len(), 1);
    let (honest, mut ro) = worker(&s, 1);
    tokio::time::sleep(Duration::from_millis(30)).await;
    s.tick();
    assert!(
        drain(&mut ro).iter().any(|l| l.0 == k),
        "copied to the idle worker"
    );
    assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
    s.grant(honest, 1);
    // The honest worker answers what else it is sent (a copy of the second hoarder's task)
    // until, after twice a straggler's time, it may confirm its own answer.
    let mut again = false;
    for _ in 0..20 {
        tokio::time::sleep(Duration::from_millis(10)).await;
        s.tick();
        for (key, payload) in drain(&mut ro) {
            if key == k {
                again = true;
            } else {
                let _ = s.complete(honest, key, payload * 10);
                s.grant(honest, 1);
            }
        }
        if again {
            break;
        }
    }
    assert!(again, "the honest worker was never given the task again");
    assert_eq!(s.complete(honest, k, 30), Ok(Completion::Won));
    assert_eq!(t.await, Ok(30));
}

#[tokio::test]
async fn a_slow_copy_answered_for_verification_still_leaves_the_hoarded_lease_copyable() {
    let s = verifying_with_stragglers();
    let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
    let Hoarded {
        ticket: t,
        key: k,
        honest,
        honest_lane: _ro,
        hoarder_lane: _rh,
    } = hoarded_then_copied(&s).await;
    // The copy takes longer than a straggler's time: both leases are old, the task has its
    // two copies, and a pass of re-issue passes over them.
    tokio::time::sleep(Duration::from_millis(30)).await;
    s.tick();
    assert!(drain(&mut rv).is_empty());
    assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
    s.tick();
    assert_eq!(
        drain(&mut rv).first().map(|l| l.0),
        Some(k),
        "the hoarder's lease is copied to the verifier"
    );
    assert_eq!(s.complete(v, k, 30), Ok(Completion::Won));
    assert_eq!(t.await, Ok(30));
}

#[tokio::test]
async fn a_verified_task_only_a_hoarder_could_confirm_goes_back_to_the_first_worker() {
    let s = verifying_with_stragglers();
    // The hoarder takes one task and never grants credit again.
    let _first = s.submit(1);
    let (_hoarder, mut rh) = worker(&s, 1);
    assert_eq!(drain(&mut rh).len(), 1);
    let t = s.submit(2);
    let (honest, mut ro) = worker(&s, 1);
    let k = drain(&mut ro)[0].0;
    assert_eq!(s.complete(honest, k, 20), Ok(Completion::Held));
    s.grant(honest, 1);
    assert!(
        drain(&mut ro).iter().all(|l| l.0 != k),
        "too early: the hoarder might still take it"
    );
    tokio::time::sleep(Duration::from_millis(30)).await;
    s.tick();
    assert!(
        drain(&mut ro).iter().any(|l| l.0 == k),
        "queued past a straggler's time"
    );
    assert_eq!(s.complete(honest, k, 20), Ok(Completion::Won));
    assert_eq!(t.await, Ok(20));
}

/// What a simulated worker does with the tasks it is sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Conduct {
    /// Answers each after `delay` steps.
    Honest { delay: u32 },
    /// Never answers and never frees a slot.
    Hoarder,
    /// Hands each back at once and frees the slot again.
    HandBack,
    /// Reports each as failed and frees the slot again (only next to a verifier: remote
    /// reports alone never fail a task, so without a trusted worker it would wait).
    Fails,
    /// Hoards, then disconnects at step `at`.
    Leaves { at: u32 },
}

/// One honest worker and one to three others of random conducts (failing ones only beside a
/// verifier, who redoes what they fail).
fn random_conducts(rng: &mut rand::rngs::StdRng, verifier: bool) -> Vec<Conduct> {
    use rand::Rng;
    let mut conducts = vec![Conduct::Honest {
        delay: rng.random_range(0..4),
    }];
    for _ in 0..rng.random_range(1..4) {
        conducts.push(match rng.random_range(0..5) {
            0 => Conduct::Honest {
                delay: rng.random_range(0..12),
            },
            1 => Conduct::Hoarder,
            2 => Conduct::HandBack,
            3 if verifier => Conduct::Fails,
            _ => Conduct::Leaves {
                at: rng.random_range(1..40),
            },
        });
    }
    conducts
}

/// Every task still in the scheduler, with its state: why a run of the test is stuck.
fn stuck(s: &Sched) -> String {
    let st = s.lock();
    let lines: Vec<String> = st
        .tasks
        .iter()
        .map(|(k, e)| {
            let holders: Vec<WorkerId> = e.holders.iter().map(|h| h.0).collect();
            format!(
                "task {k}: queued {} holders {holders:?} avoid {:?} answers {} trusted only {}",
                e.queued,
                e.avoid,
                e.answers.len(),
                e.trusted_only
            )
        })
        .collect();
    lines.join("\n")
}

/// Random mixes of honest, slow, hoarding and hand-back workers, with and without a trusted
/// verifier and with 0 to 100% of results verified: as long as one honest worker stays,
/// every task is answered with its true result within a bounded number of ticks.
#[tokio::test]
async fn every_task_is_answered_whatever_the_mix_of_workers() {
    use rand::{Rng, SeedableRng};
    for seed in 0..100u64 {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let s = Sched::with_agreement(
            SchedulerConfig {
                verify_fraction: [0.0, 0.5, 1.0][rng.random_range(0..3)],
                straggler_min: Duration::from_millis(4),
                max_strikes: 1000,
                ..SchedulerConfig::default()
            },
            Arc::new(|a: &u32, b: &u32| a == b),
        );
        let verifier = rng
            .random_bool(0.5)
            .then(|| trusted(&s, WorkerKind::Verifier, 1));
        let conducts = random_conducts(&mut rng, verifier.is_some());
        let tickets: Vec<_> = (0..20u32).map(|i| s.submit(i)).collect();
        let mut workers: Vec<_> = conducts
            .iter()
            .map(|&c| {
                let (id, rx) = worker(&s, rng.random_range(1..3));
                (id, rx, c, Vec::<(TaskKey, u32, u32)>::new())
            })
            .collect();
        let mut verifier = verifier.map(|(id, rx)| (id, rx, Vec::<(TaskKey, u32)>::new()));
        let mut pending: Vec<_> = tickets.into_iter().enumerate().collect();
        let mut step = 0;
        while !pending.is_empty() {
            step += 1;
            if step >= 2000 {
                panic!(
                    "seed {seed}: {} tasks never answered ({conducts:?}, verifier: {}):\n{}",
                    pending.len(),
                    verifier.is_some(),
                    stuck(&s)
                );
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
            s.tick();
            for (id, rx, conduct, held) in &mut workers {
                for (key, payload) in drain(rx) {
                    match *conduct {
                        Conduct::Honest { delay } => held.push((key, payload, step + delay)),
                        Conduct::Hoarder | Conduct::Leaves { .. } => {}
                        Conduct::HandBack => {
                            s.hand_back(*id, key);
                            s.grant(*id, 1);
                        }
                        Conduct::Fails => {
                            s.fail(*id, key, "made up");
                            s.grant(*id, 1);
                        }
                    }
                }
                if *conduct == (Conduct::Leaves { at: step }) {
                    s.disconnect(*id);
                }
                let (due, later): (Vec<_>, Vec<_>) =
                    held.drain(..).partition(|&(_, _, at)| at <= step);
                *held = later;
                for (key, payload, _) in due {
                    let _ = s.complete(*id, key, payload * 10);
                    s.grant(*id, 1);
                }
            }
            if let Some((id, rx, held)) = &mut verifier {
                held.extend(drain(rx));
                for (key, payload) in held.drain(..) {
                    let _ = s.complete(*id, key, payload * 10);
                    s.grant(*id, 1);
                }
            }
            let mut left = Vec::new();
            for (i, mut t) in pending {
                match futures_poll(&mut t) {
                    Some(answer) => assert_eq!(answer, Ok(i as u32 * 10), "seed {seed}"),
                    None => left.push((i, t)),
                }
            }
            pending = left;
        }
    }
}

#[tokio::test]
async fn a_lease_no_idle_worker_may_copy_does_not_block_those_behind_it() {
    let s = Sched::new(SchedulerConfig {
        straggler_min: Duration::from_millis(20),
        ..SchedulerConfig::default()
    });
    let t0 = s.submit(0);
    // The fast worker hands the first task back: it may not take that one again.
    let (fast, mut rf) = worker(&s, 1);
    let k0 = drain(&mut rf)[0].0;
    s.hand_back(fast, k0);
    let (slow, mut rs) = worker(&s, 2);
    assert_eq!(drain(&mut rs)[0].0, k0);
    let t1 = s.submit(1);
    let k1 = drain(&mut rs)[0].0;
    // A busy worker with no free slot may still take the first task later.
    let (tx, _rb) = mpsc::unbounded_channel();
    let _busy = s.connect(1, tx);
    tokio::time::sleep(Duration::from_millis(30)).await;
    s.grant(fast, 1);
    assert_eq!(
        drain(&mut rf).first().map(|l| l.0),
        Some(k1),
        "the slow lease behind the one it may not copy is copied"
    );
    let _ = (slow, t0, t1);
}

#[tokio::test]
async fn a_liar_is_quarantined_by_a_trusted_evaluation_and_refused() {
    let s = verifying();
    let t = s.submit(3);
    let (tx, mut rl) = mpsc::unbounded_channel();
    let liar = s.connect_as(1, tx, "liar", WorkerKind::Remote);
    s.grant(liar, 1);
    let (honest, mut rh) = worker(&s, 1);
    let k = drain(&mut rl)[0].0;
    assert_eq!(s.complete(liar, k, 999), Ok(Completion::Held));
    let k2 = drain(&mut rh)[0].0;
    assert_eq!(k2, k);
    assert_eq!(
        s.complete(honest, k, 30),
        Ok(Completion::Held),
        "disagreement"
    );
    let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
    assert_eq!(drain(&mut rv)[0].0, k, "settled by a trusted evaluation");
    assert_eq!(s.complete(v, k, 30), Ok(Completion::Won));
    assert_eq!(t.await, Ok(30));
    let st = s.stats();
    assert_eq!((st.quarantined, st.disagreements), (1, 2));
    assert!(s.is_refused("liar"));
    assert!(!s.is_refused("trusted"));
    assert!(rl.recv().await.is_none(), "the liar's lane is closed");
    // A trusted worker's result is never held.
    let t = s.submit(4);
    let k = drain(&mut rv).first().map(|g| g.0);
    assert!(k.is_none(), "a verifier takes only tasks that need it");
    let (l, mut rlocal) = trusted(&s, WorkerKind::Local, 1);
    let k = drain(&mut rlocal)[0].0;
    assert_eq!(s.complete(l, k, 40), Ok(Completion::Won));
    assert_eq!(t.await, Ok(40));
    let _ = honest;
}

#[tokio::test]
async fn a_worker_dodging_audited_tasks_or_named_after_the_fact_is_quarantined() {
    let s = verifying();
    let t = s.submit_verified(5);
    let (tx, mut rd) = mpsc::unbounded_channel();
    let dodger = s.connect_as(1, tx, "dodger", WorkerKind::Remote);
    s.grant(dodger, 1);
    let k = drain(&mut rd)[0].0;
    s.fail(dodger, k, "made up");
    assert!(!s.is_refused("dodger"), "a failure alone proves nothing");
    let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
    assert_eq!(drain(&mut rv)[0].0, k);
    assert_eq!(s.complete(v, k, 50), Ok(Completion::Won));
    assert_eq!(t.await, Ok(50));
    assert!(
        s.is_refused("dodger"),
        "the task it failed succeeded elsewhere"
    );
    assert!(rd.recv().await.is_none(), "its lane is closed");
    // By name, after the fact: a remote worker, connected or gone, but never a trusted one.
    let (tx, _rl) = mpsc::unbounded_channel();
    let _liar = s.connect_as(1, tx, "liar", WorkerKind::Remote);
    assert!(s.quarantine_name("liar", "a test"));
    assert!(s.quarantine_name("gone", "a test"));
    assert!(s.is_refused("liar") && s.is_refused("gone"));
    assert!(!s.quarantine_name("trusted", "a test"));
    assert!(!s.quarantine_name("", "a test"));
    assert_eq!(s.stats().quarantined, 3);
}

fn futures_poll<F: Future + Unpin>(f: &mut F) -> Option<F::Output> {
    let waker = std::task::Waker::noop();
    let mut cx = Context::from_waker(waker);
    match Pin::new(f).poll(&mut cx) {
        Poll::Ready(v) => Some(v),
        Poll::Pending => None,
    }
}

#[tokio::test]
async fn stragglers_are_copied_to_idle_workers_when_the_queue_is_empty() {
    let s = Sched::new(SchedulerConfig {
        straggler_min: Duration::from_millis(20),
        ..SchedulerConfig::default()
    });
    let t = s.submit(3);
    let (slow, mut rs) = worker(&s, 1);
    let k = drain(&mut rs)[0].0;
    let (fast, mut rf) = worker(&s, 1);
    assert!(drain(&mut rf).is_empty(), "too early to copy");
    tokio::time::sleep(Duration::from_millis(30)).await;
    s.tick();
    assert_eq!(drain(&mut rf)[0].0, k);
    assert_eq!(s.stats().reissued, 1);
    s.complete(fast, k, 11).unwrap();
    assert_eq!(s.complete(slow, k, 12), Err(Refusal::AlreadyDone));
    assert_eq!(t.await, Ok(11));
    assert_eq!(s.stats().duplicates, 1);
}

#[tokio::test]
async fn hand_back_requeues_and_credit_is_capped() {
    let s = Sched::new(SchedulerConfig {
        max_credit: 2,
        ..quiet()
    });
    let _t: Vec<_> = (0..4).map(|i| s.submit(i)).collect();
    let (a, mut ra) = worker(&s, 100);
    let got = drain(&mut ra);
    assert_eq!(got.len(), 2);
    s.hand_back(a, got[1].0);
    assert_eq!(s.stats().queued, 3);
    assert_eq!(s.leased_payload(a, got[1].0), Err(Refusal::NotLeased));
    assert_eq!(*s.leased_payload(a, got[0].0).unwrap(), 0);
}

#[tokio::test]
async fn dropped_lane_counts_as_disconnect() {
    let s = Sched::new(quiet());
    let (tx, rx) = mpsc::unbounded_channel();
    let a = s.connect(1, tx);
    drop(rx);
    let _t = s.submit(1);
    s.grant(a, 1);
    let st = s.stats();
    assert_eq!((st.workers, st.queued), (0, 1));
}
