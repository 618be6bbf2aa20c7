//! A decoder's calibration on disk, beside its model bank:
//! `calibration-<world>.json` holds the fitted [`Calibration`] and what it
//! was fitted on (the decoder's checkpoint metadata, frames, seed), so that
//! it is used only with the decoder it belongs to. The reproduction writes
//! them; the CLI and the Python agent read them with the bank.

use std::path::{Path, PathBuf};

use aifnav_nn::model_bank::ModelBank;
use serde::{Deserialize, Serialize};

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
