//! Seeded sampling of free robot positions for the experiments.

use aifnav_env::{Pose, Scene};
use anyhow::{Result, bail};
use rand::Rng;

/// A position uniform in `[-lim, lim]^2` intersected with the area, where
/// the robot (at the world's start yaw) overlaps no object.
pub fn free_position(scene: &Scene, lim: f64, rng: &mut impl Rng) -> Result<[f64; 2]> {
    let area = *scene.area();
    let yaw = scene.world().spec().start_yaw;
    let (x0, x1) = (area.x[0].max(-lim), area.x[1].min(lim));
    let (y0, y1) = (area.y[0].max(-lim), area.y[1].min(lim));
    if x0 >= x1 || y0 >= y1 {
        bail!(
            "lim = {lim} leaves no room in the area {:?}",
            area.as_array()
        );
    }
    for _ in 0..10_000 {
        let p = [rng.random_range(x0..=x1), rng.random_range(y0..=y1)];
        if scene.check_pose(Pose::new(p[0], p[1], yaw)).is_ok() {
            return Ok(p);
        }
    }
    bail!("no free position found in [-{lim}, {lim}]^2")
}

/// A position uniform in `[-lim, lim]^2` (no collision check: beliefs may
/// be anywhere).
pub fn belief_position(lim: f64, rng: &mut impl Rng) -> [f64; 2] {
    [rng.random_range(-lim..=lim), rng.random_range(-lim..=lim)]
}
