//! Renderer tests: geometry, Default against Reference, smoothness, the
//! two_walls symmetries, and the fidelity claim about the original frames
//! (docs/thesis.md, 'Worlds and camera').

use std::f64::consts::{FRAC_PI_2, PI};

use super::{RenderQuality, Renderer};
use crate::camera::Camera;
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

/// Largest share of pixels allowed to differ by more than 8 levels between
/// `Default` and `Reference` in one frame. Measured worst over the pose set
/// below: 1.9% (grazing views of discs in front of discs, where the cap
/// plane is a poor depth proxy), typically 0.1-1% (seams where two edges
/// share a pixel, e.g. along the ground contact; the reference's own
/// 16x16 sampling error).
const MAX_OVER8_SHARE: f64 = 0.025;
/// The same over the whole pose set (measured: 0.6%).
const MAX_OVER8_SHARE_ALL: f64 = 0.01;

#[test]
fn default_matches_reference() {
    let mut worst = DiffStats::default();
    let (mut total_over8, mut frames) = (0, 0);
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
        assert!(
            (s.over8 as f64) <= MAX_OVER8_SHARE * 6400.0,
            "{world} {pose:?}: {s:?}"
        );
        total_over8 += s.over8;
        frames += 1;
        worst.over1 = worst.over1.max(s.over1);
        worst.over8 = worst.over8.max(s.over8);
        worst.max = worst.max.max(s.max);
    }
    println!("worst {worst:?}, {total_over8} pixels over 8 levels in {frames} frames");
    assert!((total_over8 as f64) <= MAX_OVER8_SHARE_ALL * 6400.0 * frames as f64);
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

/// Points on the face of an object that faces the robot (the box face or
/// cylinder cap whose normal points most towards -y), on a grid from its
/// centre outwards, in world coordinates.
fn front_face_points(sc: &Scene, i: usize) -> Vec<[f64; 3]> {
    let co = &sc.physics().colliders[sc.objects()[i].collider];
    let pose = *co.position();
    let w = |v: [f32; 3]| {
        let p = pose.transform_point(rapier3d::math::Vector::new(v[0], v[1], v[2]));
        [p.x as f64, p.y as f64, p.z as f64]
    };
    let rot = |v: [f32; 3]| {
        let p = pose.rotation * rapier3d::math::Vector::new(v[0], v[1], v[2]);
        [p.x as f64, p.y as f64, p.z as f64]
    };
    let mut out = Vec::new();
    let grid = [
        0.0f32, 0.2, -0.2, 0.4, -0.4, 0.6, -0.6, 0.8, -0.8, 0.9, -0.9,
    ];
    if let Some(c) = co.shape().as_cuboid() {
        let h = c.half_extents;
        let h = [h.x, h.y, h.z];
        // The local axis and sign whose outward normal has the lowest y.
        let (axis, sign) = (0..3)
            .flat_map(|a| [(a, 1.0f32), (a, -1.0)])
            .min_by(|p, q| {
                let n = |(a, s): (usize, f32)| {
                    let mut e = [0.0; 3];
                    e[a] = s;
                    rot(e)[1]
                };
                n(*p).total_cmp(&n(*q))
            })
            .unwrap();
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for &s in &grid {
            for &t in &grid {
                let mut l = [0.0; 3];
                l[axis] = sign * h[axis];
                l[u] = s * h[u];
                l[v] = t * h[v];
                out.push(w(l));
            }
        }
    } else if let Some(c) = co.shape().as_cylinder() {
        let sign = if rot([0.0, 1.0, 0.0])[1] < 0.0 {
            1.0
        } else {
            -1.0
        };
        for &s in &grid {
            for &t in &grid {
                if s * s + t * t <= 0.5 {
                    out.push(w([s * c.radius, sign * c.half_height, t * c.radius]));
                }
            }
        }
    }
    out
}

#[test]
fn thesis_objects_appear_where_their_geometry_says() {
    use crate::render::reference::trace;
    use rapier3d::prelude::QueryFilter;
    for world in ["squares", "circles"] {
        let sc = scene(world);
        let mut def = Renderer::new(&sc, RenderQuality::Default);
        let mut fast = Renderer::new(&sc, RenderQuality::Fast);
        let qp = sc
            .physics()
            .query_pipeline_with_filter(QueryFilter::default().exclude_rigid_body(sc.robot_body()));
        let colours = (
            sc.world().spec().ground_rgb.map(f32::from),
            sc.world().spec().background_rgb.map(f32::from),
        );
        let (mut fd, mut ff) = (def.new_frame(), fast.new_frame());
        for i in 0..sc.objects().len() {
            let rgb = sc.objects()[i].rgb;
            let target = rgb.map(f32::from);
            let mut checked = false;
            let pts = front_face_points(&sc, i);
            'search: for y in [8.0, 2.0, -4.0, -8.0] {
                let x = pts[0][0].clamp(-7.9, 7.9);
                let pose = Pose::new(x, y, FRAC_PI_2);
                let cam = Camera::new(sc.world().camera(), &pose);
                for p in &pts {
                    let Some([px, py]) = cam.project(*p) else {
                        continue;
                    };
                    let (c, r) = (px.floor() as i64, py.floor() as i64);
                    if !(2..78).contains(&c) || !(2..78).contains(&r) {
                        continue;
                    }
                    // Rapier must see this object at the 5x5 pixel centres
                    // around it (so filtering cannot mix in anything else).
                    let hit = (-2..=2).all(|dy| {
                        (-2..=2).all(|dx| {
                            let (sx, sy) = ((c + dx) as f64 + 0.5, (r + dy) as f64 + 0.5);
                            trace(&sc, &qp, &cam, colours, sx, sy) == target
                        })
                    });
                    if !hit {
                        continue;
                    }
                    def.render(&sc, &pose, &mut fd);
                    fast.render(&sc, &pose, &mut ff);
                    let (c, r) = (c as usize, r as usize);
                    assert_eq!(
                        ff.pixel(c, r),
                        rgb,
                        "{world} `{}` fast",
                        sc.objects()[i].name
                    );
                    let got = fd.pixel(c, r);
                    assert!(
                        (0..3).all(|k| got[k].abs_diff(rgb[k]) <= 2),
                        "{world} `{}` at {pose:?} pixel ({c}, {r}): {got:?} != {rgb:?}",
                        sc.objects()[i].name
                    );
                    checked = true;
                    break 'search;
                }
            }
            assert!(
                checked,
                "{world}: no visible point of `{}` found",
                sc.objects()[i].name
            );
        }
    }
}

#[test]
fn image_changes_smoothly_with_pose() {
    // A 2 mm step moves an edge at >= 9 m by at most 66.3 * 0.002 / 9 =
    // 0.015 px horizontally (less vertically): with full contrast (255)
    // that is <= 4 levels of box coverage, plus 1 of rounding.
    let sc = scene("squares");
    let mut r = Renderer::new(&sc, RenderQuality::Default);
    let (mut a, mut b) = (r.new_frame(), r.new_frame());
    let mut moved = 0;
    for (x, y) in [(0.0, 0.0), (-3.0, 5.0), (4.0, -6.0)] {
        for (dx, dy, dyaw) in [(0.002, 0.0, 0.0), (0.0, 0.002, 0.0), (0.0, 0.0, 2e-4)] {
            r.render(&sc, &Pose::new(x, y, FRAC_PI_2), &mut a);
            r.render(&sc, &Pose::new(x + dx, y + dy, FRAC_PI_2 + dyaw), &mut b);
            let s = diff(&a, &b);
            if s.max > 5 {
                for (i, (p, q)) in a
                    .as_bytes()
                    .chunks(3)
                    .zip(b.as_bytes().chunks(3))
                    .enumerate()
                {
                    if (0..3).any(|k| p[k].abs_diff(q[k]) > 5) {
                        println!("pixel ({}, {}): {p:?} -> {q:?}", i % 80, i / 80);
                    }
                }
            }
            assert!(s.max <= 5, "({x}, {y}) step ({dx}, {dy}, {dyaw}): {s:?}");
            moved += s.over1;
        }
    }
    // The steps do move the image (the test is not vacuous).
    assert!(moved > 0);
}

#[test]
fn two_walls_symmetries() {
    let tw = scene("two_walls");
    let ci = scene("circles");
    let sq = scene("squares");
    for (x, y) in [(0.0, 0.0), (-3.211, 6.513), (5.0, -4.0), (-7.0, -7.5)] {
        // Facing -y in two_walls = facing +y at (-x, -y) in circles.
        let a = render(&tw, RenderQuality::Default, Pose::new(x, y, -FRAC_PI_2));
        let b = render(&ci, RenderQuality::Default, Pose::new(-x, -y, FRAC_PI_2));
        let s = diff(&a, &b);
        assert!(s.max <= 2, "circles side at ({x}, {y}): {s:?}");
        // Facing +y: the circles wall is behind the camera and clipped.
        let a = render(&tw, RenderQuality::Default, Pose::new(x, y, FRAC_PI_2));
        let b = render(&sq, RenderQuality::Default, Pose::new(x, y, FRAC_PI_2));
        let s = diff(&a, &b);
        assert!(s.max <= 2, "squares side at ({x}, {y}): {s:?}");
    }
}

/// The fidelity claim (docs/thesis.md, 'Worlds and camera'): "wall edge near
/// column 61 of 80 and the taupe/maroon boundary near row 27 at pose
/// (-3.211, 6.513) in the circles world".
///
/// With the documented camera (f = 320 / tan(hfov/2) = 530.47 sensor px,
/// i.e. fx = 66.31, fy = 165.77 output px, horizon at row 75) and the
/// world file, facing +y from (-3.211, 6.513) the camera is 11.86 m from
/// the taupe panel: its bottom edge (z = 5.937) projects to output row
/// 75 - 165.77 * 5.835 / 11.86 = -6.6, above the image, so the frame shows
/// no taupe at all; the wall's left edge (x = -9.80) is at column 3.2 and
/// its right edge off the image. This test checks the renderer gives
/// exactly that, and that no reading of the pose by axis swap / negation,
/// with or without a mirrored image, puts both features within 1.5 px of
/// the claim (the computation is done here with the same `Camera`).
///
/// The two claimed numbers are consistent with each other only for a
/// mirrored image (the left wall edge seen at column 61 for x = -3.211)
/// and a focal length / wall distance ratio of ~26.1 px/m, i.e. a camera
/// ~20.3 m from the wall (robot y ~ -1.9) with the documented focal
/// length, or the stated y = 6.513 with f ~ 310 px, or y = -6.513 with
/// f ~ 651 px: none is the documented camera at a simple reading of the
/// pose.
#[test]
fn thesis_fidelity_claim_under_the_documented_camera() {
    let sc = scene("circles");
    let spec = *sc.world().camera();
    let taupe_bottom = 16.648 - 21.4217 / 2.0;
    let taupe_front = 18.46 - 0.03073 / 2.0;
    let wall_front = 18.4858 - 0.03073 / 2.0;
    let (wall_left, wall_right) = (0.13881 - 19.8811 / 2.0, 0.13881 + 19.8811 / 2.0);
    let features = |x: f64, y: f64, mirror: bool| {
        let cam = Camera::new(&spec, &Pose::new(x, y, FRAC_PI_2));
        let row = cam.project([x, taupe_front, taupe_bottom]).map(|p| p[1]);
        let col = |wx: f64| cam.project([wx, wall_front, 1.0]).map(|p| p[0]);
        let cols =
            [col(wall_left), col(wall_right)].map(|c| c.map(|c| if mirror { 80.0 - c } else { c }));
        (row, cols)
    };
    // The documented reading.
    let (row, cols) = features(-3.211, 6.513, false);
    let row = row.unwrap();
    let left = cols[0].unwrap();
    assert!((row - -6.6).abs() < 0.1, "{row}");
    assert!((left - 3.2).abs() < 0.1, "{left}");
    assert!(cols[1].unwrap() > 80.0);
    let f = render(
        &sc,
        RenderQuality::Default,
        Pose::new(-3.211, 6.513, FRAC_PI_2),
    );
    let taupe = [136u8, 102, 85];
    let maroon = [136u8, 34, 34];
    let bg = sc.world().spec().background_rgb;
    for y in 0..75 {
        for x in 5..80 {
            assert_ne!(f.pixel(x, y), taupe, "taupe at ({x}, {y})");
        }
    }
    // Background left of the edge at 3.2, maroon right of it (row 40 is
    // clear of the discs there).
    assert_eq!(f.pixel(1, 40), bg);
    assert_eq!(f.pixel(6, 40), maroon);
    // No simple reading matches both claimed numbers.
    for (a, b) in [(-3.211, 6.513), (6.513, -3.211)] {
        for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
            for mirror in [false, true] {
                let (row, cols) = features(sx * a, sy * b, mirror);
                let row_ok = row.is_some_and(|r| (r - 27.0).abs() < 1.5);
                let col_ok = cols
                    .iter()
                    .any(|c| c.is_some_and(|c| (c - 61.0).abs() < 1.5));
                assert!(
                    !(row_ok && col_ok),
                    "({}, {}) mirror {mirror} matches",
                    sx * a,
                    sy * b
                );
            }
        }
    }
    // The consistent reading: mirrored, x = -3.211, wall ~20.3 m away.
    let (row, cols) = features(-3.211, -1.93, true);
    assert!(
        (row.unwrap() - 27.0).abs() < 1.0 && (cols[0].unwrap() - 61.0).abs() < 1.0,
        "{row:?} {cols:?}"
    );
}

/// The poses of [`frames_equal_the_previous_renderer`] (headings as the
/// decimals the hash was recorded with: 1.5708 is not exactly pi/2).
#[allow(clippy::approx_constant)]
const REGRESSION_POSES: [(&str, f64, f64, f64); 21] = [
    ("squares", 0.0, 0.0, 1.5708),
    ("squares", -6.5, 7.5, 1.5708),
    ("squares", 5.0, -7.0, 2.2),
    ("squares", -7.5, 3.0, 0.6),
    ("squares", 1.2, 7.6, 1.5708),
    ("squares", 0.3, 7.8, 1.2),
    ("squares", 7.9, 7.9, 2.5),
    ("squares", -3.0, -3.0, -1.0),
    ("circles", -3.211, 6.513, 1.5708),
    ("circles", 4.0, -5.0, 1.5708),
    ("circles", 7.5, 7.5, 2.6),
    ("circles", 0.0, 7.7, 1.5708),
    ("circles", -1.0, 7.75, 1.9),
    ("circles", 2.0, 3.0, 0.3),
    ("two_walls", 1.0, 2.0, 0.0),
    ("two_walls", -2.0, -7.0, -1.5708),
    ("two_walls", 6.0, 1.0, 2.356),
    ("two_walls", -7.0, -7.5, -2.4),
    ("two_walls", 0.0, 7.6, 1.5708),
    ("two_walls", 0.0, -7.6, -1.5708),
    ("two_walls", 3.0, -2.0, 3.0),
];

/// FNV-1a (64 bit) of the `Default` then `Fast` frame of every pose of
/// [`REGRESSION_POSES`], as rendered before the planar, vectorised
/// compositing and filter (interleaved scalar loops, commit afe2b41).
const PREVIOUS_RENDERER_HASH: u64 = 0xfdd7_09d3_5d42_42a8;

/// The vectorised renderer (planar buffers, fused backdrop and filter,
/// AVX2 copies) does the previous renderer's arithmetic in the same order:
/// its frames are bit-identical (max abs difference 0) at 21 poses over the
/// three worlds, near walls and far, both qualities.
#[test]
fn frames_equal_the_previous_renderer() {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (world, x, y, yaw) in REGRESSION_POSES {
        let sc = scene(world);
        for q in [RenderQuality::Default, RenderQuality::Fast] {
            for &b in render(&sc, q, Pose::new(x, y, yaw)).as_bytes() {
                h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    assert_eq!(h, PREVIOUS_RENDERER_HASH, "{h:#x}");
}

/// FNV-1a (64 bit) of the `Default` then `Fast` frame of each of 3,000
/// seeded random poses (1,000 per world, any heading, valid poses only), as
/// rendered at commit 2e841f8, before the streamed filter, the occlusion
/// skip and the vertical-edge accumulation.
const SEEDED_POSES_HASH: u64 = 0x63de_06dd_14fa_faff;

/// The optimised renderer is bit-identical to commit 2e841f8's on many
/// poses (near walls, far, grazing views), not just the hand-picked ones.
#[test]
fn frames_equal_the_previous_renderer_at_seeded_poses() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut frames = 0;
    for world in ["squares", "circles", "two_walls"] {
        let sc = scene(world);
        let area = *sc.area();
        let mut renderers =
            [RenderQuality::Default, RenderQuality::Fast].map(|q| Renderer::new(&sc, q));
        let mut f = renderers[0].new_frame();
        let mut n = 0;
        while n < 1000 {
            let p = Pose::new(
                rng.random_range(area.x[0]..=area.x[1]),
                rng.random_range(area.y[0]..=area.y[1]),
                rng.random_range(-PI..PI),
            );
            if sc.check_pose(p).is_err() {
                continue;
            }
            n += 1;
            for r in &mut renderers {
                r.render(&sc, &p, &mut f);
                for &b in f.as_bytes() {
                    h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
                }
                frames += 1;
            }
        }
    }
    assert_eq!(frames, 6000);
    assert_eq!(h, SEEDED_POSES_HASH, "{h:#x}");
}

/// Renderers of different worlds and qualities take turns on one thread's
/// shared raster buffers (`raster_pool`): each frame equals the one a
/// renderer alone on a fresh thread draws.
#[test]
fn renderers_sharing_a_threads_buffers_draw_what_they_draw_alone() {
    let cases = [
        (
            "circles",
            RenderQuality::Default,
            Pose::new(-3.211, 6.513, FRAC_PI_2),
        ),
        (
            "squares",
            RenderQuality::Reference,
            Pose::new(0.0, 0.0, FRAC_PI_2),
        ),
        ("two_walls", RenderQuality::Fast, Pose::new(1.0, 2.0, 0.0)),
        ("squares", RenderQuality::Default, Pose::new(5.0, -7.0, 2.2)),
        (
            "circles",
            RenderQuality::Default,
            Pose::new(-3.211, 6.513, FRAC_PI_2),
        ),
    ];
    let alone: Vec<Frame> = cases
        .iter()
        .map(|&(w, q, p)| {
            std::thread::spawn(move || render(&scene(w), q, p))
                .join()
                .unwrap()
        })
        .collect();
    let scenes: Vec<Scene> = cases.iter().map(|c| scene(c.0)).collect();
    let mut renderers: Vec<Renderer> = scenes
        .iter()
        .zip(&cases)
        .map(|(sc, c)| Renderer::new(sc, c.1))
        .collect();
    for round in 0..2 {
        for (i, (r, sc)) in renderers.iter_mut().zip(&scenes).enumerate() {
            let mut f = r.new_frame();
            r.render(sc, &cases[i].2, &mut f);
            assert!(f == alone[i], "case {i}, round {round}");
        }
    }
}
