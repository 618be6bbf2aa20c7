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

/// Filters an HWC float image (`3 * w * h` values, 0-255) with `filter`
/// (none: unfiltered) and writes it rounded into HWC bytes. `tmp` has the
/// image's size. Both passes run on the flat interleaved array (neighbours
/// are 3 and `3 w` apart), and the vertical one is fused with the rounding,
/// so every loop is contiguous.
pub fn finish(
    image: &mut [f32],
    tmp: &mut [f32],
    w: usize,
    h: usize,
    filter: Option<&PipelineFilter>,
    out: &mut [u8],
) {
    let n = 3 * w * h;
    match filter {
        Some(f) if w >= 2 && h >= 2 => {
            horizontal(&image[..n], &mut tmp[..n], w, f.ax);
            vertical_into(&tmp[..n], &mut out[..n], w, h, f.ay);
        }
        Some(f) => {
            // Degenerate sizes: the plain per-axis loops.
            filter_plane(image, tmp, w, h, f);
            store(&image[..n], &mut out[..n]);
        }
        None => store(&image[..n], &mut out[..n]),
    }
}

#[inline]
fn quantise(v: f32) -> u8 {
    // Clamp by comparisons (no NaN handling) and round by the 2^23 trick:
    // adding 2^23 leaves round(v) in the low mantissa bits, so no
    // (saturating) float-to-int conversion runs.
    let v = if v > 0.0 { v } else { 0.0 };
    let v = if v < 255.0 { v } else { 255.0 };
    ((v + 8_388_608.0).to_bits() & 0xff) as u8
}

fn store(image: &[f32], out: &mut [u8]) {
    for (o, &v) in out.iter_mut().zip(image) {
        *o = quantise(v);
    }
}

/// `[a, 1-2a, a]` along rows of an HWC image into `dst`, truncated and
/// renormalised at the row ends (`w >= 2`).
fn horizontal(src: &[f32], dst: &mut [f32], w: usize, a: f32) {
    let m = 1.0 - 2.0 * a;
    let edge = 1.0 / (a + m);
    let rw = 3 * w;
    for (s, d) in src.chunks_exact(rw).zip(dst.chunks_exact_mut(rw)) {
        for c in 0..3 {
            d[c] = (m * s[c] + a * s[3 + c]) * edge;
            d[rw - 3 + c] = (m * s[rw - 3 + c] + a * s[rw - 6 + c]) * edge;
        }
        for (((o, &v), &u), &t) in d[3..rw - 3]
            .iter_mut()
            .zip(&s[3..rw - 3])
            .zip(&s[..rw - 6])
            .zip(&s[6..])
        {
            *o = m * v + a * (u + t);
        }
    }
}

/// `[a, 1-2a, a]` along columns of an HWC image, rounded into bytes
/// (`h >= 2`).
fn vertical_into(src: &[f32], out: &mut [u8], w: usize, h: usize, a: f32) {
    let m = 1.0 - 2.0 * a;
    let edge = 1.0 / (a + m);
    let rw = 3 * w;
    for y in 0..h {
        let cur = &src[y * rw..(y + 1) * rw];
        let o = &mut out[y * rw..(y + 1) * rw];
        if y == 0 || y == h - 1 {
            let nb = if y == 0 {
                &src[rw..2 * rw]
            } else {
                &src[(y - 1) * rw..y * rw]
            };
            for ((o, &v), &u) in o.iter_mut().zip(cur).zip(nb) {
                *o = quantise((m * v + a * u) * edge);
            }
        } else {
            let up = &src[(y - 1) * rw..y * rw];
            let dn = &src[(y + 1) * rw..(y + 2) * rw];
            for (((o, &v), &u), &d) in o.iter_mut().zip(cur).zip(up).zip(dn) {
                *o = quantise(m * v + a * (u + d));
            }
        }
    }
}

/// The same filter, written plainly per pixel and channel (any size).
fn filter_plane(p: &mut [f32], tmp: &mut [f32], w: usize, h: usize, f: &PipelineFilter) {
    let at = |x: usize, y: usize, c: usize| 3 * (y * w + x) + c;
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut wsum) = ((1.0 - 2.0 * f.ax) * p[at(x, y, c)], 1.0 - 2.0 * f.ax);
                for nx in [x.wrapping_sub(1), x + 1] {
                    if nx < w {
                        s += f.ax * p[at(nx, y, c)];
                        wsum += f.ax;
                    }
                }
                tmp[at(x, y, c)] = s / wsum;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut wsum) = ((1.0 - 2.0 * f.ay) * tmp[at(x, y, c)], 1.0 - 2.0 * f.ay);
                for ny in [y.wrapping_sub(1), y + 1] {
                    if ny < h {
                        s += f.ay * tmp[at(x, ny, c)];
                        wsum += f.ay;
                    }
                }
                p[at(x, y, c)] = s / wsum;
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
        let mut tmp = vec![0.0; 3 * w * h];
        let mut out = vec![0u8; 3 * w * h];
        finish(&mut planes, &mut tmp, w, h, Some(&f), &mut out);
        assert!(out.iter().all(|&v| v == 100));
        // An interior impulse keeps its mass, and the fast path agrees with
        // the plain one.
        let mut p = vec![0.0f32; 3 * w * h];
        p[3 * (2 * w + 2) + 1] = 100.0;
        let mut fast = vec![0u8; 3 * w * h];
        finish(&mut p.clone(), &mut tmp, w, h, Some(&f), &mut fast);
        filter_plane(&mut p, &mut tmp, w, h, &f);
        assert!((p.iter().sum::<f32>() - 100.0).abs() < 1e-4);
        assert!((p[3 * (2 * w + 3) + 1] - 100.0 * 0.05 * 0.92).abs() < 1e-4);
        let plain: Vec<u8> = p.iter().map(|&v| quantise(v)).collect();
        assert_eq!(fast, plain);
    }
}
