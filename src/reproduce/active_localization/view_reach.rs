//! The bound every policy of the active section meets: from a start, how
//! few frames can possibly name the pose in an aliased world.
//!
//! A world's `[[repeats]]` make its copies' views alike: a pose's frame
//! names the pose when it differs from the frame at each of its copies
//! (the pose moved by a multiple of a repeat's step) that lies in the area.
//! Over a grid of the area, [`ViewReach`] records which poses' frames do;
//! from a start, no policy whose moves are at most `step_m` per axis can
//! see such a frame before the `1 + ceil(d / step_m)`-th, where `d` is the
//! largest per-axis distance to the nearest of them (the first frame is
//! the start's own). The weights may need a frame or two more to reach the
//! resolved weight, so this is a bound, not a prediction; a run resolved
//! sooner is one whose hypotheses missed the other copies (the belief
//! lucky, not informed).

use aifnav_env::{EnvBuilder, Frame, Pose, World};
use anyhow::Result;
use rayon::prelude::*;

/// A frame "differs" from a copy's when more than this share of its bytes
/// do: a translated copy's frame differs only by the coverage rounding of
/// its edges, well under 0.5% in the aliased worlds (their tests).
pub const DIFFERING_SHARE: f64 = 0.01;

/// The most poses a grid may have (each renders up to one frame per copy).
pub const MAX_GRID_POSES: f64 = 4.0e6;

/// Which poses' frames name the pose, on a grid of the area.
#[derive(Debug, Clone)]
pub struct ViewReach {
    x0: f64,
    y0: f64,
    cell_m: f64,
    nx: usize,
    ny: usize,
    /// Row-major (`y` rows of `nx`), true where the frame names the pose.
    unique: Vec<bool>,
}

impl ViewReach {
    /// Renders every grid pose of `world`'s area (spacing `cell_m`, at its
    /// start heading) and each of its copies in the area.
    pub fn new(world: &World, cell_m: f64) -> Result<Self> {
        anyhow::ensure!(
            cell_m.is_finite() && cell_m > 0.0,
            "the grid spacing must be > 0, got {cell_m}"
        );
        let a = *world.area();
        let (cols, rows) = ((a.x[1] - a.x[0]) / cell_m, (a.y[1] - a.y[0]) / cell_m);
        anyhow::ensure!(
            (cols + 1.0) * (rows + 1.0) <= MAX_GRID_POSES,
            "a grid of {cell_m} m over the {} x {} m area has more than {MAX_GRID_POSES} poses",
            a.x[1] - a.x[0],
            a.y[1] - a.y[0]
        );
        let (nx, ny) = (cols.floor() as usize + 1, rows.floor() as usize + 1);
        let yaw = world.spec().start_yaw;
        let steps: Vec<[f64; 2]> = world
            .spec()
            .repeats
            .iter()
            .flat_map(|r| {
                let n = r.count as i64 - 1;
                (-n..=n)
                    .filter(|&k| k != 0)
                    .map(move |k| [k as f64 * r.step[0], k as f64 * r.step[1]])
            })
            .collect();
        let inside =
            |x: f64, y: f64| (a.x[0]..=a.x[1]).contains(&x) && (a.y[0]..=a.y[1]).contains(&y);
        let rows = (0..ny)
            .into_par_iter()
            .map(|j| -> Result<Vec<bool>> {
                let mut env = EnvBuilder::new(world.clone()).build()?;
                let (mut here, mut there) = (Frame::new(1, 1), Frame::new(1, 1));
                let y = a.y[0] + j as f64 * cell_m;
                let mut row = Vec::with_capacity(nx);
                for i in 0..nx {
                    let x = a.x[0] + i as f64 * cell_m;
                    env.render_at(&Pose::new(x, y, yaw), &mut here);
                    let mut names = true;
                    for s in &steps {
                        let (cx, cy) = (x + s[0], y + s[1]);
                        if !inside(cx, cy) {
                            continue;
                        }
                        env.render_at(&Pose::new(cx, cy, yaw), &mut there);
                        let (p, q) = (here.as_bytes(), there.as_bytes());
                        let differing = p.iter().zip(q).filter(|(u, v)| u != v).count();
                        if (differing as f64) <= DIFFERING_SHARE * p.len() as f64 {
                            names = false;
                            break;
                        }
                    }
                    row.push(names);
                }
                Ok(row)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            x0: a.x[0],
            y0: a.y[0],
            cell_m,
            nx,
            ny,
            unique: rows.concat(),
        })
    }

    /// The share of the grid's poses whose frame names the pose.
    pub fn unique_share(&self) -> f64 {
        self.unique.iter().filter(|u| **u).count() as f64 / self.unique.len() as f64
    }

    /// The fewest frames until one names the pose, from `start`, moving at
    /// most `step_m` per axis per step (`None`: no grid pose's frame does).
    pub fn frames_from(&self, start: [f64; 2], step_m: f64) -> Option<usize> {
        let mut best = f64::INFINITY;
        for j in 0..self.ny {
            let dy = (self.y0 + j as f64 * self.cell_m - start[1]).abs();
            for i in 0..self.nx {
                if self.unique[j * self.nx + i] {
                    let dx = (self.x0 + i as f64 * self.cell_m - start[0]).abs();
                    best = best.min(dx.max(dy));
                }
            }
        }
        // A grid pose stands for the cell around it: half a cell nearer.
        let d = (best - self.cell_m / 2.0).max(0.0);
        best.is_finite()
            .then(|| 1 + (d / step_m - 1e-9).ceil().max(0.0) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// In the marked wall only the back of the area names the pose, and a
    /// start at the front needs about its distance from there in moves.
    #[test]
    fn the_marked_wall_is_named_only_from_its_back() {
        let world = World::builtin("marked_wall").unwrap();
        let reach = ViewReach::new(&world, 0.25).unwrap();
        let share = reach.unique_share();
        assert!((0.1..0.35).contains(&share), "{share}");
        assert_eq!(reach.frames_from([0.0, -1.75], 0.5), Some(1));
        let front = reach.frames_from([0.0, 1.75], 0.5).unwrap();
        assert!((6..=8).contains(&front), "{front}");
        // A world without repeats: every view names its pose.
        let squares = ViewReach::new(&World::builtin("squares").unwrap(), 4.0).unwrap();
        assert_eq!(squares.unique_share(), 1.0);
        assert!(ViewReach::new(&world, 0.0).is_err());
        // A grid too fine for the area is an error, not a hang.
        let e = ViewReach::new(&world, 1e-3).unwrap_err().to_string();
        assert!(e.contains("more than"), "{e}");
    }
}
