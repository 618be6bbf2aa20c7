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

use super::cpu::{has_avx2, has_avx512};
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

/// What shows through where the drawn objects leave alpha: per row one
/// colour (0-255), weighted by `1 - alpha` per pixel.
#[derive(Debug, Clone, Copy)]
pub struct Backdrop<'a> {
    /// Coverage alpha of the drawn objects, `w * h`, row-major.
    pub alpha: &'a [f32],
    /// The colour behind row `y` (ground, background or their blend).
    pub rows: &'a [[f32; 3]],
    /// Rows where nothing was drawn (image and alpha all zero): such a row
    /// is its backdrop colour, and equal neighbours give equal output.
    pub empty: &'a [bool],
}

/// Whether [`finish`] with `filter` leaves a `w x h` image all zero (the
/// streamed path zeroes each row as it reads it; rows of a [`Backdrop`]
/// marked empty are zero already), which spares the renderer a clear.
pub fn leaves_image_zero(w: usize, h: usize, filter: Option<&PipelineFilter>) -> bool {
    filter.is_some() && w >= 2 && h >= 2
}

/// Scratch length [`finish`] needs for a `w x h` image (the plain filter of
/// degenerate sizes needs a whole image; the streamed one a window of rows).
pub fn scratch_len(w: usize, h: usize) -> usize {
    (3 * w * h).max(13 * w + 2)
}

/// Composites `backdrop` under a planar float image (R, G, B planes of
/// `w * h` values, 0-255, row-major, premultiplied), filters it with
/// `filter` (none: unfiltered) and writes it rounded into HWC bytes. `tmp`
/// holds at least [`scratch_len`] values; `image` may be overwritten, and
/// is left all zero when filtered at `w, h >= 2` (see [`leaves_image_zero`]).
///
/// One streamed pass over the rows (LLVM vectorises the row loops; they are
/// compiled for AVX2 and AVX-512 too, see [`super::cpu`]): per row, backdrop +
/// horizontal filter into a three-row window of the scratch, then the
/// vertical filter of the row before + rounding + interleaving into bytes,
/// so the intermediate image never leaves the L1 cache. The arithmetic per
/// value is that of the plain per-pixel filter, in the same order.
pub fn finish(
    image: &mut [f32],
    tmp: &mut [f32],
    w: usize,
    h: usize,
    backdrop: Option<Backdrop<'_>>,
    filter: Option<&PipelineFilter>,
    out: &mut [u8],
) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU supports AVX-512F, the only feature the copy
        // enables.
        unsafe { finish_avx512(image, tmp, w, h, backdrop, filter, out) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2, the only feature the copy enables.
        unsafe { finish_avx2(image, tmp, w, h, backdrop, filter, out) };
        return;
    }
    finish_plain(image, tmp, w, h, backdrop, filter, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn finish_avx512(
    image: &mut [f32],
    tmp: &mut [f32],
    w: usize,
    h: usize,
    backdrop: Option<Backdrop<'_>>,
    filter: Option<&PipelineFilter>,
    out: &mut [u8],
) {
    finish_plain(image, tmp, w, h, backdrop, filter, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn finish_avx2(
    image: &mut [f32],
    tmp: &mut [f32],
    w: usize,
    h: usize,
    backdrop: Option<Backdrop<'_>>,
    filter: Option<&PipelineFilter>,
    out: &mut [u8],
) {
    finish_plain(image, tmp, w, h, backdrop, filter, out);
}

#[inline(always)]
fn finish_plain(
    image: &mut [f32],
    tmp: &mut [f32],
    w: usize,
    h: usize,
    backdrop: Option<Backdrop<'_>>,
    filter: Option<&PipelineFilter>,
    out: &mut [u8],
) {
    let plane = w * h;
    let n = 3 * plane;
    let tmp = &mut tmp[..scratch_len(w, h)];
    match filter {
        Some(f) if w >= 2 && h >= 2 => {
            streamed(&mut image[..n], backdrop, tmp, w, h, f, &mut out[..n])
        }
        _ => {
            if let Some(b) = backdrop {
                for c in 0..3 {
                    for y in 0..h {
                        let row = &mut image[c * plane + y * w..c * plane + (y + 1) * w];
                        under(row, &b.alpha[y * w..(y + 1) * w], b.rows[y][c]);
                    }
                }
            }
            if let Some(f) = filter {
                // Degenerate sizes: the plain per-axis loops.
                filter_plane(image, tmp, w, h, f);
            }
            store(&image[..n], plane, &mut out[..n]);
        }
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

/// `row += (1 - alpha) * colour`: the backdrop under premultiplied values.
#[inline(always)]
fn under(row: &mut [f32], alpha: &[f32], colour: f32) {
    for (v, &a) in row.iter_mut().zip(alpha) {
        *v += (1.0 - a) * colour;
    }
}

/// Rounds the three planes of `image` (`plane` values each) into HWC bytes.
#[inline(always)]
fn store(image: &[f32], plane: usize, out: &mut [u8]) {
    let (r, rest) = image.split_at(plane);
    let (g, b) = rest.split_at(plane);
    for (((o, &r), &g), &b) in out.chunks_exact_mut(3).zip(r).zip(g).zip(b) {
        o[0] = quantise(r);
        o[1] = quantise(g);
        o[2] = quantise(b);
    }
}

/// Backdrop, `[ax, 1-2ax, ax]` along the rows and `[ay, 1-2ay, ay]` along
/// the columns (both truncated and renormalised at the ends; `w, h >= 2`),
/// rounded into HWC bytes, one row at a time. `tmp` holds the horizontally
/// filtered rows `y - 1, y, y + 1` (three planes each) and one padded row.
#[inline(always)]
fn streamed(
    image: &mut [f32],
    backdrop: Option<Backdrop<'_>>,
    tmp: &mut [f32],
    w: usize,
    h: usize,
    f: &PipelineFilter,
    out: &mut [u8],
) {
    let plane = w * h;
    let (window, rest) = tmp.split_at_mut(9 * w);
    let (padded, rows) = rest.split_at_mut(w + 2);
    let rows = &mut rows[..3 * w];
    // Window slot of row y: 3 w values (R, G, B) at (y % 3) * 3 w.
    let slot = |y: usize| (y % 3) * 3 * w;
    // What an empty row is (its backdrop colour's bits), `None` for a drawn
    // one: output rows with the same tap and the same three source rows are
    // equal, and are copied instead of computed again.
    let key = |y: usize| -> Option<[u32; 3]> {
        let b = backdrop?;
        b.empty[y].then(|| b.rows[y].map(f32::to_bits))
    };
    for y in 0..=h {
        // Output row y - 2 (inner tap) had the sources y - 3, y - 2, y - 1;
        // row y - 1 has y - 2, y - 1, y.
        let same = y >= 3 && y < h && {
            let k = key(y);
            k.is_some() && (y - 3..y).all(|j| key(j) == k)
        };
        if same {
            // Rows y - 1 and y are the same empty row as y - 2 (and y - 3),
            // so the window already holds row y's values in row y - 3's
            // slot, and row y - 1's output is row y - 2's.
            let r = y - 1;
            out.copy_within(3 * (r - 1) * w..3 * r * w, 3 * r * w);
            continue;
        }
        if y < h {
            let s = slot(y);
            for c in 0..3 {
                // Each source row is read once and zeroed (while in cache).
                let src = &mut image[c * plane + y * w..c * plane + (y + 1) * w];
                let row = &mut padded[1..=w];
                match backdrop {
                    // `v + (1 - alpha) colour`, as `under` does in place.
                    Some(b) => {
                        let (alpha, colour) = (&b.alpha[y * w..(y + 1) * w], b.rows[y][c]);
                        for ((o, v), &a) in row.iter_mut().zip(src).zip(alpha) {
                            *o = *v + (1.0 - a) * colour;
                            *v = 0.0;
                        }
                    }
                    None => {
                        row.copy_from_slice(src);
                        src.fill(0.0);
                    }
                }
                horizontal_row(padded, &mut window[s + c * w..s + (c + 1) * w], f.ax);
            }
        }
        if y == 0 {
            continue;
        }
        // Vertical filter of row y - 1 from rows y - 2, y - 1 and y.
        let r = y - 1;
        let cur = slot(r);
        for (c, o) in rows.chunks_exact_mut(w).enumerate() {
            let at = |s: usize| &window[s + c * w..s + (c + 1) * w];
            if r == 0 || r == h - 1 {
                let nb = if r == 0 { slot(1) } else { slot(r - 1) };
                edge_tap(at(cur), at(nb), o, f.ay);
            } else {
                inner_tap(at(cur), at(slot(r - 1)), at(slot(y)), o, f.ay);
            }
        }
        store(rows, w, &mut out[3 * r * w..3 * (r + 1) * w]);
    }
}

/// `[a, 1-2a, a]` along one row held in `padded[1..=w]` (`w >= 2`, the two
/// ends truncated and renormalised) into `dst` (`w` values).
#[inline(always)]
fn horizontal_row(padded: &[f32], dst: &mut [f32], a: f32) {
    let w = dst.len();
    let m = 1.0 - 2.0 * a;
    let edge = 1.0 / (a + m);
    inner_tap(&padded[1..=w], &padded[..w], &padded[2..w + 2], dst, a);
    let s = &padded[1..=w];
    dst[0] = (m * s[0] + a * s[1]) * edge;
    dst[w - 1] = (m * s[w - 1] + a * s[w - 2]) * edge;
}

/// `o = m v + a (u + d)`, `m = 1 - 2a`, elementwise over `o`'s length.
#[inline(always)]
fn inner_tap(v: &[f32], u: &[f32], d: &[f32], o: &mut [f32], a: f32) {
    let m = 1.0 - 2.0 * a;
    let n = o.len();
    let (v, u, d) = (&v[..n], &u[..n], &d[..n]);
    for (((o, &v), &u), &d) in o.iter_mut().zip(v).zip(u).zip(d) {
        *o = m * v + a * (u + d);
    }
}

/// `o = (m v + a u) / (a + m)`: the tap with one neighbour off the edge.
#[inline(always)]
fn edge_tap(v: &[f32], u: &[f32], o: &mut [f32], a: f32) {
    let m = 1.0 - 2.0 * a;
    let edge = 1.0 / (a + m);
    let n = o.len();
    let (v, u) = (&v[..n], &u[..n]);
    for ((o, &v), &u) in o.iter_mut().zip(v).zip(u) {
        *o = (m * v + a * u) * edge;
    }
}

/// The same filter, written plainly per pixel and channel (any size) on
/// the planar image.
fn filter_plane(p: &mut [f32], tmp: &mut [f32], w: usize, h: usize, f: &PipelineFilter) {
    let at = |x: usize, y: usize, c: usize| c * w * h + y * w + x;
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                tmp[at(x, y, c)] = tap3(f.ax, w, x, |nx| p[at(nx, y, c)]);
            }
        }
        for y in 0..h {
            for x in 0..w {
                p[at(x, y, c)] = tap3(f.ay, h, y, |ny| tmp[at(x, ny, c)]);
            }
        }
    }
}

/// One 3-tap `[a, 1 - 2a, a]` sample at `i` of a line of `n` values read by
/// `value`, renormalised where a neighbour falls off the edge.
fn tap3(a: f32, n: usize, i: usize, value: impl Fn(usize) -> f32) -> f32 {
    let (mut s, mut wsum) = ((1.0 - 2.0 * a) * value(i), 1.0 - 2.0 * a);
    for j in [i.wrapping_sub(1), i + 1] {
        if j < n {
            s += a * value(j);
            wsum += a;
        }
    }
    s / wsum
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
        let mut tmp = vec![0.0; scratch_len(w, h)];
        let mut out = vec![0u8; 3 * w * h];
        finish(&mut planes, &mut tmp, w, h, None, Some(&f), &mut out);
        assert!(out.iter().all(|&v| v == 100));
        // An interior impulse (green, pixel (2, 2)) keeps its mass.
        let plane = w * h;
        let mut p = vec![0.0f32; 3 * plane];
        p[plane + 2 * w + 2] = 100.0;
        filter_plane(&mut p, &mut tmp, w, h, &f);
        assert!((p.iter().sum::<f32>() - 100.0).abs() < 1e-4);
        assert!((p[plane + 2 * w + 3] - 100.0 * 0.05 * 0.92).abs() < 1e-4);
    }

    /// The fused, vectorised passes: their AVX2 and AVX-512 copies (where
    /// the CPU has them) give exactly the bytes of the baseline copy, and both agree with the
    /// plain per-pixel backdrop + filter up to rounding order (it divides by
    /// the weight sum and adds the taps one by one; measured: at most 1
    /// level, on under 1% of the values), on images of arbitrary values,
    /// with and without a backdrop, for several sizes (with the degenerate
    /// ones, which run the plain loops).
    #[test]
    fn fused_passes_equal_the_plain_filter() {
        let f = PipelineFilter {
            ax: 0.0498,
            ay: 0.0417,
        };
        for (w, h) in [(80, 80), (5, 7), (2, 2), (17, 3), (1, 4), (6, 1)] {
            let (plane, n) = (w * h, 3 * w * h);
            let img: Vec<f32> = (0..n)
                .map(|i| ((i * 7919) % 1000) as f32 * 0.3 - 20.0)
                .collect();
            let alpha: Vec<f32> = (0..plane).map(|i| ((i * 31) % 11) as f32 / 10.0).collect();
            let rows: Vec<[f32; 3]> = (0..h).map(|y| [y as f32, 90.0, 200.0 - y as f32]).collect();
            for with_backdrop in [false, true] {
                let mut plain = img.clone();
                if with_backdrop {
                    for c in 0..3 {
                        for i in 0..plane {
                            plain[c * plane + i] += (1.0 - alpha[i]) * rows[i / w][c];
                        }
                    }
                }
                let mut tmp = vec![0.0; scratch_len(w, h)];
                filter_plane(&mut plain, &mut tmp, w, h, &f);
                let want: Vec<u8> = (0..n)
                    .map(|k| quantise(plain[(k % 3) * plane + k / 3]))
                    .collect();
                let none_empty = vec![false; h];
                let backdrop = with_backdrop.then_some(Backdrop {
                    alpha: &alpha,
                    rows: &rows,
                    empty: &none_empty,
                });
                let mut got = vec![0u8; n];
                finish(
                    &mut img.clone(),
                    &mut tmp,
                    w,
                    h,
                    backdrop,
                    Some(&f),
                    &mut got,
                );
                let mut base = vec![0u8; n];
                finish_plain(
                    &mut img.clone(),
                    &mut tmp,
                    w,
                    h,
                    backdrop,
                    Some(&f),
                    &mut base,
                );
                assert_eq!(got, base, "{w}x{h} backdrop {with_backdrop}: copies differ");
                #[cfg(target_arch = "x86_64")]
                for (copy, available) in [("avx2", has_avx2()), ("avx512", has_avx512())] {
                    if !available {
                        continue;
                    }
                    let mut wide = vec![0u8; n];
                    let (img, f) = (&mut img.clone(), Some(&f));
                    // SAFETY: the CPU has the copy's feature (checked above).
                    unsafe {
                        if copy == "avx2" {
                            finish_avx2(img, &mut tmp, w, h, backdrop, f, &mut wide);
                        } else {
                            finish_avx512(img, &mut tmp, w, h, backdrop, f, &mut wide);
                        }
                    }
                    assert_eq!(
                        wide, base,
                        "{w}x{h} backdrop {with_backdrop}: {copy} differs"
                    );
                }
                let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
                let max = got.iter().zip(&want).map(|(a, b)| a.abs_diff(*b)).max();
                assert!(max <= Some(1), "{w}x{h} backdrop {with_backdrop}: {max:?}");
                assert!(
                    differ * 100 <= n,
                    "{w}x{h} backdrop {with_backdrop}: {differ}/{n}"
                );
            }
        }
    }

    /// Rows marked empty (nothing drawn) are reused where their neighbours
    /// repeat: the bytes equal those computed with no row marked, for runs
    /// of empty rows at the top, in the middle and at the bottom, with one
    /// backdrop colour changing inside a run.
    #[test]
    fn empty_rows_give_the_bytes_of_computed_rows() {
        let f = PipelineFilter {
            ax: 0.0498,
            ay: 0.0417,
        };
        for (w, h) in [(80, 80), (7, 9), (3, 4)] {
            let (plane, n) = (w * h, 3 * w * h);
            let drawn = |y: usize| (h / 3..h / 3 + 2).contains(&y) || y == h - 2;
            let mut img = vec![0.0f32; n];
            let mut alpha = vec![0.0f32; plane];
            for y in (0..h).filter(|&y| drawn(y)) {
                for x in 0..w {
                    let i = y * w + x;
                    alpha[i] = ((i * 31) % 11) as f32 / 10.0;
                    for c in 0..3 {
                        img[c * plane + i] = ((i * 7919 + c) % 1000) as f32 * 0.2;
                    }
                }
            }
            let rows: Vec<[f32; 3]> = (0..h)
                .map(|y| {
                    if y < h / 2 {
                        [10.0, 90.0, 200.0]
                    } else {
                        [60.0, 50.0, 40.0]
                    }
                })
                .collect();
            let empty: Vec<bool> = (0..h).map(|y| !drawn(y)).collect();
            let none_empty = vec![false; h];
            let mut frames = [empty, none_empty].map(|e| {
                let mut tmp = vec![0.0; scratch_len(w, h)];
                let mut out = vec![0u8; n];
                let backdrop = Backdrop {
                    alpha: &alpha,
                    rows: &rows,
                    empty: &e,
                };
                finish(
                    &mut img.clone(),
                    &mut tmp,
                    w,
                    h,
                    Some(backdrop),
                    Some(&f),
                    &mut out,
                );
                out
            });
            assert_eq!(frames[0], frames[1], "{w}x{h}");
            frames[0].dedup();
            assert!(frames[0].len() > 2, "{w}x{h}: degenerate image");
        }
    }
}
