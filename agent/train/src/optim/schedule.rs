//! Learning-rate schedules.

/// `torch.optim.lr_scheduler.StepLR`: the rate is multiplied by `gamma`
/// every `step_size` epochs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLr {
    /// Initial learning rate.
    pub base: f64,
    /// Epochs between decays.
    pub step_size: usize,
    /// Decay factor.
    pub gamma: f64,
}

impl StepLr {
    /// The learning rate during (0-based) `epoch`.
    pub fn lr(&self, epoch: usize) -> f64 {
        self.base * self.gamma.powi((epoch / self.step_size.max(1)) as i32)
    }
}

/// [`StepLr`], then a half-cosine decay to 0 over the last
/// `anneal_epochs` of `epochs`, per mini-batch.
///
/// Why: at the thesis' StepLR rates (still 6.3e-4 after 200 epochs) the
/// last weights are a noisy draw, and the decoder's bias under inference
/// (its free-energy optimum next to the true pose) is as noisy; annealing
/// the rate to 0 halves that bias (`docs/results/annealed/`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnnealedStepLr {
    /// The schedule before the anneal (and its rate at the anneal's start).
    pub step: StepLr,
    /// Epochs of the run.
    pub epochs: usize,
    /// Final epochs that anneal (0: StepLR throughout).
    pub anneal_epochs: usize,
}

impl AnnealedStepLr {
    /// The rate of mini-batch `batch` (of `batches`) in (0-based) `epoch`.
    pub fn lr(&self, epoch: usize, batch: usize, batches: usize) -> f64 {
        let start = self.epochs.saturating_sub(self.anneal_epochs);
        if self.anneal_epochs == 0 || epoch < start {
            return self.step.lr(epoch);
        }
        let total = (self.anneal_epochs * batches.max(1)) as f64;
        let t = ((epoch - start) * batches.max(1) + batch) as f64;
        self.step.lr(start) * 0.5 * (1.0 + (std::f64::consts::PI * t / total).cos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anneals_from_the_step_rate_to_zero_over_the_last_epochs() {
        let step = StepLr {
            base: 1e-3,
            step_size: 2,
            gamma: 0.5,
        };
        let s = AnnealedStepLr {
            step,
            epochs: 6,
            anneal_epochs: 2,
        };
        // Before the anneal: StepLR, constant within an epoch.
        for e in 0..4 {
            assert_eq!(s.lr(e, 0, 10), step.lr(e));
            assert_eq!(s.lr(e, 9, 10), step.lr(e));
        }
        // The anneal starts at the StepLR rate of its first epoch ...
        assert_eq!(s.lr(4, 0, 10), step.lr(4));
        // ... is at half of it half-way, falls monotonically and ends near 0.
        assert!((s.lr(5, 0, 10) - 0.5 * step.lr(4)).abs() < 1e-15);
        let rates: Vec<f64> = (4..6)
            .flat_map(|e| (0..10).map(move |b| (e, b)))
            .map(|(e, b)| s.lr(e, b, 10))
            .collect();
        assert!(rates.windows(2).all(|w| w[1] < w[0]));
        assert!(rates[19] > 0.0 && rates[19] < 0.01 * step.lr(4));
        // No anneal: StepLR.
        let plain = AnnealedStepLr {
            anneal_epochs: 0,
            ..s
        };
        assert_eq!(plain.lr(5, 7, 10), step.lr(5));
        // An anneal longer than the run anneals all of it from the base.
        let all = AnnealedStepLr {
            anneal_epochs: 9,
            ..s
        };
        assert_eq!(all.lr(0, 0, 10), 1e-3);
    }

    #[test]
    fn decays_every_step_size_epochs() {
        let s = StepLr {
            base: 1e-3,
            step_size: 20,
            gamma: 0.95,
        };
        assert_eq!(s.lr(0), 1e-3);
        assert_eq!(s.lr(19), 1e-3);
        assert!((s.lr(20) - 0.95e-3).abs() < 1e-15);
        assert!((s.lr(199) - 1e-3 * 0.95f64.powi(9)).abs() < 1e-15);
    }
}
