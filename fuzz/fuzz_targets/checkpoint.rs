//! Fuzz target: the checkpoint loaders (JSON metadata + safetensors weights)
//! and one forward pass of an accepted model, via
//! [`aifnav::fuzz_entry::checkpoint_bundle`].
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use aifnav::fuzz_entry::{FuzzInputError, checkpoint_bundle, scratch_dir};
use libfuzzer_sys::fuzz_target;

static SCRATCH: OnceLock<PathBuf> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let dir = SCRATCH.get_or_init(|| scratch_dir().expect("a scratch directory in TMPDIR"));
    if let Err(FuzzInputError::Invariant(m)) = checkpoint_bundle(data, dir) {
        panic!("{m}");
    }
});
