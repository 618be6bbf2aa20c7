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
//! `|o - g(mu)|^2 / (N - D)` at the mode (`D` pose coordinates fitted), or
//! a fixed value. With `c = 1` this is the textbook estimate, which assumes
//! the `N` pixel errors are independent. They are not: the residual of a
//! trained decoder is systematic and correlated across neighbouring pixels,
//! and the naive covariance is about 20x over-confident (docs/thesis.md,
//! 'Method'). The inflation `c` is calibrated on held-out poses
//! ([`calibrate`], [`fit_inflation`]) so that the 95% ellipse covers the
//! truth in 95% of them; `N / c` is then the effective number of
//! independent pixels. It is validated by the coverage on other held-out
//! poses ([`coverage`]).
//!
//! Metric covariances scale by the area's extent: `Cov_m = S Cov S`,
//! `S = diag(x extent, y extent)` (and 1 for a heading, already radians).
//!
//! # Pose dimension
//! Covariances are `D x D` for a pose of `D` coordinates ([`crate::pose`]):
//! the confidence region of the whole pose uses the chi-square quantile of
//! `D` degrees of freedom ([`chi2_quantile`]), the [`Ellipse`] is that of
//! the position block. For `D = 2` every formula is the closed-form 2x2 one
//! (operation for operation); other sizes invert by Cholesky.

use std::path::Path;

use aifnav_env::Area;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::gauss_newton::{Linearisation, LmParams, refine};
use crate::observation::ObservedImage;
use crate::pose::{PoseSpace, linalg, serde_arrays};
use aifnav_nn::models::GenerativeModel;

pub mod chi_square;

pub use crate::pose::linalg::Mat;

/// A 2x2 matrix, row-major: [`Mat`] of a 2-D pose.
pub type Mat2 = Mat<2>;

/// Where the pixel noise variance `s^2` comes from.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum NoiseModel {
    /// `s^2 = |o - g(mu)|^2 / (N - D)` at the mode (adapts to the frame).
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
    /// How well the decoder fits its own world's frames (the image MSE at
    /// the calibration fits): the noise model of the context evidence (the
    /// evidence filter of the agent's context inference); absent in
    /// calibrations written before it existed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit_mse: Option<FitMse>,
}

/// The image MSE `|o - g(mu*)|^2 / N` of a decoder's fits `mu*` to held-out
/// frames of its own world: its mean is the pixel variance `s^2` of the
/// context evidence, its log-normal spread (mean and standard deviation of
/// `ln MSE`) where a fit stops being an explanation of the frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitMse {
    /// Mean MSE.
    pub mean: f64,
    /// Mean of `ln MSE`.
    pub log_mean: f64,
    /// Standard deviation of `ln MSE`.
    pub log_sd: f64,
    /// Largest MSE of the samples.
    pub max: f64,
    /// Number of fits.
    pub samples: usize,
}

impl FitMse {
    /// The statistics of `mse` (finite, > 0 values; others are skipped);
    /// `None` without at least two of them.
    pub fn from_samples(mse: impl IntoIterator<Item = f64>) -> Option<Self> {
        let v: Vec<f64> = mse
            .into_iter()
            .filter(|m| m.is_finite() && *m > 0.0)
            .collect();
        if v.len() < 2 {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let log_mean = v.iter().map(|m| m.ln()).sum::<f64>() / n;
        let var = v.iter().map(|m| (m.ln() - log_mean).powi(2)).sum::<f64>() / (n - 1.0);
        Some(Self {
            mean,
            log_mean,
            log_sd: var.sqrt(),
            max: v.iter().copied().fold(0.0, f64::max),
            samples: v.len(),
        })
    }

    /// Checks every field finite, `mean`, `max` > 0, `log_sd` >= 0 and
    /// `samples` >= 2.
    pub fn validate(&self) -> Result<()> {
        let ok = [self.mean, self.log_mean, self.log_sd, self.max]
            .iter()
            .all(|v| v.is_finite())
            && self.mean > 0.0
            && self.max > 0.0
            && self.log_sd >= 0.0
            && self.samples >= 2;
        if ok {
            Ok(())
        } else {
            Err(AgentError::Invalid(format!(
                "calibration.fit_mse needs finite values, mean and max > 0, log_sd >= 0 and \
                 >= 2 samples, got {self:?}"
            )))
        }
    }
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
            fit_mse: None,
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
        if let Some(f) = &self.fit_mse {
            f.validate()?;
        }
        Ok(())
    }

    /// `s^2` for a fit of `D` coordinates over `n` pixels.
    pub fn pixel_variance<const D: usize>(&self, lin: &Linearisation<D>, n: usize) -> f64 {
        match self.noise {
            NoiseModel::Residual => lin.sq_error / (n.saturating_sub(D).max(1)) as f64,
            NoiseModel::Fixed { variance } => variance,
        }
    }

    /// The naive (`c = 1`) covariance, normalised; `None` when `J^T J` is
    /// singular or the fit is not finite.
    pub fn naive_covariance<const D: usize>(
        &self,
        lin: &Linearisation<D>,
        n: usize,
    ) -> Option<Mat<D>> {
        let inv = inverse(lin.jtj)?;
        let s2 = self.pixel_variance(lin, n);
        s2.is_finite().then(|| linalg::scale(&inv, s2))
    }

    /// The calibrated covariance `c s^2 (J^T J)^-1`, normalised.
    pub fn covariance<const D: usize>(&self, lin: &Linearisation<D>, n: usize) -> Option<Mat<D>> {
        self.naive_covariance(lin, n)
            .map(|c| linalg::scale(&c, self.inflation))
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

/// The inverse of a symmetric positive-definite `D x D` matrix; `None`
/// otherwise. `D = 2` by the closed form (the determinant), larger sizes by
/// Cholesky ([`linalg::spd_inverse`]).
pub fn inverse<const D: usize>(m: Mat<D>) -> Option<Mat<D>> {
    if D != 2 {
        return linalg::spd_inverse(&m);
    }
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    (det.is_finite() && det > 0.0 && m[0][0] > 0.0).then(|| {
        let inv = [
            [m[1][1] / det, -m[0][1] / det],
            [-m[1][0] / det, m[0][0] / det],
        ];
        std::array::from_fn(|i| std::array::from_fn(|j| inv[i][j]))
    })
}

/// A normalised covariance in metres^2 on `area` (`Cov_m = S Cov S`; a
/// heading's rows and columns stay in radians).
pub fn to_metres<const D: usize>(cov: Mat<D>, area: &Area) -> Mat<D> {
    let (w, h) = area.extent();
    let s: [f64; D] = std::array::from_fn(|i| match i {
        0 => w,
        1 => h,
        _ => 1.0,
    });
    std::array::from_fn(|i| std::array::from_fn(|j| cov[i][j] * s[i] * s[j]))
}

/// The `p` quantile of the chi-square distribution with 2 degrees of
/// freedom, `-2 ln(1 - p)` (5.991 for 0.95).
pub fn chi2_2_quantile(p: f64) -> f64 {
    -2.0 * (1.0 - p).ln()
}

/// The `p` quantile of the chi-square distribution with `dof` degrees of
/// freedom: [`chi2_2_quantile`] for 2, [`chi_square::quantile`] otherwise
/// (7.815 for 0.95 and 3).
pub fn chi2_quantile(p: f64, dof: usize) -> f64 {
    if dof == 2 {
        chi2_2_quantile(p)
    } else {
        chi_square::quantile(p, dof)
    }
}

/// `e^T Cov^-1 e`; `None` when `cov` is not positive definite.
pub fn mahalanobis2<const D: usize>(e: [f64; D], cov: Mat<D>) -> Option<f64> {
    let inv = inverse(cov)?;
    Some(linalg::quadratic_form(&e, &inv))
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

/// The `confidence` ellipse of the position of `N(center_m, cov_m)`
/// (metres; for a 3-DoF pose the marginal of the position, its 2x2 block);
/// `None` when that block is not a finite positive semi-definite matrix.
pub fn ellipse<const D: usize>(
    center_m: [f64; D],
    cov_m: Mat<D>,
    confidence: f64,
) -> Option<Ellipse> {
    let center_m = [center_m[0], center_m[1]];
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

/// One held-out pose (of `D` coordinates): the estimate's error and its
/// naive covariance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSample<const D: usize = 2> {
    /// `estimate - truth`, metres (a heading's wrapped, radians).
    #[serde(with = "serde_arrays::vector")]
    pub error_m: [f64; D],
    /// The naive (`c = 1`) covariance of the estimate, metres^2.
    #[serde(with = "serde_arrays::matrix")]
    pub naive_covariance_m: Mat<D>,
    /// The image MSE of the fit, `|o - g(estimate)|^2 / N`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_mse: Option<f64>,
}

impl<const D: usize> CalibrationSample<D> {
    /// `e^T Cov_naive^-1 e`; `None` for a singular covariance.
    pub fn mahalanobis2(&self) -> Option<f64> {
        mahalanobis2(self.error_m, self.naive_covariance_m)
    }
}

/// The smallest inflation `c` whose `confidence` region covers the truth in
/// at least a `confidence` share of `samples`: the nearest-rank
/// `confidence` quantile of the naive squared Mahalanobis distances over
/// `chi2_D(confidence)` ([`chi2_quantile`]; the ellipse's `chi2_2` for a
/// 2-D pose). Samples with a singular covariance count as not covered
/// (they are the infinite end of the quantile).
pub fn fit_inflation<const D: usize>(
    samples: &[CalibrationSample<D>],
    confidence: f64,
) -> Result<f64> {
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
    Ok((q / chi2_quantile(confidence, D)).max(f64::MIN_POSITIVE))
}

/// Share of `samples` whose truth lies inside the `confidence` region (the
/// ellipse for a 2-D pose) of the covariance `inflation * naive`.
pub fn coverage<const D: usize>(
    samples: &[CalibrationSample<D>],
    inflation: f64,
    confidence: f64,
) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    let k = chi2_quantile(confidence, D) * inflation;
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
/// rendered frame or tensor) and its true pose (metres; a heading in
/// radians), the estimate
/// is the local optimum LM reaches from the true pose (the optimum a
/// successful global localization converges to, without paying for the
/// global search) and its naive covariance under `config.noise`. Batched:
/// one decoder call per LM step on `config.batch` poses.
pub fn calibration_samples<const D: usize>(
    model: &dyn GenerativeModel,
    area: &Area,
    observations: &[ObservedImage<'_>],
    truth_m: &[[f64; D]],
    config: &CalibrationConfig,
) -> Result<Vec<CalibrationSample<D>>> {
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
    let space = PoseSpace::<D>::new(*area);
    let mut out = Vec::with_capacity(observations.len());
    for (obs, truth) in observations
        .chunks(config.batch)
        .zip(truth_m.chunks(config.batch))
    {
        let rows = obs
            .iter()
            .map(ObservedImage::to_tensor)
            .collect::<Result<Vec<_>>>()?;
        let batch = Tensor::cat(&rows, 0)?;
        let start: Vec<[f64; D]> = truth.iter().map(|t| space.normalize(*t)).collect();
        let (_, lm) = refine(model, &start, &batch, &config.lm, config.steps)?;
        for (h, t) in truth.iter().enumerate() {
            let estimate = space.denormalize(lm.beliefs()[h]);
            let cov = noise
                .naive_covariance(&lm.linearisations()[h], n)
                .map(|c| to_metres(c, area))
                .unwrap_or([[f64::NAN; D]; D]);
            out.push(CalibrationSample {
                error_m: PoseSpace::<D>::difference(estimate, *t),
                naive_covariance_m: cov,
                fit_mse: Some(lm.linearisations()[h].sq_error / n as f64),
            });
        }
    }
    Ok(out)
}

/// Calibrates the noise model of `model` on held-out frames with known
/// poses (see [`calibration_samples`] and [`fit_inflation`]). Validate the
/// result by [`coverage`] on other held-out frames.
pub fn calibrate<const D: usize>(
    model: &dyn GenerativeModel,
    area: &Area,
    observations: &[ObservedImage<'_>],
    truth_m: &[[f64; D]],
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
        fit_mse: FitMse::from_samples(samples.iter().filter_map(|s| s.fit_mse)),
    })
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    use super::*;
    use crate::pose::test_model::LinearInputModel;

    const AREA: Area = Area {
        x: [-8.0, 8.0],
        y: [-4.0, 4.0],
    };

    const COV3: Mat<3> = [[2.0, 0.3, 0.1], [0.3, 1.0, -0.2], [0.1, -0.2, 0.5]];

    #[test]
    fn three_dof_covariances_invert_scale_and_project_to_the_position() {
        let inv = inverse(COV3).unwrap();
        let p = linalg::mat_mul(&COV3, &inv);
        let eye = linalg::identity::<3>();
        assert!(
            p.iter()
                .flatten()
                .zip(eye.iter().flatten())
                .all(|(a, b)| (a - b).abs() < 1e-14),
            "{p:?}"
        );
        assert!(inverse([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).is_none());
        let e = [0.5, -1.0, 0.25];
        let direct: f64 = (0..3)
            .map(|i| (0..3).map(|j| e[i] * inv[i][j] * e[j]).sum::<f64>())
            .sum();
        assert!((mahalanobis2(e, COV3).unwrap() - direct).abs() < 1e-14);
        // Metres: the position rows and columns scale, the heading's stay.
        let m = to_metres(COV3, &AREA);
        assert_eq!(m[0][0], COV3[0][0] * 16.0 * 16.0);
        assert_eq!(m[0][1], COV3[0][1] * 16.0 * 8.0);
        assert_eq!(m[0][2], COV3[0][2] * 16.0);
        assert_eq!(m[2][2], COV3[2][2]);
        // The ellipse is the position block's.
        let block = [[m[0][0], m[0][1]], [m[1][0], m[1][1]]];
        assert_eq!(
            ellipse([1.0, 2.0, 3.0], m, 0.95),
            ellipse([1.0, 2.0], block, 0.95)
        );
        // The quantile: the closed form for 2, chi-square's for 3.
        assert_eq!(
            chi2_quantile(0.95, 2).to_bits(),
            chi2_2_quantile(0.95).to_bits()
        );
        assert!((chi2_quantile(0.95, 3) - 7.814_727_903_251_178).abs() < 1e-10);
    }

    #[test]
    fn three_dof_inflation_is_fitted_with_three_degrees_of_freedom() {
        // Errors drawn from N(0, c Cov) with c = 4: the fit finds c and the
        // calibrated region covers 95%.
        let c = 4.0f64;
        // Cholesky factor of COV3 by hand (lower).
        let mut chol = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..=i {
                let s: f64 = (0..j).map(|k| chol[i][k] * chol[j][k]).sum();
                chol[i][j] = if i == j {
                    (COV3[i][i] - s).sqrt()
                } else {
                    (COV3[i][j] - s) / chol[j][j]
                };
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let samples: Vec<CalibrationSample<3>> = (0..4000)
            .map(|_| {
                let z: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
                CalibrationSample {
                    error_m: std::array::from_fn(|i| {
                        c.sqrt() * (0..3).map(|k| chol[i][k] * z[k]).sum::<f64>()
                    }),
                    naive_covariance_m: COV3,
                    fit_mse: None,
                }
            })
            .collect();
        let fitted = fit_inflation(&samples, 0.95).unwrap();
        assert!((fitted / c - 1.0).abs() < 0.08, "{fitted}");
        assert!((coverage(&samples, c, 0.95) - 0.95).abs() < 0.015);
        assert!(coverage(&samples, 1.0, 0.95) < 0.7);
    }

    #[test]
    fn three_dof_calibration_samples_stay_at_a_noiseless_truth() {
        let m = LinearInputModel::random([3, 8, 8], 2);
        let truth_m = [[2.0, -1.0, PI - 0.01], [-3.0, 2.5, -2.0]];
        let space = PoseSpace::<3>::new(AREA);
        let tensors: Vec<Tensor> = truth_m
            .iter()
            .map(|t| m.image_tensor(space.normalize(*t)))
            .collect();
        let obs: Vec<ObservedImage<'_>> = tensors.iter().map(ObservedImage::from).collect();
        let config = CalibrationConfig {
            noise: NoiseModel::Fixed { variance: 1e-4 },
            ..CalibrationConfig::default()
        };
        let s = calibration_samples(&m, &AREA, &obs, &truth_m, &config).unwrap();
        for x in &s {
            // From the truth of a noiseless model LM stays at the truth (up
            // to the f32 images); the heading error is the wrapped one.
            assert!(x.error_m.iter().all(|v| v.abs() < 1e-3), "{x:?}");
            assert!(x.naive_covariance_m.iter().flatten().all(|v| v.is_finite()));
            assert!(x.mahalanobis2().is_some());
        }
    }

    #[test]
    fn two_dof_calibration_samples_serialise_as_they_always_did() {
        let s = CalibrationSample {
            error_m: [0.5, -0.25],
            naive_covariance_m: [[1.0, 0.125], [0.125, 2.0]],
            fit_mse: None,
        };
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(
            json,
            r#"{"error_m":[0.5,-0.25],"naive_covariance_m":[[1.0,0.125],[0.125,2.0]]}"#
        );
        assert_eq!(serde_json::from_str::<CalibrationSample>(&json).unwrap(), s);
    }
}
