//! Optimizers with the exact PyTorch update rules (candle-nn's SGD has no
//! momentum and its AdamW defaults to weight decay 0.01), plus StepLR.
//!
//! The moment buffers are plain `Vec<f32>`s owned by the optimizer; the
//! update runs on raw slices and writes each parameter back once.

pub mod adam;
pub mod schedule;
pub mod sgd;

pub use adam::Adam;
pub use schedule::{AnnealedStepLr, StepLr};
pub use sgd::Sgd;

use aifnav_nn::param_epoch;
use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

use crate::error::Result;

/// A first-order optimizer over a fixed list of variables.
pub trait Optimizer {
    /// Applies one update from the gradients (variables without a gradient
    /// are left unchanged).
    fn step(&mut self, grads: &GradStore) -> Result<()>;
    /// The current learning rate.
    fn lr(&self) -> f64;
    /// Sets the learning rate (for schedules).
    fn set_lr(&mut self, lr: f64);
}

/// Runs `update(param, grad, index)` producing the new parameter values for
/// every variable that has a gradient, and writes them back.
pub(crate) fn apply(
    vars: &[Var],
    grads: &GradStore,
    mut update: impl FnMut(usize, &[f32], &[f32]) -> Vec<f32>,
) -> Result<()> {
    for (i, var) in vars.iter().enumerate() {
        let Some(g) = grads.get(var) else { continue };
        let new = aifnav_nn::ops::with_slice(var.as_tensor(), |p| {
            aifnav_nn::ops::with_slice(g, |g| update(i, p, g))
        })??;
        var.set(&Tensor::from_vec(new, var.shape(), var.device())?)?;
        param_epoch::bump();
    }
    Ok(())
}
