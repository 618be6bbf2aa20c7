//! Context inference: which of the bank's generative models explains the
//! observation (thesis eqs. 8-9). The agent asks its [`ContextInference`]
//! first in every step; the perception then runs on that context's decoder.
//!
//! - [`ClassifierVote`]: the thesis' rule, the mode of the classifier's last
//!   `n` labels ([`ContextMemory`]).
//! - [`FixedContext`]: one context throughout (a bank without a classifier).
//! - [`EvidenceFilter`]: beyond the thesis, a hidden-Markov filter over the
//!   contexts and `unknown`, its likelihood each context's free energy at
//!   its own belief (and the classifier's probabilities); the agent runs it
//!   with the decoders' fits, since it needs every context's belief.
//! - [`fit_temperature`]: the classifier's probabilities calibrated by one
//!   temperature on held-out frames ([`ClassifierCalibration`]: the
//!   expected calibration error and reliability before and after).

mod classifier_calibration;
mod classifier_vote;
mod evidence;
mod memory;

pub use classifier_calibration::{
    ClassifierCalibration, RELIABILITY_BINS, ReliabilityBin, expected_calibration_error,
    fit_temperature, mean_nll, reliability,
};
pub use classifier_vote::{ClassifierVote, FixedContext, argmax, class_probabilities, softmax};
pub(crate) use evidence::log_sum_exp;
pub use evidence::{
    ContextNoise, EvidenceConfig, EvidenceFilter, EvidenceStep, MIN_PIXEL_VARIANCE,
};
pub use memory::{ContextMemory, windowed_mode};

use candle_core::Tensor;

use crate::error::Result;

/// What context inference decided for one observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ContextStep {
    /// The context (decoder index) to use this step.
    pub active: usize,
    /// The classifier's label of the observation (eq. 9), if it has one.
    pub label: Option<usize>,
    /// The classifier's softmax probabilities.
    pub probabilities: Option<Vec<f64>>,
    /// Share of each class in the memory window (fig. 14); empty without one.
    pub ratios: Vec<f64>,
    /// The classifier's logits were non-finite: the state was not updated.
    pub nonfinite: bool,
    /// The evidence filter's step, under that rule.
    pub evidence: Option<EvidenceStep>,
}

/// Chooses the active context from the observations, one step at a time.
///
/// [`ContextInference::infer`] may fail; the agent then keeps its previous
/// state (it steps a clone and commits it on success).
pub trait ContextInference: Send + Sync {
    /// Takes in the observation `obs` (`(1, C, H, W)` f32) and returns the
    /// context to use for it.
    fn infer(&mut self, obs: &Tensor) -> Result<ContextStep>;

    /// Forgets every observation: back to the initial context.
    fn reset(&mut self);

    /// The active context.
    fn active(&self) -> usize;

    /// The label memory, for rules that keep one.
    fn memory(&self) -> Option<&ContextMemory> {
        None
    }

    /// A boxed copy of the current state.
    fn clone_box(&self) -> Box<dyn ContextInference>;
}
