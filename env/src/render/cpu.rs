//! Run-time choice of the instruction set for the renderer's hot loops.
//!
//! The kernels are written as plain loops over slices that LLVM vectorises;
//! each is compiled twice, for the baseline target (SSE2 on x86-64) and with
//! AVX2 enabled, and the AVX2 copy runs when the CPU has it. FMA is not
//! enabled: without it both copies do the same IEEE operations in the same
//! order, so frames are bit-identical whichever copy runs.

/// Whether the AVX2 copies of the kernels may run on this CPU.
#[inline]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
