//! The compositing kernel of the analytic rasteriser: one mesh's coverage
//! along one row span, depth-tested into the frame's planar buffers. A
//! fragment nearer than what a pixel holds goes over it, a farther one
//! under it, and within the blend band of [`Fragment::blend`] the two mix;
//! the order meshes arrive in is the caller's.
//!
//! Everything is a branch-free loop over contiguous `f32` slices (colour
//! planes, not interleaved pixels), so LLVM vectorises it; the kernel is
//! compiled for the baseline target, AVX2 and AVX-512 ([`super::cpu`]).

use super::cpu::{has_avx2, has_avx512};

/// Most depth planes per mesh used in the depth test.
pub const MAX_DEPTH_PLANES: usize = 12;

/// Inverse depth of a mesh across the screen: `min` of the affine functions
/// `a x + b y + c` that are positive, clamped to `[lo, hi]`.
#[derive(Debug, Clone, Copy)]
pub struct Depth {
    /// Number of planes in use (at least 1).
    pub n: usize,
    /// The mesh's inverse-depth range: the entry point lies within it, so
    /// extrapolated planes outside the silhouette are clamped to it.
    pub lo: f32,
    /// Upper end of the range.
    pub hi: f32,
    /// Plane coefficients of `x`.
    pub a: [f32; MAX_DEPTH_PLANES],
    /// Plane coefficients of `y`.
    pub b: [f32; MAX_DEPTH_PLANES],
    /// Plane constants.
    pub c: [f32; MAX_DEPTH_PLANES],
}

/// What one mesh draws: its depth, flat colour (0-255) and the slope of the
/// over/under blend (per unit of inverse depth).
#[derive(Debug, Clone, Copy)]
pub struct Fragment<'a> {
    /// The mesh's inverse depth.
    pub depth: &'a Depth,
    /// Flat colour.
    pub rgb: [f32; 3],
    /// `0.5 / band`: the blend goes from under to over across `band`.
    pub blend: f32,
}

/// The pixels of one row span in the frame's planar buffers, all of the
/// span's length: premultiplied colour planes, coverage alpha, and the
/// inverse depth of the front-most fragment (0: none yet).
#[derive(Debug)]
pub struct Pixels<'a> {
    /// Red plane.
    pub r: &'a mut [f32],
    /// Green plane.
    pub g: &'a mut [f32],
    /// Blue plane.
    pub b: &'a mut [f32],
    /// Accumulated alpha.
    pub alpha: &'a mut [f32],
    /// Front-most inverse depth.
    pub depth: &'a mut [f32],
}

/// Pixels per chunk of the kernel's baseline and AVX2 copies: one AVX2
/// register of `f32`.
pub const LANES: usize = 8;

/// Pixels per chunk of the AVX-512 copy: one AVX-512 register.
const LANES_AVX512: usize = 16;

/// The chunk width of the copy that runs on this CPU. Spans whose start and
/// length are multiples of it (see [`super::coverage`]) run without a
/// scalar remainder.
pub fn lanes() -> usize {
    if has_avx512() { LANES_AVX512 } else { LANES }
}

/// Composites `frag` with per-pixel coverage `cov` over the span of row
/// centre `y` whose pixel centres are `xs` (x + 0.5, at least the span's
/// length). A pixel of coverage 0 is left exactly as it was, so spans may be
/// padded with zero coverage to whole chunks of [`lanes`] pixels.
pub fn composite(frag: &Fragment<'_>, y: f32, xs: &[f32], cov: &[f32], px: Pixels<'_>) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU supports AVX-512F, the only feature the copy
        // enables.
        unsafe { composite_avx512(frag, y, xs, cov, px) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2, the only feature the copy enables.
        unsafe { composite_avx2(frag, y, xs, cov, px) };
        return;
    }
    composite_plain::<LANES>(frag, y, xs, cov, px);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn composite_avx512(frag: &Fragment<'_>, y: f32, xs: &[f32], cov: &[f32], px: Pixels<'_>) {
    composite_plain::<LANES_AVX512>(frag, y, xs, cov, px);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn composite_avx2(frag: &Fragment<'_>, y: f32, xs: &[f32], cov: &[f32], px: Pixels<'_>) {
    composite_plain::<LANES>(frag, y, xs, cov, px);
}

/// The span in whole chunks of `L` pixels (fixed-size arrays, which LLVM
/// keeps in vector registers), then any remainder one pixel at a time;
/// every pixel gets the same operations in the same order either way.
#[inline(always)]
fn composite_plain<const L: usize>(
    frag: &Fragment<'_>,
    y: f32,
    xs: &[f32],
    cov: &[f32],
    px: Pixels<'_>,
) {
    let n = cov.len();
    let Pixels {
        r,
        g,
        b,
        alpha,
        depth,
    } = px;
    let (xs, r, g, b, alpha, depth) = (
        &xs[..n],
        &mut r[..n],
        &mut g[..n],
        &mut b[..n],
        &mut alpha[..n],
        &mut depth[..n],
    );
    // The entry-depth planes at this row: `a x + c`.
    let d = frag.depth;
    let planes = d.n.clamp(1, MAX_DEPTH_PLANES);
    let mut ac = [[0.0f32; 2]; MAX_DEPTH_PLANES];
    for (i, p) in ac.iter_mut().enumerate().take(planes) {
        *p = [d.a[i], d.b[i] * y + d.c[i]];
    }
    let ac = &ac[..planes];
    let full = n - n % L;
    for k in (0..full).step_by(L) {
        let e = k + L;
        chunk::<L>(
            frag,
            ac,
            xs[k..e].try_into().unwrap_or(&[0.0; L]),
            cov[k..e].try_into().unwrap_or(&[0.0; L]),
            Chunk {
                r: (&mut r[k..e]).try_into().ok(),
                g: (&mut g[k..e]).try_into().ok(),
                b: (&mut b[k..e]).try_into().ok(),
                alpha: (&mut alpha[k..e]).try_into().ok(),
                depth: (&mut depth[k..e]).try_into().ok(),
            },
        );
    }
    for k in full..n {
        chunk::<1>(
            frag,
            ac,
            &[xs[k]],
            &[cov[k]],
            Chunk {
                r: Some(std::array::from_mut(&mut r[k])),
                g: Some(std::array::from_mut(&mut g[k])),
                b: Some(std::array::from_mut(&mut b[k])),
                alpha: Some(std::array::from_mut(&mut alpha[k])),
                depth: Some(std::array::from_mut(&mut depth[k])),
            },
        );
    }
}

/// `L` pixels of the frame's planes (always `Some`: the slices have length
/// `L` by construction; `Option` keeps the conversion free of panics).
struct Chunk<'a, const L: usize> {
    r: Option<&'a mut [f32; L]>,
    g: Option<&'a mut [f32; L]>,
    b: Option<&'a mut [f32; L]>,
    alpha: Option<&'a mut [f32; L]>,
    depth: Option<&'a mut [f32; L]>,
}

#[inline(always)]
fn chunk<const L: usize>(
    frag: &Fragment<'_>,
    ac: &[[f32; 2]],
    xs: &[f32; L],
    cov: &[f32; L],
    px: Chunk<'_, L>,
) {
    let (Some(r), Some(g), Some(b), Some(va), Some(wd)) = (px.r, px.g, px.b, px.alpha, px.depth)
    else {
        return;
    };
    // Entry inverse depth: min over the planes of their positive values,
    // clamped to the mesh's range.
    let mut inv = [0.0f32; L];
    let [a, c] = ac[0];
    for (v, &x) in inv.iter_mut().zip(xs) {
        let p = a * x + c;
        *v = if p > 0.0 { p } else { f32::INFINITY };
    }
    for &[a, c] in &ac[1..] {
        for (v, &x) in inv.iter_mut().zip(xs) {
            let p = a * x + c;
            *v = smaller(*v, if p > 0.0 { p } else { f32::INFINITY });
        }
    }
    let d = frag.depth;
    let [cr, cg, cb] = frag.rgb;
    let (blend, lo, hi) = (frag.blend, d.lo, d.hi);
    // Values in, values out (local arrays, which stay in registers).
    let (mut vr, mut vg, mut vb, mut a0, mut w0) = (*r, *g, *b, *va, *wd);
    for k in 0..L {
        // `clamp` without its `lo <= hi` assertion (which would keep the
        // loop scalar); `lo <= hi` by construction and `inv` is never NaN.
        let iv = smaller(larger(inv[k], lo), hi);
        let alpha = if cov[k] > 0.9999 { 1.0 } else { cov[k] };
        // Nearer: over what is there; farther: under it. Within the blend
        // band the two mix, so the frame stays continuous when an order
        // flips in a pixel. Over an empty pixel (alpha 0, colour 0) `o = 1`
        // gives exactly `alpha * rgb`. Coverage 0 gives `s = 0`, `t = 1`:
        // the pixel is unchanged (all values are finite and >= 0).
        let o = ((iv - w0[k]) * blend + 0.5).clamp(0.0, 1.0);
        let o = if a0[k] == 0.0 { 1.0 } else { o };
        let s = o * alpha + (1.0 - o) * (1.0 - a0[k]) * alpha;
        let t = 1.0 - o * alpha;
        vr[k] = s * cr + t * vr[k];
        vg[k] = s * cg + t * vg[k];
        vb[k] = s * cb + t * vb[k];
        w0[k] = if alpha > 0.0 {
            larger(w0[k], iv)
        } else {
            w0[k]
        };
        a0[k] = s + t * a0[k];
    }
    (*r, *g, *b, *va, *wd) = (vr, vg, vb, a0, w0);
}

/// `a.min(b)` for values that are never NaN (nor zeros of both signs): one
/// comparison, without `f32::min`'s NaN handling.
#[inline(always)]
fn smaller(a: f32, b: f32) -> f32 {
    if b < a { b } else { a }
}

/// `a.max(b)` for values that are never NaN (nor zeros of both signs).
#[inline(always)]
fn larger(a: f32, b: f32) -> f32 {
    if b > a { b } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pseudo-random values in `[lo, hi)` (a fixed LCG: reproducible).
    fn values(n: usize, seed: u32, lo: f32, hi: f32) -> Vec<f32> {
        let mut x = seed;
        (0..n)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                lo + (hi - lo) * (x >> 8) as f32 / (1u32 << 24) as f32
            })
            .collect()
    }

    /// Composites four fragments over a row with `run`, returning the five
    /// planes.
    fn composite_with(run: impl Fn(&Fragment<'_>, f32, &[f32], &[f32], Pixels<'_>)) -> Vec<f32> {
        let w = 80;
        let xs: Vec<f32> = (0..w).map(|x| x as f32 + 0.5).collect();
        let mut planes = vec![0.0f32; 5 * w];
        for m in 0..4u32 {
            let mut cov = values(w, 17 + m, -0.3, 1.3);
            cov.iter_mut().for_each(|c| *c = c.clamp(0.0, 1.0));
            let p = values(3 * MAX_DEPTH_PLANES, 91 + m, -0.002, 0.002);
            let depth = Depth {
                n: 1 + m as usize * 3,
                lo: 0.05,
                hi: 0.5 + m as f32 * 0.1,
                a: std::array::from_fn(|i| p[i]),
                b: std::array::from_fn(|i| p[MAX_DEPTH_PLANES + i]),
                c: std::array::from_fn(|i| 0.2 + p[2 * MAX_DEPTH_PLANES + i] * 100.0),
            };
            let frag = Fragment {
                depth: &depth,
                rgb: [30.0 + m as f32, 200.0, 90.0 * m as f32],
                blend: 0.5 / (1e-3 * depth.lo),
            };
            // Spans of several lengths and offsets, some of whole chunks.
            for (x0, len) in [(0, 80), (3, 21), (16, 32), (40, 7), (77, 3)] {
                let (r, rest) = planes.split_at_mut(w);
                let (g, rest) = rest.split_at_mut(w);
                let (b, rest) = rest.split_at_mut(w);
                let (alpha, depth) = rest.split_at_mut(w);
                let px = Pixels {
                    r: &mut r[x0..x0 + len],
                    g: &mut g[x0..x0 + len],
                    b: &mut b[x0..x0 + len],
                    alpha: &mut alpha[x0..x0 + len],
                    depth: &mut depth[x0..x0 + len],
                };
                run(&frag, 10.5, &xs[x0..], &cov[x0..x0 + len], px);
            }
        }
        planes
    }

    /// The baseline, AVX2 and AVX-512 copies (where the CPU has them), and
    /// the chunk widths 1, 8 and 16, give bit-identical planes.
    #[test]
    fn every_copy_and_chunk_width_gives_the_same_bits() {
        let base = composite_with(composite_plain::<1>);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(base.iter().any(|&v| v != 0.0));
        let eight = composite_with(composite_plain::<8>);
        let sixteen = composite_with(composite_plain::<16>);
        assert_eq!(bits(&eight), bits(&base));
        assert_eq!(bits(&sixteen), bits(&base));
        #[cfg(target_arch = "x86_64")]
        {
            if has_avx2() {
                // SAFETY: the CPU has AVX2.
                let v =
                    composite_with(|f, y, xs, c, px| unsafe { composite_avx2(f, y, xs, c, px) });
                assert_eq!(bits(&v), bits(&base), "avx2");
            }
            if has_avx512() {
                // SAFETY: the CPU has AVX-512F.
                let v =
                    composite_with(|f, y, xs, c, px| unsafe { composite_avx512(f, y, xs, c, px) });
                assert_eq!(bits(&v), bits(&base), "avx512");
            }
        }
        let dispatched = composite_with(composite);
        assert_eq!(bits(&dispatched), bits(&base));
    }
}
