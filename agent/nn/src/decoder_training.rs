//! The decoder's fused training pass (training only): the whole decoder
//! as one candle op whose backward computes every parameter gradient in one
//! sweep ([`Decoder::forward_fused`], [`FusedPass`]); the same result as the
//! autograd graph of [`Decoder::forward_t`].

use std::sync::{Arc, Mutex};

use candle_core::Tensor;
use rand_chacha::ChaCha8Rng;

use crate::decoder::{DROPOUT, Decoder, check_mu};
use crate::error::{AgentError, Result};
use crate::ops::dropout::MaskMul;
use crate::ops::storage_slice;

/// The state one fused training pass shares between its forward and
/// backward: activations, the dropout mask, and the parameter gradients.
#[derive(Debug, Default)]
struct FusedState {
    /// `acts[0]` is mu, `acts[i + 1]` the output of layer `i`, for every
    /// layer but the last (whose output candle keeps and passes to `bwd`).
    acts: Vec<Vec<f32>>,
    /// The input of the last layer after dropout, if dropout is on.
    masked: Option<Vec<f32>>,
    /// Weight and bias gradients in parameter order, once backward ran.
    grads: Vec<Option<Vec<f32>>>,
}

/// The whole decoder as one candle op on `mu` (training only): the layers
/// run on the raw kernels and the backward computes every parameter
/// gradient in one sweep, skipping candle's per-layer graph bookkeeping
/// (a zero-filled buffer and an add per intermediate gradient). The
/// parameter gradients are handed over through [`FusedPass`].
struct DecoderTrainOp {
    decoder: Decoder,
    mask: Option<MaskMul>,
    state: Arc<Mutex<FusedState>>,
}

impl candle_core::CustomOp1 for DecoderTrainOp {
    fn name(&self) -> &'static str {
        "aifnav-decoder-train"
    }

    fn cpu_fwd(
        &self,
        s: &candle_core::CpuStorage,
        l: &candle_core::Layout,
    ) -> candle_core::Result<(candle_core::CpuStorage, candle_core::Shape)> {
        let mu = crate::ops::cpu_slice(s, l)?;
        let k = mu.len() / self.decoder.input_width();
        let last = self.decoder.layers().len() - 1;
        let (inputs, outputs) = self
            .decoder
            .with_weights(|ws| {
                // acts[0] = mu, acts[i + 1] = output of layer i; the input of
                // layer i is acts[i], except the (masked) input of the last.
                let mut acts = vec![mu.to_vec()];
                let mut masked = None;
                for (i, layer) in self.decoder.layers().iter().enumerate() {
                    let x = if i == last
                        && let Some(m) = &self.mask
                    {
                        let v: Vec<f32> =
                            acts[i].iter().zip(m.mask()).map(|(a, b)| a * b).collect();
                        masked.insert(v).as_slice()
                    } else {
                        acts[i].as_slice()
                    };
                    let y = layer.forward_raw(k, x, ws[2 * i], Some(ws[2 * i + 1]), layer.relu);
                    acts.push(y);
                }
                (acts, masked)
            })
            .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        // The output goes to candle, which hands it back to `bwd` as `res`.
        let mut inputs = inputs;
        let out = inputs.pop().unwrap_or_default();
        let mut st = self.state.lock().expect("fused state lock");
        st.acts = inputs;
        st.masked = outputs;
        Ok((
            candle_core::CpuStorage::F32(out),
            candle_core::Shape::from(Decoder::image_dims(k)),
        ))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let k = arg.dim(0)?;
        let last = self.decoder.layers().len() - 1;
        let (res, grad) = (res.contiguous()?, grad.contiguous()?);
        let (rs, rl) = res.storage_and_layout();
        let (gs, gl) = grad.storage_and_layout();
        let (res_last, grad_last) = (storage_slice(&rs, rl)?, storage_slice(&gs, gl)?);
        let mut g: Vec<f32> = Vec::new();
        let mut st = self.state.lock().expect("fused state lock");
        let st = &mut *st;
        let mut grads: Vec<Option<Vec<f32>>> = vec![None; 2 * self.decoder.layers().len()];
        self.decoder
            .with_weights(|ws| {
                for (i, layer) in self.decoder.layers().iter().enumerate().rev() {
                    let need = crate::ops::layer_op::Need {
                        x: i > 0,
                        w: true,
                        b: true,
                    };
                    let x = match (&st.masked, i == last) {
                        (Some(m), true) => m.as_slice(),
                        _ => st.acts[i].as_slice(),
                    };
                    let (y, gy) = if i == last {
                        (res_last, grad_last)
                    } else {
                        (st.acts[i + 1].as_slice(), g.as_slice())
                    };
                    let r = layer.backward_raw(k, x, ws[2 * i], y, gy, need);
                    grads[2 * i] = r.dw;
                    grads[2 * i + 1] = r.db;
                    g = r.dx.unwrap_or_default();
                    if i == last
                        && let Some(m) = &self.mask
                    {
                        for (v, mv) in g.iter_mut().zip(m.mask()) {
                            *v *= mv;
                        }
                    }
                }
            })
            .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        st.grads = grads;
        st.acts.clear();
        st.masked = None;
        // Nothing upstream of mu needs a gradient in training.
        Ok(None)
    }
}

/// A fused training forward pass; after `backward` of a loss built on its
/// prediction, [`FusedPass::add_grads`] puts the parameter gradients into the
/// gradient store for the optimizer.
pub struct FusedPass {
    decoder: Decoder,
    state: Arc<Mutex<FusedState>>,
}

impl std::fmt::Debug for FusedPass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FusedPass").finish_non_exhaustive()
    }
}

impl FusedPass {
    /// Moves the parameter gradients of the last backward into `grads`.
    pub fn add_grads(&self, grads: &mut candle_core::backprop::GradStore) -> Result<()> {
        let mut st = self.state.lock().expect("fused state lock");
        if st.grads.is_empty() {
            return Err(AgentError::Invalid(
                "fused pass: backward has not run".into(),
            ));
        }
        for (var, g) in self.decoder.params().vars().iter().zip(st.grads.drain(..)) {
            if let Some(g) = g {
                grads.insert(
                    var.as_tensor(),
                    Tensor::from_vec(g, var.shape(), var.device())?,
                );
            }
        }
        Ok(())
    }
}

impl Decoder {
    /// Training forward as one fused op (same result as [`Decoder::forward_t`]
    /// with the same dropout RNG state): returns the prediction, tracked
    /// through a fresh variable of `mu`, and the pass handle for the gradients.
    pub fn forward_fused(
        &self,
        mu: &Tensor,
        dropout: Option<&mut ChaCha8Rng>,
    ) -> Result<(Tensor, FusedPass)> {
        let k = check_mu(mu, self.input_width())?;
        let last = &self.layers()[self.layers().len() - 1];
        let mask = dropout.map(|rng| MaskMul::dropout(rng, k * last.in_len(), DROPOUT));
        let state = Arc::new(Mutex::new(FusedState::default()));
        let op = DecoderTrainOp {
            decoder: self.clone(),
            mask,
            state: state.clone(),
        };
        // A variable input makes candle record the op and call its backward.
        let mu = candle_core::Var::from_tensor(&mu.contiguous()?)?;
        let pred = mu.as_tensor().apply_op1(op)?;
        Ok((
            pred,
            FusedPass {
                decoder: self.clone(),
                state,
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::assert_close;
    use rand::SeedableRng;

    #[test]
    fn fused_training_pass_matches_the_autograd_graph() {
        let d = Decoder::new(&mut ChaCha8Rng::seed_from_u64(7)).unwrap();
        let mu = Tensor::from_vec(
            vec![0.3f32, 0.7, 0.55, 0.2, 0.9, 0.45],
            (3, 2),
            &candle_core::Device::Cpu,
        )
        .unwrap();
        let target = crate::ops::tests_util::rand_tensor(&[3, 3, 80, 80], 9);
        let (mut r1, mut r2) = (ChaCha8Rng::seed_from_u64(3), ChaCha8Rng::seed_from_u64(3));
        let graph = d.forward_t(&mu, Some(&mut r1)).unwrap();
        let (fused, pass) = d.forward_fused(&mu, Some(&mut r2)).unwrap();
        assert_close(&fused, &graph, 1e-6, "prediction");
        let g1 = crate::ops::mse::mse(&graph, &target)
            .unwrap()
            .backward()
            .unwrap();
        let mut g2 = crate::ops::mse::mse(&fused, &target)
            .unwrap()
            .backward()
            .unwrap();
        pass.add_grads(&mut g2).unwrap();
        for (name, v) in d.params().names().zip(d.params().vars()) {
            assert_close(
                g2.get(v.as_tensor()).unwrap(),
                g1.get(v.as_tensor()).unwrap(),
                1e-5,
                name,
            );
        }
    }
}
