//! A process-wide counter of parameter writes.
//!
//! Every write of trained parameters (an optimizer step of `aifnav-train`,
//! loading a checkpoint into a parameter set: `init::ParamSet::load_map`)
//! bumps it, so data derived from parameters (the decoder's transposed fully
//! connected weights) can tell whether it is still current by comparing
//! epochs.

use std::sync::atomic::{AtomicU64, Ordering};

static EPOCH: AtomicU64 = AtomicU64::new(0);

/// The current epoch. Read it *before* deriving data from parameters: a
/// write that races with the derivation then shows as a newer epoch.
pub fn current() -> u64 {
    EPOCH.load(Ordering::Acquire)
}

/// Records that parameters were written (call after the write).
pub fn bump() {
    EPOCH.fetch_add(1, Ordering::AcqRel);
}

#[cfg(test)]
mod tests {
    #[test]
    fn bump_advances_the_epoch() {
        let e = super::current();
        super::bump();
        assert!(super::current() > e);
    }
}
