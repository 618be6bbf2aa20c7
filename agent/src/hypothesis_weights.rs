//! The global mode's posterior over its `K` hypotheses (beyond the thesis):
//! each hypothesis `k` is a candidate explanation of the frame, and its
//! weight is its likelihood under the calibrated noise model, normalised,
//!
//! `w_k = exp(-F_k) / sum_j exp(-F_j)`,  `-F_k = ln p(o | mu_k)`
//!
//! with `ln p(o | mu_k)` exactly the context evidence of
//! [`ContextNoise::log_likelihood`] (thesis eq. 2, the sensory term, over
//! `N / c` effective pixels of variance `s^2`): the evidence filter weighs
//! contexts by it, these weights weigh one context's hypotheses. The weights
//! are of the current frame alone (a uniform prior over the hypotheses: the
//! cover and the resampling, not a filter, place them); a discarded
//! (non-finite) hypothesis weighs 0. Their entropy `H = -sum w ln w` (nats)
//! is what the expected-free-energy policy (`policy::ExpectedFreeEnergy`) plans to
//! reduce.

use crate::context::{ContextNoise, log_sum_exp};
use crate::error::{AgentError, Result};

/// The hypotheses' weights and the noise model behind them (see the module
/// docs).
#[derive(Debug, Clone, PartialEq)]
pub struct HypothesisWeights {
    /// The noise model the weights (and the policy's predictions) use.
    pub noise: ContextNoise,
    /// `w_k`, summing to 1.
    pub weights: Vec<f64>,
    /// `-sum w ln w`, nats.
    pub entropy: f64,
}

impl HypothesisWeights {
    /// The weights of hypotheses with image MSEs `mse` (`discarded[k]`:
    /// weight 0). Errors when no hypothesis has a finite fit.
    pub fn new(noise: ContextNoise, mse: &[f64], discarded: &[bool]) -> Result<Self> {
        let log_l: Vec<f64> = mse
            .iter()
            .zip(discarded)
            .map(|(&m, &d)| {
                if d {
                    f64::NEG_INFINITY
                } else {
                    noise.log_likelihood(m)
                }
            })
            .collect();
        let z = log_sum_exp(&log_l);
        if !z.is_finite() {
            return Err(AgentError::Invalid(
                "no hypothesis has a finite fit to weigh it by".into(),
            ));
        }
        let weights: Vec<f64> = log_l.iter().map(|l| (l - z).exp()).collect();
        Ok(Self {
            noise,
            entropy: entropy(&weights),
            weights,
        })
    }
}

/// `-sum w ln w` of normalised weights, nats (`0 ln 0 = 0`).
pub fn entropy(w: &[f64]) -> f64 {
    -w.iter()
        .filter(|&&v| v > 0.0)
        .map(|&v| v * v.ln())
        .sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise() -> ContextNoise {
        ContextNoise {
            pixel_variance: 0.01,
            effective_pixels: 100.0,
            unknown_mse: f64::INFINITY,
        }
    }

    #[test]
    fn equal_fits_share_the_weight_and_a_worse_fit_loses_it() {
        let w = HypothesisWeights::new(noise(), &[0.01, 0.01, 0.5], &[false; 3]).unwrap();
        assert!((w.weights[0] - 0.5).abs() < 1e-12 && w.weights[2] < 1e-100);
        assert!((w.entropy - 2f64.ln()).abs() < 1e-9);
        // The ratio of two weights is the ratio of their likelihoods.
        let w = HypothesisWeights::new(noise(), &[0.010, 0.011], &[false; 2]).unwrap();
        let expected = noise().log_likelihood(0.010) - noise().log_likelihood(0.011);
        assert!(((w.weights[0] / w.weights[1]).ln() - expected).abs() < 1e-9);
        // A discarded hypothesis weighs nothing; none finite is an error.
        let w = HypothesisWeights::new(noise(), &[0.01, 0.01], &[false, true]).unwrap();
        assert_eq!(w.weights, vec![1.0, 0.0]);
        assert_eq!(w.entropy, 0.0);
        assert!(HypothesisWeights::new(noise(), &[f64::NAN], &[false]).is_err());
    }
}
