//! The names of the training profiles, recorded in every checkpoint: the
//! thesis' sizes, a quick one for the ~15-minute reproduction, an accurate
//! one for a new world's bank, and a tiny one for tests. What each stands for (sizes, epochs, rates) is
//! `aifnav-train`'s `profile::ProfileSpec`.

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};

/// A named set of dataset sizes and training lengths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// The thesis: 10,000 samples per world (7,000 / 3,000), 200 decoder
    /// epochs, classifier until 100% validation accuracy or 50 epochs.
    Thesis,
    /// Fewer samples and epochs: both decoders and the classifier train in
    /// a few minutes on 2 cores. Its last 15 decoder epochs anneal the
    /// learning rate to 0 (not the thesis' schedule: halves the decoder's
    /// localization bias at the same cost).
    Quick,
    /// A new world's bank to about a centimetre: the thesis' 10,000
    /// samples per world, 40 decoder epochs of which the last 15 anneal the
    /// learning rate to 0, the quick profile's classifier recipe. The
    /// default of `aifnav train`.
    Accurate,
    /// A few dozen samples and epochs, for tests.
    Tiny,
}

impl Profile {
    /// All profiles, for CLI help and parsing.
    pub const ALL: [Profile; 4] = [
        Profile::Thesis,
        Profile::Quick,
        Profile::Accurate,
        Profile::Tiny,
    ];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Thesis => "thesis",
            Profile::Quick => "quick",
            Profile::Accurate => "accurate",
            Profile::Tiny => "tiny",
        }
    }

    /// Parses a profile name.
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                AgentError::Invalid(format!(
                    "unknown profile `{s}` (thesis, quick, accurate, tiny)"
                ))
            })
    }
}

/// How the context classifier (thesis eq. 9) is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassifierRecipe {
    /// The thesis': SGD with momentum (`classifier_lr`,
    /// `classifier_momentum`), stopping at the first epoch with 100%
    /// validation accuracy when `classifier_early_stop`. Its probabilities
    /// stop near 1/n: the first perfect epoch is reached long before the
    /// cross-entropy falls.
    #[default]
    Thesis,
    /// Calibrated confidence: Adam at `classifier_lr` for every one of
    /// `classifier_max_epochs`, keeping the weights of the epoch with the
    /// lowest validation cross-entropy (the held-out likelihood, which
    /// calibration asks for, rather than the first perfect accuracy).
    Calibrated,
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
