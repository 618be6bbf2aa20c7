//! The thesis' context rule (eqs. 8-9): every observation is labelled by the
//! classifier, and the active context is the mode of the last `n` labels.

use std::sync::Arc;

use candle_core::{DType, Tensor};

use super::{ContextInference, ContextMemory, ContextStep};
use crate::error::{AgentError, Result};
use aifnav_nn::models::ContextModel;

/// Softmax of finite logits.
pub fn softmax(logits: &[f64]) -> Vec<f64> {
    let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let exp: Vec<f64> = logits.iter().map(|l| (l - max).exp()).collect();
    let sum: f64 = exp.iter().sum();
    exp.iter().map(|e| e / sum).collect()
}

/// Index of the first maximum.
pub fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

/// Classifier labels (eq. 9) voted over a memory of `n` (eq. 8).
#[derive(Clone)]
pub struct ClassifierVote {
    classifier: Arc<dyn ContextModel>,
    memory: ContextMemory,
    initial: usize,
    active: usize,
}

impl ClassifierVote {
    /// The rule over `classifier` with a memory of `n` labels, starting (and
    /// restarting) in context `initial`.
    pub fn new(classifier: Arc<dyn ContextModel>, n: usize, initial: usize) -> Result<Self> {
        let memory = ContextMemory::new(n, classifier.num_classes())?;
        Ok(Self {
            classifier,
            memory,
            initial,
            active: initial,
        })
    }
}

/// The classifier's softmax probabilities of `obs` at `temperature` (the
/// logits divided by it; 1 is the classifier as trained), `None` when its
/// logits are not finite.
pub fn class_probabilities(
    classifier: &dyn ContextModel,
    obs: &Tensor,
    temperature: f64,
) -> Result<Option<Vec<f64>>> {
    let logits = classifier
        .logits(obs)?
        .to_dtype(DType::F64)?
        .flatten_all()?
        .to_vec1::<f64>()?;
    if logits.len() != classifier.num_classes() {
        return Err(AgentError::Invalid(format!(
            "classifier returned {} logits for {} classes",
            logits.len(),
            classifier.num_classes()
        )));
    }
    if !logits.iter().all(|l| l.is_finite()) {
        return Ok(None);
    }
    if temperature == 1.0 {
        return Ok(Some(softmax(&logits)));
    }
    let scaled: Vec<f64> = logits.iter().map(|l| l / temperature).collect();
    Ok(Some(softmax(&scaled)))
}

impl ContextInference for ClassifierVote {
    fn infer(&mut self, obs: &Tensor) -> Result<ContextStep> {
        let (mut label, mut probabilities, mut nonfinite) = (None, None, false);
        if let Some(p) = class_probabilities(self.classifier.as_ref(), obs, 1.0)? {
            let l = argmax(&p);
            self.active = self.memory.push(l)?;
            label = Some(l);
            probabilities = Some(p);
        } else {
            nonfinite = true;
        }
        Ok(ContextStep {
            active: self.active,
            label,
            probabilities,
            ratios: self.memory.ratios(),
            nonfinite,
            evidence: None,
        })
    }

    fn reset(&mut self) {
        self.memory.clear();
        self.active = self.initial;
    }

    fn active(&self) -> usize {
        self.active
    }

    fn memory(&self) -> Option<&ContextMemory> {
        Some(&self.memory)
    }

    fn clone_box(&self) -> Box<dyn ContextInference> {
        Box::new(self.clone())
    }
}

/// One context throughout: a bank without a classifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedContext(pub usize);

impl ContextInference for FixedContext {
    fn infer(&mut self, _obs: &Tensor) -> Result<ContextStep> {
        Ok(ContextStep {
            active: self.0,
            label: None,
            probabilities: None,
            ratios: Vec::new(),
            nonfinite: false,
            evidence: None,
        })
    }

    fn reset(&mut self) {}

    fn active(&self) -> usize {
        self.0
    }

    fn clone_box(&self) -> Box<dyn ContextInference> {
        Box::new(*self)
    }
}
