//! The small separable filter that turns exact box coverage into the
//! thesis' bilinear downsampling, and the final quantisation to bytes.
//!
//! # Which filter, and why
//! The thesis squashes the 640x256 crop to 256x256 and then to 80x80, both
//! "bilinear". We model that as antialiased bilinear resizing (PIL's and
//! torchvision's: a tent whose radius is the downscale factor, in input
//! pixels; at a factor of exactly 1 it is the identity), the kind that
//! smooths edges as the thesis frames show. In output pixels the combined
//! kernel is, for the thesis camera,
//! - horizontally: tent(0.3125) (640 -> 256) convolved with tent(1)
//!   (256 -> 80): variance 0.3125^2/6 + 1/6 = 0.1829 px^2;
//! - vertically: identity (256 -> 256) then tent(1): variance 1/6.
//!
//! Exact coverage is a box of width one output pixel (variance 1/12).
//! Following it with the 3-tap filter `[a, 1 - 2a, a]` (variance `2a`)
//! gives a kernel with the same support width class and the same second
//! moment as the pipeline's: `a = (var - 1/12) / 2`, i.e. `a_x = 0.0498`,
//! `a_y = 0.0417` for the thesis camera. Matching the second moment makes
//! edge profiles agree to first order (same edge blur, same position);
//! the 3-tap kernel is cheap and keeps the frame a smooth function of the
//! pose. At the image border the kernel is truncated and renormalised, as
//! PIL does.
//!
//! If the original used OpenCV's non-antialiased `INTER_LINEAR` instead,
//! its kernel would be narrower than a box (variance ~0.02 px^2) and alias;
//! no filter after box coverage can reproduce that, and `a` is clamped to
//! zero whenever the pipeline's variance is below the box's.

use crate::world::CameraSpec;

/// Weights of the separable 3-tap filter `[a, 1 - 2a, a]` per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineFilter {
    /// Side weight along x.
    pub ax: f32,
    /// Side weight along y.
    pub ay: f32,
}

/// Variance (output px^2) of one antialiased-bilinear resize stage with
/// `scale` input pixels per output pixel of that stage, where one input
/// pixel measures `in_px` final output pixels.
fn stage_variance(scale: f64, in_px: f64) -> f64 {
    if (scale - 1.0).abs() < 1e-9 {
        return 0.0;
    }
    let radius = scale.max(1.0) * in_px;
    radius * radius / 6.0
}

impl PipelineFilter {
    /// The filter for a camera: sensor width -> `crop_rows` (the square
    /// intermediate) -> output, and `crop_rows` -> `crop_rows` -> output.
    pub fn from_spec(spec: &CameraSpec) -> PipelineFilter {
        let [sw, _] = spec.sensor_px.map(|v| v as f64);
        let [ow, oh] = spec.output_px.map(|v| v as f64);
        let mid = spec.crop_rows as f64;
        let var_x = stage_variance(sw / mid, ow / sw) + stage_variance(mid / ow, ow / mid);
        let var_y = stage_variance(1.0, oh / mid) + stage_variance(mid / oh, oh / mid);
        let side = |var: f64| ((var - 1.0 / 12.0) / 2.0).clamp(0.0, 0.25) as f32;
        PipelineFilter {
            ax: side(var_x),
            ay: side(var_y),
        }
    }
}

/// Filters three colour planes (`w * h` each, values 0-255) in place with
/// `filter` (none: unfiltered) and writes them rounded into HWC bytes.
/// `tmp` holds one plane.
pub fn finish(
    planes: &mut [f32],
    tmp: &mut [f32],
    w: usize,
    h: usize,
    filter: Option<&PipelineFilter>,
    out: &mut [u8],
) {
    let n = w * h;
    if let Some(f) = filter {
        for plane in planes.chunks_exact_mut(n) {
            filter_plane(plane, tmp, w, h, f);
        }
    }
    let (r, rest) = planes.split_at(n);
    let (g, b) = rest.split_at(n);
    for (i, px) in out.chunks_exact_mut(3).enumerate().take(n) {
        px[0] = quantise(r[i]);
        px[1] = quantise(g[i]);
        px[2] = quantise(b[i]);
    }
}

#[inline]
fn quantise(v: f32) -> u8 {
    (v.clamp(0.0, 255.0) + 0.5) as u8
}

fn filter_plane(p: &mut [f32], tmp: &mut [f32], w: usize, h: usize, f: &PipelineFilter) {
    // Horizontal pass into tmp.
    let (a, m) = (f.ax, 1.0 - 2.0 * f.ax);
    let edge = 1.0 / (a + m);
    for (src, dst) in p.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        if w == 1 {
            dst[0] = src[0];
            continue;
        }
        dst[0] = (m * src[0] + a * src[1]) * edge;
        for x in 1..w - 1 {
            dst[x] = m * src[x] + a * (src[x - 1] + src[x + 1]);
        }
        dst[w - 1] = (m * src[w - 1] + a * src[w - 2]) * edge;
    }
    // Vertical pass back into p.
    let (a, m) = (f.ay, 1.0 - 2.0 * f.ay);
    let edge = 1.0 / (a + m);
    if h == 1 {
        p[..w].copy_from_slice(&tmp[..w]);
        return;
    }
    for y in 0..h {
        let row = &mut p[y * w..(y + 1) * w];
        let c = &tmp[y * w..(y + 1) * w];
        if y == 0 {
            let d = &tmp[w..2 * w];
            for x in 0..w {
                row[x] = (m * c[x] + a * d[x]) * edge;
            }
        } else if y == h - 1 {
            let u = &tmp[(y - 1) * w..y * w];
            for x in 0..w {
                row[x] = (m * c[x] + a * u[x]) * edge;
            }
        } else {
            let u = &tmp[(y - 1) * w..y * w];
            let d = &tmp[(y + 1) * w..(y + 2) * w];
            for x in 0..w {
                row[x] = m * c[x] + a * (u[x] + d[x]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_filter_weights() {
        let f = PipelineFilter::from_spec(&CameraSpec::default());
        let vx = 0.3125f64.powi(2) / 6.0 + 1.0 / 6.0;
        assert!((f.ax as f64 - (vx - 1.0 / 12.0) / 2.0).abs() < 1e-7);
        assert!((f.ay as f64 - 1.0 / 24.0).abs() < 1e-7);
    }

    #[test]
    fn filter_preserves_constants_and_mass() {
        let f = PipelineFilter { ax: 0.05, ay: 0.04 };
        let (w, h) = (5, 5);
        let mut planes = vec![100.0f32; 3 * w * h];
        let mut tmp = vec![0.0; w * h];
        let mut out = vec![0u8; 3 * w * h];
        finish(&mut planes, &mut tmp, w, h, Some(&f), &mut out);
        assert!(out.iter().all(|&v| v == 100));
        // An interior impulse keeps its mass.
        let mut p = vec![0.0f32; w * h];
        p[2 * w + 2] = 1.0;
        filter_plane(&mut p, &mut tmp, w, h, &f);
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!((p[2 * w + 3] - 0.05 * 0.92).abs() < 1e-6);
    }
}
