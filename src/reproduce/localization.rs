//! Experiment 2 (thesis figs. 6-9): localization by perceptual inference.
//!
//! Each run: a true position uniform over the area, a fixed observation of
//! it (the env's frame after a reset there), and a belief that starts
//! uniform in `[-lim, lim]^2` and descends free energy for `steps` steps
//! (eqs. 3-4). The robot does not move, so the runs are independent
//! perception-only runs; they go through the decoder as one batch
//! ([`free_energy::perceptual_step`] with one observation per hypothesis)
//! instead of one [`aifnav_agent::rollout()`] each: the same update as a
//! single-belief [`aifnav_agent::Agent`] per run, 100 runs in one decoder
//! call.

use std::time::Instant;

use aifnav_agent::GenerativeModel;
use aifnav_agent::free_energy::{self, FreeEnergyParams, is_finite2};
use aifnav_env::{EnvBuilder, Pose, ResetOptions, World};
use anyhow::Result;
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::sampling::{belief_position, free_position};

/// Where the observation of the true pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ObservationSource {
    /// The rendered camera frame at the true pose (the honest setting).
    Camera,
    /// The decoder's own image of the true pose (what the thesis ran).
    Synthetic,
}

impl ObservationSource {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            ObservationSource::Camera => "camera",
            ObservationSource::Synthetic => "synthetic",
        }
    }
}

/// One localization experiment.
#[derive(Debug, Clone, Serialize)]
pub struct LocalizationSpec {
    /// Initial beliefs are uniform in `[-lim, lim]^2`.
    pub lim: f64,
    /// Number of runs.
    pub runs: usize,
    /// Steps per run.
    pub steps: usize,
    /// Where the observed images come from.
    pub source: ObservationSource,
    /// Update parameters (the thesis' localization used `Sigma_o = 1000`).
    pub params: FreeEnergyParams,
    /// Seed of the true poses and initial beliefs.
    pub seed: u64,
}

/// What a localization experiment measured.
#[derive(Debug, Clone, Serialize)]
pub struct LocalizationResult {
    /// World name.
    pub world: String,
    /// The spec it ran.
    pub spec: LocalizationSpec,
    /// True positions, metres.
    pub truth: Vec<[f64; 2]>,
    /// Beliefs per run and step (`steps + 1` entries: the start, then after
    /// every update), metres.
    pub beliefs: Vec<Vec<[f64; 2]>>,
    /// Belief error per run and step, metres.
    pub errors: Vec<Vec<f64>>,
    /// Runs in which a non-finite update was refused at least once.
    pub nonfinite_runs: usize,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Frames as one `(K, 3, H, W)` float tensor in `[0, 1]`.
pub fn frames_tensor(frames: &[aifnav_env::Frame]) -> Result<Tensor> {
    let (w, h) = (frames[0].width(), frames[0].height());
    let plane = 3 * w * h;
    let mut buf = vec![0f32; frames.len() * plane];
    for (f, dst) in frames.iter().zip(buf.chunks_exact_mut(plane)) {
        f.write_chw_f32(dst);
    }
    Ok(Tensor::from_vec(
        buf,
        (frames.len(), 3, h, w),
        &Device::Cpu,
    )?)
}

/// Runs one localization experiment in `world` with its `decoder`.
pub fn run(
    world: &World,
    decoder: &dyn GenerativeModel,
    spec: &LocalizationSpec,
) -> Result<LocalizationResult> {
    let t0 = Instant::now();
    let mut env = EnvBuilder::new(world.clone()).build()?;
    let area = *world.area();
    let yaw = world.spec().start_yaw;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut truth = Vec::with_capacity(spec.runs);
    let mut start = Vec::with_capacity(spec.runs);
    for _ in 0..spec.runs {
        truth.push(free_position(env.scene(), f64::INFINITY, &mut rng)?);
        start.push(belief_position(spec.lim, &mut rng));
    }
    let norm = |p: [f64; 2]| area.normalize(p[0], p[1]);
    let metric = |m: [f64; 2]| {
        let (x, y) = area.denormalize(m[0], m[1]);
        [x, y]
    };
    let obs = match spec.source {
        ObservationSource::Camera => {
            let frames = truth
                .iter()
                .map(|t| {
                    let options = ResetOptions {
                        pose: Some(Pose::new(t[0], t[1], yaw)),
                        ..ResetOptions::default()
                    };
                    env.reset_in_place(None, options)?;
                    Ok(env.frame().clone())
                })
                .collect::<Result<Vec<_>>>()?;
            frames_tensor(&frames)?
        }
        ObservationSource::Synthetic => {
            let t: Vec<[f64; 2]> = truth.iter().map(|&t| norm(t)).collect();
            decoder.predict(&free_energy::belief_tensor(&t)?)?
        }
    };
    let mut mu: Vec<[f64; 2]> = start.iter().map(|&s| norm(s)).collect();
    let mut beliefs: Vec<Vec<[f64; 2]>> = start.iter().map(|&s| vec![s]).collect();
    let mut refused = vec![false; spec.runs];
    for _ in 0..spec.steps {
        let (next, _) = free_energy::perceptual_step(decoder, &mu, &obs, &spec.params)?;
        for (i, n) in next.into_iter().enumerate() {
            // As the agent does: a non-finite update is refused, not propagated.
            if is_finite2(n) {
                mu[i] = n;
            } else {
                refused[i] = true;
            }
            beliefs[i].push(metric(mu[i]));
        }
    }
    let errors = beliefs
        .iter()
        .zip(&truth)
        .map(|(b, t)| b.iter().map(|p| (p[0] - t[0]).hypot(p[1] - t[1])).collect())
        .collect();
    Ok(LocalizationResult {
        world: world.name().to_string(),
        spec: spec.clone(),
        truth,
        beliefs,
        errors,
        nonfinite_runs: refused.iter().filter(|&&r| r).count(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}
