//! `C (m x n) [+]= A (m x k) * B (n x k)^T` for row-major `A` and `B`: every
//! output is the dot product of a row of `A` and a row of `B`, both
//! contiguous.
//!
//! This is the shape of every convolution weight gradient here (output
//! gradient times im2col columns, input times im2col of the output
//! gradient, summed over the pixels). `gemm` has to repack the whole
//! `B` (an im2col matrix, up to 0.9 MB per sample) into its panel layout
//! for it on every call; the AVX-512 kernel below reads both operands as
//! they are, in 4 x 4 tiles of 16-lane dot products; its AVX2 + FMA copy in
//! 4 x 2 tiles of 8-lane ones (AVX2 has 16 vector registers: 8
//! accumulators and 6 operands). Without either it falls back to [`matmul`].
//! The copies sum in different orders (16 lanes, 8 lanes, `gemm`'s), so
//! they agree to rounding (tested to 1e-5 of the largest output), each
//! deterministic on its own.

use super::gemm::{MatRef, matmul};

/// `c (m x n, row-major) = [c +] a (m x k) * b (n x k)^T`, one thread.
///
/// Each output is summed in a fixed order (16 lanes over `k`, then the
/// lanes), so the result is the same on every run.
// A BLAS-style signature: the dimensions and operands are all needed.
#[allow(clippy::too_many_arguments)]
pub fn matmul_abt(
    c: &mut [f32],
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    accumulate: bool,
) {
    assert!(
        a.len() >= m * k && b.len() >= n * k && c.len() >= m * n,
        "matmul_abt operands out of bounds"
    );
    if m == 0 || n == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if k >= MIN_K && super::has_avx512() {
        // SAFETY: the CPU supports AVX-512F; the bounds were checked above.
        unsafe { abt_avx512(c, m, n, k, a, b, accumulate) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if k >= MIN_K && super::has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA; the bounds were checked above.
        unsafe { abt_avx2(c, m, n, k, a, b, accumulate) };
        return;
    }
    matmul(
        c,
        m,
        n,
        k,
        MatRef::rows(a, k),
        MatRef::rows_t(b, k),
        accumulate,
        1,
    );
}

/// Shortest dot product the AVX-512 kernel takes: below it the 16
/// horizontal sums per tile cost more than `gemm`'s packing.
pub const MIN_K: usize = 256;

/// Rows of `A` and of `B` per tile.
const TILE: usize = 4;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn abt_avx512(c: &mut [f32], m: usize, n: usize, k: usize, a: &[f32], b: &[f32], accumulate: bool) {
    use std::arch::x86_64::{
        __m512, _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_maskz_loadu_ps, _mm512_reduce_add_ps,
        _mm512_setzero_ps,
    };
    let k16 = k / 16 * 16;
    let tail = k - k16;
    let mask: u16 = ((1u32 << tail) - 1) as u16;
    let (ap, bp) = (a.as_ptr(), b.as_ptr());
    for i in (0..m).step_by(TILE) {
        // Edge tiles repeat the last row (computed, not stored).
        let ar: [usize; TILE] = std::array::from_fn(|t| (i + t).min(m - 1) * k);
        for j in (0..n).step_by(TILE) {
            let br: [usize; TILE] = std::array::from_fn(|t| (j + t).min(n - 1) * k);
            let mut acc: [[__m512; TILE]; TILE] = [[_mm512_setzero_ps(); TILE]; TILE];
            let mut p = 0;
            while p < k16 {
                // SAFETY: row * k + p + 15 < (row + 1) * k <= len for every
                // row < m (a) or < n (b), as asserted by the caller.
                let (av, bv): ([__m512; TILE], [__m512; TILE]) = unsafe {
                    (
                        std::array::from_fn(|t| _mm512_loadu_ps(ap.add(ar[t] + p))),
                        std::array::from_fn(|t| _mm512_loadu_ps(bp.add(br[t] + p))),
                    )
                };
                for (ac, x) in acc.iter_mut().zip(&av) {
                    for (acv, y) in ac.iter_mut().zip(&bv) {
                        *acv = _mm512_fmadd_ps(*x, *y, *acv);
                    }
                }
                p += 16;
            }
            if tail > 0 {
                // SAFETY: masked lanes are not read (no fault); the others
                // lie inside the row as above.
                let (av, bv): ([__m512; TILE], [__m512; TILE]) = unsafe {
                    (
                        std::array::from_fn(|t| _mm512_maskz_loadu_ps(mask, ap.add(ar[t] + p))),
                        std::array::from_fn(|t| _mm512_maskz_loadu_ps(mask, bp.add(br[t] + p))),
                    )
                };
                for (ac, x) in acc.iter_mut().zip(&av) {
                    for (acv, y) in ac.iter_mut().zip(&bv) {
                        *acv = _mm512_fmadd_ps(*x, *y, *acv);
                    }
                }
            }
            for (ti, ac) in acc.iter().enumerate().take(m - i) {
                let row = &mut c[(i + ti) * n..(i + ti + 1) * n];
                for (tj, v) in ac.iter().enumerate().take(n - j) {
                    let s = _mm512_reduce_add_ps(*v);
                    let d = &mut row[j + tj];
                    *d = if accumulate { *d + s } else { s };
                }
            }
        }
    }
}

/// Rows of `A` and of `B` per tile of the AVX2 kernel.
const TILE_A2: usize = 4;
const TILE_B2: usize = 2;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn abt_avx2(c: &mut [f32], m: usize, n: usize, k: usize, a: &[f32], b: &[f32], accumulate: bool) {
    use std::arch::x86_64::{
        __m256, _mm_add_ps, _mm_add_ss, _mm_cvtss_f32, _mm_movehl_ps, _mm_shuffle_ps,
        _mm256_castps256_ps128, _mm256_extractf128_ps, _mm256_fmadd_ps, _mm256_loadu_ps,
        _mm256_setzero_ps,
    };
    let k8 = k / 8 * 8;
    let (ap, bp) = (a.as_ptr(), b.as_ptr());
    // The 8 lanes summed in a fixed order: halves, pairs, then the last two.
    let reduce = |v: __m256| {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        _mm_cvtss_f32(_mm_add_ss(s, _mm_shuffle_ps::<1>(s, s)))
    };
    for i in (0..m).step_by(TILE_A2) {
        // Edge tiles repeat the last row (computed, not stored).
        let ar: [usize; TILE_A2] = std::array::from_fn(|t| (i + t).min(m - 1) * k);
        for j in (0..n).step_by(TILE_B2) {
            let br: [usize; TILE_B2] = std::array::from_fn(|t| (j + t).min(n - 1) * k);
            let mut acc: [[__m256; TILE_B2]; TILE_A2] = [[_mm256_setzero_ps(); TILE_B2]; TILE_A2];
            let mut p = 0;
            while p < k8 {
                // SAFETY: row * k + p + 7 < (row + 1) * k <= len for every
                // row < m (a) or < n (b), as asserted by the caller.
                let (av, bv): ([__m256; TILE_A2], [__m256; TILE_B2]) = unsafe {
                    (
                        std::array::from_fn(|t| _mm256_loadu_ps(ap.add(ar[t] + p))),
                        std::array::from_fn(|t| _mm256_loadu_ps(bp.add(br[t] + p))),
                    )
                };
                for (ac, x) in acc.iter_mut().zip(&av) {
                    for (acv, y) in ac.iter_mut().zip(&bv) {
                        *acv = _mm256_fmadd_ps(*x, *y, *acv);
                    }
                }
                p += 8;
            }
            for (ti, ac) in acc.iter().enumerate().take(m - i) {
                let (ra, row) = (
                    &a[ar[ti]..ar[ti] + k],
                    &mut c[(i + ti) * n..(i + ti + 1) * n],
                );
                for (tj, v) in ac.iter().enumerate().take(n - j) {
                    let rb = &b[br[tj]..br[tj] + k];
                    // The tail past the last 8 lanes, in order.
                    let s = (k8..k).fold(reduce(*v), |s, q| ra[q].mul_add(rb[q], s));
                    let d = &mut row[j + tj];
                    *d = if accumulate { *d + s } else { s };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The result of the dispatching entry point and of every kernel copy
    /// this CPU can run (so each is checked on a machine that has it).
    fn copies(
        m: usize,
        n: usize,
        k: usize,
        a: &[f32],
        b: &[f32],
        init: &[f32],
        accumulate: bool,
    ) -> Vec<(&'static str, Vec<f32>)> {
        let mut out = Vec::new();
        let mut got = init.to_vec();
        matmul_abt(&mut got, m, n, k, a, b, accumulate);
        out.push(("dispatch", got));
        #[cfg(target_arch = "x86_64")]
        {
            if crate::ops::has_avx2_fma() {
                let mut got = init.to_vec();
                // SAFETY: the CPU has AVX2 and FMA; the operands fit.
                unsafe { abt_avx2(&mut got, m, n, k, a, b, accumulate) };
                out.push(("avx2", got));
            }
            if std::is_x86_feature_detected!("avx512f") {
                let mut got = init.to_vec();
                // SAFETY: the CPU has AVX-512F; the operands fit.
                unsafe { abt_avx512(&mut got, m, n, k, a, b, accumulate) };
                out.push(("avx512", got));
            }
        }
        out
    }

    #[test]
    fn matches_gemm_on_edge_and_tail_shapes() {
        // m, n not multiples of the tile; k below MIN_K (the gemm
        // fallback), at it, and above it with and without a 16-lane tail.
        for &(m, n, k) in &[
            (1, 1, 1),
            (3, 5, 7),
            (128, 20, 25),
            (4, 4, MIN_K),
            (1, 1, 300),
            (9, 13, 257),
            (6, 75, 576),
            (16, 144, 1600),
        ] {
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..n * k).map(|i| (i as f32 * 0.23).cos()).collect();
            let init: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.11).sin()).collect();
            for accumulate in [false, true] {
                let mut want = init.clone();
                matmul(
                    &mut want,
                    m,
                    n,
                    k,
                    MatRef::rows(&a, k),
                    MatRef::rows_t(&b, k),
                    accumulate,
                    1,
                );
                let scale = want.iter().fold(1.0f32, |s, v| s.max(v.abs()));
                for (copy, got) in copies(m, n, k, &a, &b, &init, accumulate) {
                    for (g, w) in got.iter().zip(&want) {
                        assert!(
                            (g - w).abs() <= 1e-5 * scale,
                            "{copy} {m}x{n}x{k} accumulate {accumulate}: {g} vs {w}"
                        );
                    }
                }
            }
        }
    }
}
