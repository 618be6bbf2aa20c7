//! Laplace posterior covariance of the belief with a calibrated noise model,
//! its 95% ellipse, and the calibration routine.
//!
//! # Covariance
//! The Laplace approximation (thesis ref. \[7\], the `q(x)` of eq. 2) is a
//! Gaussian around the mode `mu` with precision the Hessian of `-ln p(o, mu)`.
//! With pixel noise of variance `s^2` and the Gauss-Newton Hessian
//! ([`crate::free_energy::gauss_newton_curvature`]),
//!
//! ```text
//! Cov(mu) = c * s^2 * (J^T J)^-1          (normalised units)
//! ```
//!
//! The thesis' `Sigma_o` is a gain (5000 for images in `[0, 1]`), not a
//! noise variance, so `s^2` comes from the [`NoiseModel`]: the residual
//! `|o - g(mu)|^2 / (N - 2)` at the mode, or a fixed value. With `c = 1`
//! this is the textbook estimate, which assumes the `N` pixel errors are
//! independent. They are not: the residual of a trained decoder is
//! systematic and correlated across neighbouring pixels, and the naive
//! covariance is about 20x over-confident (docs/thesis.md, 'Method'). The
//! inflation `c` is calibrated on held-out poses ([`calibrate`],
//! [`fit_inflation`]) so that the 95% ellipse covers the truth in 95% of them; `N / c` is then the
//! effective number of independent pixels. It is validated by the coverage
//! on other held-out poses ([`coverage`]).
//!
//! Metric covariances scale by the area's extent: `Cov_m = S Cov S`,
//! `S = diag(x extent, y extent)`.

use std::path::Path;

use aifnav_env::Area;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::gauss_newton::{Linearisation, LmParams, refine};
use crate::observation::Observation;
use aifnav_nn::models::GenerativeModel;

/// A 2x2 matrix, row-major.
pub type Mat2 = [[f64; 2]; 2];

/// Where the pixel noise variance `s^2` comes from.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum NoiseModel {
    /// `s^2 = |o - g(mu)|^2 / (N - 2)` at the mode (adapts to the frame).
    #[default]
    Residual,
    /// A known per-pixel variance.
    Fixed {
        /// `s^2`.
        variance: f64,
    },
}

/// The noise model of one decoder: `Cov = inflation * s^2 * (J^T J)^-1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Calibration {
    /// Source of `s^2`.
    pub noise: NoiseModel,
    /// The inflation `c` (1 = pixels independent).
    pub inflation: f64,
    /// Held-out poses it was fitted on (0 = not calibrated).
    pub samples: usize,
    /// The confidence it was fitted for (e.g. 0.95).
    pub confidence: f64,
    /// Coverage of the naive (`c = 1`) ellipse on the calibration poses.
    pub naive_coverage: Option<f64>,
    /// Coverage of the calibrated ellipse on the calibration poses.
    pub coverage: Option<f64>,
}

impl Default for Calibration {
    /// Uncalibrated: residual noise, `c = 1`.
    fn default() -> Self {
        Self {
            noise: NoiseModel::Residual,
            inflation: 1.0,
            samples: 0,
            confidence: 0.95,
            naive_coverage: None,
            coverage: None,
        }
    }
}

impl Calibration {
    /// Checks `inflation` (and a fixed variance) finite and `> 0` and
    /// `confidence` in `(0, 1)`.
    pub fn validate(&self) -> Result<()> {
        if !(self.inflation.is_finite() && self.inflation > 0.0) {
            return Err(AgentError::Invalid(format!(
                "calibration.inflation must be finite and > 0, got {}",
                self.inflation
            )));
        }
        if let NoiseModel::Fixed { variance } = self.noise
            && !(variance.is_finite() && variance > 0.0)
        {
            return Err(AgentError::Invalid(format!(
                "a fixed noise variance must be finite and > 0, got {variance}"
            )));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(AgentError::Invalid(format!(
                "calibration.confidence must be in (0, 1), got {}",
                self.confidence
            )));
        }
        Ok(())
    }

    /// `s^2` for a fit over `n` pixels.
    pub fn pixel_variance(&self, lin: &Linearisation, n: usize) -> f64 {
        match self.noise {
            NoiseModel::Residual => lin.sq_error / (n.saturating_sub(2).max(1)) as f64,
            NoiseModel::Fixed { variance } => variance,
        }
    }

    /// The naive (`c = 1`) covariance, normalised; `None` when `J^T J` is
    /// singular or the fit is not finite.
    pub fn naive_covariance(&self, lin: &Linearisation, n: usize) -> Option<Mat2> {
        let inv = inverse(lin.jtj)?;
        let s2 = self.pixel_variance(lin, n);
        s2.is_finite().then(|| scale(inv, s2))
    }

    /// The calibrated covariance `c s^2 (J^T J)^-1`, normalised.
    pub fn covariance(&self, lin: &Linearisation, n: usize) -> Option<Mat2> {
        self.naive_covariance(lin, n)
            .map(|c| scale(c, self.inflation))
    }

    /// `N / c`: how many independent pixels the `n` correlated ones are
    /// worth.
    pub fn effective_pixels(&self, n: usize) -> f64 {
        n as f64 / self.inflation
    }

    /// Writes the calibration as JSON (e.g. beside a decoder checkpoint).
    pub fn save(&self, path: &Path) -> Result<()> {
        let json = serde_json::to_string_pretty(self).map_err(|e| AgentError::file(path, e))?;
        std::fs::write(path, json).map_err(|e| AgentError::file(path, e))
    }

    /// Reads a calibration written by [`Calibration::save`] and validates it.
    pub fn load(path: &Path) -> Result<Self> {
        let s = std::fs::read_to_string(path).map_err(|e| AgentError::file(path, e))?;
        let c: Self = serde_json::from_str(&s).map_err(|e| AgentError::file(path, e))?;
        c.validate().map_err(|e| AgentError::file(path, e))?;
        Ok(c)
    }
}

/// The inverse of a symmetric positive-definite 2x2 matrix; `None` otherwise.
pub fn inverse(m: Mat2) -> Option<Mat2> {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    (det.is_finite() && det > 0.0 && m[0][0] > 0.0).then(|| {
        [
            [m[1][1] / det, -m[0][1] / det],
            [-m[1][0] / det, m[0][0] / det],
        ]
    })
}

fn scale(m: Mat2, s: f64) -> Mat2 {
    [[m[0][0] * s, m[0][1] * s], [m[1][0] * s, m[1][1] * s]]
}

/// A normalised covariance in metres^2 on `area`.
pub fn to_metres(cov: Mat2, area: &Area) -> Mat2 {
    let (w, h) = area.extent();
    let s = [w, h];
    [
        [cov[0][0] * s[0] * s[0], cov[0][1] * s[0] * s[1]],
        [cov[1][0] * s[1] * s[0], cov[1][1] * s[1] * s[1]],
    ]
}

/// The `p` quantile of the chi-square distribution with 2 degrees of
/// freedom, `-2 ln(1 - p)` (5.991 for 0.95).
pub fn chi2_2_quantile(p: f64) -> f64 {
    -2.0 * (1.0 - p).ln()
}

/// `e^T Cov^-1 e`; `None` when `cov` is not positive definite.
pub fn mahalanobis2(e: [f64; 2], cov: Mat2) -> Option<f64> {
    let inv = inverse(cov)?;
    Some(
        e[0] * (inv[0][0] * e[0] + inv[0][1] * e[1]) + e[1] * (inv[1][0] * e[0] + inv[1][1] * e[1]),
    )
}

/// A confidence ellipse `{x : (x - c)^T Cov^-1 (x - c) <= chi2_2(p)}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ellipse {
    /// Centre, metres.
    pub center_m: [f64; 2],
    /// Semi-axis along the major direction, metres.
    pub semi_major_m: f64,
    /// Semi-axis along the minor direction, metres.
    pub semi_minor_m: f64,
    /// Angle of the major axis from world +x, radians in `(-pi/2, pi/2]`.
    pub angle_rad: f64,
    /// The probability `p` it holds under the Gaussian.
    pub confidence: f64,
}

/// The `confidence` ellipse of `N(center_m, cov_m)` (metres); `None` when
/// `cov_m` is not a finite positive semi-definite matrix.
pub fn ellipse(center_m: [f64; 2], cov_m: Mat2, confidence: f64) -> Option<Ellipse> {
    let (a, b, d) = (cov_m[0][0], 0.5 * (cov_m[0][1] + cov_m[1][0]), cov_m[1][1]);
    if !(a.is_finite() && b.is_finite() && d.is_finite()) {
        return None;
    }
    // Eigenvalues of [[a, b], [b, d]].
    let mean = 0.5 * (a + d);
    let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let (l1, l2) = (mean + r, mean - r);
    if l2 < -1e-12 * l1.abs().max(f64::MIN_POSITIVE) {
        return None;
    }
    let k = chi2_2_quantile(confidence);
    Some(Ellipse {
        center_m,
        semi_major_m: (k * l1).sqrt(),
        semi_minor_m: (k * l2.max(0.0)).sqrt(),
        angle_rad: 0.5 * (2.0 * b).atan2(a - d),
        confidence,
    })
}

/// One held-out pose: the estimate's error and its naive covariance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSample {
    /// `estimate - truth`, metres.
    pub error_m: [f64; 2],
    /// The naive (`c = 1`) covariance of the estimate, metres^2.
    pub naive_covariance_m: Mat2,
}

impl CalibrationSample {
    /// `e^T Cov_naive^-1 e`; `None` for a singular covariance.
    pub fn mahalanobis2(&self) -> Option<f64> {
        mahalanobis2(self.error_m, self.naive_covariance_m)
    }
}

/// The smallest inflation `c` whose `confidence` ellipse covers the truth in
/// at least a `confidence` share of `samples`: the nearest-rank
/// `confidence` quantile of the naive squared Mahalanobis distances over
/// `chi2_2(confidence)`. Samples with a singular covariance count as not
/// covered (they are the infinite end of the quantile).
pub fn fit_inflation(samples: &[CalibrationSample], confidence: f64) -> Result<f64> {
    if samples.is_empty() || !(confidence > 0.0 && confidence < 1.0) {
        return Err(AgentError::Invalid(format!(
            "fit_inflation needs samples and confidence in (0, 1), got {} and {confidence}",
            samples.len()
        )));
    }
    let mut d2: Vec<f64> = samples
        .iter()
        .map(|s| s.mahalanobis2().unwrap_or(f64::INFINITY))
        .collect();
    d2.sort_by(f64::total_cmp);
    let rank = ((confidence * d2.len() as f64).ceil() as usize).clamp(1, d2.len());
    let q = d2[rank - 1];
    if !q.is_finite() {
        return Err(AgentError::Invalid(
            "too many held-out poses have a singular covariance".into(),
        ));
    }
    // A perfect fit (q = 0) still needs a positive inflation.
    Ok((q / chi2_2_quantile(confidence)).max(f64::MIN_POSITIVE))
}

/// Share of `samples` whose truth lies inside the `confidence` ellipse of
/// the covariance `inflation * naive`.
pub fn coverage(samples: &[CalibrationSample], inflation: f64, confidence: f64) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    let k = chi2_2_quantile(confidence) * inflation;
    let inside = samples
        .iter()
        .filter(|s| s.mahalanobis2().is_some_and(|d| d <= k))
        .count();
    inside as f64 / samples.len() as f64
}

/// Settings of [`calibrate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Source of `s^2` of the calibrated model.
    pub noise: NoiseModel,
    /// The confidence to fit (0.95).
    pub confidence: f64,
    /// LM parameters of the refinement.
    pub lm: LmParams,
    /// LM steps from the true pose to the estimate.
    pub steps: usize,
    /// Poses per decoder batch.
    pub batch: usize,
}

impl Default for CalibrationConfig {
    /// Residual noise, 95%, default LM, 15 steps, batches of 32.
    fn default() -> Self {
        Self {
            noise: NoiseModel::Residual,
            confidence: 0.95,
            lm: LmParams::default(),
            steps: 15,
            batch: 32,
        }
    }
}

/// The calibration samples of held-out frames: for each observation (a
/// rendered frame or tensor) and its true position (metres), the estimate
/// is the local optimum LM reaches from the true pose (the optimum a
/// successful global localization converges to, without paying for the
/// global search) and its naive covariance under `config.noise`. Batched:
/// one decoder call per LM step on `config.batch` poses.
pub fn calibration_samples(
    model: &dyn GenerativeModel,
    area: &Area,
    observations: &[Observation<'_>],
    truth_m: &[[f64; 2]],
    config: &CalibrationConfig,
) -> Result<Vec<CalibrationSample>> {
    if observations.len() != truth_m.len() || observations.is_empty() || config.batch == 0 {
        return Err(AgentError::Invalid(format!(
            "calibration needs as many true poses ({}) as observations ({}), at least one, \
             and batch >= 1",
            truth_m.len(),
            observations.len()
        )));
    }
    let noise = Calibration {
        noise: config.noise,
        ..Calibration::default()
    };
    noise.validate()?;
    let n: usize = model.image_shape().iter().product();
    let mut out = Vec::with_capacity(observations.len());
    for (obs, truth) in observations
        .chunks(config.batch)
        .zip(truth_m.chunks(config.batch))
    {
        let rows = obs
            .iter()
            .map(Observation::to_tensor)
            .collect::<Result<Vec<_>>>()?;
        let batch = Tensor::cat(&rows, 0)?;
        let start: Vec<[f64; 2]> = truth.iter().map(|t| area.normalize(t[0], t[1])).collect();
        let (_, lm) = refine(model, &start, &batch, &config.lm, config.steps)?;
        for (h, t) in truth.iter().enumerate() {
            let (x, y) = area.denormalize(lm.beliefs()[h][0], lm.beliefs()[h][1]);
            let cov = noise
                .naive_covariance(&lm.linearisations()[h], n)
                .map(|c| to_metres(c, area))
                .unwrap_or([[f64::NAN; 2]; 2]);
            out.push(CalibrationSample {
                error_m: [x - t[0], y - t[1]],
                naive_covariance_m: cov,
            });
        }
    }
    Ok(out)
}

/// Calibrates the noise model of `model` on held-out frames with known
/// poses (see [`calibration_samples`] and [`fit_inflation`]). Validate the
/// result by [`coverage`] on other held-out frames.
pub fn calibrate(
    model: &dyn GenerativeModel,
    area: &Area,
    observations: &[Observation<'_>],
    truth_m: &[[f64; 2]],
    config: &CalibrationConfig,
) -> Result<Calibration> {
    let samples = calibration_samples(model, area, observations, truth_m, config)?;
    let inflation = fit_inflation(&samples, config.confidence)?;
    Ok(Calibration {
        noise: config.noise,
        inflation,
        samples: samples.len(),
        confidence: config.confidence,
        naive_coverage: Some(coverage(&samples, 1.0, config.confidence)),
        coverage: Some(coverage(&samples, inflation, config.confidence)),
    })
}
