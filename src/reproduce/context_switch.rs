//! Experiment 5 (thesis fig. 14): context switching in `two_walls`.
//!
//! The robot stands still; for the first `turn_step` steps it faces the
//! squares wall (+y), then the env turns it by pi to face the circles wall
//! (one [`rollout()`], the turn a scripted [`aifnav_agent::Rollout::drive`]). The
//! agent labels every frame with the classifier (eq. 9) and uses the mode
//! of its last n labels (eq. 8); we record the memory's class shares per
//! step and the step at which the active decoder changed. Under the
//! evidence rule (the config's `context`), the filter's posterior per step
//! instead.

use std::time::Instant;

use aifnav_agent::{Agent, AgentConfig, AgentModels, RolloutStep, fixed_length_env, rollout};
use aifnav_env::{Action, Pose, ResetOptions, Task, World};
use anyhow::{Result, bail};
use serde::Serialize;

/// The context-switch run.
#[derive(Debug, Clone, Serialize)]
pub struct ContextSwitchSpec {
    /// Total steps (thesis: 30).
    pub steps: usize,
    /// Steps facing the first wall before the turn (thesis: 14).
    pub turn_step: usize,
    /// Where the robot stands, metres.
    pub position: [f64; 2],
    /// Agent parameters (memory n = 10 in the thesis).
    pub config: AgentConfig,
}

/// What the run measured.
#[derive(Debug, Clone, Serialize)]
pub struct ContextSwitchResult {
    /// The spec it ran.
    pub spec: ContextSwitchSpec,
    /// Classifier label per step.
    pub labels: Vec<usize>,
    /// Class shares of the memory per step (after the step's label).
    pub ratios: Vec<Vec<f64>>,
    /// Active decoder per step.
    pub active: Vec<usize>,
    /// The evidence filter's posterior per step (the contexts, then
    /// `unknown` when allowed), under that rule; empty under the vote.
    pub posterior: Vec<Vec<f64>>,
    /// Steps the evidence filter called unknown.
    pub unknown_steps: Vec<usize>,
    /// First step (1-based) whose active decoder differs from the first one.
    pub switch_step: Option<usize>,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Runs the fig. 14 experiment; `models` needs a classifier.
pub fn run(
    world: &World,
    models: &AgentModels,
    spec: &ContextSwitchSpec,
) -> Result<ContextSwitchResult> {
    run_observed(world, models, spec, |_| Ok(()))
}

/// [`run`], handing every rollout step to `observe` (e.g. a recording).
pub fn run_observed(
    world: &World,
    models: &AgentModels,
    spec: &ContextSwitchSpec,
    mut observe: impl FnMut(&RolloutStep) -> Result<()>,
) -> Result<ContextSwitchResult> {
    if models.classifier.is_none() {
        bail!("the context-switch experiment needs a classifier");
    }
    let t0 = Instant::now();
    let facing = world.spec().start_yaw;
    let mut env = fixed_length_env(world.clone(), Task::Localization, spec.steps)
        .max_turn(std::f64::consts::PI)
        .build()?;
    let options = ResetOptions {
        pose: Some(Pose::new(spec.position[0], spec.position[1], facing)),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options)?;
    let mut agent = Agent::new(models.clone(), spec.config.clone())?;
    agent.reset(spec.position)?;
    let mut out = ContextSwitchResult {
        spec: spec.clone(),
        labels: Vec::new(),
        ratios: Vec::new(),
        active: Vec::new(),
        posterior: Vec::new(),
        unknown_steps: Vec::new(),
        switch_step: None,
        seconds: 0.0,
    };
    let mut run = rollout(&mut agent, &mut env, spec.steps)?;
    for step in 1..=spec.steps {
        if step == spec.turn_step + 1 {
            run.drive(Action::Delta {
                dx: 0.0,
                dy: 0.0,
                dyaw: std::f64::consts::PI,
            })?;
        }
        let Some(rolled) = run.step()? else {
            bail!("step {step}: the env ended the run");
        };
        observe(&rolled)?;
        let rec = rolled.record;
        let Some(label) = rec.context.label else {
            bail!("step {step}: the classifier gave no label");
        };
        out.labels.push(label);
        out.ratios.push(rec.context.ratios.clone());
        if let Some(e) = &rec.context.evidence {
            out.posterior.push(e.posterior.clone());
            if e.unknown {
                out.unknown_steps.push(step);
            }
        }
        out.active.push(rec.context.active);
        if out.switch_step.is_none() && rec.context.active != out.active[0] {
            out.switch_step = Some(step);
        }
    }
    out.seconds = t0.elapsed().as_secs_f64();
    Ok(out)
}
