//! A decoder's calibration on disk, beside its model bank:
//! `calibration-<world>.json` holds the fitted [`Calibration`] and what it
//! was fitted on (the decoder's checkpoint metadata, frames, seed), so that
//! it is used only with the decoder it belongs to; `calibration-classifier.json`
//! the same for the classifier's temperature. The reproduction writes them;
//! the CLI and the Python agent read them with the bank
//! ([`with_bank_calibrations`]).

use std::path::{Path, PathBuf};

use aifnav_nn::model_bank::ModelBank;
use serde::{Deserialize, Serialize};

use crate::config::AgentConfig;
use crate::context::ClassifierCalibration;
use crate::uncertainty::Calibration;

/// The calibration file of a world's decoder (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// The decoder's checkpoint metadata (world fingerprint, training).
    pub decoder: serde_json::Value,
    /// Held-out frames.
    pub frames: usize,
    /// Seed of their poses.
    pub seed: u64,
    /// The fitted noise model.
    pub calibration: Calibration,
}

/// Path of a world's calibration in a models directory.
pub fn calibration_path(models_dir: &Path, world: &str) -> PathBuf {
    models_dir.join(format!("calibration-{world}.json"))
}

/// The calibrations of a model bank directory, one per decoder (index =
/// context), when every decoder has a valid one fitted on that very decoder
/// (its checkpoint metadata); `None` otherwise.
pub fn load_calibrations(models_dir: &Path, bank: &ModelBank) -> Option<Vec<Calibration>> {
    bank.decoders()
        .ok()?
        .iter()
        .map(|d| {
            let path = calibration_path(models_dir, &d.meta.worlds.first()?.name);
            let text = std::fs::read_to_string(path).ok()?;
            let f: CalibrationFile = serde_json::from_str(&text).ok()?;
            let meta = serde_json::to_value(&d.meta).ok()?;
            (f.decoder == meta && f.calibration.validate().is_ok()).then_some(f.calibration)
        })
        .collect()
}

/// The classifier's calibration file: its temperature and what it was
/// fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassifierCalibrationFile {
    /// The classifier's checkpoint metadata.
    pub classifier: serde_json::Value,
    /// Held-out frames per world.
    pub frames: usize,
    /// Seed of their poses.
    pub seed: u64,
    /// The fitted temperature and its measures.
    pub calibration: ClassifierCalibration,
}

/// Path of the classifier's calibration in a models directory.
pub fn classifier_calibration_path(models_dir: &Path) -> PathBuf {
    models_dir.join("calibration-classifier.json")
}

/// The classifier's calibration in a model bank directory, when it was
/// fitted on that very classifier; `None` otherwise.
pub fn load_classifier_calibration(
    models_dir: &Path,
    bank: &ModelBank,
) -> Option<ClassifierCalibration> {
    let c = bank.classifier()?;
    let text = std::fs::read_to_string(classifier_calibration_path(models_dir)).ok()?;
    let f: ClassifierCalibrationFile = serde_json::from_str(&text).ok()?;
    let meta = serde_json::to_value(&c.meta).ok()?;
    (f.classifier == meta && f.calibration.validate().is_ok()).then_some(f.calibration)
}

/// `config` with the bank directory's calibrations where it has none of its
/// own: the decoders' (when every decoder has one) and the classifier's
/// temperature (when `config` keeps the default 1).
pub fn with_bank_calibrations(
    mut config: AgentConfig,
    models_dir: &Path,
    bank: &ModelBank,
) -> AgentConfig {
    if config.calibration.is_empty()
        && let Some(c) = load_calibrations(models_dir, bank)
    {
        config.calibration = c;
    }
    if config.classifier_temperature == 1.0
        && let Some(c) = load_classifier_calibration(models_dir, bank)
    {
        config.classifier_temperature = c.temperature;
    }
    config
}
