//! What a freshly trained bank is worth, measured before anyone uses it:
//! `aifnav train` ends with this check of each decoder it trained.
//!
//! Per world (2-DoF decoders), on poses the training never saw:
//! - the global mode's noise calibration, fitted and saved as
//!   `calibration-<world>.json` with the seeds and frame count of the
//!   reproduction's global section, so that section, `Agent.load` and the
//!   evidence rule reuse it instead of refitting;
//! - a short global localization: `runs` frames at poses uniform over the
//!   area, `K` hypotheses from the cover, `steps` LM steps each: the share
//!   of runs that end within 0.10 m and 0.25 m, the median error and the
//!   share whose truth lies in the calibrated 95% ellipse;
//! - the decoder's bias floor at the same poses (LM from the truth:
//!   [`crate::reproduce::bias_floor`]): the median error no search with
//!   this decoder can beat.
//!
//! The numbers go to `check-<world>.json` in the bank and to stdout.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aifnav_agent::{AgentModels, GenerativeModel};
use aifnav_env::World;
use aifnav_nn::model_bank::ModelBank;
use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::reproduce::bias_floor::{FloorSummary, summarize_floor};
use crate::reproduce::calibration::calibrate_world;
use crate::reproduce::global::{GlobalLocalizationSummary, GlobalSpec, localization};

/// The check's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BankCheckSpec {
    /// Global localization runs per world (0: no check).
    pub runs: usize,
    /// Hypotheses `K`.
    pub hypotheses: usize,
    /// LM steps per run.
    pub steps: usize,
    /// Held-out frames of the calibration.
    pub calibration_frames: usize,
    /// Seed of the poses (the reproduction's: the training seed).
    pub seed: u64,
}

impl Default for BankCheckSpec {
    /// K = 32 and 20 steps as in the global section; 40 runs: a minute or
    /// two per world on 2 cores, a share known to about +-8 points.
    fn default() -> Self {
        Self {
            runs: 40,
            hypotheses: 32,
            steps: 20,
            calibration_frames: 1000,
            seed: 0,
        }
    }
}

/// What the check measured for one world.
#[derive(Debug, Clone, Serialize)]
pub struct WorldCheck {
    /// World.
    pub world: String,
    /// The decoder's validation MSE at the end of its training.
    pub validation_mse: f64,
    /// The calibrated inflation of the Laplace covariance.
    pub inflation: f64,
    /// Whether the calibration file was reused (same decoder and frames).
    pub calibration_reused: bool,
    /// The sizes.
    pub spec: BankCheckSpec,
    /// Global localization at the last step.
    pub global: GlobalLocalizationSummary,
    /// The decoder's bias floor at the same poses.
    pub floor: FloorSummary,
    /// Wall time of the world's check (calibration included), seconds.
    pub seconds: f64,
}

/// Where the check of `world` is written in the bank `dir`.
pub fn check_path(dir: &Path, world: &str) -> PathBuf {
    dir.join(format!("check-{world}.json"))
}

/// Checks the decoders of `worlds` (each at its class `classes[i]`) in
/// `bank`, saved in `dir`, and writes `check-<world>.json` for each.
/// Worlds with a heading (3-DoF decoders) are left out: their global
/// localization is the rooms section's (`aifnav reproduce --only rooms`).
pub fn check_bank(
    dir: &Path,
    bank: &ModelBank,
    worlds: &[(World, usize)],
    spec: &BankCheckSpec,
) -> Result<Vec<WorldCheck>> {
    if spec.runs == 0 || spec.hypotheses == 0 || spec.steps == 0 {
        bail!("the bank check needs runs, K and steps >= 1, got {spec:?}");
    }
    let area = bank.area()?;
    let mut out = Vec::new();
    for (world, class) in worlds.iter().filter(|(w, _)| w.pose_dim() == 2) {
        let t0 = Instant::now();
        let entry = bank.decoder_slot(*class).with_context(|| {
            format!(
                "the bank in {} has no decoder of class {class}",
                dir.display()
            )
        })?;
        let decoder: std::sync::Arc<dyn GenerativeModel> = entry.model.clone();
        // The global section's seeds (`reproduce::global::run`): its
        // calibration file is this one, and its first runs are these.
        let cal = calibrate_world(
            dir,
            world,
            decoder.as_ref(),
            serde_json::to_value(&entry.meta)?,
            spec.calibration_frames,
            spec.seed.wrapping_add(700),
        )?;
        let global_spec = GlobalSpec {
            hypotheses: vec![spec.hypotheses],
            navigation_hypotheses: spec.hypotheses,
            calibration_frames: spec.calibration_frames,
            localization_runs: spec.runs,
            localization_steps: spec.steps,
            navigation_runs: 0,
            navigation_steps: 0,
            cost_steps: 0,
            cost_hypotheses: Vec::new(),
            jacobian: Default::default(),
        };
        let r = localization(
            world,
            &AgentModels::single(decoder, area),
            &cal.calibration,
            spec.hypotheses,
            &global_spec,
            spec.seed.wrapping_add(800),
        )?;
        let check = WorldCheck {
            world: world.name().to_string(),
            validation_mse: entry.meta.training.final_val_loss,
            inflation: cal.calibration.inflation,
            calibration_reused: cal.reused,
            spec: *spec,
            global: r.summary(),
            floor: summarize_floor(&r.floor),
            seconds: t0.elapsed().as_secs_f64(),
        };
        let path = check_path(dir, world.name());
        // Staged, so a full disk never leaves half a check beside the bank.
        aifnav_nn::staged_file::write_bytes(
            &path,
            serde_json::to_string_pretty(&check)?.as_bytes(),
        )
        .with_context(|| format!("writing the bank check {}", path.display()))?;
        out.push(check);
    }
    Ok(out)
}
