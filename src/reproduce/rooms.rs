//! Beyond the thesis: localization and navigation in `(x, y, heading)` in
//! the rooms walled on every side (`busy_room`, `sparse_room`), on real
//! rendered frames with poses and headings uniform over the room.
//!
//! Per room, with the rooms' own bank (3-DoF decoders):
//! 1. **Calibration**: the 3x3 Laplace covariance's inflation fitted on
//!    held-out frames ([`aifnav_agent::uncertainty::calibrate`]), and its
//!    coverage checked on as many other held-out frames: the share whose
//!    truth lies in the 95% region (`chi^2_3`).
//! 2. **Localization** from the seeded cover of `(x, y, heading)`: `runs`
//!    env episodes reset at uniform poses (the env samples the heading), one
//!    [`aifnav_agent::rollout()`] of `steps` each; measured: the share within
//!    0.10 m and 2 degrees at the last step, the medians of the final
//!    position and heading errors, steps to converge, and the cost per
//!    hypothesis-step on one core.
//! 3. **Navigation by driving**: start and goal poses sampled by the env,
//!    the agent in `action_mode = drive` (turn, then forward, stopped by
//!    rapier at contact); success: the env terminated within 0.25 m and 10
//!    degrees of the goal.

use std::path::{Path, PathBuf};

use aifnav_agent::uncertainty::{
    CalibrationConfig, Mat, calibrate, calibration_samples, chi2_quantile, coverage, mahalanobis2,
};
use aifnav_agent::{
    ActionMode, Agent, AgentConfig, AgentModels, GlobalConfig, ObservedImage, StepRecord,
    fixed_length_env, rollout,
};
use aifnav_env::{EnvBuilder, Frame, Pose, ResetOptions, Task, World, heading_error};
use aifnav_nn::jacobian_pass::JacobianPrecision;
use aifnav_train::profile::Profile;
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use serde::Serialize;

use crate::bank_training::TrainedModel;
use crate::step_cost::{StepCost, step_cost};

use super::ExperimentSizes;
use super::report::{Timing, render_rooms};
use super::section_training::{SectionTraining, decoder_profile};
use super::stats::{TOL_TIGHT_M, median, share};
use super::stopwatch::Stopwatch;

/// The rooms' heading tolerance of a localization success: 2 degrees.
pub const HEADING_TOL_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// Sizes and settings of the room experiments.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoomSpec {
    /// Hypotheses `K` of localization and navigation.
    pub hypotheses: usize,
    /// Held-out frames the calibration is fitted on.
    pub calibration_frames: usize,
    /// Other held-out frames its coverage is checked on.
    pub coverage_frames: usize,
    /// Localization runs per room.
    pub localization_runs: usize,
    /// Localization steps (target: converged within 30).
    pub localization_steps: usize,
    /// Navigation runs per room.
    pub navigation_runs: usize,
    /// Navigation steps (the episode's limit).
    pub navigation_steps: usize,
    /// Steps timed by the one-core cost measurement.
    pub cost_steps: usize,
    /// How the decoders compute the LM steps' Jacobian.
    pub jacobian: JacobianPrecision,
}

impl RoomSpec {
    /// The settings of a profile: 100 localization runs of 30 steps, 50
    /// navigation runs of 80 steps, calibration on 500 frames and its
    /// check on 1,000 (tiny: a handful of each); `K` = 64 (the cover of a
    /// 3-D pose space needs about twice the 2-D one's 32).
    pub fn new(profile: Profile, sizes: &ExperimentSizes) -> Self {
        let tiny = profile == Profile::Tiny;
        Self {
            hypotheses: if tiny { 8 } else { 64 },
            calibration_frames: if tiny { 8 } else { 500 },
            coverage_frames: if tiny { 8 } else { 1000 },
            localization_runs: sizes.localization_runs,
            localization_steps: sizes.localization_steps.min(30),
            navigation_runs: sizes.navigation_runs,
            navigation_steps: if tiny { sizes.navigation_steps } else { 80 },
            cost_steps: if tiny { 2 } else { 10 },
            jacobian: JacobianPrecision::default(),
        }
    }
}

/// What one room's experiments measured.
#[derive(Debug, Clone, Serialize)]
pub struct RoomResult {
    /// The room.
    pub world: String,
    /// The fitted inflation of the Laplace covariance.
    pub inflation: f64,
    /// Share of the check frames inside their 95% region.
    pub coverage_95: f64,
    /// Localization runs.
    pub localization: Vec<RoomRun>,
    /// Navigation runs.
    pub navigation: Vec<DriveRun>,
    /// One core, steady state.
    pub one_core: Option<StepCost>,
}

/// One localization run.
#[derive(Debug, Clone, Serialize)]
pub struct RoomRun {
    /// True pose `(x, y, heading)`.
    pub truth: [f64; 3],
    /// Position error per step, metres.
    pub position_error_m: Vec<f64>,
    /// Heading error per step, radians.
    pub heading_error_rad: Vec<f64>,
    /// The last step's belief.
    pub belief: [f64; 3],
    /// Whether the truth lies in the last step's 95% region.
    pub inside_95: bool,
}

/// One navigation run by driving.
#[derive(Debug, Clone, Serialize)]
pub struct DriveRun {
    /// Start pose.
    pub start: [f64; 3],
    /// Goal pose.
    pub goal: [f64; 3],
    /// Reached within the env's tolerances (the episode terminated).
    pub success: bool,
    /// Steps taken.
    pub steps: usize,
    /// Final distance to the goal, metres.
    pub distance_m: f64,
    /// Final heading error, radians.
    pub heading_error_rad: f64,
    /// Steps whose motion rapier stopped at a contact.
    pub blocked_steps: usize,
}

/// The headline numbers of a room.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RoomSummary {
    /// Localization runs.
    pub runs: usize,
    /// Share within 0.10 m and 2 degrees at the last step.
    pub within_tight: f64,
    /// Median final position error, metres.
    pub median_position_m: f64,
    /// Median final heading error, degrees.
    pub median_heading_deg: f64,
    /// Median steps until the error stays within 0.10 m and 2 degrees, over
    /// the runs that got there.
    pub median_steps: Option<f64>,
    /// Share of the check frames inside their 95% region.
    pub coverage_95: f64,
    /// Navigation runs.
    pub navigation_runs: usize,
    /// Share of navigation runs that reached the goal.
    pub navigation_success: f64,
}

impl RoomResult {
    /// The headline numbers.
    pub fn summary(&self) -> RoomSummary {
        let tight = |r: &RoomRun, i: usize| {
            r.position_error_m[i] <= TOL_TIGHT_M && r.heading_error_rad[i] <= HEADING_TOL_RAD
        };
        let finals: Vec<bool> = self
            .localization
            .iter()
            .map(|r| !r.position_error_m.is_empty() && tight(r, r.position_error_m.len() - 1))
            .collect();
        let steps: Vec<f64> = self
            .localization
            .iter()
            .filter_map(|r| {
                let n = r.position_error_m.len();
                let first_bad_from_end = (0..n).rev().find(|&i| !tight(r, i));
                match first_bad_from_end {
                    None if n > 0 => Some(1.0),
                    Some(i) if i + 1 < n => Some((i + 2) as f64),
                    _ => None,
                }
            })
            .collect();
        let last = |v: &Vec<f64>| v.last().copied().unwrap_or(f64::NAN);
        RoomSummary {
            runs: self.localization.len(),
            within_tight: share(&finals),
            median_position_m: median(
                &self
                    .localization
                    .iter()
                    .map(|r| last(&r.position_error_m))
                    .collect::<Vec<_>>(),
            ),
            median_heading_deg: median(
                &self
                    .localization
                    .iter()
                    .map(|r| last(&r.heading_error_rad).to_degrees())
                    .collect::<Vec<_>>(),
            ),
            median_steps: (!steps.is_empty()).then(|| median(&steps)),
            coverage_95: self.coverage_95,
            navigation_runs: self.navigation.len(),
            navigation_success: share(
                &self
                    .navigation
                    .iter()
                    .map(|r| r.success)
                    .collect::<Vec<_>>(),
            ),
        }
    }
}

fn observed(frames: &[Frame]) -> Vec<ObservedImage<'_>> {
    frames.iter().map(ObservedImage::from).collect()
}

fn coordinates(p: &Pose) -> [f64; 3] {
    [p.x, p.y, p.yaw]
}

/// Frames at `n` poses the env samples (position and heading uniform over
/// the free room), seeded: reset `i` uses `seed + i`.
fn sampled_frames(world: &World, n: usize, seed: u64) -> Result<(Vec<Frame>, Vec<[f64; 3]>)> {
    let mut env = EnvBuilder::new(world.clone()).build()?;
    let mut frames = Vec::with_capacity(n);
    let mut poses = Vec::with_capacity(n);
    for i in 0..n as u64 {
        env.reset_in_place(Some(seed.wrapping_add(i)), ResetOptions::default())?;
        frames.push(env.frame().clone());
        poses.push(coordinates(&env.scene().pose()));
    }
    Ok((frames, poses))
}

/// The global agent config of the rooms: `K` hypotheses, the calibration;
/// the context by the vote, as measured so far (the evidence filter is
/// measured in `--only context`).
fn room_config(
    spec: &RoomSpec,
    action_mode: ActionMode,
    calibration: aifnav_agent::uncertainty::Calibration,
) -> AgentConfig {
    AgentConfig::global()
        .with_global(GlobalConfig {
            hypotheses: spec.hypotheses,
            jacobian: spec.jacobian,
            ..GlobalConfig::default()
        })
        .with_action_mode(action_mode)
        .with_calibration(vec![calibration])
        .with_context(aifnav_agent::ContextRule::Vote)
}

fn localize_run(
    world: &World,
    models: &AgentModels,
    config: &AgentConfig,
    truth: [f64; 3],
    steps: usize,
) -> Result<RoomRun> {
    let mut env = fixed_length_env(world.clone(), Task::Localization, steps).build()?;
    let options = ResetOptions {
        pose: Some(Pose::new(truth[0], truth[1], truth[2])),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options)?;
    let mut agent = Agent::<3>::for_poses(models.clone(), config.clone())?;
    let (x, y) = models.area.denormalize(0.5, 0.5);
    agent.reset([x, y, 0.0])?;
    let records: Vec<StepRecord<3>> = rollout(&mut agent, &mut env, steps)?
        .map(|s| Ok(s?.record))
        .collect::<Result<_>>()?;
    let truth_pose = Pose::new(truth[0], truth[1], truth[2]);
    let heading = |b: &[f64; 3]| heading_error(&Pose::new(b[0], b[1], b[2]), &truth_pose);
    let last = records.last();
    let inside_95 = last.is_some_and(|l| inside_region(l.belief_m, truth, l.covariance_m, 0.95));
    Ok(RoomRun {
        truth,
        position_error_m: records
            .iter()
            .map(|r| (r.belief_m[0] - truth[0]).hypot(r.belief_m[1] - truth[1]))
            .collect(),
        heading_error_rad: records.iter().map(|r| heading(&r.belief_m)).collect(),
        belief: last.map_or([f64::NAN; 3], |l| l.belief_m),
        inside_95,
    })
}

/// Whether `truth` lies in the `confidence` region of `N(estimate, cov)`
/// (the heading difference wrapped).
fn inside_region(
    estimate: [f64; 3],
    truth: [f64; 3],
    cov: Option<Mat<3>>,
    confidence: f64,
) -> bool {
    let e = aifnav_agent::pose::PoseSpace::<3>::difference(estimate, truth);
    cov.and_then(|c| mahalanobis2(e, c))
        .is_some_and(|d| d <= chi2_quantile(confidence, 3))
}

fn drive_run(
    world: &World,
    models: &AgentModels,
    config: &AgentConfig,
    steps: usize,
    seed: u64,
) -> Result<DriveRun> {
    let mut env = EnvBuilder::new(world.clone())
        .task(Task::Navigation)
        .action_mode(ActionMode::Drive)
        .max_episode_steps(steps.max(1))
        .build()?;
    env.reset_in_place(Some(seed), ResetOptions::default())?;
    let start = coordinates(&env.scene().pose());
    let goal = env.goal().map(|g| coordinates(&g)).unwrap_or([f64::NAN; 3]);
    let mut agent = Agent::<3>::for_poses(models.clone(), config.clone())?;
    let (x, y) = models.area.denormalize(0.5, 0.5);
    agent.reset([x, y, 0.0])?;
    let mut taken = 0;
    let mut blocked_steps = 0;
    let mut success = false;
    for step in rollout(&mut agent, &mut env, steps)? {
        let step = step?;
        taken += 1;
        if let Some(t) = &step.transition {
            blocked_steps += usize::from(t.info.blocked);
            success |= t.terminated;
        }
    }
    let info = env.info();
    Ok(DriveRun {
        start,
        goal,
        success,
        steps: taken,
        distance_m: info.distance.unwrap_or(f64::NAN),
        heading_error_rad: info.heading_error.unwrap_or(f64::NAN),
        blocked_steps,
    })
}

/// Runs every experiment of one room with its decoder (index `class` of
/// `models`).
pub fn room(
    world: &World,
    models: &AgentModels,
    class: usize,
    spec: &RoomSpec,
    seed: u64,
) -> Result<RoomResult> {
    if world.pose_dim() != 3 {
        bail!(
            "{} has a fixed heading (reset_heading = \"fixed\"): the room experiments need a world \
             that samples it",
            world.name()
        );
    }
    let decoder = models
        .decoders
        .get(class)
        .ok_or_else(|| anyhow::anyhow!("the rooms' bank has no decoder for class {class}"))?;
    let single = AgentModels::single(decoder.clone(), *world.area());
    // Held-out frames: seeds far from the training sampler's and apart.
    let base = seed.wrapping_mul(1_000_003).wrapping_add(0x5eed_0000);
    let (fit_frames, fit_truth) = sampled_frames(world, spec.calibration_frames, base)?;
    let (check_frames, check_truth) =
        sampled_frames(world, spec.coverage_frames, base.wrapping_add(1 << 32))?;
    let ccfg = CalibrationConfig::default();
    let calibration = calibrate::<3>(
        decoder.as_ref(),
        world.area(),
        &observed(&fit_frames),
        &fit_truth,
        &ccfg,
    )?;
    let check = calibration_samples::<3>(
        decoder.as_ref(),
        world.area(),
        &observed(&check_frames),
        &check_truth,
        &ccfg,
    )?;
    let coverage_95 = coverage(&check, calibration.inflation, 0.95);

    let locate = room_config(spec, ActionMode::Absolute, calibration.clone());
    let (_, truth) = sampled_frames(world, spec.localization_runs, base.wrapping_add(2 << 32))?;
    let localization = truth
        .par_iter()
        .map(|t| localize_run(world, &single, &locate, *t, spec.localization_steps))
        .collect::<Result<Vec<_>>>()?;

    let drive = room_config(spec, ActionMode::Drive, calibration.clone());
    let navigation = (0..spec.navigation_runs as u64)
        .into_par_iter()
        .map(|i| {
            drive_run(
                world,
                &single,
                &drive,
                spec.navigation_steps,
                base.wrapping_add(3 << 32).wrapping_add(i),
            )
        })
        .collect::<Result<Vec<_>>>()?;

    let one_core = match check_frames.first() {
        Some(f) if spec.cost_steps > 0 => {
            let obs = ObservedImage::from(f).to_tensor()?;
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
            pool.install(|| {
                step_cost::<3>(
                    decoder.as_ref(),
                    &obs,
                    &locate.global,
                    &[spec.hypotheses],
                    spec.cost_steps,
                )
            })?
            .into_iter()
            .next()
        }
        _ => None,
    };
    Ok(RoomResult {
        world: world.name().to_string(),
        inflation: calibration.inflation,
        coverage_95,
        localization,
        navigation,
        one_core,
    })
}

/// Writes one row per localization run and one per navigation run.
pub fn write_csv(dir: &Path, r: &RoomResult) -> Result<()> {
    #[derive(Serialize)]
    struct LocRow {
        run: usize,
        x: f64,
        y: f64,
        heading: f64,
        position_error_m: f64,
        heading_error_deg: f64,
        inside_95: bool,
    }
    #[derive(Serialize)]
    struct NavRow {
        run: usize,
        success: bool,
        steps: usize,
        distance_m: f64,
        heading_error_deg: f64,
        blocked_steps: usize,
    }
    let mut w = csv::Writer::from_path(dir.join(format!("rooms_localization_{}.csv", r.world)))?;
    for (run, l) in r.localization.iter().enumerate() {
        w.serialize(LocRow {
            run,
            x: l.truth[0],
            y: l.truth[1],
            heading: l.truth[2],
            position_error_m: l.position_error_m.last().copied().unwrap_or(f64::NAN),
            heading_error_deg: l
                .heading_error_rad
                .last()
                .copied()
                .unwrap_or(f64::NAN)
                .to_degrees(),
            inside_95: l.inside_95,
        })?;
    }
    w.flush()?;
    let mut w = csv::Writer::from_path(dir.join(format!("rooms_navigation_{}.csv", r.world)))?;
    for (run, n) in r.navigation.iter().enumerate() {
        w.serialize(NavRow {
            run,
            success: n.success,
            steps: n.steps,
            distance_m: n.distance_m,
            heading_error_deg: n.heading_error_rad.to_degrees(),
            blocked_steps: n.blocked_steps,
        })?;
    }
    w.flush()?;
    Ok(())
}

/// What `aifnav reproduce --only rooms` needs.
#[derive(Debug, Clone)]
pub struct RoomsConfig {
    /// The rooms' bank (trained in `<out>/models` or reused), the profile
    /// of its training and of the experiment sizes, the seed, the output.
    pub training: SectionTraining,
    /// Experiment sizes.
    pub sizes: ExperimentSizes,
    /// The Jacobian setting.
    pub jacobian: JacobianPrecision,
    /// Hypotheses `K` instead of the profile's.
    pub hypotheses: Option<usize>,
    /// Localization and navigation runs per room instead of the profile's.
    pub runs: Option<usize>,
    /// A bank of the rooms' decoders (busy_room's class 0, sparse_room's 1)
    /// to use instead of training (or reusing) one in `<out>/models`.
    pub models: Option<PathBuf>,
}

/// Everything the rooms' experiments measured.
#[derive(Debug, Clone)]
pub struct RoomsReport {
    /// Profile.
    pub profile: Profile,
    /// Seed.
    pub seed: u64,
    /// The rooms' bank directory.
    pub models_dir: String,
    /// Its training summaries (empty when reused).
    pub trained: Vec<TrainedModel>,
    /// The settings.
    pub spec: RoomSpec,
    /// One per room.
    pub rooms: Vec<RoomResult>,
    /// Wall time per part.
    pub timings: Vec<Timing>,
}

/// Trains (or reuses) the rooms' bank in `<out>/models`, runs every room's
/// experiments and writes their CSVs and `<out>/report.md`.
pub fn run(cfg: &RoomsConfig) -> Result<RoomsReport> {
    let run = &cfg.training;
    std::fs::create_dir_all(&run.out).with_context(|| run.out.display().to_string())?;
    let worlds = vec![World::builtin("busy_room")?, World::builtin("sparse_room")?];
    let (bank, trained, models_dir, timing) = run.bank_or_given(
        cfg.models.as_deref(),
        &worlds,
        true,
        decoder_profile(run.profile),
    )?;
    let decoders = bank.decoders()?;
    let names: Vec<&str> = decoders
        .iter()
        .map(|d| d.meta.worlds[0].name.as_str())
        .collect();
    let rooms: Vec<&str> = worlds.iter().map(|w| w.name()).collect();
    if names != rooms {
        bail!(
            "the bank in {} holds the decoders of {names:?}; the rooms' section needs those of {rooms:?}, \
             in this order (their context classes)",
            models_dir.display()
        );
    }
    let mut timings = vec![timing];
    let models = AgentModels::from_bank_for_poses::<3>(&bank)?;
    let mut spec = RoomSpec::new(run.profile, &cfg.sizes);
    spec.jacobian = cfg.jacobian;
    if let Some(k) = cfg.hypotheses {
        spec.hypotheses = k;
    }
    if let Some(n) = cfg.runs {
        spec.localization_runs = n;
        spec.navigation_runs = n;
    }
    let mut rooms = Vec::new();
    for (class, world) in worlds.iter().enumerate() {
        let t = Stopwatch::start();
        let r = room(world, &models, class, &spec, run.seed)?;
        write_csv(&run.out, &r)?;
        timings.push(Timing::new(&format!("{} experiments", world.name()), &t));
        rooms.push(r);
    }
    let report = RoomsReport {
        profile: run.profile,
        seed: run.seed,
        models_dir: models_dir.display().to_string(),
        trained,
        spec,
        rooms,
        timings,
    };
    let path = run.out.join("report.md");
    std::fs::write(&path, render_rooms(&report)?).with_context(|| path.display().to_string())?;
    Ok(report)
}
