//! Localize from one camera frame with the thesis' perceptual inference
//! (eqs. 3-4), printing the belief error every 10 steps.
//!
//! ```text
//! cargo run --release --bin aifnav -- train --world squares --world circles --out models
//! cargo run --release --example localize -- models
//! ```

use aifnav::agent::{Agent, AgentConfig, AgentModels, rollout};
use aifnav::env::{EnvBuilder, Pose, ResetOptions, World};
use aifnav::nn::model_bank::ModelBank;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or("models".into());
    let bank = ModelBank::load(dir.as_ref())?;
    let world = World::builtin("squares")?;

    // The robot stands at the true pose; the agent sees its camera frame.
    let truth = Pose::new(2.0, 3.0, world.spec().start_yaw);
    let mut env = EnvBuilder::new(world).build()?;
    let options = ResetOptions {
        pose: Some(truth),
        ..ResetOptions::default()
    };
    env.reset(None, options)?;

    // The thesis' localization runs used Sigma_o = 1000.
    let config = AgentConfig::thesis().with_sigma_o(1000.0);
    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, config)?;
    agent.reset([-1.0, 0.0])?;
    for step in rollout(&mut agent, &mut env, 100)? {
        let rec = step?.record;
        if rec.step % 10 == 0 {
            println!(
                "step {:>3}: belief ({:6.2}, {:6.2}) m, error {:.3} m, F {:.4}",
                rec.step,
                rec.belief_m[0],
                rec.belief_m[1],
                rec.pose_error_m.unwrap_or(f64::NAN),
                rec.free_energy.energy()
            );
        }
    }
    Ok(())
}
