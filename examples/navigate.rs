//! Navigate to a goal image with active inference (eqs. 5-7) through the
//! env's Gymnasium-style API: the agent's absolute action is the target the
//! robot is teleported to.
//!
//! ```text
//! cargo run --release --example navigate -- models
//! ```

use aifnav::agent::{Agent, AgentConfig, AgentModels, Goal};
use aifnav::env::{EnvBuilder, Pose, ResetOptions, Task, World};
use aifnav::nn::model_bank::ModelBank;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or("models".into());
    let bank = ModelBank::load(dir.as_ref())?;
    let world = World::builtin("squares")?;
    let yaw = world.spec().start_yaw;
    let mut env = EnvBuilder::new(world)
        .task(Task::Navigation)
        .max_episode_steps(100)
        .build()?;
    let options = ResetOptions {
        pose: Some(Pose::new(-3.0, -2.0, yaw)),
        goal: Some(Pose::new(2.0, 1.0, yaw)),
        world: None,
    };
    let (obs, info) = env.reset(Some(0), options)?;
    let goal = Goal::new(obs.goal.as_ref().expect("navigation has a goal"))?;

    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, AgentConfig::thesis())?;
    agent.reset([info.pose.x, info.pose.y])?;
    let mut frame = obs.image;
    loop {
        let rec = agent.step(&frame, Some(&goal))?;
        let action = rec.action.expect("a goal gives an action").to_env();
        let step = env.step(action)?;
        println!(
            "step {:>3}: robot ({:6.2}, {:6.2}), {:.3} m to the goal",
            step.info.step,
            step.info.pose.x,
            step.info.pose.y,
            step.info.distance.unwrap_or(f64::NAN)
        );
        if step.terminated || step.truncated {
            println!(
                "{}",
                if step.terminated {
                    "reached the goal"
                } else {
                    "out of steps"
                }
            );
            return Ok(());
        }
        frame = step.obs.image;
    }
}
