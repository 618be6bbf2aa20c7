//! Fully connected layer `relu?(x W^T + b)` with the fused epilogue, one GEMM
//! per pass (the batch is the GEMM's row dimension).

use candle_core::Tensor;

use super::bias_relu::masked_grad;
use super::gemm::{MatRef, matmul};
use super::gemv;
use super::layer_op::{self, Grads, LayerKernel, Need};
use super::threads;

/// Shape of a linear layer: input `(batch, inp)`, weight `(out, inp)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinearSpec {
    /// Batch size.
    pub batch: usize,
    /// Input features.
    pub inp: usize,
    /// Output features.
    pub out: usize,
}

/// Weight elements (1 MiB of f32) from which [`forward`] runs its GEMM as
/// `W x^T`.
pub const LARGE_WEIGHT: usize = 1 << 18;

/// `relu?(x W^T + bias)`, `(batch, out)`.
///
/// Above [`gemv::MAX_BATCH`] one GEMM `x W^T`, or, for a weight of at
/// least [`LARGE_WEIGHT`] elements, `y^T = W x^T` (`out x batch`, each row
/// starting from its bias) transposed: `gemm` reads a large row-major `W`
/// as its left operand at its full rate, where as the column-major right
/// operand of `x W^T` it ran at a third of it (the decoder's fc2 at batch
/// 96: 45-60 against 185-200 GFLOP/s on one AVX-512 core; small weights,
/// which stay in cache, were faster the first way). The products are the
/// same; `gemm` blocks the sums by its own shape rules, so they may round
/// differently: within 1e-6 of the largest output (tested).
pub fn forward(s: &LinearSpec, x: &[f32], w: &[f32], bias: Option<&[f32]>, relu: bool) -> Vec<f32> {
    assert!(x.len() == s.batch * s.inp && w.len() == s.out * s.inp);
    let mut y = if s.batch <= gemv::MAX_BATCH || s.out * s.inp < LARGE_WEIGHT {
        let mut y = vec![0.0f32; s.batch * s.out];
        let acc = if let Some(b) = bias {
            for row in y.chunks_exact_mut(s.out) {
                row.copy_from_slice(b);
            }
            true
        } else {
            false
        };
        if s.batch <= gemv::MAX_BATCH {
            gemv::dot_rows(x, s.batch, s.inp, w, s.out, &mut y);
        } else {
            matmul(
                &mut y,
                s.batch,
                s.out,
                s.inp,
                MatRef::rows(x, s.inp),
                MatRef::rows_t(w, s.inp),
                acc,
                threads(),
            );
        }
        y
    } else {
        let mut yt = vec![0.0f32; s.out * s.batch];
        if let Some(b) = bias {
            for (row, &bo) in yt.chunks_exact_mut(s.batch).zip(b) {
                row.fill(bo);
            }
        }
        matmul(
            &mut yt,
            s.out,
            s.batch,
            s.inp,
            MatRef::rows(w, s.inp),
            MatRef::rows_t(x, s.inp),
            bias.is_some(),
            threads(),
        );
        transpose(&yt, s.out, s.batch)
    };
    if relu {
        for v in &mut y {
            *v = v.max(0.0);
        }
    }
    y
}

/// [`forward`] for a batch of at most [`gemv::MAX_BATCH`] from the
/// transposed weight `wt` (`inp x out`): `y[s, :] = b + sum_i x[s, i] wt[i, :]`
/// skips the weight rows of zero inputs, which after a ReLU are about half,
/// so it reads about half the weight where [`forward`] reads all of it.
pub fn forward_small_t(
    s: &LinearSpec,
    x: &[f32],
    wt: &[f32],
    bias: Option<&[f32]>,
    relu: bool,
) -> Vec<f32> {
    assert!(x.len() == s.batch * s.inp && wt.len() == s.out * s.inp);
    let mut y = vec![0.0f32; s.batch * s.out];
    if let Some(b) = bias {
        for row in y.chunks_exact_mut(s.out) {
            row.copy_from_slice(b);
        }
    }
    gemv::axpy_rows(x, s.batch, s.inp, wt, s.out, &mut y);
    if relu {
        for v in &mut y {
            *v = v.max(0.0);
        }
    }
    y
}

/// The input gradient of [`forward`] (small batch, transposed weight `wt`),
/// computed only where `active > 0` and zero elsewhere. Pass the layer's
/// input as `active` when that input is a ReLU output: the gradient of the
/// other entries is masked by that ReLU anyway.
pub fn input_grad_small_t(
    s: &LinearSpec,
    wt: &[f32],
    res: &[f32],
    grad: &[f32],
    relu: bool,
    active: &[f32],
) -> Vec<f32> {
    let mut g = vec![0.0f32; s.batch * s.out];
    masked_grad(grad, res, relu, &mut g);
    let mut dx = vec![0.0f32; s.batch * s.inp];
    gemv::dot_rows_where(&g, s.batch, s.out, wt, s.inp, active, &mut dx);
    dx
}

/// `w` (`rows x cols`, row-major) transposed, in cache-sized blocks.
pub fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    assert!(w.len() == rows * cols);
    const B: usize = 32;
    let mut t = vec![0.0f32; rows * cols];
    for r0 in (0..rows).step_by(B) {
        for c0 in (0..cols).step_by(B) {
            for r in r0..(r0 + B).min(rows) {
                for c in c0..(c0 + B).min(cols) {
                    t[c * rows + r] = w[r * cols + c];
                }
            }
        }
    }
    t
}

/// Backward of [`forward`] given its output `res` and the output gradient.
pub fn backward(
    s: &LinearSpec,
    x: &[f32],
    w: &[f32],
    res: &[f32],
    grad: &[f32],
    relu: bool,
    need: Need,
) -> Grads {
    let mut g = vec![0.0f32; s.batch * s.out];
    masked_grad(grad, res, relu, &mut g);
    let mut out = Grads::default();
    if need.b {
        let mut db = vec![0.0f32; s.out];
        for row in g.chunks_exact(s.out) {
            super::bias_relu::add_into(&mut db, row);
        }
        out.db = Some(db);
    }
    if need.w {
        // dW (out x inp) = g^T (out x batch) * x (batch x inp)
        let mut dw = vec![0.0f32; s.out * s.inp];
        matmul(
            &mut dw,
            s.out,
            s.inp,
            s.batch,
            MatRef::rows_t(&g, s.out),
            MatRef::rows(x, s.inp),
            false,
            threads(),
        );
        out.dw = Some(dw);
    }
    if need.x {
        // dx (batch x inp) = g (batch x out) * W (out x inp)
        let mut dx = vec![0.0f32; s.batch * s.inp];
        if s.batch <= gemv::MAX_BATCH {
            gemv::axpy_rows(&g, s.batch, s.out, w, s.inp, &mut dx);
        } else {
            matmul(
                &mut dx,
                s.batch,
                s.inp,
                s.out,
                MatRef::rows(&g, s.out),
                MatRef::rows(w, s.inp),
                false,
                threads(),
            );
        }
        out.dx = Some(dx);
    }
    out
}

/// The candle op: `(x, w, b) -> relu?(x W^T + b)`.
#[derive(Debug, Clone, Copy)]
pub struct LinearOp {
    /// Apply ReLU to the output.
    pub relu: bool,
}

impl LayerKernel for LinearOp {
    type Spec = LinearSpec;

    fn name(&self) -> &'static str {
        "aifnav-linear"
    }

    fn spec(&self, x: &[usize], w: &[usize]) -> candle_core::Result<LinearSpec> {
        match (x, w) {
            (&[batch, inp], &[out, inp2]) if inp == inp2 => Ok(LinearSpec { batch, inp, out }),
            _ => candle_core::bail!("linear: bad shapes x {x:?}, w {w:?}"),
        }
    }

    fn out_dims(&self, s: &LinearSpec) -> Vec<usize> {
        vec![s.batch, s.out]
    }

    fn bias_len(&self, s: &LinearSpec) -> usize {
        s.out
    }

    fn forward(&self, s: &LinearSpec, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        forward(s, x, w, Some(b), self.relu)
    }

    fn backward(
        &self,
        s: &LinearSpec,
        x: &[f32],
        w: &[f32],
        res: &[f32],
        grad: &[f32],
        need: Need,
    ) -> Grads {
        backward(s, x, w, res, grad, self.relu, need)
    }
}

/// `relu?(x W^T + b)` on candle tensors, differentiable.
pub fn linear(x: &Tensor, w: &Tensor, b: &Tensor, relu: bool) -> candle_core::Result<Tensor> {
    layer_op::apply(LinearOp { relu }, x, w, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::{assert_close, rand_tensor};
    use candle_core::Var;

    #[test]
    fn the_transposed_gemm_matches_x_times_w_transposed() {
        // The decoder's fc2 at a Jacobian's batch and an odd large weight
        // (the `W x^T` path), a small one (the `x W^T` path itself).
        use crate::ops::tests_util::rand_vec;
        for &(batch, inp, out) in &[(96, 1024, 3200), (20, 512, 513), (9, 37, 29)] {
            let s = LinearSpec { batch, inp, out };
            let x = rand_vec(batch * inp, 1);
            let w = rand_vec(out * inp, 2);
            let b = rand_vec(out, 3);
            for (bias, relu) in [(Some(&b[..]), true), (None, false)] {
                let got = forward(&s, &x, &w, bias, relu);
                // x W^T as one GEMM, the bias first.
                let mut want = vec![0.0f32; batch * out];
                if let Some(b) = bias {
                    for row in want.chunks_exact_mut(out) {
                        row.copy_from_slice(b);
                    }
                }
                let (a, bm) = (MatRef::rows(&x, inp), MatRef::rows_t(&w, inp));
                matmul(&mut want, batch, out, inp, a, bm, bias.is_some(), 1);
                if relu {
                    want.iter_mut().for_each(|v| *v = v.max(0.0));
                }
                let scale = want.iter().fold(1.0f32, |m, v| m.max(v.abs()));
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() <= 1e-6 * scale, "{s:?}: {g} vs {w}");
                }
            }
        }
    }

    #[test]
    fn transposed_small_batch_kernels_match_the_gemm_path() {
        // Odd sizes; inputs with exact zeros (a ReLU output) and negatives.
        for &(batch, inp, out) in &[(1, 37, 29), (3, 64, 50), (8, 5, 3)] {
            let s = LinearSpec { batch, inp, out };
            let x: Vec<f32> = (0..batch * inp)
                .map(|i| ((i as f32 * 0.77).sin() - 0.3).max(0.0))
                .collect();
            let w: Vec<f32> = (0..out * inp).map(|i| (i as f32 * 0.31).cos()).collect();
            let b: Vec<f32> = (0..out).map(|i| (i as f32 * 0.9).sin()).collect();
            let grad: Vec<f32> = (0..batch * out).map(|i| (i as f32 * 0.43).sin()).collect();
            let wt = transpose(&w, out, inp);
            for relu in [true, false] {
                let want = forward(&s, &x, &w, Some(&b), relu);
                let got = forward_small_t(&s, &x, &wt, Some(&b), relu);
                let scale = want.iter().fold(1.0f32, |m, v| m.max(v.abs()));
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() <= 1e-5 * scale, "forward {s:?}");
                }
                let need = Need {
                    x: true,
                    w: false,
                    b: false,
                };
                let full = backward(&s, &x, &w, &want, &grad, relu, need).dx.unwrap();
                let part = input_grad_small_t(&s, &wt, &want, &grad, relu, &x);
                let scale = full.iter().fold(1.0f32, |m, v| m.max(v.abs()));
                for ((p, f), xv) in part.iter().zip(&full).zip(&x) {
                    let want = if *xv > 0.0 { *f } else { 0.0 };
                    assert!((p - want).abs() <= 1e-5 * scale, "input grad {s:?}");
                }
            }
        }
    }

    #[test]
    fn matches_stock_linear() {
        for relu in [true, false] {
            let x = Var::from_tensor(&rand_tensor(&[5, 7], 31)).unwrap();
            let w = Var::from_tensor(&rand_tensor(&[4, 7], 32)).unwrap();
            let b = Var::from_tensor(&rand_tensor(&[4], 33)).unwrap();
            let up = rand_tensor(&[5, 4], 34);
            let ours = linear(&x, &w, &b, relu).unwrap();
            let mut stock = x
                .matmul(&w.t().unwrap())
                .unwrap()
                .broadcast_add(&b)
                .unwrap();
            if relu {
                stock = stock.relu().unwrap();
            }
            assert_close(&ours, &stock, 1e-5, "forward");
            let g1 = (ours * &up).unwrap().sum_all().unwrap().backward().unwrap();
            let g2 = (stock * &up)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            for (name, v) in [("x", &x), ("w", &w), ("b", &b)] {
                assert_close(g1.get(v).unwrap(), g2.get(v).unwrap(), 1e-5, name);
            }
        }
    }
}
