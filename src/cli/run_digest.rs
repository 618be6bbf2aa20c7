//! A stable 64-bit FNV-1a digest of everything a run produced (frames,
//! poses, rewards, beliefs), printed by `aifnav soak --digest` so that tests
//! can compare two runs bit for bit.

/// Streaming FNV-1a over bytes; floats are hashed by their bit patterns.
#[derive(Debug, Clone, Copy)]
pub struct RunDigest(u64);

impl Default for RunDigest {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl RunDigest {
    /// Feeds raw bytes.
    pub fn bytes(&mut self, data: &[u8]) {
        for &b in data {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// Feeds floats by their exact bit patterns.
    pub fn f64s(&mut self, values: &[f64]) {
        for v in values {
            self.bytes(&v.to_bits().to_le_bytes());
        }
    }

    /// Feeds an integer or flag.
    pub fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    /// The digest as 16 hex digits.
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_fnv1a_reference_values() {
        // Published FNV-1a 64 test vectors.
        let mut d = RunDigest::default();
        assert_eq!(d.hex(), "cbf29ce484222325");
        d.bytes(b"a");
        assert_eq!(d.hex(), "af63dc4c8601ec8c");
        let mut e = RunDigest::default();
        e.bytes(b"foobar");
        assert_eq!(e.hex(), "85944171f73967e8");
        let (mut x, mut y) = (RunDigest::default(), RunDigest::default());
        x.f64s(&[0.0]);
        y.f64s(&[-0.0]);
        assert_ne!(x.hex(), y.hex(), "bit patterns, not values");
    }
}
