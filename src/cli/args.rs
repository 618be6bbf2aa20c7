//! Argument parsers shared by several subcommands.

use aifnav_env::{Pose, World};

/// Parses `X,Y` or `X,Y,YAW` (metres, radians); a missing yaw is `None`.
pub fn parse_xy_yaw(s: &str) -> Result<(f64, f64, Option<f64>), String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if !(2..=3).contains(&parts.len()) {
        return Err(format!("`{s}`: expected X,Y or X,Y,YAW"));
    }
    let mut v = Vec::with_capacity(3);
    for p in &parts {
        let x: f64 = p
            .parse()
            .map_err(|_| format!("`{s}`: `{p}` is not a number"))?;
        if !x.is_finite() {
            return Err(format!("`{s}`: `{p}` is not finite"));
        }
        v.push(x);
    }
    Ok((v[0], v[1], v.get(2).copied()))
}

/// A pose from `X,Y[,YAW]`, taking the world's start yaw when none is given.
pub fn pose_in(world: &World, xy: (f64, f64, Option<f64>)) -> Pose {
    Pose::new(xy.0, xy.1, xy.2.unwrap_or(world.spec().start_yaw))
}

/// A built-in world name or a world file path.
pub fn load_world(name_or_path: &str) -> anyhow::Result<World> {
    Ok(World::builtin_or_file(name_or_path)?)
}
