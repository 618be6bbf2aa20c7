//! The classifier's probabilities made to mean something: temperature
//! scaling (one scalar `T`, `softmax(logits / T)`, fitted by the negative
//! log-likelihood of held-out labelled frames; it keeps every label and
//! changes only the confidence) and its measures, the expected calibration
//! error and the reliability diagram's bins.
//!
//! The thesis' classifier stops at its first epoch of 100% validation
//! accuracy, when its two logits are still nearly tied (probabilities
//! 0.49-0.51 on real frames): right labels, meaningless confidence. A
//! temperature below 1 sharpens them to what held-out frames support.

use serde::{Deserialize, Serialize};

use super::classifier_vote::softmax;
use crate::error::{AgentError, Result};

/// Bins of the reliability diagram and the calibration error.
pub const RELIABILITY_BINS: usize = 10;

/// Smallest and largest temperature the fit considers.
const TEMPERATURE_RANGE: [f64; 2] = [1e-4, 1e4];

/// The fitted temperature and what it did on the frames it was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassifierCalibration {
    /// The temperature `T`.
    pub temperature: f64,
    /// Held-out frames it was fitted on.
    pub samples: usize,
    /// Their accuracy (the temperature does not change it).
    pub accuracy: f64,
    /// Mean negative log-likelihood at `T = 1` and at `T`.
    pub nll: [f64; 2],
    /// Expected calibration error at `T = 1` and at `T`.
    pub ece: [f64; 2],
}

impl ClassifierCalibration {
    /// Checks the temperature finite and `> 0`.
    pub fn validate(&self) -> Result<()> {
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return Err(AgentError::Invalid(format!(
                "the classifier temperature must be finite and > 0, got {}",
                self.temperature
            )));
        }
        Ok(())
    }
}

/// One bin of the reliability diagram: frames whose top probability fell in
/// `[lo, hi)`, their mean confidence and accuracy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReliabilityBin {
    /// Lower edge of the confidence bin.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Frames in the bin.
    pub count: usize,
    /// Their mean top probability.
    pub confidence: f64,
    /// Their share of right labels.
    pub accuracy: f64,
}

fn check(logits: &[Vec<f64>], labels: &[usize]) -> Result<()> {
    if logits.is_empty() || logits.len() != labels.len() {
        return Err(AgentError::Invalid(format!(
            "classifier calibration needs as many labels ({}) as logit rows ({}), at least one",
            labels.len(),
            logits.len()
        )));
    }
    for (row, &l) in logits.iter().zip(labels) {
        if l >= row.len() || !row.iter().all(|v| v.is_finite()) {
            return Err(AgentError::Invalid(format!(
                "label {l} for {} finite logits expected, got {row:?}",
                row.len()
            )));
        }
    }
    Ok(())
}

fn scaled(row: &[f64], t: f64) -> Vec<f64> {
    softmax(&row.iter().map(|v| v / t).collect::<Vec<_>>())
}

/// Mean negative log-likelihood of `labels` under `softmax(logits / t)`.
pub fn mean_nll(logits: &[Vec<f64>], labels: &[usize], t: f64) -> f64 {
    let total: f64 = logits
        .iter()
        .zip(labels)
        .map(|(row, &l)| {
            let z: Vec<f64> = row.iter().map(|v| v / t).collect();
            let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lse = m + z.iter().map(|v| (v - m).exp()).sum::<f64>().ln();
            lse - z[l]
        })
        .sum();
    total / logits.len() as f64
}

/// The reliability diagram of `softmax(logits / t)` against `labels`
/// ([`RELIABILITY_BINS`] equal-width bins of the top probability).
pub fn reliability(logits: &[Vec<f64>], labels: &[usize], t: f64) -> Vec<ReliabilityBin> {
    let b = RELIABILITY_BINS;
    let mut sums = vec![(0usize, 0.0f64, 0usize); b];
    for (row, &l) in logits.iter().zip(labels) {
        let p = scaled(row, t);
        let (top, conf) =
            p.iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |a, (i, v)| if v > a.1 { (i, v) } else { a },
                );
        let i = ((conf * b as f64) as usize).min(b - 1);
        sums[i].0 += 1;
        sums[i].1 += conf;
        sums[i].2 += usize::from(top == l);
    }
    sums.iter()
        .enumerate()
        .map(|(i, &(n, conf, right))| ReliabilityBin {
            lo: i as f64 / b as f64,
            hi: (i + 1) as f64 / b as f64,
            count: n,
            confidence: if n > 0 { conf / n as f64 } else { 0.0 },
            accuracy: if n > 0 { right as f64 / n as f64 } else { 0.0 },
        })
        .collect()
}

/// The expected calibration error: the frames' share-weighted gap between
/// confidence and accuracy over the reliability bins.
pub fn expected_calibration_error(bins: &[ReliabilityBin]) -> f64 {
    let n: usize = bins.iter().map(|b| b.count).sum();
    if n == 0 {
        return 0.0;
    }
    bins.iter()
        .map(|b| b.count as f64 * (b.confidence - b.accuracy).abs())
        .sum::<f64>()
        / n as f64
}

/// Fits the temperature on held-out `logits` (one row per frame) and their
/// true `labels` by the mean negative log-likelihood: golden-section search
/// on `ln T` (the NLL of temperature scaling is unimodal in it) over
/// `[1e-4, 1e4]`.
pub fn fit_temperature(logits: &[Vec<f64>], labels: &[usize]) -> Result<ClassifierCalibration> {
    check(logits, labels)?;
    let f = |lt: f64| mean_nll(logits, labels, lt.exp());
    let (mut a, mut b) = (TEMPERATURE_RANGE[0].ln(), TEMPERATURE_RANGE[1].ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..100 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    let t = ((a + b) / 2.0).exp();
    let right = logits
        .iter()
        .zip(labels)
        .filter(|(row, l)| super::classifier_vote::argmax(row) == **l)
        .count();
    let cal = ClassifierCalibration {
        temperature: t,
        samples: logits.len(),
        accuracy: right as f64 / logits.len() as f64,
        nll: [mean_nll(logits, labels, 1.0), mean_nll(logits, labels, t)],
        ece: [
            expected_calibration_error(&reliability(logits, labels, 1.0)),
            expected_calibration_error(&reliability(logits, labels, t)),
        ],
    };
    cal.validate()?;
    Ok(cal)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    use super::*;

    /// Frames whose logits are a true signal times 0.05: right labels, tied
    /// probabilities (the quick bank's classifier), with label noise that
    /// makes a finite temperature right.
    fn tied(n: usize) -> (Vec<Vec<f64>>, Vec<usize>) {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 1.0).unwrap();
        (0..n)
            .map(|i| {
                let l = i % 2;
                let margin: f64 = 3.0 + noise.sample(&mut rng);
                let row = if l == 0 {
                    vec![0.05 * margin, 0.0]
                } else {
                    vec![0.0, 0.05 * margin]
                };
                (row, l)
            })
            .unzip()
    }

    #[test]
    fn tied_logits_are_sharpened_and_the_calibration_error_falls() {
        let (logits, labels) = tied(2000);
        let c = fit_temperature(&logits, &labels).unwrap();
        assert!(c.temperature < 0.2, "{c:?}");
        assert!(c.nll[1] < c.nll[0] && c.ece[1] < c.ece[0] / 4.0, "{c:?}");
        assert!(c.ece[1] < 0.03, "{c:?}");
        // The fit is the NLL's minimum.
        for s in [0.8, 1.25] {
            assert!(mean_nll(&logits, &labels, c.temperature * s) >= c.nll[1] - 1e-12);
        }
        let bins = reliability(&logits, &labels, c.temperature);
        assert_eq!(bins.iter().map(|b| b.count).sum::<usize>(), 2000);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(fit_temperature(&[], &[]).is_err());
        assert!(fit_temperature(&[vec![0.0, 1.0]], &[2]).is_err());
        assert!(fit_temperature(&[vec![f64::NAN, 1.0]], &[0]).is_err());
        assert!(fit_temperature(&[vec![0.0, 1.0]], &[0, 1]).is_err());
    }
}
