//! 2-D transposed convolution (square kernel, stride, zero padding, no
//! output padding) with fused bias and ReLU: one GEMM per sample into
//! columns, then col2im.

use candle_core::Tensor;
use rayon::prelude::*;

use super::bias_relu::{add_bias_grad, add_into, masked_grad};
use super::gemm::{MatRef, matmul};
use super::gemm_abt::matmul_abt;
use super::im2col::{Patch, col2im_bias_act_ld, im2col_ld};
use super::layer_op::{self, Grads, LayerKernel, Need};
use super::sample_groups::{gather, group_len, scatter};
use super::{chunk_len, threads, with_scratch};

/// Shape of a transposed convolution: input `(batch, c_in, h, w)`, weight
/// `(c_in, c_out, k, k)` (PyTorch's and candle's layout), output
/// `(batch, c_out, (h - 1) stride - 2 pad + k, ...)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvTSpec {
    /// Batch size.
    pub batch: usize,
    /// Input channels.
    pub c_in: usize,
    /// Input height.
    pub h: usize,
    /// Input width.
    pub w: usize,
    /// Output channels.
    pub c_out: usize,
    /// Kernel size.
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Zero padding.
    pub pad: usize,
}

impl ConvTSpec {
    /// Output height.
    pub fn oh(&self) -> usize {
        (self.h - 1) * self.stride + self.k - 2 * self.pad
    }

    /// Output width.
    pub fn ow(&self) -> usize {
        (self.w - 1) * self.stride + self.k - 2 * self.pad
    }

    /// The im2col geometry over the output image; its columns are the input pixels.
    fn patch(&self) -> Patch {
        Patch {
            c: self.c_out,
            h: self.oh(),
            w: self.ow(),
            k: self.k,
            stride: self.stride,
            pad: self.pad,
        }
    }

    /// Elements of one input sample.
    pub fn in_len(&self) -> usize {
        self.c_in * self.h * self.w
    }

    /// Elements of one output sample.
    pub fn out_len(&self) -> usize {
        self.c_out * self.oh() * self.ow()
    }

    /// Elements of the weight.
    pub fn w_len(&self) -> usize {
        self.c_in * self.c_out * self.k * self.k
    }

    /// The same layer on another batch size.
    pub fn with_batch(mut self, batch: usize) -> Self {
        self.batch = batch;
        self
    }
}

/// `relu?(conv_transpose(x, w) + bias)`, `(batch, c_out, oh, ow)` row-major.
pub fn forward(s: &ConvTSpec, x: &[f32], w: &[f32], bias: Option<&[f32]>, relu: bool) -> Vec<f32> {
    let p = s.patch();
    let (rows, hw) = (p.col_rows(), s.h * s.w);
    debug_assert_eq!(p.col_cols(), hw);
    let (il, ol) = (s.in_len(), s.out_len());
    assert!(x.len() == s.batch * il && w.len() == s.w_len());
    let mut out = vec![0.0f32; s.batch * ol];
    let cl = chunk_len(s.batch);
    let gt = if s.batch >= threads() { 1 } else { threads() };
    let g = group_len(hw).min(cl);
    out.par_chunks_mut(cl * ol)
        .zip(x.par_chunks(cl * il))
        .for_each(|(oc, xc)| {
            let xg_len = if g > 1 { g * il } else { 0 };
            with_scratch(rows * g * hw, xg_len, |col, xg| {
                for (og, xs) in oc.chunks_mut(g * ol).zip(xc.chunks(g * il)) {
                    let ld = xs.len() / il * hw;
                    let b = if ld == hw {
                        xs
                    } else {
                        gather(xs, s.c_in, hw, xg);
                        &xg[..xs.len()]
                    };
                    // col (rows x m hw) = W^T (rows x c_in) * x (c_in x m hw)
                    matmul(
                        col,
                        rows,
                        ld,
                        s.c_in,
                        MatRef::rows_t(w, rows),
                        MatRef::rows(b, ld),
                        false,
                        gt,
                    );
                    for (j, o) in og.chunks_mut(ol).enumerate() {
                        col2im_bias_act_ld(&p, &col[j * hw..], ld, o, bias, relu);
                    }
                }
            });
        });
    out
}

/// Backward of [`forward`] given its output `res` and the output gradient.
pub fn backward(
    s: &ConvTSpec,
    x: &[f32],
    w: &[f32],
    res: &[f32],
    grad: &[f32],
    relu: bool,
    need: Need,
) -> Grads {
    let p = s.patch();
    let (rows, hw) = (p.col_rows(), s.h * s.w);
    let (il, ol, oplane) = (s.in_len(), s.out_len(), s.oh() * s.ow());
    assert!(res.len() == s.batch * ol && grad.len() == s.batch * ol);
    let cl = chunk_len(s.batch);
    let nchunks = s.batch.div_ceil(cl);
    let gt = if s.batch >= threads() { 1 } else { threads() };
    let mut dx = if need.x {
        vec![0.0f32; s.batch * il]
    } else {
        Vec::new()
    };
    let dx_chunks: Vec<Option<&mut [f32]>> = if need.x {
        dx.chunks_mut(cl * il).map(Some).collect()
    } else {
        (0..nchunks).map(|_| None).collect()
    };
    let partial: Vec<(Vec<f32>, Vec<f32>)> = dx_chunks
        .into_par_iter()
        .enumerate()
        .map(|(ci, mut dxc)| {
            let mut dw = if need.w {
                vec![0.0f32; s.w_len()]
            } else {
                Vec::new()
            };
            let mut db = if need.b {
                vec![0.0f32; s.c_out]
            } else {
                Vec::new()
            };
            let n0 = ci * cl;
            let n1 = (n0 + cl).min(s.batch);
            let grp = group_len(hw).min(n1 - n0);
            let side = if grp > 1 { 2 * grp * il } else { 0 };
            with_scratch(ol + side, rows * grp * hw, |buf, col| {
                let (g, side) = buf.split_at_mut(ol);
                let (xg, dxg) = side.split_at_mut(side.len() / 2);
                for a in (n0..n1).step_by(grp) {
                    let b = (a + grp).min(n1);
                    let ld = (b - a) * hw;
                    for n in a..b {
                        masked_grad(
                            &grad[n * ol..(n + 1) * ol],
                            &res[n * ol..(n + 1) * ol],
                            relu,
                            g,
                        );
                        if need.b {
                            add_bias_grad(&*g, oplane, &mut db);
                        }
                        if need.w || need.x {
                            // dcol (rows x m hw), sample n's columns = im2col(g)
                            im2col_ld(&p, &*g, &mut col[(n - a) * hw..], ld);
                        }
                    }
                    if need.w {
                        // dW (c_in x rows) += x (c_in x m hw) * dcol^T
                        let xs = &x[a * il..b * il];
                        let xs = if b - a == 1 {
                            xs
                        } else {
                            gather(xs, s.c_in, hw, xg);
                            &xg[..xs.len()]
                        };
                        if gt == 1 {
                            matmul_abt(&mut dw, s.c_in, rows, ld, xs, &*col, true);
                        } else {
                            matmul(
                                &mut dw,
                                s.c_in,
                                rows,
                                ld,
                                MatRef::rows(xs, ld),
                                MatRef::rows_t(&*col, ld),
                                true,
                                gt,
                            );
                        }
                    }
                    if let Some(dxc) = dxc.as_deref_mut() {
                        // dx (c_in x m hw) = W (c_in x rows) * dcol
                        let dst = &mut dxc[(a - n0) * il..(b - n0) * il];
                        let single = b - a == 1;
                        let out: &mut [f32] = if single { dst } else { &mut dxg[..dst.len()] };
                        matmul(
                            out,
                            s.c_in,
                            ld,
                            rows,
                            MatRef::rows(w, rows),
                            MatRef::rows(&*col, ld),
                            false,
                            gt,
                        );
                        if !single {
                            scatter(&dxg[..dst.len()], s.c_in, hw, dst);
                        }
                    }
                }
            });
            (dw, db)
        })
        .collect();
    let mut grads = Grads::default();
    if need.x {
        grads.dx = Some(dx);
    }
    let mut it = partial.into_iter();
    if let Some((mut dw, mut db)) = it.next() {
        for (w2, b2) in it {
            add_into(&mut dw, &w2);
            add_into(&mut db, &b2);
        }
        if need.w {
            grads.dw = Some(dw);
        }
        if need.b {
            grads.db = Some(db);
        }
    }
    grads
}

/// The candle op: `(x, w, b) -> relu?(conv_transpose2d(x, w) + b)`.
#[derive(Debug, Clone, Copy)]
pub struct ConvTranspose2dOp {
    /// Stride.
    pub stride: usize,
    /// Zero padding.
    pub pad: usize,
    /// Apply ReLU to the output.
    pub relu: bool,
}

impl LayerKernel for ConvTranspose2dOp {
    type Spec = ConvTSpec;

    fn name(&self) -> &'static str {
        "aifnav-conv-transpose2d"
    }

    fn spec(&self, x: &[usize], w: &[usize]) -> candle_core::Result<ConvTSpec> {
        if x.len() != 4 || w.len() != 4 || w[0] != x[1] || w[2] != w[3] {
            candle_core::bail!("conv_transpose2d: bad shapes x {x:?}, w {w:?}");
        }
        if x[2] == 0 || x[3] == 0 || (x[2] - 1) * self.stride + w[2] < 2 * self.pad + 1 {
            candle_core::bail!("conv_transpose2d: empty output for x {x:?}, w {w:?}");
        }
        Ok(ConvTSpec {
            batch: x[0],
            c_in: x[1],
            h: x[2],
            w: x[3],
            c_out: w[1],
            k: w[2],
            stride: self.stride,
            pad: self.pad,
        })
    }

    fn out_dims(&self, s: &ConvTSpec) -> Vec<usize> {
        vec![s.batch, s.c_out, s.oh(), s.ow()]
    }

    fn bias_len(&self, s: &ConvTSpec) -> usize {
        s.c_out
    }

    fn forward(&self, s: &ConvTSpec, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        forward(s, x, w, Some(b), self.relu)
    }

    fn backward(
        &self,
        s: &ConvTSpec,
        x: &[f32],
        w: &[f32],
        res: &[f32],
        grad: &[f32],
        need: Need,
    ) -> Grads {
        backward(s, x, w, res, grad, self.relu, need)
    }
}

/// `relu?(conv_transpose2d(x, w, stride, pad) + b)` on candle tensors, differentiable.
pub fn conv_transpose2d(
    x: &Tensor,
    w: &Tensor,
    b: &Tensor,
    stride: usize,
    pad: usize,
    relu: bool,
) -> candle_core::Result<Tensor> {
    layer_op::apply(ConvTranspose2dOp { stride, pad, relu }, x, w, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::{assert_close, rand_tensor};
    use candle_core::Var;

    fn check(batch: usize, c_in: usize, hw: usize, c_out: usize, relu: bool) {
        let x = Var::from_tensor(&rand_tensor(&[batch, c_in, hw, hw], 11)).unwrap();
        let w = Var::from_tensor(&rand_tensor(&[c_in, c_out, 4, 4], 12)).unwrap();
        let b = Var::from_tensor(&rand_tensor(&[c_out], 13)).unwrap();
        let up = rand_tensor(&[batch, c_out, 2 * hw, 2 * hw], 14);
        let ours = conv_transpose2d(&x, &w, &b, 2, 1, relu).unwrap();
        let mut stock = x
            .conv_transpose2d(&w, 1, 0, 2, 1)
            .unwrap()
            .broadcast_add(&b.reshape((1, c_out, 1, 1)).unwrap())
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

    #[test]
    fn matches_stock_conv_transpose2d() {
        check(3, 4, 5, 6, true);
        // 5x5 inputs go in groups of samples (one short at the end).
        check(13, 4, 5, 6, true);
        check(2, 6, 8, 3, true);
        check(1, 3, 4, 2, false);
    }
}
