//! The candle plumbing shared by the layer kernels: one [`CustomOp3`]
//! `(x, w, b) -> relu?(op(x, w) + b)` over any [`LayerKernel`] (convolution,
//! transposed convolution, linear), with a backward that computes only the
//! gradients of tracked arguments.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};

use super::{cpu_slice, storage_slice};

/// Which gradients a backward pass must produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Need {
    /// Gradient of the input.
    pub x: bool,
    /// Gradient of the weight.
    pub w: bool,
    /// Gradient of the bias.
    pub b: bool,
}

/// Gradients from a backward pass (`None` where not requested).
#[derive(Debug, Default)]
pub struct Grads {
    /// Input gradient.
    pub dx: Option<Vec<f32>>,
    /// Weight gradient.
    pub dw: Option<Vec<f32>>,
    /// Bias gradient.
    pub db: Option<Vec<f32>>,
}

/// A layer `relu?(op(x, w) + b)` on raw row-major slices.
pub trait LayerKernel: Copy + Send + Sync + 'static {
    /// The shape of one call (batch included).
    type Spec: Copy;

    /// The op's name for candle.
    fn name(&self) -> &'static str;

    /// The spec for input dims `x` and weight dims `w`, or a shape error.
    fn spec(&self, x: &[usize], w: &[usize]) -> candle_core::Result<Self::Spec>;

    /// Output dims of the whole batch.
    fn out_dims(&self, s: &Self::Spec) -> Vec<usize>;

    /// Length of the bias (output channels or features).
    fn bias_len(&self, s: &Self::Spec) -> usize;

    /// The forward pass.
    fn forward(&self, s: &Self::Spec, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32>;

    /// The gradients `need` asks for, from the input, weight, the forward's
    /// output `res` and the output gradient.
    fn backward(
        &self,
        s: &Self::Spec,
        x: &[f32],
        w: &[f32],
        res: &[f32],
        grad: &[f32],
        need: Need,
    ) -> Grads;
}

/// A [`LayerKernel`] as a candle op.
#[derive(Debug, Clone, Copy)]
pub struct LayerOp<K>(pub K);

impl<K: LayerKernel> CustomOp3 for LayerOp<K> {
    fn name(&self) -> &'static str {
        self.0.name()
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let k = &self.0;
        let s = k.spec(l1.dims(), l2.dims())?;
        let b = cpu_slice(s3, l3)?;
        if b.len() != k.bias_len(&s) {
            candle_core::bail!(
                "{}: bias has {} elements, expected {}",
                k.name(),
                b.len(),
                k.bias_len(&s)
            );
        }
        let out = k.forward(&s, cpu_slice(s1, l1)?, cpu_slice(s2, l2)?, b);
        Ok((CpuStorage::F32(out), Shape::from(k.out_dims(&s))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let need = Need {
            x: x.track_op(),
            w: w.track_op(),
            b: b.track_op(),
        };
        let k = &self.0;
        let s = k.spec(x.dims(), w.dims())?;
        let (x, w, res, grad) = (
            x.contiguous()?,
            w.contiguous()?,
            res.contiguous()?,
            grad.contiguous()?,
        );
        let g = {
            let (xs, xl) = x.storage_and_layout();
            let (ws, wl) = w.storage_and_layout();
            let (rs, rl) = res.storage_and_layout();
            let (gs, gl) = grad.storage_and_layout();
            k.backward(
                &s,
                storage_slice(&xs, xl)?,
                storage_slice(&ws, wl)?,
                storage_slice(&rs, rl)?,
                storage_slice(&gs, gl)?,
                need,
            )
        };
        let dev = x.device();
        let dx =
            g.dx.map(|v| Tensor::from_vec(v, x.shape(), dev))
                .transpose()?;
        let dw =
            g.dw.map(|v| Tensor::from_vec(v, w.shape(), dev))
                .transpose()?;
        let db =
            g.db.map(|v| Tensor::from_vec(v, b.shape(), dev))
                .transpose()?;
        Ok((dx, dw, db))
    }
}

/// Applies `kernel` to `(x, w, b)`: through candle's autograd when any
/// argument is tracked, without building a graph otherwise.
pub fn apply<K: LayerKernel>(
    kernel: K,
    x: &Tensor,
    w: &Tensor,
    b: &Tensor,
) -> candle_core::Result<Tensor> {
    let (x, w, b) = (x.contiguous()?, w.contiguous()?, b.contiguous()?);
    if x.track_op() || w.track_op() || b.track_op() {
        x.apply_op3(&w, &b, LayerOp(kernel))
    } else {
        x.apply_op3_no_bwd(&w, &b, &LayerOp(kernel))
    }
}
