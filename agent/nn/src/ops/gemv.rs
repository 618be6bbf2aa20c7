//! Small-batch matrix-vector products for the fully connected layers.
//!
//! With one to a few hypotheses the decoder's Linear(1024, 3200) is a
//! matrix-vector product over a 13 MB weight: `gemm` packs the whole matrix
//! for it (0.7 ms at batch 1, 3.4 ms at batch 3 here), while one streaming
//! pass that reads each weight row once for every sample is bound by memory
//! bandwidth only. Compiled for AVX2+FMA and chosen at run time.

/// Largest batch for which the streaming kernels beat `gemm`.
pub const MAX_BATCH: usize = 8;

/// `y[s, o] += dot(w[o, :], x[s, :])` for `w (out x inp)` row-major.
pub fn dot_rows(x: &[f32], batch: usize, inp: usize, w: &[f32], out: usize, y: &mut [f32]) {
    assert!(x.len() >= batch * inp && w.len() >= out * inp && y.len() >= batch * out);
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { dot_rows_avx2(x, batch, inp, w, out, y) };
        return;
    }
    dot_rows_generic(x, batch, inp, w, out, y);
}

/// `y[s, :] += sum_o g[s, o] * w[o, :]` (i.e. `y += g w`) for `w (out x inp)`.
pub fn axpy_rows(g: &[f32], batch: usize, out: usize, w: &[f32], inp: usize, y: &mut [f32]) {
    assert!(g.len() >= batch * out && w.len() >= out * inp && y.len() >= batch * inp);
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { axpy_rows_avx2(g, batch, out, w, inp, y) };
        return;
    }
    axpy_rows_generic(g, batch, out, w, inp, y);
}

/// [`dot_rows`] restricted to the outputs `(s, o)` with `active[s, o] > 0`;
/// the other entries of `y` are left as they are.
///
/// With `w` the transposed weight of a layer whose input went through a
/// ReLU, this computes only the input-gradient entries the ReLU lets through
/// (and reads only their weight rows).
pub fn dot_rows_where(
    x: &[f32],
    batch: usize,
    inp: usize,
    w: &[f32],
    out: usize,
    active: &[f32],
    y: &mut [f32],
) {
    assert!(x.len() >= batch * inp && w.len() >= out * inp && y.len() >= batch * out);
    assert!(active.len() >= batch * out);
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { dot_rows_where_avx2(x, batch, inp, w, out, active, y) };
        return;
    }
    dot_rows_where_generic(x, batch, inp, w, out, active, y);
}

#[inline(always)]
fn dot_rows_where_generic(
    x: &[f32],
    batch: usize,
    inp: usize,
    w: &[f32],
    out: usize,
    active: &[f32],
    y: &mut [f32],
) {
    for o in 0..out {
        if (0..batch).all(|s| active[s * out + o] <= 0.0) {
            continue;
        }
        let row = &w[o * inp..(o + 1) * inp];
        for s in 0..batch {
            if active[s * out + o] > 0.0 {
                y[s * out + o] += dot(row, &x[s * inp..(s + 1) * inp]);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dot_rows_where_avx2(
    x: &[f32],
    batch: usize,
    inp: usize,
    w: &[f32],
    out: usize,
    active: &[f32],
    y: &mut [f32],
) {
    dot_rows_where_generic(x, batch, inp, w, out, active, y);
}

#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    // 32 independent lanes so the compiler vectorises without reassociating.
    let mut acc = [0.0f32; 32];
    let (ca, cb) = (a.chunks_exact(32), b.chunks_exact(32));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..32 {
            acc[i] = x[i].mul_add(y[i], acc[i]);
        }
    }
    let mut s: f32 = acc.iter().sum();
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

#[inline(always)]
fn dot_rows_generic(x: &[f32], batch: usize, inp: usize, w: &[f32], out: usize, y: &mut [f32]) {
    for o in 0..out {
        let row = &w[o * inp..(o + 1) * inp];
        for s in 0..batch {
            y[s * out + o] += dot(row, &x[s * inp..(s + 1) * inp]);
        }
    }
}

#[inline(always)]
fn axpy_rows_generic(g: &[f32], batch: usize, out: usize, w: &[f32], inp: usize, y: &mut [f32]) {
    for o in 0..out {
        let row = &w[o * inp..(o + 1) * inp];
        for s in 0..batch {
            let a = g[s * out + o];
            if a == 0.0 {
                continue; // ReLU-masked gradients are often exactly zero.
            }
            for (d, v) in y[s * inp..(s + 1) * inp].iter_mut().zip(row) {
                *d = v.mul_add(a, *d);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dot_rows_avx2(x: &[f32], batch: usize, inp: usize, w: &[f32], out: usize, y: &mut [f32]) {
    dot_rows_generic(x, batch, inp, w, out, y);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn axpy_rows_avx2(g: &[f32], batch: usize, out: usize, w: &[f32], inp: usize, y: &mut [f32]) {
    axpy_rows_generic(g, batch, out, w, inp, y);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn match_naive_products() {
        let (batch, inp, out) = (3, 70, 9);
        let x: Vec<f32> = (0..batch * inp).map(|i| (i as f32 * 0.3).sin()).collect();
        let w: Vec<f32> = (0..out * inp).map(|i| (i as f32 * 0.7).cos()).collect();
        let g: Vec<f32> = (0..batch * out).map(|i| (i as f32 * 0.5).sin()).collect();
        let mut y = vec![1.0f32; batch * out];
        dot_rows(&x, batch, inp, &w, out, &mut y);
        let mut dx = vec![0.0f32; batch * inp];
        axpy_rows(&g, batch, out, &w, inp, &mut dx);
        // Only where `active > 0`, the rest untouched (NaN stays NaN).
        let active: Vec<f32> = (0..batch * out).map(|i| (i % 3) as f32 - 0.5).collect();
        let mut ys = vec![f32::NAN; batch * out];
        for (v, a) in ys.iter_mut().zip(&active) {
            if *a > 0.0 {
                *v = 1.0;
            }
        }
        dot_rows_where(&x, batch, inp, &w, out, &active, &mut ys);
        for (i, (v, a)) in ys.iter().zip(&active).enumerate() {
            if *a > 0.0 {
                assert_eq!(*v, y[i], "where {i}");
            } else {
                assert!(v.is_nan(), "where {i} touched");
            }
        }
        for s in 0..batch {
            for o in 0..out {
                let want: f32 = 1.0
                    + (0..inp)
                        .map(|i| x[s * inp + i] * w[o * inp + i])
                        .sum::<f32>();
                assert!((y[s * out + o] - want).abs() < 1e-4, "dot {s} {o}");
            }
            for i in 0..inp {
                let want: f32 = (0..out).map(|o| g[s * out + o] * w[o * inp + i]).sum();
                assert!((dx[s * inp + i] - want).abs() < 1e-4, "axpy {s} {i}");
            }
        }
    }
}
