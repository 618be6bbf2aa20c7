//! Experiment 3 (thesis figs. 10-13): navigation by active inference.
//!
//! Each run: the robot starts uniform in `[-lim, lim]^2` with belief and
//! action at its true start (docs/thesis.md, 'Inference loop'), the goal is
//! the rendered frame at a position uniform over the area, and every step the
//! agent sees the camera frame at the robot's pose, updates belief and action (eqs. 5-7)
//! and the env moves the robot to the action's target (stopped at contacts):
//! one [`rollout()`] of a fixed length. Runs are independent and run in
//! parallel (rayon), each with its own [`Agent`] and env.

use aifnav_agent::{Agent, AgentConfig, AgentModels, fixed_length_env, rollout};
use aifnav_env::{Pose, ResetOptions, Task, World};
use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::sampling::free_position;
use super::stopwatch::Stopwatch;

/// One navigation experiment.
#[derive(Debug, Clone, Serialize)]
pub struct NavigationSpec {
    /// Starts are uniform in `[-lim, lim]^2`.
    pub lim: f64,
    /// Number of runs.
    pub runs: usize,
    /// Steps per run.
    pub steps: usize,
    /// Agent parameters.
    pub config: AgentConfig,
    /// Seed of starts and goals.
    pub seed: u64,
}

/// What a navigation experiment measured.
#[derive(Debug, Clone, Serialize)]
pub struct NavigationResult {
    /// World name.
    pub world: String,
    /// The spec it ran.
    pub spec: NavigationSpec,
    /// Start positions, metres.
    pub start: Vec<[f64; 2]>,
    /// Goal positions, metres.
    pub goal: Vec<[f64; 2]>,
    /// Robot positions per run and step (`steps + 1`, from the start).
    pub positions: Vec<Vec<[f64; 2]>>,
    /// Beliefs per run and step (`steps + 1`), metres.
    pub beliefs: Vec<Vec<[f64; 2]>>,
    /// Distance robot-goal per run and step, metres.
    pub errors: Vec<Vec<f64>>,
    /// Steps in which the agent refused a non-finite update (all runs).
    pub nonfinite_steps: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Process CPU time, seconds (all threads), when known.
    pub cpu_seconds: Option<f64>,
}

struct Run {
    positions: Vec<[f64; 2]>,
    beliefs: Vec<[f64; 2]>,
    nonfinite: usize,
}

fn one_run(
    world: &World,
    models: &AgentModels,
    config: &AgentConfig,
    start: [f64; 2],
    goal: [f64; 2],
    steps: usize,
) -> Result<Run> {
    let yaw = world.spec().start_yaw;
    let mut env = fixed_length_env(world.clone(), Task::Navigation, steps).build()?;
    let options = ResetOptions {
        pose: Some(Pose::new(start[0], start[1], yaw)),
        goal: Some(Pose::new(goal[0], goal[1], yaw)),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options)?;
    let mut agent = Agent::new(models.clone(), config.clone())?;
    agent.reset(start)?;
    let mut run = Run {
        positions: vec![start],
        beliefs: vec![start],
        nonfinite: 0,
    };
    for step in rollout(&mut agent, &mut env, steps)? {
        let step = step?;
        if !step.record.health.is_ok() {
            run.nonfinite += 1;
        }
        run.positions.push([step.pose_after.x, step.pose_after.y]);
        run.beliefs.push(step.record.belief_m);
    }
    Ok(run)
}

/// Runs one navigation experiment in `world` (the models' decoder of the
/// world's class is used; without a classifier, `config.initial_context`).
pub fn run(world: &World, models: &AgentModels, spec: &NavigationSpec) -> Result<NavigationResult> {
    let t0 = Stopwatch::start();
    let sampler = fixed_length_env(world.clone(), Task::Navigation, spec.steps).build()?;
    let scene = sampler.scene();
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut start = Vec::with_capacity(spec.runs);
    let mut goal = Vec::with_capacity(spec.runs);
    for _ in 0..spec.runs {
        start.push(free_position(scene, spec.lim, &mut rng)?);
        goal.push(free_position(scene, f64::INFINITY, &mut rng)?);
    }
    let runs = start
        .par_iter()
        .zip(&goal)
        .map(|(&s, &g)| one_run(world, models, &spec.config, s, g, spec.steps))
        .collect::<Result<Vec<_>>>()?;
    let errors = runs
        .iter()
        .zip(&goal)
        .map(|(r, g)| {
            r.positions
                .iter()
                .map(|p| (p[0] - g[0]).hypot(p[1] - g[1]))
                .collect()
        })
        .collect();
    Ok(NavigationResult {
        world: world.name().to_string(),
        spec: spec.clone(),
        nonfinite_steps: runs.iter().map(|r| r.nonfinite).sum(),
        positions: runs.iter().map(|r| r.positions.clone()).collect(),
        beliefs: runs.into_iter().map(|r| r.beliefs).collect(),
        errors,
        start,
        goal,
        seconds: t0.seconds(),
        cpu_seconds: t0.cpu_seconds(),
    })
}
