//! The compositing kernel of the analytic rasteriser: one mesh's coverage
//! along one row span, depth-tested into the frame's planar buffers (the
//! visibility rule is documented in [`super::raster`]).
//!
//! Everything is a branch-free loop over contiguous `f32` slices (colour
//! planes, not interleaved pixels), so LLVM vectorises it; the kernel is
//! compiled for the baseline target and for AVX2 ([`super::cpu`]).

use super::cpu::has_avx2;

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

/// Composites `frag` with per-pixel coverage `cov` over the span of row
/// centre `y` whose pixel centres are `xs` (x + 0.5), using `inv` (at least
/// the span's length) as scratch.
pub fn composite(
    frag: &Fragment<'_>,
    y: f32,
    xs: &[f32],
    cov: &[f32],
    inv: &mut [f32],
    px: Pixels<'_>,
) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2, the only feature the copy enables.
        unsafe { composite_avx2(frag, y, xs, cov, inv, px) };
        return;
    }
    composite_plain(frag, y, xs, cov, inv, px);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn composite_avx2(
    frag: &Fragment<'_>,
    y: f32,
    xs: &[f32],
    cov: &[f32],
    inv: &mut [f32],
    px: Pixels<'_>,
) {
    composite_plain(frag, y, xs, cov, inv, px);
}

#[inline(always)]
fn composite_plain(
    frag: &Fragment<'_>,
    y: f32,
    xs: &[f32],
    cov: &[f32],
    inv: &mut [f32],
    px: Pixels<'_>,
) {
    let n = cov.len();
    let d = frag.depth;
    let (xs, inv) = (&xs[..n], &mut inv[..n]);
    // Entry inverse depth: min over the planes of their positive values,
    // clamped to the mesh's range.
    let (a, c) = (d.a[0], d.b[0] * y + d.c[0]);
    for (v, &x) in inv.iter_mut().zip(xs) {
        let p = a * x + c;
        *v = if p > 0.0 { p } else { f32::INFINITY };
    }
    for i in 1..d.n.min(MAX_DEPTH_PLANES) {
        let (a, c) = (d.a[i], d.b[i] * y + d.c[i]);
        for (v, &x) in inv.iter_mut().zip(xs) {
            let p = a * x + c;
            *v = v.min(if p > 0.0 { p } else { f32::INFINITY });
        }
    }
    let Pixels {
        r,
        g,
        b,
        alpha: va,
        depth: wd,
    } = px;
    let (r, g, b, va, wd) = (
        &mut r[..n],
        &mut g[..n],
        &mut b[..n],
        &mut va[..n],
        &mut wd[..n],
    );
    let [cr, cg, cb] = frag.rgb;
    let (blend, lo, hi) = (frag.blend, d.lo, d.hi);
    for k in 0..n {
        // `clamp` without its `lo <= hi` assertion (which would keep the
        // loop scalar); `lo <= hi` by construction and `inv` is never NaN.
        let iv = inv[k].max(lo).min(hi);
        let alpha = if cov[k] > 0.9999 { 1.0 } else { cov[k] };
        let (a0, w0) = (va[k], wd[k]);
        // Nearer: over what is there; farther: under it. Within the blend
        // band the two mix, so the frame stays continuous when an order
        // flips in a pixel. Over an empty pixel (alpha 0, colour 0) `o = 1`
        // gives exactly `alpha * rgb`.
        let o = ((iv - w0) * blend + 0.5).clamp(0.0, 1.0);
        let o = if a0 == 0.0 { 1.0 } else { o };
        let s = o * alpha + (1.0 - o) * (1.0 - a0) * alpha;
        let t = 1.0 - o * alpha;
        r[k] = s * cr + t * r[k];
        g[k] = s * cg + t * g[k];
        b[k] = s * cb + t * b[k];
        va[k] = s + t * a0;
        wd[k] = if alpha > 0.0 { w0.max(iv) } else { w0 };
    }
}
