//! 2-D convolution (square kernel, stride, zero padding) with fused bias and
//! ReLU: im2col + one GEMM per sample, parallel over the batch.

use candle_core::Tensor;
use rayon::prelude::*;

use super::bias_relu::{add_bias_grad, add_into, bias_act, masked_grad};
use super::gemm::{MatRef, matmul};
use super::gemm_abt::matmul_abt;
use super::im2col::{Patch, col2im_add, im2col};
use super::layer_op::{self, Grads, LayerKernel, Need};
use super::{chunk_len, threads, with_scratch};

/// Shape of a convolution: input `(batch, c_in, h, w)`, weight
/// `(c_out, c_in, k, k)`, output `(batch, c_out, oh, ow)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvSpec {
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

impl ConvSpec {
    fn patch(&self) -> Patch {
        Patch {
            c: self.c_in,
            h: self.h,
            w: self.w,
            k: self.k,
            stride: self.stride,
            pad: self.pad,
        }
    }

    /// Output height.
    pub fn oh(&self) -> usize {
        self.patch().oh()
    }

    /// Output width.
    pub fn ow(&self) -> usize {
        self.patch().ow()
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
        self.c_out * self.c_in * self.k * self.k
    }

    /// The same convolution on another batch size.
    pub fn with_batch(mut self, batch: usize) -> Self {
        self.batch = batch;
        self
    }
}

/// `relu?(conv(x, w) + bias)`, `(batch, c_out, oh, ow)` row-major.
pub fn forward(s: &ConvSpec, x: &[f32], w: &[f32], bias: Option<&[f32]>, relu: bool) -> Vec<f32> {
    let p = s.patch();
    let (rows, plane) = (p.col_rows(), p.col_cols());
    let (il, ol) = (s.in_len(), s.out_len());
    assert!(x.len() == s.batch * il && w.len() == s.w_len());
    let mut out = vec![0.0f32; s.batch * ol];
    let cl = chunk_len(s.batch);
    let gt = if s.batch >= threads() { 1 } else { threads() };
    out.par_chunks_mut(cl * ol)
        .zip(x.par_chunks(cl * il))
        .for_each(|(oc, xc)| {
            with_scratch(rows * plane, 0, |col, _| {
                for (o, xs) in oc.chunks_mut(ol).zip(xc.chunks(il)) {
                    im2col(&p, xs, col);
                    matmul(
                        o,
                        s.c_out,
                        plane,
                        rows,
                        MatRef::rows(w, rows),
                        MatRef::rows(&*col, plane),
                        false,
                        gt,
                    );
                    bias_act(o, bias, plane, relu);
                }
            });
        });
    out
}

/// Backward of [`forward`] given its output `res` and the output gradient.
pub fn backward(
    s: &ConvSpec,
    x: &[f32],
    w: &[f32],
    res: &[f32],
    grad: &[f32],
    relu: bool,
    need: Need,
) -> Grads {
    let p = s.patch();
    let (rows, plane) = (p.col_rows(), p.col_cols());
    let (il, ol) = (s.in_len(), s.out_len());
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
            with_scratch(ol, rows * plane, |g, col| {
                let n0 = ci * cl;
                let n1 = (n0 + cl).min(s.batch);
                for n in n0..n1 {
                    masked_grad(
                        &grad[n * ol..(n + 1) * ol],
                        &res[n * ol..(n + 1) * ol],
                        relu,
                        g,
                    );
                    if need.b {
                        add_bias_grad(&*g, plane, &mut db);
                    }
                    if need.w {
                        im2col(&p, &x[n * il..(n + 1) * il], col);
                        // dW (c_out x rows) += g (c_out x plane) * col^T
                        if gt == 1 {
                            matmul_abt(&mut dw, s.c_out, rows, plane, &*g, &*col, true);
                        } else {
                            matmul(
                                &mut dw,
                                s.c_out,
                                rows,
                                plane,
                                MatRef::rows(&*g, plane),
                                MatRef::rows_t(&*col, plane),
                                true,
                                gt,
                            );
                        }
                    }
                    if let Some(dxc) = dxc.as_deref_mut() {
                        // dcol (rows x plane) = W^T * g, then scatter back.
                        matmul(
                            col,
                            rows,
                            plane,
                            s.c_out,
                            MatRef::rows_t(w, rows),
                            MatRef::rows(&*g, plane),
                            false,
                            gt,
                        );
                        let off = (n - n0) * il;
                        col2im_add(&p, &*col, &mut dxc[off..off + il]);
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

/// The candle op: `(x, w, b) -> relu?(conv2d(x, w) + b)`.
#[derive(Debug, Clone, Copy)]
pub struct Conv2dOp {
    /// Stride.
    pub stride: usize,
    /// Zero padding.
    pub pad: usize,
    /// Apply ReLU to the output.
    pub relu: bool,
}

impl LayerKernel for Conv2dOp {
    type Spec = ConvSpec;

    fn name(&self) -> &'static str {
        "aifnav-conv2d"
    }

    fn spec(&self, x: &[usize], w: &[usize]) -> candle_core::Result<ConvSpec> {
        if x.len() != 4 || w.len() != 4 || w[1] != x[1] || w[2] != w[3] {
            candle_core::bail!("conv2d: bad shapes x {x:?}, w {w:?}");
        }
        if x[2] + 2 * self.pad < w[2] || x[3] + 2 * self.pad < w[2] {
            candle_core::bail!("conv2d: kernel {w:?} larger than padded input {x:?}");
        }
        Ok(ConvSpec {
            batch: x[0],
            c_in: x[1],
            h: x[2],
            w: x[3],
            c_out: w[0],
            k: w[2],
            stride: self.stride,
            pad: self.pad,
        })
    }

    fn out_dims(&self, s: &ConvSpec) -> Vec<usize> {
        vec![s.batch, s.c_out, s.oh(), s.ow()]
    }

    fn bias_len(&self, s: &ConvSpec) -> usize {
        s.c_out
    }

    fn forward(&self, s: &ConvSpec, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        forward(s, x, w, Some(b), self.relu)
    }

    fn backward(
        &self,
        s: &ConvSpec,
        x: &[f32],
        w: &[f32],
        res: &[f32],
        grad: &[f32],
        need: Need,
    ) -> Grads {
        backward(s, x, w, res, grad, self.relu, need)
    }
}

/// `relu?(conv2d(x, w, stride, pad) + b)` on candle tensors, differentiable.
pub fn conv2d(
    x: &Tensor,
    w: &Tensor,
    b: &Tensor,
    stride: usize,
    pad: usize,
    relu: bool,
) -> candle_core::Result<Tensor> {
    layer_op::apply(Conv2dOp { stride, pad, relu }, x, w, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::{assert_close, rand_tensor};
    use candle_core::{Device, Var};

    fn check(batch: usize, c_in: usize, hw: usize, c_out: usize, k: usize, pad: usize, relu: bool) {
        let dev = Device::Cpu;
        let x = Var::from_tensor(&rand_tensor(&[batch, c_in, hw, hw], 1)).unwrap();
        let w = Var::from_tensor(&rand_tensor(&[c_out, c_in, k, k], 2)).unwrap();
        let b = Var::from_tensor(&rand_tensor(&[c_out], 3)).unwrap();
        let up = rand_tensor(
            &[batch, c_out, hw + 2 * pad - k + 1, hw + 2 * pad - k + 1],
            4,
        );
        let ours = conv2d(&x, &w, &b, 1, pad, relu).unwrap();
        let mut stock = x
            .conv2d(&w, pad, 1, 1, 1)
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
        let _ = dev;
    }

    #[test]
    fn matches_stock_conv2d() {
        check(3, 4, 9, 5, 3, 1, true);
        check(2, 3, 12, 6, 5, 0, true);
        check(1, 2, 7, 3, 3, 1, false);
    }

    #[test]
    fn untracked_arguments_get_no_gradient() {
        let x = rand_tensor(&[2, 3, 8, 8], 5);
        let w = Var::from_tensor(&rand_tensor(&[4, 3, 3, 3], 6)).unwrap();
        let b = rand_tensor(&[4], 7);
        let y = conv2d(&x, &w, &b, 1, 1, true).unwrap();
        let g = y.sum_all().unwrap().backward().unwrap();
        assert!(g.get(&x).is_none() && g.get(&b).is_none());
        assert_eq!(g.get(&w).unwrap().dims(), &[4, 3, 3, 3]);
    }
}
