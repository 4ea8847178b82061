//! Digests of an evaluation's paths: SHA-256 of their exact bytes. A summary result carries them
//! instead of the paths, so a coordinator can tell, when it later obtains the paths (from a worker
//! or by simulating the robot itself), that they are the ones the summary was computed from.
//!
//! Layout hashed (all integers and f64 bit patterns little-endian): for the trajectory, the tag
//! `precog-trajectory-v1`, the training steps and the simulated steps as u64, then every x, every
//! y, every z, then the four touch bytes of every step; for the predicted series, the tag
//! `precog-predicted-v1`, the number of steps as u64, then every predicted x and every predicted y.

use ring::digest::{Context, SHA256};
use sim_core::{Evaluation, Trajectory};

/// Bytes of one digest.
pub const DIGEST_BYTES: usize = 32;

/// A SHA-256 digest.
pub type Digest = [u8; DIGEST_BYTES];

/// The digests of one evaluation's paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PathDigest {
    /// Of the trajectory (x, y, z, touch of every simulated step).
    pub trajectory: Digest,
    /// Of the predicted series, when the evaluation has a fit.
    pub predicted: Option<Digest>,
}

impl PathDigest {
    /// The digests of `evaluation`'s paths, which must be complete (not a summary's).
    pub fn of(evaluation: &Evaluation) -> Self {
        PathDigest {
            trajectory: trajectory(&evaluation.trajectory),
            predicted: evaluation
                .fit
                .as_ref()
                .map(|f| predicted(&f.predicted_x, &f.predicted_y)),
        }
    }

    /// The trajectory digest as 64 lowercase hex digits (for logs and files).
    pub fn trajectory_hex(&self) -> String {
        hex(&self.trajectory)
    }
}

/// Lowercase hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Feeds bytes to the hash in large blocks (one `update` per value would cost more than the
/// hashing itself).
struct Hasher {
    context: Context,
    buffer: Vec<u8>,
}

impl Hasher {
    const BLOCK: usize = 64 * 1024;

    fn new(tag: &[u8]) -> Self {
        let mut h = Hasher {
            context: Context::new(&SHA256),
            buffer: Vec::with_capacity(Self::BLOCK),
        };
        h.bytes(tag);
        h
    }

    fn bytes(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
        if self.buffer.len() >= Self::BLOCK {
            self.context.update(&self.buffer);
            self.buffer.clear();
        }
    }

    fn count(&mut self, n: usize) {
        self.bytes(&(n as u64).to_le_bytes());
    }

    fn floats(&mut self, values: &[f64]) {
        for v in values {
            self.bytes(&v.to_bits().to_le_bytes());
        }
    }

    fn finish(mut self) -> Digest {
        self.context.update(&self.buffer);
        let mut out = [0u8; DIGEST_BYTES];
        out.copy_from_slice(self.context.finish().as_ref());
        out
    }
}

/// The digest of a trajectory.
pub fn trajectory(t: &Trajectory) -> Digest {
    let mut h = Hasher::new(b"precog-trajectory-v1");
    h.count(t.steps);
    h.count(t.x.len());
    h.floats(&t.x);
    h.floats(&t.y);
    h.floats(&t.z);
    for feet in &t.touch {
        for &v in feet {
            h.bytes(&[v as u8]);
        }
    }
    h.finish()
}

/// The digest of the predicted series of a fit.
pub fn predicted(x: &[f64], y: &[f64]) -> Digest {
    let mut h = Hasher::new(b"precog-predicted-v1");
    h.count(x.len());
    h.floats(x);
    h.floats(y);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(n: usize) -> Trajectory {
        Trajectory {
            x: (0..n).map(|i| i as f64 * 0.1).collect(),
            y: vec![0.5; n],
            z: vec![1.0; n],
            touch: vec![[1, -1, 1, -1]; n],
            steps: n,
        }
    }

    #[test]
    fn known_answer_of_sha256_and_sensitivity_to_every_bit() {
        // The empty-input SHA-256, to pin the hash function itself.
        let empty = ring::digest::digest(&SHA256, b"");
        assert_eq!(
            hex(empty.as_ref()),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        let t = path(10_000);
        let d = trajectory(&t);
        assert_eq!(d, trajectory(&t.clone()), "deterministic");
        let mut x = t.clone();
        x.x[9_999] = f64::from_bits(x.x[9_999].to_bits() ^ 1);
        assert_ne!(trajectory(&x), d, "one bit of one x");
        let mut zero = t.clone();
        zero.y[3] = -0.0;
        let mut neg = t.clone();
        neg.y[3] = 0.0;
        assert_ne!(trajectory(&zero), trajectory(&neg), "-0.0 and 0.0 differ");
        let mut touch = t.clone();
        touch.touch[0][2] = -1;
        assert_ne!(trajectory(&touch), d);
        let mut steps = t.clone();
        steps.steps = 9_000;
        assert_ne!(trajectory(&steps), d, "the training steps count");
        // x and y swapped must not collide.
        assert_ne!(predicted(&t.x, &t.y), predicted(&t.y, &t.x));
        assert_eq!(hex(&d).len(), 64);
    }
}
