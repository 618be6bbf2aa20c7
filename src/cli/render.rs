//! `aifnav render`: one frame, exactly what the env observes at a pose.

use std::path::PathBuf;

use aifnav_env::{EnvBuilder, RenderQuality, ResetOptions};
use anyhow::Context;
use clap::Args;

use super::args::{load_world, parse_xy_yaw, pose_in};

/// Render one observation frame to a PNG file.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Built-in world (squares, circles, two_walls) or a world file (.toml/.json).
    #[arg(long, default_value = "squares")]
    world: String,
    /// Robot pose `X,Y[,YAW]` in metres and radians (yaw defaults to the
    /// world's start yaw; without `--pose`, the centre of the area at the
    /// start yaw).
    #[arg(long, value_parser = parse_xy_yaw, allow_hyphen_values = true)]
    pose: Option<(f64, f64, Option<f64>)>,
    /// Output PNG path.
    #[arg(long, default_value = "frame.png")]
    out: PathBuf,
    /// Render quality.
    #[arg(long, value_enum, default_value = "default")]
    quality: Quality,
}

/// Render quality as a CLI value.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Quality {
    /// One sample per pixel.
    Fast,
    /// Anti-aliased (what the env observes by default).
    Default,
    /// Brute-force supersampled ray casting through rapier.
    Reference,
}

impl From<Quality> for RenderQuality {
    fn from(q: Quality) -> Self {
        match q {
            Quality::Fast => RenderQuality::Fast,
            Quality::Default => RenderQuality::Default,
            Quality::Reference => RenderQuality::Reference,
        }
    }
}

/// Runs `aifnav render`.
pub fn run(a: RenderArgs) -> anyhow::Result<()> {
    let world = load_world(&a.world)?;
    let pose = match a.pose {
        Some(p) => pose_in(&world, p),
        None => {
            let [x0, x1, y0, y1] = world.area().as_array();
            pose_in(&world, ((x0 + x1) / 2.0, (y0 + y1) / 2.0, None))
        }
    };
    let mut env = EnvBuilder::new(world).quality(a.quality.into()).build()?;
    let options = ResetOptions {
        pose: Some(pose),
        ..ResetOptions::default()
    };
    env.reset_in_place(None, options)?;
    let frame = env.frame().clone();
    let world = env.world();
    let img = image::RgbImage::from_raw(
        frame.width() as u32,
        frame.height() as u32,
        frame.into_vec(),
    )
    .context("frame size")?;
    img.save(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "wrote {} ({}x{}) of `{}` at ({:.3}, {:.3}, yaw {:.3})",
        a.out.display(),
        img.width(),
        img.height(),
        world.name(),
        pose.x,
        pose.y,
        pose.yaw
    );
    Ok(())
}
