//! The fused epilogues of every layer: bias add + ReLU on the way forward,
//! ReLU mask + bias gradient on the way back. Fusing them into the
//! convolution's per-sample loop keeps the data in cache; as separate candle
//! element-wise ops they cost more than some of the convolutions.

/// `y = relu?(y + bias)` for one sample `y` of shape `(c, plane)`.
pub fn bias_act(y: &mut [f32], bias: Option<&[f32]>, plane: usize, relu: bool) {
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
pub fn masked_grad(grad: &[f32], res: &[f32], relu: bool, g: &mut [f32]) {
    if relu {
        for ((gv, &d), &r) in g.iter_mut().zip(grad).zip(res) {
            *gv = if r > 0.0 { d } else { 0.0 };
        }
    } else {
        g.copy_from_slice(grad);
    }
}

/// `db[c] += sum(g[c, :])` for one sample `g` of shape `(c, plane)`.
pub fn add_bias_grad(g: &[f32], plane: usize, db: &mut [f32]) {
    for (row, d) in g.chunks_exact(plane).zip(db.iter_mut()) {
        *d += row.iter().sum::<f32>();
    }
}

/// Adds `src` into `dst` element-wise.
pub fn add_into(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}
