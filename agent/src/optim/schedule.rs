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

#[cfg(test)]
mod tests {
    use super::*;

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
