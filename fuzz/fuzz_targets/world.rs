//! Fuzz target: world-file parser (TOML and JSON), validation, rapier scene,
//! renderer, one seeded reset and one step, via
//! [`aifnav::fuzz_entry::world_bytes`].
#![no_main]

use aifnav::fuzz_entry::{FuzzInputError, world_bytes};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(FuzzInputError::Invariant(m)) = world_bytes(data) {
        panic!("{m}");
    }
});
