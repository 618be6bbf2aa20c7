//! `aifnav localize`: one localization run (thesis sec. 3.2) with a
//! per-step table and an optional GIF.

use aifnav::report::animation::RunAnimation;
use aifnav_agent::{Agent, AgentModels, InferenceMode, prediction_frame, rollout};
use aifnav_env::{EnvBuilder, ResetOptions, Task};
use anyhow::{Context, Result};
use clap::Args;

use super::args::{
    AgentArgs, RunArgs, load_models, load_world, parse_xy_yaw, pose_in, set_world_context,
    with_models_calibration,
};
use super::rerun_recording::RerunRun;

/// Localize from one camera frame by perceptual inference (eqs. 3-4), or
/// from anywhere in the area with `--mode global` (the 95% ellipse per step).
#[derive(Debug, Args)]
pub struct LocalizeArgs {
    /// True pose `X,Y[,YAW]`: the frame observed is rendered there.
    #[arg(long, value_parser = parse_xy_yaw, allow_hyphen_values = true)]
    truth: (f64, f64, Option<f64>),
    /// Initial belief `X,Y` in metres (`--mode global` starts from the
    /// cover of the whole area instead).
    #[arg(long, value_parser = parse_xy_yaw, allow_hyphen_values = true, default_value = "0,0")]
    start: (f64, f64, Option<f64>),
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    agent: AgentArgs,
}

/// Runs `aifnav localize`.
pub fn run(a: LocalizeArgs) -> Result<()> {
    let world = load_world(&a.run.world)?;
    let bank = load_models(&a.run.models)?;
    let mut config = a.agent.resolve()?;
    set_world_context(&mut config, &world, &bank, &a.run.models)?;
    let config = with_models_calibration(config, &a.run.models, &bank)?;
    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, config)?;
    let truth = pose_in(&world, a.truth);
    let mut env = EnvBuilder::new(world).task(Task::Localization).build()?;
    let options = ResetOptions {
        pose: Some(truth),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options).context("the true pose")?;
    agent.reset([a.start.0, a.start.1])?;
    let mut anim = a.run.gif.as_ref().map(|_| RunAnimation::new(3));
    let mut recording = a
        .run
        .rerun
        .as_deref()
        .map(|out| RerunRun::start(out, &a.run.world, "localization", &a.run.models))
        .transpose()?;
    // The covariance columns appear when the agent reports one (global
    // mode, or the thesis mode with `uncertainty = true` in the config).
    let uncertainty = agent.config().mode == InferenceMode::Global || agent.config().uncertainty;
    print!(
        "{:>5} {:>9} {:>9} {:>9} {:>10} {:>12} {:>4}",
        "step", "belief_x", "belief_y", "error_m", "mse", "F_error", "ctx"
    );
    if uncertainty {
        print!(
            " {:>10} {:>10} {:>10} {:>9} {:>9} {:>7}",
            "cov_xx", "cov_xy", "cov_yy", "ell95_a_m", "ell95_b_m", "ell_deg"
        );
    }
    let efe = matches!(
        agent.config().policy,
        aifnav_agent::PolicyRule::ExpectedFreeEnergy(_)
    );
    if agent.config().mode == InferenceMode::Global {
        print!(" {:>9}", "entropy");
    }
    if efe {
        print!(" {:>5} {:>15} {:>10}", "modes", "move_m", "G");
    }
    println!();
    let mut run = rollout(&mut agent, &mut env, a.run.steps as usize)?;
    while let Some(step) = run.step()? {
        if let Some(r) = recording.as_mut() {
            r.push(&step)?;
        }
        let rec = step.record;
        print!(
            "{:>5} {:>9.3} {:>9.3} {:>9.3} {:>10.5} {:>12.4} {:>4}",
            rec.step,
            rec.belief_m[0],
            rec.belief_m[1],
            rec.pose_error_m.unwrap_or(f64::NAN),
            rec.mse,
            rec.free_energy.energy(),
            rec.context.active
        );
        if uncertainty {
            let c = rec.covariance_m.unwrap_or([[f64::NAN; 2]; 2]);
            let (ea, eb, deg) = rec.ellipse_95.map_or((f64::NAN, f64::NAN, f64::NAN), |e| {
                (e.semi_major_m, e.semi_minor_m, e.angle_rad.to_degrees())
            });
            print!(
                " {:>10.3e} {:>10.3e} {:>10.3e} {:>9.4} {:>9.4} {:>7.1}",
                c[0][0], c[0][1], c[1][1], ea, eb, deg
            );
        }
        if let Some(h) = rec.hypothesis_entropy {
            print!(" {h:>9.4}");
        }
        if let Some(e) = &rec.policy.efe {
            let c = &e.candidates[e.chosen];
            print!(
                " {:>5} {:>15} {:>10.4}",
                e.modes,
                format!("[{:.3}, {:.3}]", c.move_m[0], c.move_m[1]),
                c.g
            );
        }
        println!();
        if let (Some(anim), Some(p)) = (anim.as_mut(), run.agent().last_prediction()) {
            anim.push(&step.observation, &prediction_frame(p)?);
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
