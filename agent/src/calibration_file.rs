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
use crate::error::{AgentError, Result};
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

/// Reads a calibration file of type `T`: `None` when there is none; an
/// error when it cannot be read or is not a valid file of its kind (a
/// malformed file is never taken for a missing one).
fn read_file<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(AgentError::file(path, format!("cannot read: {e}"))),
    };
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| AgentError::file(path, format!("not a calibration file: {e}")))
}

/// The calibrations of a model bank directory, one per decoder (index =
/// context), when every decoder has one fitted on that very decoder (its
/// checkpoint metadata); `None` when one is missing or was fitted on
/// another decoder (it belongs to that one). An unreadable, malformed or
/// invalid file is an error.
pub fn load_calibrations(models_dir: &Path, bank: &ModelBank) -> Result<Option<Vec<Calibration>>> {
    let mut out = Vec::new();
    for d in bank.decoders()? {
        let Some(world) = d.meta.worlds.first() else {
            return Ok(None);
        };
        let path = calibration_path(models_dir, &world.name);
        let Some(f) = read_file::<CalibrationFile>(&path)? else {
            return Ok(None);
        };
        f.calibration
            .validate()
            .map_err(|e| AgentError::file(&path, e))?;
        let meta = serde_json::to_value(&d.meta)
            .map_err(|e| AgentError::file(&path, format!("decoder metadata: {e}")))?;
        if f.decoder != meta {
            return Ok(None);
        }
        out.push(f.calibration);
    }
    Ok(Some(out))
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
/// fitted on that very classifier; `None` when the bank has no classifier,
/// the file is missing or was fitted on another classifier. An unreadable,
/// malformed or invalid file is an error.
pub fn load_classifier_calibration(
    models_dir: &Path,
    bank: &ModelBank,
) -> Result<Option<ClassifierCalibration>> {
    let Some(c) = bank.classifier() else {
        return Ok(None);
    };
    let path = classifier_calibration_path(models_dir);
    let Some(f) = read_file::<ClassifierCalibrationFile>(&path)? else {
        return Ok(None);
    };
    f.calibration
        .validate()
        .map_err(|e| AgentError::file(&path, e))?;
    let meta = serde_json::to_value(&c.meta)
        .map_err(|e| AgentError::file(&path, format!("classifier metadata: {e}")))?;
    Ok((f.classifier == meta).then_some(f.calibration))
}

/// `config` with the bank directory's calibrations where it has none of its
/// own: the decoders' (when every decoder has one) and the classifier's
/// temperature (when `config` keeps the default 1).
///
/// A malformed calibration file is an error (see [`load_calibrations`]).
pub fn with_bank_calibrations(
    mut config: AgentConfig,
    models_dir: &Path,
    bank: &ModelBank,
) -> Result<AgentConfig> {
    if config.calibration.is_empty()
        && let Some(c) = load_calibrations(models_dir, bank)?
    {
        config.calibration = c;
    }
    if config.classifier_temperature == 1.0
        && let Some(c) = load_classifier_calibration(models_dir, bank)?
    {
        config.classifier_temperature = c.temperature;
    }
    Ok(config)
}
