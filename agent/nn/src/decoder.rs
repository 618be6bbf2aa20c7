//! The thesis' convolutional decoder g(mu): normalised pose `(K, 2)` ->
//! image `(K, 3, 80, 80)`; with the heading (`pose_dim = 3`), the pose
//! encoded as `(K, 4)` inputs `(u, v, cos h, sin h)` ([`crate::pose_input`]).
//!
//! Linear(2 or 4,1024)-ReLU-Linear(1024,3200)-ReLU-reshape(128,5,5), three
//! [ConvTranspose(k4,s2,p1)-ReLU-Conv(k3,s1,p1)-ReLU] blocks 128->64->32->16,
//! Dropout(0.1) (training only), ConvTranspose(16->3,k4,s2,p1), ReLU.
//!
//! Training runs through candle's autograd with the custom ops of
//! [`crate::ops`] (or as one fused op, [`Decoder::forward_fused`]);
//! inference (`predict`, `vjp`, `jacobian`) runs the same kernels directly
//! on the weights without building a graph.

use std::sync::{Arc, Mutex};

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};
use crate::init::ParamSet;
use crate::jacobian_pass::{JacobianPass, JacobianPrecision};
use crate::layers::{Layer, LayerKind};
use crate::models::GenerativeModel;
use crate::ops::bias_relu::{bias_act, mask_by_primal};
use crate::ops::conv_transpose2d::ConvTSpec;
use crate::ops::conv2d::ConvSpec;
use crate::ops::dropout::{MaskMul, mask_mul};
use crate::ops::linear::{self, LinearSpec};
use crate::ops::{gemv, storage_slice};
use crate::param_epoch;
use crate::pose_input::{self, POSITION_ONLY};

/// Architecture tag stored in checkpoints of 2-DoF decoders
/// ([`decoder_arch`] gives that of any pose dimension).
pub const DECODER_ARCH: &str = "aifnav-decoder-v1: Linear(2,1024)-ReLU-Linear(1024,3200)-ReLU-\
reshape(128,5,5)-3x[ConvT(k4,s2,p1)-ReLU-Conv(k3,p1)-ReLU](128-64-32-16)-Dropout(0.1)-\
ConvT(16,3,k4,s2,p1)-ReLU";

/// The architecture tag of a decoder of `pose_dim`-coordinate poses:
/// [`DECODER_ARCH`] for 2, its 4-input form naming the encoding for 3.
pub fn decoder_arch(pose_dim: usize) -> String {
    if pose_dim == POSITION_ONLY {
        DECODER_ARCH.to_string()
    } else {
        format!(
            "{} with input (u, v, cos h, sin h)",
            DECODER_ARCH.replacen("Linear(2,", "Linear(4,", 1)
        )
    }
}

/// Dropout probability before the last layer (thesis: 0.1).
pub const DROPOUT: f32 = 0.1;

/// Output image shape `[C, H, W]`.
pub const IMAGE_SHAPE: [usize; 3] = [3, 80, 80];

fn decoder_layers(input_width: usize) -> Vec<Layer> {
    let lin = |name, inp, out| Layer {
        name,
        kind: LayerKind::Linear(LinearSpec { batch: 1, inp, out }),
        relu: true,
    };
    let up = |name, c_in, hw, c_out| Layer {
        name,
        kind: LayerKind::ConvT(ConvTSpec {
            batch: 1,
            c_in,
            h: hw,
            w: hw,
            c_out,
            k: 4,
            stride: 2,
            pad: 1,
        }),
        relu: true,
    };
    let conv = |name, c, hw| Layer {
        name,
        kind: LayerKind::Conv(ConvSpec {
            batch: 1,
            c_in: c,
            h: hw,
            w: hw,
            c_out: c,
            k: 3,
            stride: 1,
            pad: 1,
        }),
        relu: true,
    };
    vec![
        lin("fc1", input_width, 1024),
        lin("fc2", 1024, 3200),
        up("up1", 128, 5, 64),
        conv("conv1", 64, 10),
        up("up2", 64, 10, 32),
        conv("conv2", 32, 20),
        up("up3", 32, 20, 16),
        conv("conv3", 16, 40),
        up("out", 16, 40, 3),
    ]
}

/// The decoder: layers plus their parameters.
#[derive(Debug, Clone)]
pub struct Decoder {
    /// Coordinates of the pose (2 or 3, [`crate::pose_input`]).
    pose_dim: usize,
    layers: Vec<Layer>,
    params: ParamSet,
    /// Transposed fully connected weights for the small-batch kernels (one
    /// per layer, empty for the convolutions). Shared by clones (which
    /// share the parameters too), as is `amx`.
    transposed: Arc<Mutex<Derived<Vec<Vec<f32>>>>>,
    /// The weights prepared for the AMX Jacobian, `None` without AMX.
    amx: Arc<Mutex<Derived<Option<JacobianPass>>>>,
    precision: JacobianPrecision,
}

/// Weights derived from the parameters, tagged with the [`param_epoch`]
/// they were made at: any parameter write makes them stale and the next
/// call that needs them rebuilds them.
struct Derived<T> {
    epoch: Option<u64>,
    value: Option<Arc<T>>,
}

impl<T> Default for Derived<T> {
    fn default() -> Self {
        Self {
            epoch: None,
            value: None,
        }
    }
}

impl<T> Derived<T> {
    /// The current value, rebuilt by `build` if the parameters changed.
    fn get(cell: &Mutex<Self>, build: impl FnOnce() -> T) -> Arc<T> {
        // Read before deriving, so a concurrent write leaves a stale tag.
        let epoch = param_epoch::current();
        let mut cache = cell
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match &cache.value {
            Some(v) if cache.epoch == Some(epoch) => v.clone(),
            _ => {
                let v = Arc::new(build());
                *cache = Self {
                    epoch: Some(epoch),
                    value: Some(v.clone()),
                };
                v
            }
        }
    }
}

impl<T> std::fmt::Debug for Derived<T> {
    // The weights are millions of floats: show only when they were made.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Derived")
            .field("epoch", &self.epoch)
            .finish()
    }
}

impl Decoder {
    /// A freshly initialised 2-DoF decoder (PyTorch-default init from
    /// `rng`): [`Decoder::with_pose_dim`] with 2.
    pub fn new(rng: &mut ChaCha8Rng) -> Result<Self> {
        Self::with_pose_dim(POSITION_ONLY, rng)
    }

    /// A freshly initialised decoder of `pose_dim`-coordinate poses (2 or 3,
    /// else [`AgentError::Invalid`]), PyTorch-default init from `rng`.
    pub fn with_pose_dim(pose_dim: usize, rng: &mut ChaCha8Rng) -> Result<Self> {
        let pose_dim = pose_input::check(pose_dim)?;
        let layers = decoder_layers(pose_input::input_width(pose_dim));
        let specs: Vec<_> = layers.iter().flat_map(Layer::param_specs).collect();
        let params = ParamSet::pytorch_default(&specs, rng)?;
        Ok(Self {
            pose_dim,
            layers,
            params,
            transposed: Arc::default(),
            amx: Arc::default(),
            precision: JacobianPrecision::default(),
        })
    }

    /// The number of pose coordinates (2, or 3 with the heading).
    pub fn pose_dim(&self) -> usize {
        self.pose_dim
    }

    /// The width of one input row: 2, or 4 with the heading.
    pub fn input_width(&self) -> usize {
        pose_input::input_width(self.pose_dim)
    }

    /// The trainable parameters.
    pub fn params(&self) -> &ParamSet {
        &self.params
    }

    /// The layers, in order.
    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    /// Differentiable forward through the autograd graph (for training):
    /// `mu (n, input_width)` -> `(n, 3, 80, 80)`. With `dropout`, a fresh Dropout(0.1)
    /// mask is drawn from that RNG before the last layer.
    pub fn forward_t(&self, mu: &Tensor, dropout: Option<&mut ChaCha8Rng>) -> Result<Tensor> {
        self.forward_with(mu, &self.params.tensors(), dropout)
    }

    fn forward_with(
        &self,
        mu: &Tensor,
        p: &[Tensor],
        mut dropout: Option<&mut ChaCha8Rng>,
    ) -> Result<Tensor> {
        check_mu(mu, self.input_width())?;
        let last = self.layers.len() - 1;
        let mut x = mu.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            if i == last
                && let Some(rng) = dropout.as_deref_mut()
            {
                let op = MaskMul::dropout(rng, x.elem_count(), DROPOUT);
                x = mask_mul(&x, op)?;
            }
            x = layer.forward_graph(&x, &p[2 * i], &p[2 * i + 1])?;
        }
        Ok(x)
    }

    /// Runs `f` on zero-copy slices of every parameter (weight, bias, ... in
    /// layer order).
    pub(crate) fn with_weights<R>(&self, f: impl FnOnce(&[&[f32]]) -> R) -> Result<R> {
        let ts = self.params.detached();
        let guards: Vec<_> = ts.iter().map(Tensor::storage_and_layout).collect();
        let slices = guards
            .iter()
            .map(|(s, l)| storage_slice(s, l))
            .collect::<candle_core::Result<Vec<&[f32]>>>()?;
        Ok(f(&slices))
    }

    /// The transposed fully connected weights for a batch of `n` samples,
    /// if the small-batch kernels apply to it.
    fn transposed_for(&self, n: usize, ws: &[&[f32]]) -> Option<Arc<Vec<Vec<f32>>>> {
        if n > gemv::MAX_BATCH {
            return None;
        }
        Some(Derived::get(&self.transposed, || {
            self.layers
                .iter()
                .enumerate()
                .map(|(i, layer)| match layer.kind {
                    LayerKind::Linear(s) => linear::transpose(ws[2 * i], s.out, s.inp),
                    _ => Vec::new(),
                })
                .collect()
        }))
    }

    /// How [`GenerativeModel::jacobian`] is computed.
    pub fn jacobian_precision(&self) -> JacobianPrecision {
        self.precision
    }

    /// Sets how [`GenerativeModel::jacobian`] is computed (`predict` and
    /// `vjp` always run the f32 kernels).
    pub fn set_jacobian_precision(&mut self, precision: JacobianPrecision) {
        self.precision = precision;
    }

    /// Raw inference forward of layer `i` on `n` samples; fully connected
    /// layers run on their transposed weight when `wt` is given.
    /// With `bias`, the layer's own bias and activation are applied.
    fn layer_forward(
        &self,
        i: usize,
        n: usize,
        x: &[f32],
        (ws, wt): (&[&[f32]], Option<&[Vec<f32>]>),
        bias: bool,
    ) -> Vec<f32> {
        let layer = &self.layers[i];
        let (b, relu) = if bias {
            (Some(ws[2 * i + 1]), layer.relu)
        } else {
            (None, false)
        };
        match (layer.kind, wt) {
            (LayerKind::Linear(s), Some(wt)) => {
                linear::forward_small_t(&LinearSpec { batch: n, ..s }, x, &wt[i], b, relu)
            }
            _ => layer.forward_raw(n, x, ws[2 * i], b, relu),
        }
    }

    /// The image and Jacobian on AMX ([`JacobianPass`]; the fully connected
    /// primal on the f32 kernels), or `None` when the pass does not apply.
    fn jacobian_amx(&self, k: usize, mu: &[f32]) -> Result<Option<(Tensor, Tensor)>> {
        self.with_weights(|ws| {
            let pass = Derived::get(&self.amx, || JacobianPass::new(&self.layers, ws));
            let Some(pass) = pass.as_ref() else {
                return Ok(None);
            };
            let wt = self.transposed_for(k, ws);
            let wt = wt.as_deref().map(Vec::as_slice);
            let acts = self.raw_activations((ws, wt), k, mu.to_vec(), pass.first_conv());
            let n = IMAGE_SHAPE.iter().product::<usize>();
            let d = self.pose_dim;
            let (mut img, mut j) = (vec![0.0f32; k * n], vec![0.0f32; k * n * d]);
            pass.jacobian_into(&acts, k, &mut img, &mut j);
            Ok(Some((
                Tensor::from_vec(img, Self::image_dims(k), &Device::Cpu)?,
                Tensor::from_vec(j, (k, n, d), &Device::Cpu)?,
            )))
        })?
    }

    /// Raw forward through the first `layers` layers keeping every
    /// activation: `acts[0] = mu`, `acts[i+1]` is the output of layer `i`.
    fn raw_activations(
        &self,
        (ws, wt): (&[&[f32]], Option<&[Vec<f32>]>),
        k: usize,
        mu: Vec<f32>,
        layers: usize,
    ) -> Vec<Vec<f32>> {
        let mut acts = vec![mu];
        for i in 0..layers {
            let y = self.layer_forward(i, k, &acts[i], (ws, wt), true);
            acts.push(y);
        }
        acts
    }

    /// `(K, C, H, W)` of `K` predicted images.
    pub(crate) fn image_dims(k: usize) -> (usize, usize, usize, usize) {
        (k, IMAGE_SHAPE[0], IMAGE_SHAPE[1], IMAGE_SHAPE[2])
    }
}

/// `K` of a `(K, width)` f32 decoder input, else [`AgentError::Invalid`].
pub(crate) fn check_mu(mu: &Tensor, width: usize) -> Result<usize> {
    match *mu.dims() {
        [k, w] if w == width && mu.dtype() == candle_core::DType::F32 => Ok(k),
        ref d => Err(AgentError::Invalid(format!(
            "decoder input must be (K, {width}) f32, got {d:?} {:?}",
            mu.dtype()
        ))),
    }
}

fn flat(t: &Tensor) -> Result<Vec<f32>> {
    Ok(crate::ops::to_vec(t)?)
}

impl GenerativeModel for Decoder {
    fn image_shape(&self) -> [usize; 3] {
        IMAGE_SHAPE
    }

    fn pose_dim(&self) -> usize {
        self.pose_dim
    }

    fn predict(&self, mu: &Tensor) -> Result<Tensor> {
        let k = check_mu(mu, self.input_width())?;
        let mu = flat(mu)?;
        let out = self.with_weights(|ws| {
            let wt = self.transposed_for(k, ws);
            let wt = wt.as_deref().map(Vec::as_slice);
            let mut x = mu;
            for i in 0..self.layers.len() {
                x = self.layer_forward(i, k, &x, (ws, wt), true);
            }
            x
        })?;
        Ok(Tensor::from_vec(out, Self::image_dims(k), &Device::Cpu)?)
    }

    fn vjp(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor> {
        let k = check_mu(mu, self.input_width())?;
        let dims = Self::image_dims(k);
        if e.dims() != [dims.0, dims.1, dims.2, dims.3] {
            return Err(AgentError::Invalid(format!(
                "vjp: error image must be {dims:?}, got {:?}",
                e.dims()
            )));
        }
        let (mu, e) = (flat(mu)?, flat(&e.to_dtype(candle_core::DType::F32)?)?);
        let g = self.with_weights(|ws| {
            let wt = self.transposed_for(k, ws);
            let wt = wt.as_deref().map(Vec::as_slice);
            let acts = self.raw_activations((ws, wt), k, mu.clone(), self.layers.len());
            let mut g = e;
            for (i, layer) in self.layers.iter().enumerate().rev() {
                g = match (layer.kind, wt) {
                    // The input is a ReLU output: only its active entries
                    // need a gradient (the next step masks the rest).
                    (LayerKind::Linear(s), Some(wt)) if i > 0 && self.layers[i - 1].relu => {
                        linear::input_grad_small_t(
                            &LinearSpec { batch: k, ..s },
                            &wt[i],
                            &acts[i + 1],
                            &g,
                            layer.relu,
                            &acts[i],
                        )
                    }
                    _ => layer.backward_input_raw(k, ws[2 * i], &acts[i + 1], &g),
                };
            }
            g
        })?;
        // (dg/du)^T e -> (dg/dmu)^T e through the encoding.
        let g = pose_input::pull_back_rows(self.pose_dim, k, &mu, g);
        Ok(Tensor::from_vec(g, (k, self.pose_dim), &Device::Cpu)?)
    }

    fn with_jacobian_precision(
        &self,
        precision: JacobianPrecision,
    ) -> Option<Arc<dyn GenerativeModel>> {
        let mut d = self.clone();
        d.set_jacobian_precision(precision);
        Some(Arc::new(d))
    }

    fn jacobian(&self, mu: &Tensor) -> Result<(Tensor, Tensor)> {
        let k = check_mu(mu, self.input_width())?;
        let mu = flat(mu)?;
        if self.precision.uses_amx()
            && let Some(out) = self.jacobian_amx(k, &mu)?
        {
            return Ok(out);
        }
        // Forward mode: push the primal and the input tangents of the D pose
        // coordinates ((1,0), (0,1); with the heading (1,0,0,0), (0,1,0,0),
        // (0,0,-sin h,cos h)) through the network as one batch of (1 + D)K;
        // biases act on the primal only, and each ReLU masks the tangents by
        // the primal's sign.
        let d = self.pose_dim;
        let rows = (1 + d) * k;
        let mut x = pose_input::tangents(d, k, &mu);
        x.splice(0..0, mu);
        let x = self.with_weights(|ws| {
            let wt = self.transposed_for(rows, ws);
            let wt = wt.as_deref().map(Vec::as_slice);
            let mut x = x;
            for (i, layer) in self.layers.iter().enumerate() {
                let mut y = self.layer_forward(i, rows, &x, (ws, wt), false);
                let ol = layer.out_len();
                let plane = ol / layer.channels();
                let (primal, tangents) = y.split_at_mut(k * ol);
                for s in primal.chunks_exact_mut(ol) {
                    bias_act(s, Some(ws[2 * i + 1]), plane, layer.relu);
                }
                if layer.relu {
                    mask_by_primal(tangents, primal);
                }
                x = y;
            }
            x
        })?;
        let n = IMAGE_SHAPE.iter().product::<usize>();
        let (primal, tangents) = x.split_at(k * n);
        let mut j = vec![0.0f32; k * n * d];
        for (idx, row) in j.chunks_exact_mut(d).enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = tangents[c * k * n + idx];
            }
        }
        let img = Tensor::from_vec(primal.to_vec(), Self::image_dims(k), &Device::Cpu)?;
        Ok((img, Tensor::from_vec(j, (k, n, d), &Device::Cpu)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::assert_close;
    use candle_core::Var;
    use rand::SeedableRng;

    /// A decoder whose Jacobian runs on the f32 kernels (what the strict
    /// tolerances below check; the AMX tangents have their own test).
    fn decoder() -> Decoder {
        let mut d = Decoder::new(&mut ChaCha8Rng::seed_from_u64(7)).unwrap();
        d.set_jacobian_precision(JacobianPrecision::F32);
        d
    }

    fn mus() -> Tensor {
        Tensor::from_vec(
            vec![0.3f32, 0.7, 0.55, 0.2, 0.9, 0.45],
            (3, 2),
            &Device::Cpu,
        )
        .unwrap()
    }

    #[test]
    fn raw_predict_matches_the_autograd_forward() {
        let d = decoder();
        let mu = mus();
        let raw = d.predict(&mu).unwrap();
        assert_eq!(raw.dims(), &[3, 3, 80, 80]);
        let graph = d.forward_t(&mu, None).unwrap();
        assert_close(&raw, &graph, 1e-5, "predict");
    }

    #[test]
    fn vjp_matches_autograd_and_the_jacobian() {
        let d = decoder();
        let mu = mus();
        let e = crate::ops::tests_util::rand_tensor(&[3, 3, 80, 80], 8);
        let ours = d.vjp(&mu, &e).unwrap();
        let mv = Var::from_tensor(&mu).unwrap();
        let g = (d.forward_t(&mv, None).unwrap() * &e)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        assert_close(&ours, g.get(&mv).unwrap(), 1e-5, "vjp vs autograd");
        let (img, j) = d.jacobian(&mu).unwrap();
        assert_close(&img, &d.predict(&mu).unwrap(), 1e-6, "jacobian primal");
        // J^T e from the full Jacobian
        let jte = j
            .transpose(1, 2)
            .unwrap()
            .matmul(&e.reshape((3, 19200, 1)).unwrap())
            .unwrap()
            .reshape((3, 2))
            .unwrap();
        assert_close(&jte, &ours, 1e-5, "J^T e vs vjp");
    }

    /// The decoder built from stock candle ops in f64 on the same weights.
    fn stock_f64(d: &Decoder, mu: &[f64]) -> Vec<f64> {
        let p: Vec<Tensor> = d
            .params()
            .detached()
            .iter()
            .map(|t| t.to_dtype(candle_core::DType::F64).unwrap())
            .collect();
        let w = d.input_width();
        let k = mu.len() / w;
        let mut x = Tensor::from_vec(mu.to_vec(), (k, w), &Device::Cpu).unwrap();
        for (i, layer) in d.layers().iter().enumerate() {
            let (w, b) = (&p[2 * i], &p[2 * i + 1]);
            x = match layer.kind {
                LayerKind::Linear(_) => x.matmul(&w.t().unwrap()).unwrap().broadcast_add(b),
                LayerKind::Conv(s) => x
                    .reshape((k, s.c_in, s.h, s.w))
                    .unwrap()
                    .conv2d(w, 1, 1, 1, 1)
                    .unwrap()
                    .broadcast_add(&b.reshape((1, (), 1, 1)).unwrap()),
                LayerKind::ConvT(s) => x
                    .reshape((k, s.c_in, s.h, s.w))
                    .unwrap()
                    .conv_transpose2d(w, 1, 0, 2, 1)
                    .unwrap()
                    .broadcast_add(&b.reshape((1, (), 1, 1)).unwrap()),
            }
            .unwrap()
            .relu()
            .unwrap();
        }
        x.flatten_all().unwrap().to_vec1::<f64>().unwrap()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        // Central differences of an f64 copy of the network (stock candle
        // ops): truncation ~eps^2, rounding ~1e-16/eps, so the remaining
        // difference is the f32 precision of our kernels.
        let d = decoder();
        let mu = mus();
        let (_, j) = d.jacobian(&mu).unwrap();
        let jv = j.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let base: Vec<f64> = mu
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|&v| v as f64)
            .collect();
        let n = 19200;
        let eps = 1e-6f64;
        for col in 0..2 {
            let shift = |s: f64| {
                let mut v = base.clone();
                for k in 0..3 {
                    v[2 * k + col] += s;
                }
                stock_f64(&d, &v)
            };
            let (p, m) = (shift(eps), shift(-eps));
            let (mut num, mut den) = (0.0f64, 0.0f64);
            for idx in 0..3 * n {
                let fd = (p[idx] - m[idx]) / (2.0 * eps);
                let an = jv[idx * 2 + col] as f64;
                num += (fd - an).powi(2);
                den += fd.powi(2);
            }
            let rel = (num / den).sqrt();
            assert!(
                den > 0.0 && rel < 1e-4,
                "column {col}: relative error {rel}"
            );
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let d = decoder();
        let bad = Tensor::zeros((2, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(matches!(d.predict(&bad), Err(AgentError::Invalid(_))));
        let e = Tensor::zeros((3, 3, 8, 8), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(matches!(d.vjp(&mus(), &e), Err(AgentError::Invalid(_))));
        // A 3-DoF decoder takes (K, 4) only; pose dimensions are 2 or 3.
        let d3 = decoder3();
        for m in [d3.predict(&mus()), d3.jacobian(&mus()).map(|(i, _)| i)] {
            let msg = format!("{:?}", m.unwrap_err());
            assert!(msg.contains("(K, 4)"), "{msg}");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert!(matches!(
            Decoder::with_pose_dim(4, &mut rng),
            Err(AgentError::Invalid(_))
        ));
    }

    /// The 3-DoF poses `(u, v, h)` of [`mus3`].
    const POSES3: [[f64; 3]; 3] = [[0.3, 0.7, 0.4], [0.55, 0.2, -2.9], [0.9, 0.45, 3.1]];

    /// A 3-DoF decoder (input `(u, v, cos h, sin h)`) on the f32 kernels.
    /// Seed 10: its image at [`POSES3`] is 93% non-zero (an untrained
    /// decoder can be dead through a ReLU: seed 7's is all zero, which would
    /// make every comparison below vacuous).
    fn decoder3() -> Decoder {
        let mut d = Decoder::with_pose_dim(3, &mut ChaCha8Rng::seed_from_u64(10)).unwrap();
        d.set_jacobian_precision(JacobianPrecision::F32);
        d
    }

    /// The encoded inputs of [`POSES3`], `(3, 4)`.
    fn mus3() -> Tensor {
        let v: Vec<f32> = POSES3.iter().flat_map(|p| pose_input::encode(p)).collect();
        Tensor::from_vec(v, (3, 4), &Device::Cpu).unwrap()
    }

    #[test]
    fn a_three_dof_decoder_takes_four_inputs_and_matches_autograd() {
        let d = decoder3();
        assert_eq!((d.pose_dim(), d.input_width()), (3, 4));
        assert_eq!(GenerativeModel::pose_dim(&d), 3);
        assert_eq!(d.layers()[0].weight_dims(), vec![1024, 4]);
        let mu = mus3();
        let raw = d.predict(&mu).unwrap();
        let live = raw.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(live.iter().filter(|v| **v > 0.0).count() > live.len() / 2);
        assert_close(&raw, &d.forward_t(&mu, None).unwrap(), 1e-5, "predict");
        // The VJP is the pose gradient: autograd's input gradient pulled
        // back through (cos h, sin h) by hand.
        let e = crate::ops::tests_util::rand_tensor(&[3, 3, 80, 80], 8);
        let ours = d.vjp(&mu, &e).unwrap();
        assert_eq!(ours.dims(), &[3, 3]);
        let mv = Var::from_tensor(&mu).unwrap();
        let g = (d.forward_t(&mv, None).unwrap() * &e)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gu = g.get(&mv).unwrap().to_vec2::<f32>().unwrap();
        let want: Vec<f32> = POSES3
            .iter()
            .zip(&gu)
            .flat_map(|(p, r)| {
                [
                    r[0],
                    r[1],
                    -(p[2].sin() as f32) * r[2] + (p[2].cos() as f32) * r[3],
                ]
            })
            .collect();
        let want = Tensor::from_vec(want, (3, 3), &Device::Cpu).unwrap();
        assert_close(&ours, &want, 1e-5, "vjp vs autograd");
        // ... and J^T e of the full pose Jacobian.
        let (img, j) = d.jacobian(&mu).unwrap();
        assert_eq!(j.dims(), &[3, 19200, 3]);
        assert_close(&img, &raw, 1e-6, "jacobian primal");
        let jte = j
            .transpose(1, 2)
            .unwrap()
            .matmul(&e.reshape((3, 19200, 1)).unwrap())
            .unwrap()
            .reshape((3, 3))
            .unwrap();
        assert_close(&jte, &ours, 1e-5, "J^T e vs vjp");
    }

    #[test]
    fn a_three_dof_jacobian_matches_finite_differences_in_x_y_and_heading() {
        // Central differences in the pose (x, y, h) of the f64 stock copy on
        // the encoded pose (cos and sin in f64): truncation ~eps^2 ~ 1e-12,
        // rounding ~1e-16 / eps ~ 1e-10, so what remains is the f32
        // precision of our kernels (~1e-6 relative through eight layers of
        // sums up to 3200 long) and the f32 rounding of cos h and sin h in
        // the input (~6e-8): the same 1e-4 bound as the 2-DoF test.
        let d = decoder3();
        let (_, j) = d.jacobian(&mus3()).unwrap();
        let jv = j.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let n = 19200;
        let eps = 1e-6f64;
        for col in 0..3 {
            let shift = |s: f64| {
                let v: Vec<f64> = POSES3
                    .iter()
                    .flat_map(|p| {
                        let mut p = *p;
                        p[col] += s;
                        [p[0], p[1], p[2].cos(), p[2].sin()]
                    })
                    .collect();
                stock_f64(&d, &v)
            };
            let (p, m) = (shift(eps), shift(-eps));
            let (mut num, mut den) = (0.0f64, 0.0f64);
            for idx in 0..3 * n {
                let fd = (p[idx] - m[idx]) / (2.0 * eps);
                let an = jv[idx * 3 + col] as f64;
                num += (fd - an).powi(2);
                den += fd.powi(2);
            }
            let rel = (num / den).sqrt();
            assert!(
                den > 0.0 && rel < 1e-4,
                "column {col}: relative error {rel}"
            );
        }
    }
}
