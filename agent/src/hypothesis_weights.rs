//! The global mode's posterior over its `K` hypotheses (beyond the thesis):
//! each hypothesis `k` is a candidate explanation of the frame, and its
//! weight is its likelihood under the calibrated noise model, normalised,
//!
//! `w_k = exp(-F_k) / sum_j exp(-F_j)`,  `-F_k = ln p(o | mu_k)`
//!
//! with `ln p(o | mu_k)` exactly the context evidence of
//! [`ContextNoise::log_likelihood`] (thesis eq. 2, the sensory term, over
//! `N / c` effective pixels of variance `s^2`): the evidence filter weighs
//! contexts by it, these weights weigh one context's hypotheses. By default
//! the weights are of the current frame alone (a uniform prior over the
//! hypotheses: the cover and the resampling place them); a discarded
//! (non-finite) hypothesis weighs 0. Their entropy `H = -sum w ln w` (nats)
//! is what the expected-free-energy policy (`policy::ExpectedFreeEnergy`) plans to
//! reduce.
//!
//! [`HypothesisFilter`] makes them a filter over steps instead: the prior
//! of hypothesis `k` at its pose now `x_k` is the motion model's density
//! there, a Gaussian about each last pose moved by the commanded move
//! (`m_j`, stopped at the area's edge) weighted by the last weights raised
//! to a memory `alpha`, shared among the hypotheses that sit at `x_k`, and
//! mixed with a uniform share `epsilon` (the robot may be elsewhere than any
//! hypothesis says: the kidnap term of a robust filter),
//!
//! `pi_k = (1 - epsilon) (sum_j w_j^alpha N(x_k; m_j, s_m^2)) / n_k / Z + epsilon / K`,
//!
//! `n_k = sum_i exp(-|x_k - x_i|^2 / 2 s_m^2)` the hypotheses near `x_k`
//! (a mode's prior does not grow with the hypotheses in it, and one merged
//! or resampled away hands its mass to those nearby). A frame alone cannot
//! tell two aliased poses apart, but a move can: where the area's edge
//! stops the robot, the copy's hypothesis moved on, and to explain the next
//! frame it must jump back. Per frame that jump is invisible (the re-fit
//! explains the frame as well as the truth does); the motion model sees it.
//! `alpha < 1` keeps the decoder's small per-frame bias between copies from
//! compounding into false certainty (the log-odds it builds stay within `1
//! / (1 - alpha)` times one frame's).

use serde::{Deserialize, Serialize};

use crate::context::{ContextNoise, log_sum_exp};
use crate::error::{AgentError, Result};
use crate::pose::PoseSpace;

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
        Self::with_prior(noise, mse, discarded, None)
    }

    /// The weights under a prior `ln pi_k` (`None`: uniform), e.g.
    /// [`HypothesisFilter::log_prior`]: `w_k ∝ pi_k p(o | mu_k)`.
    pub fn with_prior(
        noise: ContextNoise,
        mse: &[f64],
        discarded: &[bool],
        log_prior: Option<&[f64]>,
    ) -> Result<Self> {
        if let Some(p) = log_prior.filter(|p| p.len() != mse.len()) {
            return Err(AgentError::Invalid(format!(
                "a prior of {} values for {} hypotheses",
                p.len(),
                mse.len()
            )));
        }
        let log_l: Vec<f64> = mse
            .iter()
            .zip(discarded)
            .enumerate()
            .map(|(k, (&m, &d))| {
                if d {
                    f64::NEG_INFINITY
                } else {
                    noise.log_likelihood(m) + log_prior.map_or(0.0, |p| p[k])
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

/// The hypotheses' weights as a filter over steps (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HypothesisFilter {
    /// `alpha` in `[0, 1]`: the exponent of the last weights in the prior (0:
    /// the last frame is forgotten, only the motion model carries over; 1:
    /// a Bayes filter).
    pub memory: f64,
    /// `s_m`, metres: the sd of the motion model's Gaussian in position about
    /// each moved pose (> 0).
    pub motion_sd_m: f64,
    /// The same for the heading, radians (> 0; 3-DoF poses only).
    pub motion_sd_rad: f64,
    /// `epsilon` in `(0, 1)`: the uniform share of the prior; a hypothesis
    /// far from every moved pose (a fresh cover point, say) has only it.
    pub uniform_share: f64,
}

impl Default for HypothesisFilter {
    /// Memory 0.5, re-fits of 0.15 m and 0.1 rad sd, a uniform share of
    /// 1%.
    fn default() -> Self {
        Self {
            memory: 0.5,
            motion_sd_m: 0.15,
            motion_sd_rad: 0.1,
            uniform_share: 0.01,
        }
    }
}

impl HypothesisFilter {
    /// Checks every parameter finite and in its range.
    pub fn validate(&self) -> Result<()> {
        let checks = [
            ("memory", self.memory, (0.0..=1.0).contains(&self.memory)),
            ("motion_sd_m", self.motion_sd_m, self.motion_sd_m > 0.0),
            (
                "motion_sd_rad",
                self.motion_sd_rad,
                self.motion_sd_rad > 0.0,
            ),
            (
                "uniform_share",
                self.uniform_share,
                self.uniform_share > 0.0 && self.uniform_share < 1.0,
            ),
        ];
        for (name, v, ok) in checks {
            if !(v.is_finite() && ok) {
                return Err(AgentError::Invalid(format!(
                    "hypothesis_filter.{name} out of range: {v}"
                )));
            }
        }
        Ok(())
    }

    /// The log prior `ln pi_k` of each hypothesis at its pose now
    /// (`now_m`, metres and radians) from the last weights `last` and the
    /// last poses moved by the commanded move (`moved_m`, same order as
    /// `last`; stopped at the area's edge): the motion model's density at
    /// the pose, a Gaussian of sds `motion_sd_m` / `motion_sd_rad` about
    /// each moved pose weighted by `w_j^alpha` (normalised), shared among
    /// the hypotheses that sit there now (divided by their kernel count:
    /// a mode's prior mass does not grow with the hypotheses in it, and a
    /// hypothesis merged or resampled away hands its mass to those nearby).
    pub fn log_prior<const D: usize>(
        &self,
        last: &[f64],
        moved_m: &[[f64; D]],
        now_m: &[[f64; D]],
    ) -> Vec<f64> {
        let q = |a: &[f64; D], b: &[f64; D]| {
            let d = PoseSpace::<D>::difference(*a, *b);
            let mut v = 0.5 * (d[0].hypot(d[1]) / self.motion_sd_m).powi(2);
            if D == 3 {
                v += 0.5 * (d[2] / self.motion_sd_rad).powi(2);
            }
            v
        };
        let tempered: Vec<f64> = last
            .iter()
            .map(|&w| {
                if w > 0.0 {
                    self.memory * w.ln()
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect();
        let z = log_sum_exp(&tempered);
        let carried: Vec<f64> = now_m
            .iter()
            .map(|x| {
                if !z.is_finite() {
                    return f64::NEG_INFINITY;
                }
                let density: Vec<f64> = moved_m
                    .iter()
                    .zip(&tempered)
                    .map(|(m, t)| t - z - q(x, m))
                    .collect();
                let crowd: Vec<f64> = now_m.iter().map(|y| -q(x, y)).collect();
                log_sum_exp(&density) - log_sum_exp(&crowd)
            })
            .collect();
        let zc = log_sum_exp(&carried);
        let uniform = (self.uniform_share / now_m.len() as f64).ln();
        carried
            .iter()
            .map(|&c| {
                if zc.is_finite() && c.is_finite() {
                    let a = (1.0 - self.uniform_share).ln() + c - zc;
                    // ln(e^a + e^u), stably.
                    a.max(uniform) + (-(a - uniform).abs()).exp().ln_1p()
                } else {
                    uniform
                }
            })
            .collect()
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
        // A prior of the wrong length is an error, not a panic.
        let e = HypothesisWeights::with_prior(noise(), &[0.01; 2], &[false; 2], Some(&[0.0]));
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("a prior of 1 values for 2")
        );
    }

    #[test]
    fn the_filter_carries_the_last_weights_and_refutes_a_jump() {
        let f = HypothesisFilter::default();
        // Two aliased hypotheses 4 m apart that stayed where the move put
        // them keep their (tempered) prior; a third one far from both has
        // only the uniform share.
        let moved = [[0.0, 0.0], [4.0, 0.0], [9.0, 9.0]];
        let p = f.log_prior(
            &[0.5, 0.5, 0.0],
            &moved,
            &[[0.01, 0.0], [4.0, 0.0], [-3.0, 1.0]],
        );
        assert!((p[0] - p[1]).abs() < 0.01, "{p:?}");
        assert!((p[2].exp() - f.uniform_share / 3.0).abs() < 1e-12, "{p:?}");
        assert!((p.iter().map(|v| v.exp()).sum::<f64>() - 1.0).abs() < 1e-12);
        // Both fit the frame equally, but the copy had to jump 0.5 m back to
        // explain it (the edge stopped the robot, not the copy): it loses
        // nearly all its weight.
        let p = f.log_prior(
            &[0.5, 0.5],
            &[[0.0, 0.0], [4.0, 0.0]],
            &[[0.0, 0.0], [3.5, 0.0]],
        );
        let w = HypothesisWeights::with_prior(noise(), &[0.01; 2], &[false; 2], Some(&p)).unwrap();
        assert!(w.weights[0] > 0.99, "{:?}", w.weights);
        // A hypothesis merged away hands its mass to the one beside it, and
        // two hypotheses at one place share one mode's prior (memory 1: the
        // last weights as they are).
        let bayes = HypothesisFilter { memory: 1.0, ..f };
        let moved = [[0.0, 0.0], [0.02, 0.0], [4.0, 0.0]];
        let p = bayes.log_prior(
            &[0.25, 0.25, 0.5],
            &moved,
            &[[0.0, 0.0], [20.0, 20.0], [4.0, 0.0]],
        );
        assert!((p[0] - p[2]).abs() < 0.02, "{p:?}");
        let p = f.log_prior(
            &[0.5, 0.5],
            &[[0.0, 0.0], [4.0, 0.0]],
            &[[0.0, 0.0], [4.0, 0.0], [4.0, 0.0]],
        );
        assert!((p[0].exp() - p[1].exp() - p[2].exp()).abs() < 0.01, "{p:?}");
        // The memory bounds how far equal frames push the odds: with alpha =
        // 0.5 a per-frame ratio of 0.6 / 0.4 settles at odds near 2.25, not
        // 1.5^t.
        let at = [[0.0, 0.0], [4.0, 0.0]];
        let mut last = vec![0.5, 0.5];
        for _ in 0..50 {
            let p = f.log_prior(&last, &at, &at);
            let l = [0.6f64.ln() + p[0], 0.4f64.ln() + p[1]];
            let z = log_sum_exp(&l);
            last = l.iter().map(|v| (v - z).exp()).collect();
        }
        assert!((last[0] / last[1] - 2.25).abs() < 0.1, "{last:?}");
        // A heading jump counts too.
        let p = f.log_prior(
            &[0.5, 0.5],
            &[[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]],
            &[[0.0, 0.0, 0.0], [4.0, 0.0, 0.5]],
        );
        assert!((p[1].exp() - f.uniform_share / 2.0).abs() < 1e-4, "{p:?}");
        // Out-of-range parameters are named.
        let bad = HypothesisFilter { memory: 1.5, ..f };
        assert!(bad.validate().unwrap_err().to_string().contains("memory"));
        let bad = HypothesisFilter {
            uniform_share: 0.0,
            ..f
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("uniform_share")
        );
        let bad = HypothesisFilter {
            motion_sd_m: f64::NAN,
            ..f
        };
        assert!(bad.validate().is_err());
    }
}
