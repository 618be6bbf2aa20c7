//! The context switch of thesis fig. 14: in `two_walls` the robot faces the
//! squares wall for 14 steps, then turns to the circles wall; the
//! classifier's labels fill the memory and the decoder in use follows
//! their mode (eqs. 8-9).
//!
//! ```text
//! cargo run --release --example context_switch -- models
//! ```

use aifnav::agent::{Agent, AgentConfig, AgentModels};
use aifnav::env::{Pose, Renderer, Scene, World};
use aifnav::nn::model_bank::ModelBank;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or("models".into());
    let bank = ModelBank::load(dir.as_ref())?;
    let world = World::builtin("two_walls")?;
    let mut scene = Scene::new(&world);
    let mut renderer = Renderer::new(&scene, Default::default());
    let mut frame = renderer.new_frame();
    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, AgentConfig::thesis())?;
    agent.reset([0.0, 0.0])?;
    for step in 1..=30 {
        let yaw = if step <= 14 {
            std::f64::consts::FRAC_PI_2
        } else {
            -std::f64::consts::FRAC_PI_2
        };
        let pose = Pose::new(0.0, 0.0, yaw);
        scene.teleport(pose)?;
        renderer.render(&scene, &pose, &mut frame);
        let rec = agent.step(&frame, None)?;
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
