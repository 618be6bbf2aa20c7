//! Several samples side by side as one GEMM operand.
//!
//! A layer on small images has few GEMM columns per sample (the decoder's
//! 5x5 first block: 25), so one GEMM per sample spends much of its time
//! packing the weight, and the weight gradient's dot products are as short
//! as the image. Putting a group of samples' columns side by side (`(c, m
//! hw)`: channel-major, then sample, then pixel) makes one GEMM of the
//! group instead.

/// GEMM columns aimed at per group of samples (see the module docs).
pub const GROUP_COLS: usize = 256;

/// Samples per GEMM for images of `hw` pixels.
pub fn group_len(hw: usize) -> usize {
    (GROUP_COLS / hw.max(1)).max(1)
}

/// `xg (c x m hw)` = the `m` samples `(c x hw)` of `xs` side by side.
pub fn gather(xs: &[f32], c: usize, hw: usize, xg: &mut [f32]) {
    let m = xs.len() / (c * hw);
    for (j, x) in xs.chunks_exact(c * hw).enumerate() {
        for (ci, row) in x.chunks_exact(hw).enumerate() {
            let at = ci * m * hw + j * hw;
            xg[at..at + hw].copy_from_slice(row);
        }
    }
}

/// The inverse of [`gather`]: `xs` (`m` samples `(c x hw)`) from `xg`.
pub fn scatter(xg: &[f32], c: usize, hw: usize, xs: &mut [f32]) {
    let m = xs.len() / (c * hw);
    for (j, x) in xs.chunks_exact_mut(c * hw).enumerate() {
        for (ci, row) in x.chunks_exact_mut(hw).enumerate() {
            let at = ci * m * hw + j * hw;
            row.copy_from_slice(&xg[at..at + hw]);
        }
    }
}
