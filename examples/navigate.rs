//! Navigate to a goal image with active inference (eqs. 5-7) through the
//! env's Gymnasium-style API: the agent's absolute action is the target the
//! robot is teleported to.
//!
//! ```text
//! cargo run --release --example navigate -- models
//! ```

use aifnav::agent::{Agent, AgentConfig, AgentModels, rollout};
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
    let (_, info) = env.reset(Some(0), options)?;

    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, AgentConfig::thesis())?;
    agent.reset([info.pose.x, info.pose.y])?;
    // The goal image is the env's goal frame; the rollout ends with the episode.
    for step in rollout(&mut agent, &mut env, 100)? {
        let t = step?.transition.expect("a goal gives an action");
        println!(
            "step {:>3}: robot ({:6.2}, {:6.2}), {:.3} m to the goal",
            t.info.step,
            t.info.pose.x,
            t.info.pose.y,
            t.info.distance.unwrap_or(f64::NAN)
        );
        if t.terminated || t.truncated {
            println!(
                "{}",
                if t.terminated {
                    "reached the goal"
                } else {
                    "out of steps"
                }
            );
        }
    }
    Ok(())
}
