//! Throttling of failed authentications, per peer address. Every call with a missing or wrong
//! token makes its peer wait before the next one is even checked: 100 ms after the first
//! failure, doubling with each further one up to [`MAX_PENALTY`], so that guessing a token costs
//! a peer at most a few guesses a minute (a real worker with a wrong token backs off anyway).
//! Each checked failure is logged with the peer and its count; calls refused during a penalty are
//! counted and reported with the next logged failure, so the log grows by at most one line per
//! penalty per peer.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The wait after a peer's first failed authentication.
pub const FIRST_PENALTY: Duration = Duration::from_millis(100);

/// The longest wait imposed after failed authentications.
pub const MAX_PENALTY: Duration = Duration::from_secs(30);

/// Peers remembered at once; beyond it the record whose penalty ended longest ago is forgotten.
pub const MAX_PEERS: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Record {
    failures: u32,
    until: Instant,
    refused: u64,
}

/// The failed authentications of every peer (shared by all clones).
#[derive(Debug, Clone, Default)]
pub struct AuthThrottle {
    peers: Arc<Mutex<HashMap<IpAddr, Record>>>,
}

/// What the throttle says about a peer's call before its token is checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admission {
    /// Check the token.
    Check,
    /// Refuse without checking: the peer is in a penalty for this much longer.
    Wait(Duration),
}

fn penalty(failures: u32) -> Duration {
    let doublings = failures.saturating_sub(1).min(16);
    FIRST_PENALTY
        .saturating_mul(1 << doublings)
        .min(MAX_PENALTY)
}

impl AuthThrottle {
    /// A throttle that remembers nobody yet.
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<IpAddr, Record>> {
        self.peers.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether a call of `peer` may have its token checked now.
    pub fn admit(&self, peer: IpAddr) -> Admission {
        let now = Instant::now();
        let mut peers = self.lock();
        match peers.get_mut(&peer) {
            Some(r) if r.until > now => {
                r.refused += 1;
                Admission::Wait(r.until - now)
            }
            _ => Admission::Check,
        }
    }

    /// `peer` failed to authenticate (`why`): log it, and start its next penalty.
    pub fn failed(&self, peer: IpAddr, why: &str) {
        let now = Instant::now();
        let mut peers = self.lock();
        if peers.len() >= MAX_PEERS && !peers.contains_key(&peer) {
            let oldest = peers.iter().min_by_key(|(_, r)| r.until).map(|(&ip, _)| ip);
            if let Some(ip) = oldest {
                peers.remove(&ip);
            }
        }
        let r = peers.entry(peer).or_insert(Record {
            failures: 0,
            until: now,
            refused: 0,
        });
        r.failures = r.failures.saturating_add(1);
        let wait = penalty(r.failures);
        r.until = now + wait;
        tracing::warn!(
            %peer,
            failures = r.failures,
            refused_while_waiting = r.refused,
            wait_ms = wait.as_millis() as u64,
            "failed authentication: {why}"
        );
        r.refused = 0;
    }

    /// `peer` authenticated: forget its failures.
    pub fn succeeded(&self, peer: IpAddr) {
        self.lock().remove(&peer);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_double_the_wait_and_a_success_forgets_them() {
        assert_eq!(penalty(1), FIRST_PENALTY);
        assert_eq!(penalty(2), FIRST_PENALTY * 2);
        assert_eq!(penalty(40), MAX_PENALTY);
        let t = AuthThrottle::new();
        let peer = IpAddr::from([10, 0, 0, 1]);
        let other = IpAddr::from([10, 0, 0, 2]);
        assert_eq!(t.admit(peer), Admission::Check);
        t.failed(peer, "wrong token");
        assert!(matches!(t.admit(peer), Admission::Wait(w) if w <= FIRST_PENALTY));
        assert_eq!(t.admit(other), Admission::Check, "per peer");
        t.succeeded(peer);
        assert_eq!(t.admit(peer), Admission::Check);
    }

    #[test]
    fn the_peers_remembered_are_bounded() {
        let t = AuthThrottle::new();
        for i in 0..(MAX_PEERS as u32 + 10) {
            t.failed(IpAddr::from(i.to_be_bytes()), "wrong token");
        }
        assert_eq!(t.lock().len(), MAX_PEERS);
    }
}
