//! `aifnav context`: the context-switch run of thesis fig. 14.

use std::path::PathBuf;

use aifnav::reproduce::context_switch::{self, ContextSwitchSpec};
use aifnav_agent::AgentModels;
use anyhow::Result;
use clap::Args;

use super::args::{AgentArgs, DEFAULT_MODELS, load_models, load_world, parse_xy_yaw};
use super::rerun_recording::RerunRun;

/// Turn the robot from one wall to the other and watch the context memory
/// switch decoders (eqs. 8-9).
#[derive(Debug, Args)]
pub struct ContextArgs {
    /// Model bank directory (needs the classifier).
    #[arg(long, default_value = DEFAULT_MODELS)]
    models: PathBuf,
    /// World with a wall of each class in front and behind.
    #[arg(long, default_value = "two_walls")]
    world: String,
    /// Where the robot stands, `X,Y`.
    #[arg(long, value_parser = parse_xy_yaw, allow_hyphen_values = true, default_value = "0,0")]
    position: (f64, f64, Option<f64>),
    /// Total steps.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    steps: u32,
    /// Steps before the robot is turned by pi.
    #[arg(long, default_value_t = 14)]
    turn_step: u32,
    /// Write a Rerun recording of the run (`OUT.rrd`, and the run's steps
    /// as `OUT.run.json`); needs Python with aifnav and rerun-sdk.
    #[arg(long)]
    rerun: Option<PathBuf>,
    #[command(flatten)]
    agent: AgentArgs,
}

/// Runs `aifnav context`.
pub fn run(a: ContextArgs) -> Result<()> {
    let world = load_world(&a.world)?;
    let bank = load_models(&a.models)?;
    let spec = ContextSwitchSpec {
        steps: a.steps as usize,
        turn_step: a.turn_step as usize,
        position: [a.position.0, a.position.1],
        config: a.agent.resolve()?,
    };
    let mut recording = a
        .rerun
        .as_deref()
        .map(|out| RerunRun::start(out, &a.world, "localization", &a.models))
        .transpose()?;
    let r = context_switch::run_observed(&world, &AgentModels::from_bank(&bank)?, &spec, |s| {
        recording.as_mut().map_or(Ok(()), |r| r.push(s))
    })?;
    println!(
        "{:>5} {:>6} {:>7} {:>8}",
        "step", "label", "active", "ratios"
    );
    for t in 0..r.labels.len() {
        let ratios: Vec<String> = r.ratios[t].iter().map(|v| format!("{v:.1}")).collect();
        println!(
            "{:>5} {:>6} {:>7} {:>8}",
            t + 1,
            r.labels[t],
            r.active[t],
            ratios.join(" ")
        );
    }
    match r.switch_step {
        Some(s) => println!(
            "the active decoder switched at step {s}, {} steps after the turn",
            s as i64 - spec.turn_step as i64
        ),
        None => println!("the active decoder never switched"),
    }
    if let Some(r) = recording {
        r.finish()?;
    }
    Ok(())
}
