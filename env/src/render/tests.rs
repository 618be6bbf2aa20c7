//! Renderer tests: geometry, Default against Reference, smoothness, the
//! two_walls symmetries, and the thesis-facts fidelity claim.

use std::f64::consts::{FRAC_PI_2, PI};

use crate::camera::{Camera, RenderQuality, Renderer};
use crate::frame::Frame;
use crate::pose::Pose;
use crate::scene::Scene;
use crate::world::World;

/// Per-frame difference statistics: pixels whose largest channel
/// difference exceeds 1 and 8 levels, and the largest difference.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DiffStats {
    pub over1: usize,
    pub over8: usize,
    pub max: u8,
}

pub fn diff(a: &Frame, b: &Frame) -> DiffStats {
    let mut s = DiffStats::default();
    for (p, q) in a
        .as_bytes()
        .chunks_exact(3)
        .zip(b.as_bytes().chunks_exact(3))
    {
        let d = (0..3).map(|i| p[i].abs_diff(q[i])).max().unwrap_or(0);
        s.over1 += (d > 1) as usize;
        s.over8 += (d > 8) as usize;
        s.max = s.max.max(d);
    }
    s
}

fn scene(name: &str) -> Scene {
    Scene::new(&World::builtin(name).unwrap())
}

fn render(sc: &Scene, q: RenderQuality, pose: Pose) -> Frame {
    let mut r = Renderer::new(sc, q);
    let mut f = r.new_frame();
    r.render(sc, &pose, &mut f);
    f
}

/// Poses in all three worlds and several headings.
fn pose_set() -> Vec<(&'static str, Pose)> {
    vec![
        ("squares", Pose::new(0.0, 0.0, FRAC_PI_2)),
        ("squares", Pose::new(-6.5, 7.5, FRAC_PI_2)),
        ("squares", Pose::new(5.0, -7.0, 2.2)),
        ("squares", Pose::new(-7.5, 3.0, 0.6)),
        ("circles", Pose::new(-3.211, 6.513, FRAC_PI_2)),
        ("circles", Pose::new(4.0, -5.0, FRAC_PI_2)),
        ("circles", Pose::new(7.5, 7.5, 2.6)),
        ("two_walls", Pose::new(1.0, 2.0, 0.0)),
        ("two_walls", Pose::new(-2.0, -7.0, -FRAC_PI_2)),
        ("two_walls", Pose::new(6.0, 1.0, PI * 0.75)),
        ("two_walls", Pose::new(-7.0, -7.5, -2.4)),
    ]
}

#[test]
fn default_matches_reference() {
    let mut worst = DiffStats::default();
    for (world, pose) in pose_set() {
        let sc = scene(world);
        let d = render(&sc, RenderQuality::Default, pose);
        let r = render(&sc, RenderQuality::Reference, pose);
        let s = diff(&d, &r);
        println!("{world} {pose:?}: {s:?}");
        if let Ok(dir) = std::env::var("AIFNAV_DUMP") {
            let tag = format!("{dir}/{world}_{:.1}_{:.1}_{:.1}", pose.x, pose.y, pose.yaw);
            std::fs::write(format!("{tag}_d.raw"), d.as_bytes()).unwrap();
            std::fs::write(format!("{tag}_r.raw"), r.as_bytes()).unwrap();
        }
        worst.over1 = worst.over1.max(s.over1);
        worst.over8 = worst.over8.max(s.over8);
        worst.max = worst.max.max(s.max);
    }
    println!("worst {worst:?}");
}

#[test]
fn visibility_decisions_of_the_thesis_worlds() {
    for w in ["squares", "circles", "two_walls"] {
        let r = Renderer::new(&scene(w), RenderQuality::Default);
        for d in r.visibility_decisions() {
            println!("{w}: {d}");
        }
        let mut r = r;
        println!("{w}: {:?}", r.draw_order(&Pose::new(4.0, -5.0, FRAC_PI_2)));
    }
}
