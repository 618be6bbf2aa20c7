//! `aifnav navigate`: one navigation run by active inference (thesis
//! sec. 3.3) with a per-step table and an optional GIF.

use aifnav::report::animation::RunAnimation;
use aifnav_agent::{Agent, AgentModels, Goal};
use aifnav_env::{Pose, RenderQuality, Renderer, Scene};
use anyhow::{Context, Result};
use clap::Args;

use super::args::{
    AgentArgs, RunArgs, load_models, load_world, parse_xy_yaw, pose_in, set_world_context,
};
use super::localize::prediction_frame;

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
    let mut scene = Scene::new(&world);
    let start = pose_in(&world, a.start);
    let goal = pose_in(&world, a.goal);
    scene.check_pose(goal).context("the goal pose")?;
    scene.teleport(start).context("the start pose")?;
    let mut renderer = Renderer::new(&scene, RenderQuality::Default);
    let mut goal_frame = renderer.new_frame();
    renderer.render(&scene, &goal, &mut goal_frame);
    let goal_image = Goal::new(&goal_frame)?;
    agent.reset([start.x, start.y])?;
    let mut frame = renderer.new_frame();
    let mut anim = a.run.gif.as_ref().map(|_| RunAnimation::new(3));
    println!(
        "{:>5} {:>8} {:>8} {:>9} {:>9} {:>10} {:>10}",
        "step", "x", "y", "belief_x", "belief_y", "to_goal_m", "goal_mse"
    );
    for _ in 0..a.run.steps {
        let pose = scene.pose();
        renderer.render(&scene, &pose, &mut frame);
        let rec = agent.step(&frame, Some(&goal_image))?;
        if let Some(action) = rec.action {
            let t = action.target_m([pose.x, pose.y]);
            scene.move_towards(Pose::new(t[0], t[1], pose.yaw))?;
        }
        let p = scene.pose();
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
        if let (Some(anim), Some(pred)) = (anim.as_mut(), agent.last_prediction()) {
            anim.push(&frame, &prediction_frame(pred)?);
        }
    }
    if let (Some(anim), Some(path)) = (anim, &a.run.gif) {
        anim.save(path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
