//! The fused epilogues of every layer: bias add + ReLU on the way forward,
//! ReLU mask + bias gradient on the way back. Fusing them into the
//! convolution's per-sample loop keeps the data in cache; as separate candle
//! element-wise ops they cost more than some of the convolutions.

/// `y = relu?(y + bias)` for one sample `y` of shape `(c, plane)`.
///
/// Runs compiled for AVX2 when the CPU has it (the same operations).
pub fn bias_act(y: &mut [f32], bias: Option<&[f32]>, plane: usize, relu: bool) {
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { bias_act_avx2(y, bias, plane, relu) };
        return;
    }
    bias_act_impl(y, bias, plane, relu);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn bias_act_avx2(y: &mut [f32], bias: Option<&[f32]>, plane: usize, relu: bool) {
    bias_act_impl(y, bias, plane, relu);
}

#[inline(always)]
fn bias_act_impl(y: &mut [f32], bias: Option<&[f32]>, plane: usize, relu: bool) {
    for (ci, row) in y.chunks_exact_mut(plane).enumerate() {
        let b = bias.map_or(0.0, |b| b[ci]);
        if relu {
            for v in row {
                *v = (*v + b).max(0.0);
            }
        } else if b != 0.0 {
            for v in row {
                *v += b;
            }
        }
    }
}

/// `g = grad * (res > 0)` (or a copy of `grad` without ReLU).
///
/// Runs compiled for AVX2 when the CPU has it (a selection: same values).
pub fn masked_grad(grad: &[f32], res: &[f32], relu: bool, g: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { masked_grad_avx2(grad, res, relu, g) };
        return;
    }
    masked_grad_impl(grad, res, relu, g);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn masked_grad_avx2(grad: &[f32], res: &[f32], relu: bool, g: &mut [f32]) {
    masked_grad_impl(grad, res, relu, g);
}

#[inline(always)]
fn masked_grad_impl(grad: &[f32], res: &[f32], relu: bool, g: &mut [f32]) {
    if relu {
        for ((gv, &d), &r) in g.iter_mut().zip(grad).zip(res) {
            *gv = if r > 0.0 { d } else { 0.0 };
        }
    } else {
        g.copy_from_slice(grad);
    }
}

/// `db[c] += sum(g[c, :])` for one sample `g` of shape `(c, plane)`.
///
/// Each row is summed in [`LANES`] interleaved partial sums (element `i`
/// into lane `i % LANES`, so the loop vectorises instead of waiting on one
/// addition after the other), which are then added in lane order: a fixed
/// order, the same on every run and machine. Compiled for AVX2 when the CPU
/// has it (the same operations in the same order).
pub fn add_bias_grad(g: &[f32], plane: usize, db: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { add_bias_grad_avx2(g, plane, db) };
        return;
    }
    add_bias_grad_impl(g, plane, db);
}

/// Partial sums per row in [`add_bias_grad`].
pub const LANES: usize = 16;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn add_bias_grad_avx2(g: &[f32], plane: usize, db: &mut [f32]) {
    add_bias_grad_impl(g, plane, db);
}

#[inline(always)]
fn add_bias_grad_impl(g: &[f32], plane: usize, db: &mut [f32]) {
    for (row, d) in g.chunks_exact(plane).zip(db.iter_mut()) {
        let mut acc = [0.0f32; LANES];
        let blocks = row.chunks_exact(LANES);
        let rest = blocks.remainder();
        for b in blocks {
            for (a, v) in acc.iter_mut().zip(b) {
                *a += v;
            }
        }
        for (a, v) in acc.iter_mut().zip(rest) {
            *a += v;
        }
        *d += acc.iter().sum::<f32>();
    }
}

/// Zeroes `t` where `primal` is not positive, for every block of
/// `primal.len()` in `t` (a ReLU's rule for forward-mode tangents: several
/// tangents of the same primal side by side).
///
/// A select rather than a conditional store (it vectorises), compiled for
/// AVX2 when the CPU has it: the same values.
pub fn mask_by_primal(t: &mut [f32], primal: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { mask_by_primal_avx2(t, primal) };
        return;
    }
    mask_by_primal_impl(t, primal);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn mask_by_primal_avx2(t: &mut [f32], primal: &[f32]) {
    mask_by_primal_impl(t, primal);
}

#[inline(always)]
fn mask_by_primal_impl(t: &mut [f32], primal: &[f32]) {
    for block in t.chunks_exact_mut(primal.len().max(1)) {
        for (tv, &p) in block.iter_mut().zip(primal) {
            *tv = if p <= 0.0 { 0.0 } else { *tv };
        }
    }
}

/// Adds `src` into `dst` element-wise.
pub fn add_into(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_avx2_epilogues_give_the_generic_bits() {
        // Signed zeros, NaN, infinities and ordinary values, 3 channels of 13.
        let special = [0.0f32, -0.0, f32::NAN, f32::INFINITY, -f32::INFINITY, 1e-40];
        let v: Vec<f32> = (0..39)
            .map(|i| {
                special
                    .get(i % 9)
                    .copied()
                    .unwrap_or((i as f32 * 0.7).sin())
            })
            .collect();
        let bias = [0.25f32, -0.5, 0.0];
        let primal: Vec<f32> = v.iter().rev().copied().collect();
        for relu in [true, false] {
            let mut want = v.clone();
            bias_act_impl(&mut want, Some(&bias), 13, relu);
            let mut got = v.clone();
            bias_act(&mut got, Some(&bias), 13, relu);
            assert!(
                want.iter()
                    .zip(&got)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
        let mut want: Vec<f32> = v.iter().chain(&v).copied().collect();
        let mut got = want.clone();
        mask_by_primal_impl(&mut want, &primal);
        mask_by_primal(&mut got, &primal);
        assert!(
            want.iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        // NaN primal entries keep the tangent (not `p <= 0`).
        assert_eq!(got[v.len() - 1 - 2].to_bits(), v[v.len() - 1 - 2].to_bits());
    }

    #[test]
    fn bias_grad_is_the_row_sum() {
        // Plane sizes below, at and above the lane count, with a remainder.
        for plane in [1, 5, 16, 37, 100] {
            let g: Vec<f32> = (0..3 * plane).map(|i| (i as f32 * 0.61).sin()).collect();
            let mut db = [0.5f32, -1.0, 2.0];
            add_bias_grad(&g, plane, &mut db);
            for (c, d) in db.iter().enumerate() {
                let want = [0.5f64, -1.0, 2.0][c]
                    + g[c * plane..(c + 1) * plane]
                        .iter()
                        .map(|&v| v as f64)
                        .sum::<f64>();
                assert!((*d as f64 - want).abs() < 1e-5, "plane {plane} c {c}");
            }
        }
    }
}
