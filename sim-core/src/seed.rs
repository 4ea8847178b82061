//! Named random streams: every random choice derives its generator from a path of labels and ids
//! (run seed, method, trial, purpose, id), so no result depends on the order in which work happens.

use std::hash::Hasher;

use fnv::FnvHasher;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A position in the tree of random streams. Deriving is pure: the same path always gives the same
/// stream, whatever else was drawn before.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Seed(pub u64);

impl Seed {
    /// The root of a run's streams.
    pub const fn root(seed: u64) -> Self {
        Seed(seed)
    }

    /// The child stream named `label` (a purpose or a method, e.g. `"mutation"`).
    pub fn label(self, label: &str) -> Self {
        // FNV-1a 64 of the label, then mixed with the parent: stable across platforms and versions.
        let mut h = FnvHasher::default();
        h.write(label.as_bytes());
        self.index(h.finish())
    }

    /// The child stream number `i` (a trial, a generation or a robot id).
    pub fn index(self, i: u64) -> Self {
        Seed(splitmix64(
            splitmix64(self.0) ^ splitmix64(i.wrapping_add(0x9e37_79b9_7f4a_7c15)),
        ))
    }

    /// The generator of this stream.
    pub fn rng(self) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.0)
    }
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn same_path_same_stream() {
        let a = Seed::root(7).label("mutation").index(3);
        let b = Seed::root(7).label("mutation").index(3);
        assert_eq!(a, b);
        assert_eq!(a.rng().random::<u64>(), b.rng().random::<u64>());
    }

    #[test]
    fn different_paths_differ() {
        let base = Seed::root(7);
        let paths = [
            base.label("mutation").index(3),
            base.label("mutation").index(4),
            base.label("selection").index(3),
            base.index(3).label("mutation"),
            Seed::root(8).label("mutation").index(3),
        ];
        for (i, a) in paths.iter().enumerate() {
            for b in &paths[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn derivation_is_stable_across_versions() {
        // Pinned: a change here changes every run's results.
        assert_eq!(
            Seed::root(42).label("trial").index(1).0,
            3_899_917_054_429_437_438
        );
    }
}
