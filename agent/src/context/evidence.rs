//! Context by model evidence: a hidden-Markov filter over the bank's
//! contexts and an `unknown` state, whose likelihood per step is each
//! context's free energy at its own belief under the calibrated noise model,
//! optionally times the (temperature-calibrated) classifier's probability.
//!
//! # The model
//! The context `c_t` is a Markov chain: it stays with probability
//! `1 - hazard` and otherwise jumps to one of the other states uniformly. A
//! frame `o_t` under context `c` at its belief `mu_c` has the Laplace
//! free energy of the thesis (eq. 2 with the sensory term only) under the
//! calibrated pixel noise `s_c^2` of `c`'s decoder (the mean image MSE of
//! its fits to held-out frames of its own world) over the effective pixel
//! count `N / c_max` (the calibrations' inflation `c`: the pixels are
//! correlated, `N` of them are worth `N / c` independent ones; the largest
//! of the bank's, so that every context's likelihood is tempered alike and
//! they compare, and none is more confident than its calibration):
//!
//! `ln p(o_t | c) ~ -F_c = -(N / 2 c_max) (MSE_c(o_t) / s_c^2 + ln(2 pi s_c^2))`
//!
//! The `unknown` state explains a frame as well as a known context would
//! at the largest MSE its fits to its own world reach (the log-normal bound
//! `exp(mean ln MSE + z sd ln MSE)` of its calibration, [`EvidenceConfig::unknown_z`]):
//! a frame every known context fits worse than that is better called
//! unknown. Until some context has explained a frame since the reset, the
//! fits are not used at all and `unknown` cannot win (a belief still
//! converging from the cover fits badly in every world, and that is
//! evidence neither of one world nor of a new one).
//!
//! With a classifier the term `ln p_classifier(c | o_t)` is added for known
//! contexts and `ln (1 / N)` (no information) for `unknown`.
//!
//! The posterior after the step's frame decides the step's context: the
//! switch happens within the step whose frame carries the evidence.

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::uncertainty::{Calibration, FitMse, NoiseModel};

/// The smallest pixel variance a residual noise model takes (`1e-12`: a
/// noiseless fit would otherwise weigh by zero).
pub const MIN_PIXEL_VARIANCE: f64 = 1e-12;

/// Settings of the evidence filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvidenceConfig {
    /// Probability that the context changes between two steps, in `(0, 1)`.
    pub hazard: f64,
    /// Use the decoders' free energies (the model evidence).
    pub evidence: bool,
    /// Use the classifier's probabilities (when the bank has a classifier).
    pub classifier: bool,
    /// Allow the `unknown` state.
    pub unknown: bool,
    /// Where a fit stops explaining a frame: standard deviations of
    /// `ln MSE` above its mean on the calibration fits (> 0).
    pub unknown_z: f64,
}

impl Default for EvidenceConfig {
    /// Hazard 0.01, both likelihood terms, `unknown` at 6 standard
    /// deviations of the fits' log-MSE.
    fn default() -> Self {
        Self {
            hazard: 0.01,
            evidence: true,
            classifier: true,
            unknown: true,
            unknown_z: 6.0,
        }
    }
}

impl EvidenceConfig {
    /// Checks `hazard` in `(0, 1)`, `unknown_z` finite and `> 0`, and at
    /// least one likelihood term.
    pub fn validate(&self) -> Result<()> {
        if !(self.hazard > 0.0 && self.hazard < 1.0) {
            return Err(AgentError::Invalid(format!(
                "context.hazard must be in (0, 1), got {}",
                self.hazard
            )));
        }
        if !(self.unknown_z.is_finite() && self.unknown_z > 0.0) {
            return Err(AgentError::Invalid(format!(
                "context.unknown_z must be finite and > 0, got {}",
                self.unknown_z
            )));
        }
        if !(self.evidence || self.classifier) {
            return Err(AgentError::Invalid(
                "the evidence filter needs the evidence or the classifier term (or both)".into(),
            ));
        }
        Ok(())
    }
}

/// One context's noise model for its evidence (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContextNoise {
    /// The pixel variance `s^2`: the mean MSE of the calibration fits.
    pub pixel_variance: f64,
    /// Effective independent pixels, `N / inflation`.
    pub effective_pixels: f64,
    /// The MSE beyond which a fit does not explain a frame.
    pub unknown_mse: f64,
}

impl ContextNoise {
    /// The noise model of a decoder of `pixels` outputs with calibration
    /// `cal`, `unknown_z` as in [`EvidenceConfig::unknown_z`]. Errors when
    /// the calibration has no fit statistics ([`Calibration::fit_mse`]).
    pub fn from_calibration(
        cal: &Calibration,
        pixels: usize,
        unknown_z: f64,
        context: usize,
    ) -> Result<Self> {
        let f: &FitMse = cal.fit_mse.as_ref().ok_or_else(|| {
            AgentError::Invalid(format!(
                "the evidence context rule needs each decoder's calibration with its fit \
                 statistics (fit_mse); context {context} has none: calibrate it (the \
                 global mode's calibration-<world>.json), or use the classifier vote"
            ))
        })?;
        f.validate()?;
        Ok(Self {
            pixel_variance: f.mean,
            effective_pixels: cal.effective_pixels(pixels),
            unknown_mse: (f.log_mean + unknown_z * f.log_sd).exp().max(f.max),
        })
    }

    /// The noise model that weighs one context's hypotheses against each
    /// other (the global mode's `hypothesis_weights`): the
    /// calibrated one of [`ContextNoise::from_calibration`] when the
    /// calibration has its fit statistics, else the calibration's own noise
    /// model at the step's best fit (a fixed variance, or the residual
    /// `best_mse`), over the same `N / c` effective pixels. `unknown_mse` is
    /// unused there (infinite without fits).
    pub fn for_hypotheses(cal: &Calibration, pixels: usize, best_mse: f64) -> Result<Self> {
        if cal.fit_mse.is_some() {
            return Self::from_calibration(cal, pixels, EvidenceConfig::default().unknown_z, 0);
        }
        let pixel_variance = match cal.noise {
            NoiseModel::Fixed { variance } => variance,
            // A perfect fit (a noiseless model) still weighs by a finite
            // variance.
            NoiseModel::Residual => best_mse.max(MIN_PIXEL_VARIANCE),
        };
        if !pixel_variance.is_finite() {
            return Err(AgentError::Invalid(format!(
                "no finite fit to weigh the hypotheses by (best MSE {best_mse})"
            )));
        }
        Ok(Self {
            pixel_variance,
            effective_pixels: cal.effective_pixels(pixels),
            unknown_mse: f64::INFINITY,
        })
    }

    /// [`ContextNoise::for_hypotheses`] at the best MSE among the fits not
    /// `discarded` and finite: how the global mode, its reports and its
    /// decision costs all weigh one step's hypotheses.
    pub fn for_fits(
        cal: &Calibration,
        pixels: usize,
        mse: &[f64],
        discarded: &[bool],
    ) -> Result<Self> {
        let best = mse
            .iter()
            .zip(discarded)
            .filter(|(m, d)| !**d && m.is_finite())
            .map(|(m, _)| *m)
            .fold(f64::INFINITY, f64::min);
        Self::for_hypotheses(cal, pixels, best)
    }

    /// `ln p(o | c)` of a fit with image MSE `mse` (the module docs'
    /// `-F_c`); `-inf` for a non-finite MSE.
    pub fn log_likelihood(&self, mse: f64) -> f64 {
        if !mse.is_finite() {
            return f64::NEG_INFINITY;
        }
        let s2 = self.pixel_variance;
        -0.5 * self.effective_pixels * (mse / s2 + (std::f64::consts::TAU * s2).ln())
    }
}

/// What one filter step saw and decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvidenceStep {
    /// Posterior over the known contexts (and last `unknown`, when allowed).
    pub posterior: Vec<f64>,
    /// `ln p(o | c)` of each known context's fit (the evidence term).
    pub log_evidence: Vec<f64>,
    /// The image MSE of each known context at its own belief.
    pub mse: Vec<f64>,
    /// The posterior's mode is `unknown`.
    pub unknown: bool,
    /// The most probable known context.
    pub best_known: usize,
}

/// The filter's state (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct EvidenceFilter {
    config: EvidenceConfig,
    noise: Vec<ContextNoise>,
    initial: usize,
    log_posterior: Vec<f64>,
    explained: bool,
}

/// `ln sum_i exp(v_i)`, stably; `-inf` when every `v_i` is.
pub(crate) fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

impl EvidenceFilter {
    /// A filter over `noise.len()` known contexts, starting (and
    /// restarting) in context `initial`. Every context's likelihood is
    /// tempered by the smallest of their effective pixel counts (see the
    /// module docs).
    pub fn new(
        config: EvidenceConfig,
        mut noise: Vec<ContextNoise>,
        initial: usize,
    ) -> Result<Self> {
        config.validate()?;
        if noise.is_empty() || initial >= noise.len() {
            return Err(AgentError::Invalid(format!(
                "the evidence filter needs >= 1 context and initial < {}, got initial {initial}",
                noise.len()
            )));
        }
        let pixels = noise
            .iter()
            .map(|n| n.effective_pixels)
            .fold(f64::INFINITY, f64::min);
        if !(pixels.is_finite() && pixels > 0.0)
            || noise
                .iter()
                .any(|n| !(n.pixel_variance.is_finite() && n.pixel_variance > 0.0))
        {
            return Err(AgentError::Invalid(format!(
                "context noise models need finite, positive variances and pixel counts: {noise:?}"
            )));
        }
        for n in &mut noise {
            n.effective_pixels = pixels;
        }
        let mut f = Self {
            config,
            noise,
            initial,
            log_posterior: Vec::new(),
            explained: false,
        };
        f.reset();
        Ok(f)
    }

    /// Number of states: the known contexts, plus `unknown` when allowed.
    fn states(&self) -> usize {
        self.noise.len() + usize::from(self.config.unknown)
    }

    /// Back to certainty in the initial context; nothing explained yet.
    pub fn reset(&mut self) {
        let mut lp = vec![f64::NEG_INFINITY; self.states()];
        lp[self.initial] = 0.0;
        self.log_posterior = lp;
        self.explained = false;
    }

    /// The settings.
    pub fn config(&self) -> &EvidenceConfig {
        &self.config
    }

    /// The known contexts' noise models.
    pub fn noise(&self) -> &[ContextNoise] {
        &self.noise
    }

    /// The posterior's mode among the known contexts.
    pub fn best_known(&self) -> usize {
        let n = self.noise.len();
        (0..n)
            .max_by(|&a, &b| {
                self.log_posterior[a]
                    .total_cmp(&self.log_posterior[b])
                    .then(b.cmp(&a))
            })
            .unwrap_or(self.initial)
    }

    /// The posterior's mode is `unknown`.
    pub fn is_unknown(&self) -> bool {
        self.config.unknown && {
            let u = self.noise.len();
            let best = self.log_posterior[self.best_known()];
            self.log_posterior[u] > best
        }
    }

    /// One step: the prediction by the hazard, then the frame's likelihood
    /// from `mse` (each known context's image MSE at its own belief; used
    /// when [`EvidenceConfig::evidence`]) and `probabilities` (the
    /// classifier's, used when given and [`EvidenceConfig::classifier`]).
    pub fn update(&mut self, mse: &[f64], probabilities: Option<&[f64]>) -> Result<EvidenceStep> {
        let n = self.noise.len();
        if mse.len() != n {
            return Err(AgentError::Invalid(format!(
                "{} fits for {n} contexts",
                mse.len()
            )));
        }
        let probabilities = probabilities.filter(|_| self.config.classifier);
        if let Some(p) = probabilities
            && p.len() > n
        {
            return Err(AgentError::Invalid(format!(
                "{} classifier probabilities for {n} contexts",
                p.len()
            )));
        }
        let s = self.states();
        // Prediction: stay with 1 - h, else jump uniformly to another state.
        let h = self.config.hazard;
        let (stay, jump) = ((1.0 - h).ln(), (h / (s.max(2) - 1) as f64).ln());
        let predicted: Vec<f64> = if s == 1 {
            vec![0.0]
        } else {
            (0..s)
                .map(|i| {
                    let terms: Vec<f64> = (0..s)
                        .map(|j| self.log_posterior[j] + if i == j { stay } else { jump })
                        .collect();
                    log_sum_exp(&terms)
                })
                .collect()
        };
        let log_evidence: Vec<f64> = self
            .noise
            .iter()
            .zip(mse)
            .map(|(nz, &m)| nz.log_likelihood(m))
            .collect();
        if mse
            .iter()
            .zip(&self.noise)
            .any(|(&m, nz)| m.is_finite() && m <= nz.unknown_mse)
        {
            self.explained = true;
        }
        let mut log_lik = vec![0.0; s];
        // Before any frame is explained (a belief converging from the cover)
        // the fits compare nothing: every world fits badly.
        if self.config.evidence && self.explained {
            log_lik[..n].copy_from_slice(&log_evidence);
        }
        if let Some(p) = probabilities {
            for (c, l) in log_lik.iter_mut().enumerate().take(n) {
                // A class the classifier lacks has no classifier evidence.
                let pc = p.get(c).copied().unwrap_or(1.0 / n as f64);
                *l += pc.max(f64::MIN_POSITIVE).ln();
            }
        }
        if self.config.unknown {
            // Without the fits nothing can be called unexplained.
            log_lik[n] = if self.explained && self.config.evidence {
                let fit = self
                    .noise
                    .iter()
                    .map(|nz| nz.log_likelihood(nz.unknown_mse))
                    .fold(f64::NEG_INFINITY, f64::max);
                let classifier = if probabilities.is_some() {
                    (1.0 / n as f64).ln()
                } else {
                    0.0
                };
                fit + classifier
            } else {
                f64::NEG_INFINITY
            };
        }
        let joint: Vec<f64> = predicted.iter().zip(&log_lik).map(|(a, b)| a + b).collect();
        let z = log_sum_exp(&joint);
        // A frame nothing explains at all (non-finite fits and no unknown
        // state) keeps the previous posterior.
        if z.is_finite() {
            self.log_posterior = joint.iter().map(|j| j - z).collect();
        }
        Ok(self.step_record(log_evidence, mse.to_vec()))
    }

    fn step_record(&self, log_evidence: Vec<f64>, mse: Vec<f64>) -> EvidenceStep {
        EvidenceStep {
            posterior: self.log_posterior.iter().map(|l| l.exp()).collect(),
            log_evidence,
            mse,
            unknown: self.is_unknown(),
            best_known: self.best_known(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise() -> ContextNoise {
        ContextNoise {
            pixel_variance: 1e-3,
            effective_pixels: 50.0,
            unknown_mse: 5e-3,
        }
    }

    fn filter(unknown: bool) -> EvidenceFilter {
        let config = EvidenceConfig {
            unknown,
            ..EvidenceConfig::default()
        };
        EvidenceFilter::new(config, vec![noise(); 3], 0).unwrap()
    }

    #[test]
    fn one_frame_of_another_world_switches_within_the_step() {
        let mut f = filter(true);
        let s = f.update(&[1e-3, 9e-3, 9e-3], None).unwrap();
        assert_eq!((s.best_known, s.unknown), (0, false));
        let s = f.update(&[9e-3, 1.1e-3, 9e-3], None).unwrap();
        assert_eq!((s.best_known, s.unknown), (1, false));
        assert!(s.posterior[1] > 0.99, "{:?}", s.posterior);
        // A one-step visit back and forth.
        let s = f.update(&[1e-3, 9e-3, 9e-3], None).unwrap();
        assert_eq!(s.best_known, 0);
    }

    #[test]
    fn close_fits_do_not_switch_against_the_hazard() {
        // Context 1 fits marginally better (0.5 nats a frame): the hazard
        // keeps context 0 for a few frames.
        let mut f = filter(true);
        for _ in 0..5 {
            let s = f.update(&[1.02e-3, 1.0e-3, 9e-3], None).unwrap();
            assert_eq!(s.best_known, 0, "{:?}", s.posterior);
        }
    }

    #[test]
    fn unknown_needs_an_explained_frame_and_recovers() {
        let mut f = filter(true);
        // Converging from the cover: nothing fits yet, but it is not unknown,
        // and the least bad fit is no reason to switch.
        let s = f.update(&[2e-2, 1e-2, 2e-2], None).unwrap();
        assert_eq!((s.best_known, s.unknown), (0, false));
        f.update(&[1e-3, 9e-3, 9e-3], None).unwrap();
        let s = f.update(&[2e-2, 2e-2, 2e-2], None).unwrap();
        assert!(s.unknown, "{:?}", s.posterior);
        let s = f.update(&[1e-3, 9e-3, 9e-3], None).unwrap();
        assert!(!s.unknown);
        assert_eq!(s.best_known, 0);
        // Without the unknown state the least bad context wins.
        let mut f = filter(false);
        f.update(&[1e-3, 9e-3, 9e-3], None).unwrap();
        let s = f.update(&[2e-2, 1.5e-2, 2e-2], None).unwrap();
        assert_eq!((s.best_known, s.unknown, s.posterior.len()), (1, false, 3));
    }

    #[test]
    fn the_classifier_term_decides_between_equal_fits() {
        let mut f = filter(true);
        let s = f
            .update(&[1e-3, 1e-3, 1e-3], Some(&[0.001, 0.998, 0.001]))
            .unwrap();
        assert_eq!(s.best_known, 1);
        let config = EvidenceConfig {
            classifier: false,
            ..EvidenceConfig::default()
        };
        let mut f = EvidenceFilter::new(config, vec![noise(); 3], 0).unwrap();
        let s = f
            .update(&[1e-3, 1e-3, 1e-3], Some(&[0.001, 0.998, 0.001]))
            .unwrap();
        assert_eq!(s.best_known, 0);
    }

    #[test]
    fn bad_settings_and_inputs_are_errors() {
        for hazard in [0.0, 1.0, -0.1, f64::NAN] {
            let c = EvidenceConfig {
                hazard,
                ..EvidenceConfig::default()
            };
            assert!(c.validate().is_err(), "{hazard}");
        }
        let c = EvidenceConfig {
            evidence: false,
            classifier: false,
            ..EvidenceConfig::default()
        };
        assert!(c.validate().is_err());
        assert!(EvidenceFilter::new(EvidenceConfig::default(), vec![noise()], 1).is_err());
        assert!(EvidenceFilter::new(EvidenceConfig::default(), vec![], 0).is_err());
        let mut f = filter(true);
        assert!(f.update(&[1e-3], None).is_err());
        assert!(f.update(&[1e-3; 3], Some(&[0.25; 4])).is_err());
        // A non-finite fit is no evidence for its context.
        let s = f.update(&[f64::NAN, 1e-3, 9e-3], None).unwrap();
        assert_eq!(s.best_known, 1);
        let cal = Calibration::default();
        let e = ContextNoise::from_calibration(&cal, 100, 6.0, 2).unwrap_err();
        assert!(e.to_string().contains("context 2"), "{e}");
    }
}
