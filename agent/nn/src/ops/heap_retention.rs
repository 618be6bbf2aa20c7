//! Keeps freed training buffers in the process heap.
//!
//! A batch-200 decoder step allocates and frees ~250 MB of activations and
//! gradients (single buffers up to 20 MB). glibc serves such sizes with
//! fresh `mmap`s or trims them off the heap top on free, so every step
//! faulted and zeroed all of it again: 12-15% of the step in the kernel
//! (`clear_page_erms`, page faults) in `perf`. Raising the mmap and trim
//! thresholds once makes the next step reuse the same heap memory; the heap
//! then keeps its peak size (a few hundred MB) until the process ends.
//!
//! Call it before the process's first large allocations, not only at the
//! first training step: `aifnav bench models` measured the Adam step b200 at
//! 455-461 ms with the call at its start against 500-553 ms with it at the
//! first step after the inference rows (and the classifier step 220-226 vs
//! 245-263 ms; alternated, idle machine).

use std::sync::Once;

#[cfg(all(target_os = "linux", target_env = "gnu"))]
unsafe extern "C" {
    /// glibc's `int mallopt(int param, int value)`.
    fn mallopt(param: std::ffi::c_int, value: std::ffi::c_int) -> std::ffi::c_int;
}

/// glibc `M_TRIM_THRESHOLD` (malloc.h).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const M_TRIM_THRESHOLD: std::ffi::c_int = -1;
/// glibc `M_MMAP_THRESHOLD` (malloc.h).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const M_MMAP_THRESHOLD: std::ffi::c_int = -3;

static ONCE: Once = Once::new();

/// Sets the thresholds (once per process; a no-op off glibc). Failure is
/// harmless (the defaults stay), so the results are not checked.
pub fn retain_freed_memory() {
    ONCE.call_once(|| {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: mallopt only adjusts allocator parameters; glibc takes its
        // own lock, so it is safe to call with other threads allocating.
        unsafe {
            // 32 MiB is glibc's maximum mmap threshold on 64-bit targets.
            mallopt(M_MMAP_THRESHOLD, 32 << 20);
            mallopt(M_TRIM_THRESHOLD, 1 << 30);
        }
    });
}
