//! The calibration of the global mode's uncertainty (beyond the thesis):
//! the Laplace covariance's inflation of a world's decoder, fitted on
//! held-out rendered frames ([`aifnav_agent::uncertainty::calibrate`]) and
//! saved next to the models as `models/calibration-<world>.json`, reused
//! when its decoder and settings match; checked on as many other frames.

use std::path::Path;
use std::time::Instant;

use aifnav_agent::uncertainty::{
    Calibration, CalibrationConfig, calibrate, calibration_samples, coverage,
};
use aifnav_agent::{GenerativeModel, ObservedImage};
use aifnav_env::{EnvBuilder, Frame, Pose, ResetOptions, World};
use anyhow::{Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::sampling::free_position;

pub use aifnav_agent::calibration_file::{CalibrationFile, calibration_path, load_calibrations};

/// One world's calibration.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationResult {
    /// World.
    pub world: String,
    /// The noise model (inflation, coverage on its frames).
    pub calibration: Calibration,
    /// Read from a matching file instead of fitted.
    pub reused: bool,
    /// Share of other held-out frames (as many as fitted on, their own
    /// poses) whose truth lies inside the calibrated 95% ellipse of the
    /// local optimum next to it: the calibration's out-of-sample check,
    /// with ten times the runs of the localization experiment.
    pub validation_coverage: f64,
    /// Frames of that check.
    pub validation_frames: usize,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Renders frames at `n` free poses uniform over the area, seeded: the env's
/// observation after a reset at each pose.
pub(super) fn render_poses(
    world: &World,
    n: usize,
    seed: u64,
) -> Result<(Vec<Frame>, Vec<[f64; 2]>)> {
    let mut env = EnvBuilder::new(world.clone()).build()?;
    let yaw = world.spec().start_yaw;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut frames = Vec::with_capacity(n);
    let mut truth = Vec::with_capacity(n);
    for _ in 0..n {
        let p = free_position(env.scene(), f64::INFINITY, &mut rng)?;
        let options = ResetOptions {
            pose: Some(Pose::new(p[0], p[1], yaw)),
            ..ResetOptions::default()
        };
        env.reset_in_place(None, options)?;
        frames.push(env.frame().clone());
        truth.push(p);
    }
    Ok((frames, truth))
}

/// Calibrates `decoder` of `world` on `frames` held-out frames (poses from
/// `seed`), or reuses `models_dir/calibration-<world>.json` when it was
/// fitted on the same decoder, frames and seed and has the fit statistics
/// the context evidence needs (a file from before them is refitted, so a
/// reused run and a fresh one choose the same context rule).
pub fn calibrate_world(
    models_dir: &Path,
    world: &World,
    decoder: &dyn GenerativeModel,
    decoder_meta: serde_json::Value,
    frames: usize,
    seed: u64,
) -> Result<CalibrationResult> {
    let t0 = Instant::now();
    let path = calibration_path(models_dir, world.name());
    let (calibration, reused) = match std::fs::read_to_string(&path)
        .ok()
        .and_then(|text| serde_json::from_str::<CalibrationFile>(&text).ok())
    {
        Some(f)
            if f.decoder == decoder_meta
                && f.frames == frames
                && f.seed == seed
                && f.calibration.fit_mse.is_some()
                && f.calibration.validate().is_ok() =>
        {
            (f.calibration, true)
        }
        _ => (
            fit_world(&path, world, decoder, decoder_meta, frames, seed)?,
            false,
        ),
    };
    // The check's poses: another seed than the fit's and the experiments'.
    let (frames_v, truth) = render_poses(world, frames, seed.wrapping_add(1))?;
    let obs: Vec<ObservedImage<'_>> = frames_v.iter().map(ObservedImage::from).collect();
    let config = CalibrationConfig::default();
    let samples = calibration_samples(decoder, world.area(), &obs, &truth, &config)?;
    Ok(CalibrationResult {
        world: world.name().to_string(),
        validation_coverage: coverage(&samples, calibration.inflation, config.confidence),
        validation_frames: frames,
        calibration,
        reused,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Fits the calibration of `decoder` on `frames` held-out frames (poses
/// from `seed`) and writes it to `path`.
fn fit_world(
    path: &Path,
    world: &World,
    decoder: &dyn GenerativeModel,
    decoder_meta: serde_json::Value,
    frames: usize,
    seed: u64,
) -> Result<Calibration> {
    let (frames_v, truth) = render_poses(world, frames, seed)?;
    let obs: Vec<ObservedImage<'_>> = frames_v.iter().map(ObservedImage::from).collect();
    let calibration = calibrate(
        decoder,
        world.area(),
        &obs,
        &truth,
        &CalibrationConfig::default(),
    )?;
    let file = CalibrationFile {
        decoder: decoder_meta,
        frames,
        seed,
        calibration: calibration.clone(),
    };
    std::fs::write(path, serde_json::to_string_pretty(&file)?)
        .with_context(|| path.display().to_string())?;
    Ok(calibration)
}
