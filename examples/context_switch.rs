//! The context switch of thesis fig. 14: in `two_walls` the robot faces the
//! squares wall for 14 steps, then turns to the circles wall; the
//! classifier's labels fill the memory and the decoder in use follows
//! their mode (eqs. 8-9).
//!
//! ```text
//! cargo run --release --example context_switch -- models
//! ```

use aifnav::agent::{Agent, AgentConfig, AgentModels, fixed_length_env, rollout};
use aifnav::env::{Action, Pose, ResetOptions, Task, World};
use aifnav::nn::model_bank::ModelBank;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or("models".into());
    let bank = ModelBank::load(dir.as_ref())?;
    let world = World::builtin("two_walls")?;
    let mut env = fixed_length_env(world, Task::Localization, 30)
        .max_turn(std::f64::consts::PI)
        .build()?;
    let options = ResetOptions {
        pose: Some(Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2)),
        ..ResetOptions::default()
    };
    env.reset(None, options)?;
    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, AgentConfig::thesis())?;
    agent.reset([0.0, 0.0])?;
    let mut run = rollout(&mut agent, &mut env, 30)?;
    for step in 1..=30 {
        if step == 15 {
            // Turn to face the circles wall.
            run.drive(Action::Delta {
                dx: 0.0,
                dy: 0.0,
                dyaw: std::f64::consts::PI,
            })?;
        }
        let Some(rec) = run.step()?.map(|s| s.record) else {
            break;
        };
        println!(
            "step {step:>2}: label {:?}, memory {:?}, decoder {}{}",
            rec.context.label,
            rec.context.ratios,
            rec.context.active,
            if rec.context.switched {
                "  <- switched"
            } else {
                ""
            }
        );
    }
    Ok(())
}
