//! How a section beyond the thesis (`reproduce --only rooms`, `--only
//! active`) trains the bank of its own worlds in `<out>/models`, or reuses
//! the one a run with the same settings left there.

use std::path::{Path, PathBuf};

use aifnav_env::{RenderQuality, World};
use aifnav_nn::model_bank::ModelBank;
use aifnav_train::profile::{Profile, ProfileSpecs};
use anyhow::{Context, Result};

use super::report::Timing;
use super::stopwatch::Stopwatch;
use crate::bank_training::{TrainRequest, TrainedModel, train_or_reuse};

/// The profile a section beyond the thesis trains its worlds' decoders by,
/// at `profile`: beyond `tiny` the accurate profile (the thesis' 10,000
/// frames, 40 epochs, the last 15 annealed). The quick profile's 2,100
/// frames and 35 epochs leave the aliased world's repeating tiles at
/// validation MSE 0.033, where no run of any strategy resolves to 0.10 m
/// (the accurate decoder: 0.0018-0.0021, 7-14 min on 2 cores), and the
/// rooms' views over position and heading at 0.033-0.050, where no room
/// localizes. The thesis and tiny profiles keep their own.
pub fn decoder_profile(profile: Profile) -> Profile {
    match profile {
        Profile::Quick => Profile::Accurate,
        other => other,
    }
}

/// The training settings and output directory a section shares with the
/// others.
#[derive(Debug, Clone)]
pub struct SectionTraining {
    /// Training profile of the bank and the experiment sizes.
    pub profile: Profile,
    /// Output directory (`models/`, CSVs, `report.md`).
    pub out: PathBuf,
    /// Seed of training and of every experiment.
    pub seed: u64,
    /// Dataset cache directory.
    pub cache: Option<PathBuf>,
    /// Show progress bars.
    pub progress: bool,
    /// Decoder epochs override (e.g. for tests).
    pub decoder_epochs: Option<usize>,
}

impl SectionTraining {
    /// Where the bank is trained: `<out>/models`.
    pub fn models_dir(&self) -> PathBuf {
        self.out.join("models")
    }

    /// Trains (or reuses) the bank of `worlds` in [`Self::models_dir`]: a
    /// decoder per world and, with `classifier`, the context classifier;
    /// with the part's wall time, named `training` or `models (reused)`.
    pub fn bank(
        &self,
        worlds: &[World],
        classifier: bool,
    ) -> Result<(ModelBank, Vec<TrainedModel>, Timing)> {
        self.bank_with(worlds, classifier, self.profile)
    }

    /// [`Self::bank`] trained by `profile` instead of the section's (a
    /// section whose worlds need another recipe than its experiments'
    /// sizes); [`Self::decoder_epochs`] still overrides its epochs.
    pub fn bank_with(
        &self,
        worlds: &[World],
        classifier: bool,
        profile: Profile,
    ) -> Result<(ModelBank, Vec<TrainedModel>, Timing)> {
        let t = Stopwatch::start();
        let mut spec = profile.spec();
        if let Some(e) = self.decoder_epochs {
            spec = spec.with_decoder_epochs(e);
        }
        let req = TrainRequest {
            worlds: worlds.to_vec(),
            profile,
            spec,
            seed: self.seed,
            out: self.models_dir(),
            cache: self.cache.clone(),
            quality: RenderQuality::Default,
            decoders: true,
            classifier,
            progress: self.progress,
            resume: false,
            init_from: None,
        };
        let (bank, trained) = train_or_reuse(&req)?;
        let part = if trained.is_empty() {
            "models (reused)"
        } else {
            "training"
        };
        Ok((bank, trained, Timing::new(part, &t)))
    }

    /// The bank in `models` when given (loaded, its training untouched:
    /// the part is named `models (reused)`), else [`Self::bank_with`]'s;
    /// with the directory it is in.
    pub fn bank_or_given(
        &self,
        models: Option<&Path>,
        worlds: &[World],
        classifier: bool,
        profile: Profile,
    ) -> Result<(ModelBank, Vec<TrainedModel>, PathBuf, Timing)> {
        match models {
            Some(dir) => {
                let t = Stopwatch::start();
                let bank = ModelBank::load(dir)
                    .with_context(|| format!("the section's bank in {}", dir.display()))?;
                Ok((
                    bank,
                    Vec::new(),
                    dir.to_path_buf(),
                    Timing::new("models (reused)", &t),
                ))
            }
            None => {
                let (bank, trained, timing) = self.bank_with(worlds, classifier, profile)?;
                Ok((bank, trained, self.models_dir(), timing))
            }
        }
    }
}
