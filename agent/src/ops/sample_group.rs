//! Groups of samples side by side in one GEMM.
//!
//! A convolution lowered per sample runs one small GEMM per sample, which
//! re-packs the whole weight every time; on the decoder's small planes
//! (5x5 .. 20x20) that packing costs about as much as the product. Putting a
//! group of samples side by side as the GEMM's columns (`(c, sample, plane)`
//! instead of `(sample, c, plane)`) packs the weight once per group. These
//! helpers convert between the two layouts.

/// Target size (floats) of the per-group column operand: about the L2 cache.
const GROUP_FLOATS: usize = 1 << 19;

/// Samples per group when one sample's column operand has `col_floats`
/// elements and a chunk holds `chunk` samples: at least 1, at most `chunk`.
pub fn group_len(col_floats: usize, chunk: usize) -> usize {
    (GROUP_FLOATS / col_floats.max(1)).clamp(1, chunk.max(1))
}

/// `dst[c, j * plane + t] = src[j, c, t]` for the `n` samples in `src`
/// (`dst` has row stride `n * plane`).
pub fn gather(src: &[f32], n: usize, c: usize, plane: usize, dst: &mut [f32]) {
    let ld = n * plane;
    assert!(src.len() >= n * c * plane && dst.len() >= c * ld);
    for (j, sample) in src.chunks_exact(c * plane).take(n).enumerate() {
        for (ci, row) in sample.chunks_exact(plane).enumerate() {
            dst[ci * ld + j * plane..ci * ld + (j + 1) * plane].copy_from_slice(row);
        }
    }
}

/// The inverse of [`gather`]: `dst[j, c, t] = src[c, j * plane + t]`.
pub fn scatter(src: &[f32], n: usize, c: usize, plane: usize, dst: &mut [f32]) {
    scatter_bias_act(src, n, c, plane, dst, None, false);
}

/// [`scatter`] with the epilogue: `dst[j, c, t] = relu?(src[c, j * plane + t] + bias[c])`.
pub fn scatter_bias_act(
    src: &[f32],
    n: usize,
    c: usize,
    plane: usize,
    dst: &mut [f32],
    bias: Option<&[f32]>,
    relu: bool,
) {
    let ld = n * plane;
    assert!(src.len() >= c * ld && dst.len() >= n * c * plane);
    for (j, sample) in dst.chunks_exact_mut(c * plane).take(n).enumerate() {
        for (ci, row) in sample.chunks_exact_mut(plane).enumerate() {
            let s = &src[ci * ld + j * plane..ci * ld + (j + 1) * plane];
            match (bias, relu) {
                (None, false) => row.copy_from_slice(s),
                _ => {
                    let b = bias.map_or(0.0, |b| b[ci]);
                    for (d, v) in row.iter_mut().zip(s) {
                        *d = if relu { (v + b).max(0.0) } else { v + b };
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gather_then_scatter_round_trips_and_epilogue_applies() {
        let (n, c, plane) = (3, 4, 7);
        let src: Vec<f32> = (0..n * c * plane).map(|i| (i as f32 * 0.3).sin()).collect();
        let mut g = vec![0.0f32; n * c * plane];
        gather(&src, n, c, plane, &mut g);
        assert_eq!(g[2 * n * plane + plane + 5], src[c * plane + 2 * plane + 5]);
        let mut back = vec![f32::NAN; src.len()];
        scatter(&g, n, c, plane, &mut back);
        assert_eq!(back, src);
        let bias = [0.1f32, -0.2, 0.3, -0.4];
        scatter_bias_act(&g, n, c, plane, &mut back, Some(&bias), true);
        for (i, (b, s)) in back.iter().zip(&src).enumerate() {
            assert_eq!(*b, (s + bias[(i / plane) % c]).max(0.0));
        }
        assert_eq!(group_len(1 << 20, 8), 1);
        assert_eq!(group_len(100, 8), 8);
        assert_eq!(group_len(1 << 17, 200), 4);
    }
}
