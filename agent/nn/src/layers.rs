//! A layer description shared by the autograd (training) path and the raw
//! inference paths (forward, reverse-mode VJP, forward-mode Jacobian), so
//! both run the same kernels on the same weights.

use candle_core::Tensor;

use crate::ops::conv_transpose2d::{self as convt, ConvTSpec};
use crate::ops::conv2d::{self as conv, ConvSpec};
use crate::ops::layer_op::{Grads, Need};
use crate::ops::linear::{self as lin, LinearSpec};

/// What a layer computes (shapes with batch 1; the batch is set per call).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerKind {
    /// Fully connected.
    Linear(LinearSpec),
    /// Convolution.
    Conv(ConvSpec),
    /// Transposed convolution.
    ConvT(ConvTSpec),
}

/// One layer: `relu?(op(x) + b)`, parameters `<name>.weight` and `<name>.bias`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layer {
    /// Parameter name prefix.
    pub name: &'static str,
    /// The operation.
    pub kind: LayerKind,
    /// ReLU on the output.
    pub relu: bool,
}

impl Layer {
    /// Shape of the weight tensor.
    pub fn weight_dims(&self) -> Vec<usize> {
        match self.kind {
            LayerKind::Linear(s) => vec![s.out, s.inp],
            LayerKind::Conv(s) => vec![s.c_out, s.c_in, s.k, s.k],
            LayerKind::ConvT(s) => vec![s.c_in, s.c_out, s.k, s.k],
        }
    }

    /// Output channels (= bias length).
    pub fn channels(&self) -> usize {
        match self.kind {
            LayerKind::Linear(s) => s.out,
            LayerKind::Conv(s) => s.c_out,
            LayerKind::ConvT(s) => s.c_out,
        }
    }

    /// PyTorch's `fan_in` of the weight (for ConvTranspose it is computed
    /// from the weight's dim 1, i.e. output channels).
    pub fn fan_in(&self) -> usize {
        match self.kind {
            LayerKind::Linear(s) => s.inp,
            LayerKind::Conv(s) => s.c_in * s.k * s.k,
            LayerKind::ConvT(s) => s.c_out * s.k * s.k,
        }
    }

    /// Elements of one input sample.
    pub fn in_len(&self) -> usize {
        match self.kind {
            LayerKind::Linear(s) => s.inp,
            LayerKind::Conv(s) => s.in_len(),
            LayerKind::ConvT(s) => s.in_len(),
        }
    }

    /// Elements of one output sample.
    pub fn out_len(&self) -> usize {
        match self.kind {
            LayerKind::Linear(s) => s.out,
            LayerKind::Conv(s) => s.out_len(),
            LayerKind::ConvT(s) => s.out_len(),
        }
    }

    /// Output dims of one sample.
    pub fn out_dims(&self) -> Vec<usize> {
        match self.kind {
            LayerKind::Linear(s) => vec![s.out],
            LayerKind::Conv(s) => vec![s.c_out, s.oh(), s.ow()],
            LayerKind::ConvT(s) => vec![s.c_out, s.oh(), s.ow()],
        }
    }

    /// `(name, dims, fan_in)` of the weight and bias, for initialisation.
    pub fn param_specs(&self) -> [(String, Vec<usize>, usize); 2] {
        [
            (
                format!("{}.weight", self.name),
                self.weight_dims(),
                self.fan_in(),
            ),
            (
                format!("{}.bias", self.name),
                vec![self.channels()],
                self.fan_in(),
            ),
        ]
    }

    /// Raw forward on a flat batch of `n` samples.
    pub fn forward_raw(
        &self,
        n: usize,
        x: &[f32],
        w: &[f32],
        b: Option<&[f32]>,
        relu: bool,
    ) -> Vec<f32> {
        match self.kind {
            LayerKind::Linear(s) => lin::forward(&LinearSpec { batch: n, ..s }, x, w, b, relu),
            LayerKind::Conv(s) => conv::forward(&s.with_batch(n), x, w, b, relu),
            LayerKind::ConvT(s) => convt::forward(&s.with_batch(n), x, w, b, relu),
        }
    }

    /// Raw input gradient (no weight gradients) given the layer's output.
    pub fn backward_input_raw(&self, n: usize, w: &[f32], res: &[f32], grad: &[f32]) -> Vec<f32> {
        let need = Need {
            x: true,
            w: false,
            b: false,
        };
        let g = match self.kind {
            LayerKind::Linear(s) => lin::backward(
                &LinearSpec { batch: n, ..s },
                &[],
                w,
                res,
                grad,
                self.relu,
                need,
            ),
            LayerKind::Conv(s) => {
                conv::backward(&s.with_batch(n), &[], w, res, grad, self.relu, need)
            }
            LayerKind::ConvT(s) => {
                convt::backward(&s.with_batch(n), &[], w, res, grad, self.relu, need)
            }
        };
        g.dx.unwrap_or_default()
    }

    /// Raw backward: the gradients `need` asks for, given the layer's input
    /// and output.
    pub fn backward_raw(
        &self,
        n: usize,
        x: &[f32],
        w: &[f32],
        res: &[f32],
        grad: &[f32],
        need: Need,
    ) -> Grads {
        match self.kind {
            LayerKind::Linear(s) => lin::backward(
                &LinearSpec { batch: n, ..s },
                x,
                w,
                res,
                grad,
                self.relu,
                need,
            ),
            LayerKind::Conv(s) => {
                conv::backward(&s.with_batch(n), x, w, res, grad, self.relu, need)
            }
            LayerKind::ConvT(s) => {
                convt::backward(&s.with_batch(n), x, w, res, grad, self.relu, need)
            }
        }
    }

    /// Differentiable forward on candle tensors; `x` is reshaped to the
    /// layer's input shape (so a flat `(n, 3200)` feeds a `(n, 128, 5, 5)` conv).
    pub fn forward_graph(&self, x: &Tensor, w: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
        let n = x.dim(0)?;
        match self.kind {
            LayerKind::Linear(s) => lin::linear(&x.reshape((n, s.inp))?, w, b, self.relu),
            LayerKind::Conv(s) => conv::conv2d(
                &x.reshape((n, s.c_in, s.h, s.w))?,
                w,
                b,
                s.stride,
                s.pad,
                self.relu,
            ),
            LayerKind::ConvT(s) => convt::conv_transpose2d(
                &x.reshape((n, s.c_in, s.h, s.w))?,
                w,
                b,
                s.stride,
                s.pad,
                self.relu,
            ),
        }
    }
}
