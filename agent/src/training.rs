//! Training loops of the decoder (Adam + StepLR, MSE) and the classifier
//! (SGD with momentum, cross-entropy), with indicatif progress bars and a
//! per-epoch CSV log.

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;

use crate::classifier::Classifier;
use crate::decoder::Decoder;
use crate::error::Result;
use crate::optim::Optimizer;

/// One decoder training step: forward with dropout, MSE against `target`,
/// backward, optimizer update. Returns the batch loss.
pub fn decoder_step(
    decoder: &Decoder,
    opt: &mut dyn Optimizer,
    mu: &Tensor,
    target: &Tensor,
    rng: &mut ChaCha8Rng,
) -> Result<f32> {
    let pred = decoder.forward_t(mu, Some(rng))?;
    let loss = (pred - target)?.sqr()?.mean_all()?;
    let grads = loss.backward()?;
    opt.step(&grads)?;
    Ok(loss.to_scalar::<f32>()?)
}

/// One classifier training step: cross-entropy of the logits against
/// `labels` (u32), backward, optimizer update. Returns the batch loss.
pub fn classifier_step(
    classifier: &Classifier,
    opt: &mut dyn Optimizer,
    images: &Tensor,
    labels: &Tensor,
) -> Result<f32> {
    let logits = classifier.forward_t(images)?;
    let loss = candle_nn::loss::cross_entropy(&logits, labels)?;
    let grads = loss.backward()?;
    opt.step(&grads)?;
    Ok(loss.to_scalar::<f32>()?)
}

/// A `(n, ...)` tensor from the rows `idx` of a flat row-major buffer whose
/// rows have `row` elements.
pub fn gather_rows(data: &[f32], row: usize, idx: &[usize], dims: &[usize]) -> Result<Tensor> {
    let mut v = Vec::with_capacity(idx.len() * row);
    for &i in idx {
        v.extend_from_slice(&data[i * row..(i + 1) * row]);
    }
    let mut shape = vec![idx.len()];
    shape.extend_from_slice(dims);
    Ok(Tensor::from_vec(v, shape, &Device::Cpu)?)
}
