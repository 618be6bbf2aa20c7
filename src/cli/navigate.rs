//! `aifnav navigate`: one navigation run by active inference (thesis
//! sec. 3.3) with a per-step table and an optional GIF.

use aifnav::report::animation::RunAnimation;
use aifnav_agent::{Agent, AgentModels, fixed_length_env, prediction_frame, rollout};
use aifnav_env::{ResetOptions, Task};
use anyhow::{Context, Result};
use clap::Args;

use super::args::{
    AgentArgs, RunArgs, load_models, load_world, parse_xy_yaw, pose_in, set_world_context,
};
use super::rerun_recording::RerunRun;

/// Navigate to the pose whose camera frame is the goal (eqs. 5-7).
#[derive(Debug, Args)]
pub struct NavigateArgs {
    /// Start pose `X,Y[,YAW]` (belief and action start here, as in the thesis).
    #[arg(long, value_parser = parse_xy_yaw, allow_hyphen_values = true)]
    start: (f64, f64, Option<f64>),
    /// Goal pose `X,Y`: its rendered frame is the attractor image.
    #[arg(long, value_parser = parse_xy_yaw, allow_hyphen_values = true)]
    goal: (f64, f64, Option<f64>),
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    agent: AgentArgs,
}

/// Runs `aifnav navigate`.
pub fn run(a: NavigateArgs) -> Result<()> {
    let world = load_world(&a.run.world)?;
    let bank = load_models(&a.run.models)?;
    let mut config = a.agent.resolve()?;
    set_world_context(&mut config, &world, &bank, &a.run.models)?;
    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, config)?;
    let start = pose_in(&world, a.start);
    let goal = pose_in(&world, a.goal);
    let mut env = fixed_length_env(world, Task::Navigation, a.run.steps as usize).build()?;
    env.scene().check_pose(goal).context("the goal pose")?;
    env.scene().check_pose(start).context("the start pose")?;
    let options = ResetOptions {
        pose: Some(start),
        goal: Some(goal),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options)?;
    agent.reset([start.x, start.y])?;
    let mut anim = a.run.gif.as_ref().map(|_| RunAnimation::new(3));
    let mut recording = a
        .run
        .rerun
        .as_deref()
        .map(|out| RerunRun::start(out, &a.run.world, "navigation", &a.run.models))
        .transpose()?;
    println!(
        "{:>5} {:>8} {:>8} {:>9} {:>9} {:>10} {:>10}",
        "step", "x", "y", "belief_x", "belief_y", "to_goal_m", "goal_mse"
    );
    let mut run = rollout(&mut agent, &mut env, a.run.steps as usize)?;
    while let Some(step) = run.step()? {
        if let Some(r) = recording.as_mut() {
            r.push(&step)?;
        }
        let (rec, p) = (step.record, step.pose_after);
        println!(
            "{:>5} {:>8.3} {:>8.3} {:>9.3} {:>9.3} {:>10.3} {:>10.5}",
            rec.step,
            p.x,
            p.y,
            rec.belief_m[0],
            rec.belief_m[1],
            p.distance(&goal),
            rec.goal_mse.unwrap_or(f64::NAN)
        );
        if let (Some(anim), Some(pred)) = (anim.as_mut(), run.agent().last_prediction()) {
            anim.push(&step.observation, &prediction_frame(pred)?);
        }
    }
    if let (Some(anim), Some(path)) = (anim, &a.run.gif) {
        anim.save(path)?;
        println!("wrote {}", path.display());
    }
    if let Some(r) = recording {
        r.finish()?;
    }
    Ok(())
}
