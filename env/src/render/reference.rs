//! The brute-force reference: `SAMPLES x SAMPLES` rays per output pixel
//! through rapier's query pipeline (the scene's true cuboids and
//! cylinders, the robot's own body excluded) and the ground plane, averaged
//! (a box-coverage estimate), then the same filter as `Default`. Slow
//! (~1.6 M rays per 80x80 frame) and obviously correct; the differences
//! between `Default` and this measure the analytic renderer's error (plus
//! this estimate's own sampling error, at most ~1/SAMPLES of an edge's
//! contrast in a pixel).

use rapier3d::prelude::{QueryFilter, Ray};

use super::filter::{PipelineFilter, finish};
use crate::camera::Camera;
use crate::frame::Frame;
use crate::scene::Scene;

/// Rays per output pixel along each axis.
pub const SAMPLES: usize = 16;

/// Colour seen along the ray from `cam`'s eye through output position
/// `(x, y)`: the first object hit, else the ground below the horizon, else
/// the background.
pub fn trace(
    scene: &Scene,
    qp: &rapier3d::pipeline::QueryPipeline<'_>,
    cam: &Camera,
    (ground, background): ([f32; 3], [f32; 3]),
    x: f64,
    y: f64,
) -> [f32; 3] {
    let e = cam.eye();
    let d = cam.ray(x, y);
    let ground_t = if d[2] < 0.0 {
        -e[2] / d[2]
    } else {
        f64::INFINITY
    };
    let ray = Ray::new(
        rapier3d::math::Vector::new(e[0] as f32, e[1] as f32, e[2] as f32),
        rapier3d::math::Vector::new(d[0] as f32, d[1] as f32, d[2] as f32),
    );
    let max_t = ground_t.min(1.0e6) as f32;
    if let Some((handle, t)) = qp.cast_ray(&ray, max_t, true)
        && (t as f64) < ground_t
        && let Some(co) = scene.physics().colliders.get(handle)
        && let Some(o) = scene.objects().get(co.user_data as usize)
    {
        return o.rgb.map(|v| v as f32);
    }
    if ground_t.is_finite() {
        ground
    } else {
        background
    }
}

/// Renders the reference frame into `out`, using `planes` (the planar float
/// image: R, G, B planes of `w * h`) and `tmp` (of
/// [`super::filter::scratch_len`]) as scratch.
pub fn render(
    scene: &Scene,
    cam: &Camera,
    colours: ([f32; 3], [f32; 3]),
    filter: &PipelineFilter,
    (planes, tmp): (&mut [f32], &mut [f32]),
    out: &mut Frame,
) {
    let [w, h] = cam.size();
    let qp = scene
        .physics()
        .query_pipeline_with_filter(QueryFilter::default().exclude_rigid_body(scene.robot_body()));
    let inv = 1.0 / (SAMPLES * SAMPLES) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0.0f32; 3];
            for j in 0..SAMPLES {
                let sy = y as f64 + (j as f64 + 0.5) / SAMPLES as f64;
                for i in 0..SAMPLES {
                    let sx = x as f64 + (i as f64 + 0.5) / SAMPLES as f64;
                    let c = trace(scene, &qp, cam, colours, sx, sy);
                    for k in 0..3 {
                        sum[k] += c[k];
                    }
                }
            }
            for k in 0..3 {
                planes[k * w * h + y * w + x] = sum[k] * inv;
            }
        }
    }
    finish(planes, tmp, w, h, None, Some(filter), out.as_bytes_mut());
}
