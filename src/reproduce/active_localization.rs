//! Beyond the thesis: active localization and navigation in an aliased
//! world (`aliased_wall`, where one frame fits several poses 4 m apart, or
//! `marked_wall`, where they differ only from the back of the area),
//! `aifnav reproduce --only active`.
//!
//! With the world's own decoder and its calibrated noise model:
//! 1. **Active localization**: `runs` episodes from uniform poses (the env
//!    samples them), the global mode's `K` hypotheses from the seeded cover,
//!    one move per step by each strategy: the expected-free-energy policy,
//!    random moves (uniform over the same candidate moves, seeded per run),
//!    a fixed sweep, standing still. Resolved: the truth's mode (the
//!    hypotheses within [`TRUTH_MODE_M`] of it) holds at least
//!    [`RESOLVED_WEIGHT`] of the weight and its weighted mean is within
//!    [`TOL_TIGHT_M`] of the truth ([`weight_near_truth`]); measured: the
//!    steps (frames seen) until then.
//! 2. **Navigation from an ambiguous start**: starts uniform in the aliased
//!    band near the wall, goals uniform in the band far from it (where an
//!    end of the pattern or the marks are in view, so that the goal frame
//!    names one pose); success: within 0.25 m of the goal (the env
//!    terminates). The
//!    expected-free-energy policy against the global mode's
//!    localize-then-move (goal seeking from its best hypothesis).
//! 3. **The cost of one decision** on one core: an agent step under the
//!    expected-free-energy policy minus one under standing still (the same
//!    perception), beside that perception step (the anchor), `K` = 32.

use std::path::{Path, PathBuf};

use aifnav_agent::context::ContextNoise;
use aifnav_agent::hypothesis_weights::{HypothesisFilter, HypothesisWeights};
use aifnav_agent::perception::{HypothesisPercept, Percept};
use aifnav_agent::policy::{ActionSpace, EfeConfig, ExpectedFreeEnergy, Policy, PolicyInput};
use aifnav_agent::policy_rule::MovesConfig;
use aifnav_agent::uncertainty::{Calibration, CalibrationConfig, calibrate};
use aifnav_agent::{
    ActionMode, AgentConfig, AgentModels, ContextRule, GlobalConfig, ObservedImage, PolicyRule,
    RolloutStep, StepRecord, rollout,
};
use aifnav_env::{EnvBuilder, Frame, Pose, ResetOptions, Task, World};
use aifnav_train::profile::Profile;
use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::bank_training::TrainedModel;
use crate::report::plots;

use super::global::cover_agent;
use super::report::Timing;
use super::section_training::{SectionTraining, decoder_profile};
use super::stats::{TOL_TIGHT_M, median};
use super::stopwatch::Stopwatch;

mod decision_cost;
mod run_figure;
mod spec;
mod summary;
mod temperature;
mod view_reach;

pub use decision_cost::{DecisionCost, decision_cost};
use run_figure::draw_run_figure;
pub use run_figure::{RunFigure, figure_run};
pub use spec::ActiveSpec;
pub use summary::{
    ReachSummary, StrategySummary, resolved_before_bound, summarize, summarize_reach,
};
pub use temperature::{TRUTH_MODE_M, TemperatureFit, fit_temperature};
pub use view_reach::{DIFFERING_SHARE, ViewReach};

/// The most grid poses the bound ([`ViewReach`]) renders: its grid is
/// 0.1 m up to a 2,500 m^2 area, coarser beyond.
pub const MAX_REACH_POSES: f64 = 250_000.0;

/// The weight the hypotheses near the truth must hold to call a run
/// resolved.
pub const RESOLVED_WEIGHT: f64 = 0.95;

/// How a localization run moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// The move of least expected free energy.
    ExpectedFreeEnergy,
    /// A move drawn uniformly from the same candidates (standing still
    /// excluded), seeded per run.
    Random,
    /// The fixed sweep [`SWEEP`], cycled.
    Sweep,
    /// No move.
    Still,
}

impl Strategy {
    /// Every strategy, in the report's order.
    pub const ALL: [Strategy; 4] = [
        Strategy::ExpectedFreeEnergy,
        Strategy::Random,
        Strategy::Sweep,
        Strategy::Still,
    ];

    /// The name in CSVs and the report.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::ExpectedFreeEnergy => "efe",
            Strategy::Random => "random",
            Strategy::Sweep => "sweep",
            Strategy::Still => "still",
        }
    }
}

/// The fixed sweep, metres per step: a square of 2 m sides (right, back,
/// left, forward), blind to what is seen.
pub const SWEEP: [[f64; 2]; 16] = [
    [0.5, 0.0],
    [0.5, 0.0],
    [0.5, 0.0],
    [0.5, 0.0],
    [0.0, -0.5],
    [0.0, -0.5],
    [0.0, -0.5],
    [0.0, -0.5],
    [-0.5, 0.0],
    [-0.5, 0.0],
    [-0.5, 0.0],
    [-0.5, 0.0],
    [0.0, 0.5],
    [0.0, 0.5],
    [0.0, 0.5],
    [0.0, 0.5],
];

/// One localization run.
#[derive(Debug, Clone, Serialize)]
pub struct LocalizationRun {
    /// How it moved.
    pub strategy: Strategy,
    /// Run index (the same start for every strategy).
    pub run: usize,
    /// The start pose, metres.
    pub start: [f64; 2],
    /// Frames seen until resolved (1 = the first frame), `None` when not
    /// within the run's steps.
    pub steps_to_resolve: Option<usize>,
    /// The weight of the truth's mode at the first step
    /// ([`weight_near_truth`]).
    pub first_weight: f64,
    /// The entropy of the weights at the first step, nats.
    pub first_entropy: f64,
    /// The best hypothesis' position error at the last step, metres.
    pub final_error_m: f64,
    /// Steps the env shortened a move (area boundary).
    pub blocked_steps: usize,
}

/// One navigation run.
#[derive(Debug, Clone, Serialize)]
pub struct NavigationRun {
    /// `efe` or `global` (goal seeking).
    pub policy: String,
    /// Run index.
    pub run: usize,
    /// Start and goal, metres.
    pub start: [f64; 2],
    /// Goal, metres.
    pub goal: [f64; 2],
    /// Reached within the env's 0.25 m.
    pub success: bool,
    /// Steps taken.
    pub steps: usize,
    /// Final distance to the goal, metres.
    pub distance_m: f64,
}

/// What the experiments measured.
#[derive(Debug, Clone, Serialize)]
pub struct ActiveResult {
    /// The world.
    pub world: String,
    /// The calibration's inflation and fit MSE.
    pub calibration: Calibration,
    /// The weights' fitted temperature.
    pub temperature: TemperatureFit,
    /// Every localization run.
    pub localization: Vec<LocalizationRun>,
    /// Every navigation run.
    pub navigation: Vec<NavigationRun>,
    /// The decision cost, one core.
    pub cost: Option<DecisionCost>,
    /// Per localization run index, the fewest frames until one can name
    /// the pose ([`ViewReach::frames_from`] with the longest candidate
    /// move): a bound on every strategy.
    pub reach_frames: Vec<Option<usize>>,
    /// The share of the area's poses whose frame names the pose.
    pub unique_share: f64,
}

/// Frames at `n` poses the env samples (uniform over the free area),
/// seeded: reset `i` uses `seed + i`.
fn sampled_frames(world: &World, n: usize, seed: u64) -> Result<(Vec<Frame>, Vec<[f64; 2]>)> {
    let mut env = EnvBuilder::new(world.clone()).build()?;
    let mut frames = Vec::with_capacity(n);
    let mut poses = Vec::with_capacity(n);
    for i in 0..n as u64 {
        env.reset_in_place(Some(seed.wrapping_add(i)), ResetOptions::default())?;
        frames.push(env.frame().clone());
        let p = env.scene().pose();
        poses.push([p.x, p.y]);
    }
    Ok((frames, poses))
}

/// The weight of the truth's mode when it is resolved there: the
/// hypotheses within [`TRUTH_MODE_M`] of the true pose (the aliased copies
/// are 4 m away) form its mode; its weight counts when the mode's weighted
/// mean position is within [`TOL_TIGHT_M`] of the truth, else 0 (0 without
/// weights).
pub fn weight_near_truth(r: &StepRecord<2>, truth: [f64; 2]) -> f64 {
    let (mut w, mut x, mut y) = (0.0, 0.0, 0.0);
    for h in &r.hypotheses {
        if let Some(wk) = h.weight
            && (h.belief_m[0] - truth[0]).hypot(h.belief_m[1] - truth[1]) <= TRUTH_MODE_M
        {
            w += wk;
            x += wk * h.belief_m[0];
            y += wk * h.belief_m[1];
        }
    }
    if w > 0.0 && (x / w - truth[0]).hypot(y / w - truth[1]) <= TOL_TIGHT_M {
        w
    } else {
        0.0
    }
}

/// The agent config of a strategy: the global mode with `K` hypotheses,
/// relative moves, the calibration, the weights' temperature.
pub fn strategy_config(
    spec: &ActiveSpec,
    calibration: &Calibration,
    temperature: f64,
    policy: PolicyRule,
) -> AgentConfig {
    AgentConfig::global()
        .with_hypothesis_temperature(temperature)
        .with_hypothesis_filter(spec.hypothesis_filter)
        .with_global(spec.global_config())
        .with_action_mode(ActionMode::Delta)
        .with_calibration(vec![calibration.clone()])
        .with_context(ContextRule::Vote)
        .with_policy(policy)
}

/// The policy of `strategy` in run `run` (the random moves seeded by it).
fn strategy_policy(spec: &ActiveSpec, strategy: Strategy, run_seed: u64) -> Result<PolicyRule> {
    Ok(match strategy {
        Strategy::ExpectedFreeEnergy => PolicyRule::ExpectedFreeEnergy(spec.efe.clone()),
        Strategy::Random => {
            let candidates = spec.efe.moves::<2>()?;
            let moving: Vec<[f64; 2]> = candidates
                .into_iter()
                .filter(|m| m.iter().any(|v| *v != 0.0))
                .collect();
            let mut rng = ChaCha8Rng::seed_from_u64(run_seed);
            PolicyRule::ScriptedMoves(MovesConfig {
                moves: (0..spec.localization_steps.max(spec.navigation_steps))
                    .map(|_| moving[rng.random_range(0..moving.len())].to_vec())
                    .collect(),
            })
        }
        Strategy::Sweep => PolicyRule::ScriptedMoves(MovesConfig {
            moves: SWEEP.iter().map(|m| m.to_vec()).collect(),
        }),
        Strategy::Still => PolicyRule::ScriptedMoves(MovesConfig {
            moves: vec![vec![0.0, 0.0]],
        }),
    })
}

#[allow(clippy::too_many_arguments)]
fn localize_run(
    world: &World,
    models: &AgentModels,
    spec: &ActiveSpec,
    calibration: &Calibration,
    temperature: f64,
    strategy: Strategy,
    run: usize,
    seed: u64,
    mut trace: Option<&mut Vec<RolloutStep<2>>>,
) -> Result<LocalizationRun> {
    let mut env = EnvBuilder::new(world.clone())
        .task(Task::Localization)
        .max_episode_steps(spec.localization_steps.max(1))
        .build()?;
    env.reset_in_place(Some(seed), ResetOptions::default())?;
    let start = env.scene().pose();
    let policy = strategy_policy(spec, strategy, seed ^ 0x7a4d_0f5e)?;
    let mut agent = cover_agent(
        models,
        strategy_config(spec, calibration, temperature, policy),
    )?;
    let mut steps_to_resolve = None;
    let (mut first_weight, mut first_entropy) = (f64::NAN, f64::NAN);
    let mut final_error_m = f64::NAN;
    let mut blocked_steps = 0;
    let mut r = rollout(&mut agent, &mut env, spec.localization_steps)?;
    while let Some(step) = r.step()? {
        if let Some(t) = trace.as_deref_mut() {
            t.push(step.clone());
        }
        let w = weight_near_truth(&step.record, [step.pose.x, step.pose.y]);
        if step.record.step == 1 {
            first_weight = w;
            first_entropy = step.record.hypothesis_entropy.unwrap_or(f64::NAN);
        }
        final_error_m = step.record.pose_error_m.unwrap_or(f64::NAN);
        blocked_steps += usize::from(step.transition.as_ref().is_some_and(|t| t.info.blocked));
        if w >= RESOLVED_WEIGHT {
            steps_to_resolve = Some(step.record.step);
            break;
        }
    }
    Ok(LocalizationRun {
        strategy,
        run,
        start: [start.x, start.y],
        steps_to_resolve,
        first_weight,
        first_entropy,
        final_error_m,
        blocked_steps,
    })
}

/// A pose uniform in the area's `x` and in `[y_lo, y_hi]`.
fn pose_in_band(world: &World, rng: &mut ChaCha8Rng, y_lo: f64, y_hi: f64) -> Pose {
    let a = world.area();
    // Keep the robot's footprint off the area's edge.
    let m = 0.3;
    Pose::new(
        rng.random_range(a.x[0] + m..a.x[1] - m),
        rng.random_range(y_lo.max(a.y[0] + m)..y_hi.min(a.y[1] - m)),
        world.spec().start_yaw,
    )
}

#[allow(clippy::too_many_arguments)]
fn navigation_run(
    world: &World,
    models: &AgentModels,
    spec: &ActiveSpec,
    calibration: &Calibration,
    temperature: f64,
    efe: bool,
    run: usize,
    seed: u64,
) -> Result<NavigationRun> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let a = world.area();
    let start = pose_in_band(world, &mut rng, spec.start_min_y, a.y[1]);
    let goal = pose_in_band(world, &mut rng, a.y[0], spec.goal_max_y);
    let mut env = EnvBuilder::new(world.clone())
        .task(Task::Navigation)
        .max_episode_steps(spec.navigation_steps.max(1))
        .build()?;
    env.reset_in_place(
        None,
        ResetOptions {
            pose: Some(start),
            goal: Some(goal),
            ..ResetOptions::default()
        },
    )?;
    let policy = if efe {
        PolicyRule::ExpectedFreeEnergy(EfeConfig {
            goal_pose_sd_m: Some(NAVIGATION_GOAL_SD_M),
            ..spec.efe.clone()
        })
    } else {
        PolicyRule::Auto
    };
    let mut agent = cover_agent(
        models,
        strategy_config(spec, calibration, temperature, policy),
    )?;
    let mut success = false;
    let mut steps = 0;
    let mut r = rollout(&mut agent, &mut env, spec.navigation_steps)?;
    while let Some(step) = r.step()? {
        steps += 1;
        success |= step.transition.as_ref().is_some_and(|t| t.terminated);
    }
    let end = env.scene().pose();
    Ok(NavigationRun {
        policy: if efe { "efe" } else { "global" }.into(),
        run,
        start: [start.x, start.y],
        goal: [goal.x, goal.y],
        success,
        steps,
        distance_m: end.distance(&goal),
    })
}

/// The navigation's preference over poses around the goal image's own
/// localization, metres: the success radius.
pub const NAVIGATION_GOAL_SD_M: f64 = 0.25;

/// The base of the experiments' seeds: far from the training sampler's
/// (held-out frames).
fn held_out_seed(seed: u64) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(0xac71_0000)
}

/// The seed of localization run `run` (the same start for every strategy).
fn localization_seed(base: u64, run: usize) -> u64 {
    base.wrapping_add(1 << 32).wrapping_add(run as u64)
}

/// Runs every experiment in `world` with `models` (its one decoder).
pub fn experiments(
    world: &World,
    models: &AgentModels,
    spec: &ActiveSpec,
    seed: u64,
) -> Result<ActiveResult> {
    let decoder = models
        .decoders
        .first()
        .ok_or_else(|| anyhow::anyhow!("the bank has no decoder"))?;
    let base = held_out_seed(seed);
    let (frames, truth) = sampled_frames(world, spec.calibration_frames, base)?;
    let observed: Vec<ObservedImage<'_>> = frames.iter().map(ObservedImage::from).collect();
    let calibration = calibrate::<2>(
        decoder.as_ref(),
        world.area(),
        &observed,
        &truth,
        &CalibrationConfig::default(),
    )?;
    let (t_frames, t_truth) =
        sampled_frames(world, spec.temperature_frames, base.wrapping_add(3 << 32))?;
    let temperature = fit_temperature(models, spec, &calibration, &t_frames, &t_truth)?;
    let tau = temperature.temperature;
    let reach = ViewReach::new(world, spec.reach_cell_m)?;
    let longest = spec
        .efe
        .moves::<2>()?
        .iter()
        .map(|m| m[0].abs().max(m[1].abs()))
        .fold(0.0, f64::max);
    let jobs: Vec<(Strategy, usize)> = Strategy::ALL
        .iter()
        .flat_map(|&s| (0..spec.localization_runs).map(move |i| (s, i)))
        .collect();
    let localization = jobs
        .par_iter()
        .map(|&(s, i)| {
            localize_run(
                world,
                models,
                spec,
                &calibration,
                tau,
                s,
                i,
                localization_seed(base, i),
                None,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let reach_frames = (0..spec.localization_runs)
        .map(|i| {
            let start = localization
                .iter()
                .find(|l| l.run == i)
                .expect("every run index")
                .start;
            reach.frames_from(start, longest)
        })
        .collect();
    let nav_jobs: Vec<(bool, usize)> = [true, false]
        .iter()
        .flat_map(|&e| (0..spec.navigation_runs).map(move |i| (e, i)))
        .collect();
    let navigation = nav_jobs
        .par_iter()
        .map(|&(efe, i)| {
            let run_seed = base.wrapping_add(2 << 32).wrapping_add(i as u64);
            navigation_run(world, models, spec, &calibration, tau, efe, i, run_seed)
        })
        .collect::<Result<Vec<_>>>()?;
    let cost = if spec.cost_steps > 0 {
        // An aliased view: near the wall, near the middle.
        let mut env = EnvBuilder::new(world.clone()).build()?;
        env.reset_in_place(
            None,
            ResetOptions {
                pose: Some(Pose::new(
                    spec.cost_pose[0],
                    spec.cost_pose[1],
                    world.spec().start_yaw,
                )),
                ..ResetOptions::default()
            },
        )?;
        let frame = env.frame().clone();
        let p = env.scene().pose();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        Some(pool.install(|| decision_cost(models, spec, &calibration, tau, &frame, [p.x, p.y]))?)
    } else {
        None
    };
    Ok(ActiveResult {
        world: world.name().to_string(),
        calibration,
        temperature,
        localization,
        navigation,
        cost,
        reach_frames,
        unique_share: reach.unique_share(),
    })
}

/// What `aifnav reproduce --only active` needs.
#[derive(Debug, Clone)]
pub struct ActiveConfig {
    /// The world's bank (trained in `<out>/models` or reused, unless
    /// `models` is given), the profile of its training and of the
    /// experiment sizes, the seed, the output.
    pub training: SectionTraining,
    /// The aliased world: `aliased_wall` or `marked_wall` (or a world file
    /// of the kind: a wall facing `+y`, see [`ActiveSpec::new`]).
    pub world: World,
    /// A bank of the aliased world's decoder to use instead of training
    /// (or reusing) one in `<out>/models`.
    pub models: Option<PathBuf>,
    /// Runs per strategy instead of the profile's.
    pub runs: Option<usize>,
    /// The expected-free-energy policy's search depth.
    pub horizon: usize,
    /// The expected-free-energy policy's straight-line reach instead of
    /// its default.
    pub reach: Option<usize>,
    /// LM steps per frame instead of the spec's.
    pub lm_steps_per_frame: Option<usize>,
    /// The weights' filter instead of the spec's (`Some(None)`: each
    /// frame alone).
    pub hypothesis_filter: Option<Option<HypothesisFilter>>,
}

/// Everything the experiments measured, with how.
#[derive(Debug, Clone)]
pub struct ActiveReport {
    /// Profile.
    pub profile: Profile,
    /// Seed.
    pub seed: u64,
    /// The bank directory.
    pub models_dir: String,
    /// Its training summaries (empty when reused).
    pub trained: Vec<TrainedModel>,
    /// The settings.
    pub spec: ActiveSpec,
    /// The results.
    pub result: ActiveResult,
    /// The figure of one run.
    pub figure: Option<RunFigure>,
    /// Wall time per part.
    pub timings: Vec<Timing>,
}

/// Trains (or reuses) the aliased world's bank, runs the experiments and
/// writes `localization.csv`, `navigation.csv`, `summary.json`,
/// `one_run.png` and `report.md` under `<out>`.
pub fn run(cfg: &ActiveConfig) -> Result<ActiveReport> {
    let run = &cfg.training;
    let world = &cfg.world;
    if !world.spec().reset_heading.is_fixed() {
        bail!(
            "the active section's worlds have a fixed heading (poses (x, y)); {} samples the \
             heading at reset",
            world.name()
        );
    }
    let mut spec = ActiveSpec::new(run.profile, world);
    spec.efe.horizon = cfg.horizon;
    if let Some(r) = cfg.reach {
        spec.efe.reach = r;
    }
    if let Some(n) = cfg.lm_steps_per_frame {
        spec.lm_steps_per_frame = n;
    }
    if let Some(f) = cfg.hypothesis_filter {
        spec.hypothesis_filter = f;
    }
    if let Some(n) = cfg.runs {
        spec.localization_runs = n;
        spec.navigation_runs = n.div_ceil(2);
    }
    spec.validate()?;
    std::fs::create_dir_all(&run.out).with_context(|| run.out.display().to_string())?;
    let (bank, trained, models_dir, timing) = run.bank_or_given(
        cfg.models.as_deref(),
        std::slice::from_ref(world),
        false,
        decoder_profile(run.profile),
    )?;
    let decoders = bank.decoders()?;
    if decoders.len() != 1 || decoders[0].meta.worlds[0].name != world.name() {
        bail!(
            "the bank in {} must hold exactly one decoder, trained on {} (train one with \
             `aifnav train --world {} --out DIR`)",
            models_dir.display(),
            world.name(),
            world.name()
        );
    }
    let mut timings = vec![timing];
    let models = AgentModels::from_bank(&bank)?;
    let t = Stopwatch::start();
    let result = experiments(world, &models, &spec, run.seed)?;
    timings.push(Timing::new("experiments", &t));
    write_csv(&run.out, &result, &spec)?;
    let figure = draw_run_figure(world, &models, &spec, &result, run.seed, &run.out)?;
    let report = ActiveReport {
        profile: run.profile,
        seed: run.seed,
        models_dir: models_dir.display().to_string(),
        trained,
        spec,
        result,
        figure: Some(figure),
        timings,
    };
    let path = run.out.join("report.md");
    std::fs::write(&path, super::report::render_active(&report)?)
        .with_context(|| path.display().to_string())?;
    Ok(report)
}

/// Writes one row per run (`localization.csv`, `navigation.csv`) and the
/// summaries and cost (`summary.json`).
pub fn write_csv(dir: &Path, r: &ActiveResult, spec: &ActiveSpec) -> Result<()> {
    let path = dir.join("localization.csv");
    let mut w = csv::Writer::from_path(&path).with_context(|| path.display().to_string())?;
    w.write_record([
        "strategy",
        "run",
        "start_x",
        "start_y",
        "steps_to_resolve",
        "first_weight",
        "first_entropy",
        "final_error_m",
        "blocked_steps",
        "reach_frames",
    ])?;
    for l in &r.localization {
        w.write_record([
            l.strategy.name().to_string(),
            l.run.to_string(),
            l.start[0].to_string(),
            l.start[1].to_string(),
            l.steps_to_resolve.map_or(String::new(), |s| s.to_string()),
            l.first_weight.to_string(),
            l.first_entropy.to_string(),
            l.final_error_m.to_string(),
            l.blocked_steps.to_string(),
            r.reach_frames
                .get(l.run)
                .copied()
                .flatten()
                .map_or(String::new(), |f| f.to_string()),
        ])?;
    }
    w.flush()?;
    let path = dir.join("navigation.csv");
    let mut w = csv::Writer::from_path(&path).with_context(|| path.display().to_string())?;
    w.write_record([
        "policy",
        "run",
        "start_x",
        "start_y",
        "goal_x",
        "goal_y",
        "success",
        "steps",
        "distance_m",
    ])?;
    for n in &r.navigation {
        w.write_record([
            n.policy.clone(),
            n.run.to_string(),
            n.start[0].to_string(),
            n.start[1].to_string(),
            n.goal[0].to_string(),
            n.goal[1].to_string(),
            n.success.to_string(),
            n.steps.to_string(),
            n.distance_m.to_string(),
        ])?;
    }
    w.flush()?;
    let summaries: Vec<StrategySummary> = Strategy::ALL
        .iter()
        .map(|&s| summarize(&r.localization, s))
        .collect();
    let path = dir.join("summary.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&serde_json::json!({
            "localization": summaries,
            "reach": summarize_reach(r, spec.localization_steps),
            "cost": r.cost,
            "inflation": r.calibration.inflation,
            "temperature": r.temperature,
            "lm_steps_per_frame": spec.lm_steps_per_frame,
            "hypothesis_filter": spec.hypothesis_filter,
        }))?,
    )
    .with_context(|| path.display().to_string())?;
    Ok(())
}
