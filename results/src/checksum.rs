//! FNV-1a 64, the checksum of checkpoints and of the appended files they record: not a
//! cryptographic hash, a detector of torn, truncated or edited bytes. It streams (the running
//! value is the state), so an appended file's checksum grows with it. The hash itself is the
//! `fnv` crate's, the same one `sim_core::Seed::label` uses.

use std::hash::Hasher;

use fnv::FnvHasher;

/// The FNV-1a 64 checksum of a byte stream, fed in pieces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fnv1a64(u64);

impl Default for Fnv1a64 {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv1a64 {
    /// The checksum of no bytes.
    pub fn new() -> Self {
        Fnv1a64(FnvHasher::default().finish())
    }

    /// Continue from a recorded value (the checksum of the bytes so far).
    pub const fn resume(value: u64) -> Self {
        Fnv1a64(value)
    }

    /// Feed `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        let mut h = FnvHasher::with_key(self.0);
        h.write(bytes);
        self.0 = h.finish();
    }

    /// The checksum of everything fed.
    pub const fn value(self) -> u64 {
        self.0
    }

    /// The checksum of `bytes`.
    pub fn of(bytes: &[u8]) -> u64 {
        let mut h = Self::new();
        h.update(bytes);
        h.value()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values_and_streaming() {
        // The reference values of the FNV specification.
        assert_eq!(Fnv1a64::of(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(Fnv1a64::of(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(Fnv1a64::of(b"foobar"), 0x8594_4171_f739_67e8);
        let mut h = Fnv1a64::new();
        h.update(b"foo");
        let mut h = Fnv1a64::resume(h.value());
        h.update(b"bar");
        assert_eq!(h.value(), Fnv1a64::of(b"foobar"));
    }
}
