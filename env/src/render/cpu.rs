//! Run-time choice of the instruction set for the renderer's hot loops.
//!
//! The kernels are written as plain loops over slices (or fixed-size arrays)
//! that LLVM vectorises; each is compiled for the baseline target (SSE2 on
//! x86-64), with AVX2 and with AVX-512F enabled, and the widest copy the CPU
//! has runs. FMA is not enabled (and Rust never contracts a multiply and an
//! add into one): every copy does the same IEEE operations in the same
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

/// Whether the AVX-512F copies of the kernels may run on this CPU (same
/// operations as the other copies, in wider registers; no FMA either).
#[inline]
pub fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
