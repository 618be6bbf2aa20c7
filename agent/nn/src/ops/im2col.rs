//! im2col and its adjoint col2im for square kernels with stride and zero
//! padding, on one `(C, H, W)` image.
//!
//! `col` has `C * k * k` rows (channel-major, then kernel row, kernel column)
//! and `oh * ow` columns, where `oh = (h + 2 pad - k) / stride + 1`:
//! `col[(c, ki, kj), (i, j)] = img[c, i * stride + ki - pad, j * stride + kj - pad]`
//! (zero outside the image).

/// Geometry of one im2col lowering.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Patch {
    /// Channels of the image.
    pub c: usize,
    /// Image height.
    pub h: usize,
    /// Image width.
    pub w: usize,
    /// Kernel size (square).
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Zero padding on every side.
    pub pad: usize,
}

impl Patch {
    /// Output rows of the sliding window.
    pub fn oh(&self) -> usize {
        (self.h + 2 * self.pad - self.k) / self.stride + 1
    }

    /// Output columns of the sliding window.
    pub fn ow(&self) -> usize {
        (self.w + 2 * self.pad - self.k) / self.stride + 1
    }

    /// Rows of `col`: `c * k * k`.
    pub fn col_rows(&self) -> usize {
        self.c * self.k * self.k
    }

    /// Columns of `col`: `oh * ow`.
    pub fn col_cols(&self) -> usize {
        self.oh() * self.ow()
    }

    /// For kernel offset `kk` (row or column), the range of output positions
    /// `o` whose input `o * stride + kk - pad` lies in `[0, n)`.
    fn valid(&self, kk: usize, n: usize, on: usize) -> (usize, usize) {
        let s = self.stride;
        // first o with o*s + kk >= pad
        let lo = if kk >= self.pad {
            0
        } else {
            (self.pad - kk).div_ceil(s)
        };
        // last o with o*s + kk - pad <= n - 1
        let hi = if n + self.pad > kk {
            ((n + self.pad - kk - 1) / s + 1).min(on)
        } else {
            0
        };
        (lo.min(hi), hi)
    }
}

/// Fills `col` (`col_rows x col_cols`) from `img` (`c x h x w`).
///
/// Runs compiled for AVX2 when the CPU has it (a copy: the same values).
pub fn im2col(p: &Patch, img: &[f32], col: &mut [f32]) {
    im2col_ld(p, img, col, p.col_cols());
}

/// [`im2col`] into the first `col_cols` columns of a wider matrix whose
/// rows are `ld` apart (several samples side by side as one GEMM operand).
pub fn im2col_ld(p: &Patch, img: &[f32], col: &mut [f32], ld: usize) {
    assert!(ld >= p.col_cols() && img.len() >= p.c * p.h * p.w);
    assert!(col.len() >= (p.col_rows() - 1) * ld + p.col_cols());
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { im2col_avx2(p, img, col, ld) };
        return;
    }
    im2col_impl(p, img, col, ld);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn im2col_avx2(p: &Patch, img: &[f32], col: &mut [f32], ld: usize) {
    im2col_impl(p, img, col, ld);
}

#[inline(always)]
fn im2col_impl(p: &Patch, img: &[f32], col: &mut [f32], ld: usize) {
    let (oh, ow, s) = (p.oh(), p.ow(), p.stride);
    if s == 1 && oh == p.h && ow == p.w {
        im2col_same(p, img, col, ld);
        return;
    }
    let ncol = oh * ow;
    for c in 0..p.c {
        let plane = &img[c * p.h * p.w..(c + 1) * p.h * p.w];
        for ki in 0..p.k {
            let (ilo, ihi) = p.valid(ki, p.h, oh);
            for kj in 0..p.k {
                let (jlo, jhi) = p.valid(kj, p.w, ow);
                let row = (c * p.k + ki) * p.k + kj;
                let dst = &mut col[row * ld..row * ld + ncol];
                for i in 0..oh {
                    let d = &mut dst[i * ow..(i + 1) * ow];
                    if i < ilo || i >= ihi || jlo >= jhi {
                        d.fill(0.0);
                        continue;
                    }
                    d[..jlo].fill(0.0);
                    d[jhi..].fill(0.0);
                    let src = &plane[(i * s + ki - p.pad) * p.w..];
                    let j0 = jlo * s + kj - p.pad;
                    if s == 1 {
                        d[jlo..jhi].copy_from_slice(&src[j0..j0 + (jhi - jlo)]);
                    } else if s == 2 {
                        let n = jhi - jlo;
                        let (d, src) = (&mut d[jlo..jhi], &src[j0..j0 + 2 * n - 1]);
                        // Fixed-size blocks, which the compiler turns into shuffles.
                        let mut done = 0;
                        for (dc, sc) in d.chunks_exact_mut(8).zip(src.chunks_exact(16)) {
                            for t in 0..8 {
                                dc[t] = sc[2 * t];
                            }
                            done += 8;
                        }
                        for t in done..n {
                            d[t] = src[2 * t];
                        }
                    } else {
                        for (t, v) in d[jlo..jhi].iter_mut().enumerate() {
                            *v = src[j0 + t * s];
                        }
                    }
                }
            }
        }
    }
}

/// [`im2col`] for stride 1 and an output as large as the image ("same"
/// padding, `2 pad = k - 1`): then `col[(c, ki, kj), d] = plane[d + off]`
/// with `off = (ki - pad) w + kj - pad` for every in-image position, so each
/// row is one shifted copy of the plane, with the padded positions (the
/// first or last rows and columns) zeroed afterwards.
#[inline(always)]
fn im2col_same(p: &Patch, img: &[f32], col: &mut [f32], ld: usize) {
    let (h, w) = (p.h, p.w);
    let hw = h * w;
    for c in 0..p.c {
        let plane = &img[c * hw..(c + 1) * hw];
        for ki in 0..p.k {
            let (ilo, ihi) = p.valid(ki, h, h);
            for kj in 0..p.k {
                let (jlo, jhi) = p.valid(kj, w, w);
                let row = (c * p.k + ki) * p.k + kj;
                let dst = &mut col[row * ld..row * ld + hw];
                if ilo >= ihi || jlo >= jhi {
                    dst.fill(0.0);
                    continue;
                }
                let off =
                    (ki as isize - p.pad as isize) * w as isize + kj as isize - p.pad as isize;
                let (lo, hi) = (ilo * w, ihi * w);
                // dst[d] = plane[d + off] where that lies in the plane; the
                // rest of lo..hi falls on padded columns, zeroed below.
                let a = (lo as isize).max(-off) as usize;
                let b = ((hi as isize).min(hw as isize - off) as usize).max(a);
                let sa = (a as isize + off) as usize;
                dst[..a].fill(0.0);
                dst[a..b].copy_from_slice(&plane[sa..sa + (b - a)]);
                dst[b..].fill(0.0);
                if jlo > 0 || jhi < w {
                    for d in dst[lo..hi].chunks_exact_mut(w) {
                        // One padded column per side (3x3, padding 1) is a
                        // store; `fill` would be a `memset` call per row.
                        match jlo {
                            1 => d[0] = 0.0,
                            _ => d[..jlo].fill(0.0),
                        }
                        match w - jhi {
                            1 => d[jhi] = 0.0,
                            _ => d[jhi..].fill(0.0),
                        }
                    }
                }
            }
        }
    }
}

/// Adds the adjoint of [`im2col`] of `col` into `img` (`img += col2im(col)`).
///
/// Runs compiled for AVX2 when the CPU has it (same operations, same order).
pub fn col2im_add(p: &Patch, col: &[f32], img: &mut [f32]) {
    assert!(img.len() >= p.c * p.h * p.w && col.len() >= p.col_rows() * p.col_cols());
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { col2im_add_avx2(p, col, img) };
        return;
    }
    col2im_add_impl(p, col, img);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn col2im_add_avx2(p: &Patch, col: &[f32], img: &mut [f32]) {
    col2im_add_impl(p, col, img);
}

#[inline(always)]
fn col2im_add_impl(p: &Patch, col: &[f32], img: &mut [f32]) {
    let (oh, ow, s) = (p.oh(), p.ow(), p.stride);
    let ncol = oh * ow;
    for c in 0..p.c {
        let plane = &mut img[c * p.h * p.w..(c + 1) * p.h * p.w];
        for ki in 0..p.k {
            let (ilo, ihi) = p.valid(ki, p.h, oh);
            for kj in 0..p.k {
                let (jlo, jhi) = p.valid(kj, p.w, ow);
                if jlo >= jhi {
                    continue;
                }
                let row = (c * p.k + ki) * p.k + kj;
                let srcrow = &col[row * ncol..(row + 1) * ncol];
                for i in ilo..ihi {
                    let d = &mut plane[(i * s + ki - p.pad) * p.w..];
                    let src = &srcrow[i * ow + jlo..i * ow + jhi];
                    let j0 = jlo * s + kj - p.pad;
                    if s == 1 {
                        for (dv, v) in d[j0..j0 + src.len()].iter_mut().zip(src) {
                            *dv += v;
                        }
                    } else {
                        for (t, v) in src.iter().enumerate() {
                            d[j0 + t * s] += v;
                        }
                    }
                }
            }
        }
    }
}

/// `img = relu?(col2im(col) + bias)` (overwriting `img`), output by output
/// row: each image row is split into its `stride` phases (the columns
/// `x = n * stride + r`), to which every kernel column adds a contiguous,
/// vectorisable run of `col`; the phases are then interleaved with the bias
/// and ReLU applied. Each output element sums its terms in the same order
/// as [`col2im_add`] followed by the bias, so the results are identical.
/// Runs compiled for AVX2 when the CPU has it (same results: Rust never
/// fuses or reorders float operations on its own).
pub fn col2im_bias_act(p: &Patch, col: &[f32], img: &mut [f32], bias: Option<&[f32]>, relu: bool) {
    col2im_bias_act_ld(p, col, p.col_cols(), img, bias, relu);
}

/// [`col2im_bias_act`] from the first `col_cols` columns of a wider matrix
/// whose rows are `ld` apart (see [`im2col_ld`]).
pub fn col2im_bias_act_ld(
    p: &Patch,
    col: &[f32],
    ld: usize,
    img: &mut [f32],
    bias: Option<&[f32]>,
    relu: bool,
) {
    assert!(ld >= p.col_cols() && img.len() >= p.c * p.h * p.w);
    assert!(col.len() >= (p.col_rows() - 1) * ld + p.col_cols());
    #[cfg(target_arch = "x86_64")]
    if super::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        unsafe { col2im_bias_act_avx2(p, col, ld, img, bias, relu) };
        return;
    }
    col2im_bias_act_impl(p, col, ld, img, bias, relu);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn col2im_bias_act_avx2(
    p: &Patch,
    col: &[f32],
    ld: usize,
    img: &mut [f32],
    bias: Option<&[f32]>,
    relu: bool,
) {
    col2im_bias_act_impl(p, col, ld, img, bias, relu);
}

#[inline(always)]
fn col2im_bias_act_impl(
    p: &Patch,
    col: &[f32],
    ld: usize,
    img: &mut [f32],
    bias: Option<&[f32]>,
    relu: bool,
) {
    let (oh, ow, s) = (p.oh(), p.ow(), p.stride);
    // Phase r holds the row's columns x = n * s + r, n < plen(r).
    let plen = |r: usize| if r < p.w { (p.w - r).div_ceil(s) } else { 0 };
    let stride_len = p.w.div_ceil(s);
    let mut phases = vec![0.0f32; s * stride_len];
    let pad = p.pad as isize;
    // Kernel column kj adds col[.., j0..j1] to the phase run starting at d0:
    // (kj, j0, j1, d0) for every kj with a non-empty run.
    let kj_runs: Vec<(usize, usize, usize, usize)> = (0..p.k)
        .filter_map(|kj| {
            let off = kj as isize - pad;
            let (q, r) = (
                off.div_euclid(s as isize),
                off.rem_euclid(s as isize) as usize,
            );
            let len = plen(r) as isize;
            let j0 = (-q).max(0);
            let j1 = (ow as isize).min(len - q);
            (j0 < j1).then(|| {
                let d0 = r * stride_len + (j0 + q) as usize;
                (kj, j0 as usize, j1 as usize, d0)
            })
        })
        .collect();
    // Image row y gets kernel row ki from col row i, for the pairs
    // ki_rows[ki_start[y]..ki_start[y + 1]] (ki ascending).
    let mut ki_rows: Vec<(usize, usize)> = Vec::with_capacity(p.h * p.k);
    let mut ki_start = Vec::with_capacity(p.h + 1);
    for y in 0..p.h {
        ki_start.push(ki_rows.len());
        for ki in 0..p.k {
            let t = (y + p.pad) as isize - ki as isize;
            if t >= 0 && (t as usize).is_multiple_of(s) && (t as usize) / s < oh {
                ki_rows.push((ki, t as usize / s));
            }
        }
    }
    ki_start.push(ki_rows.len());
    for c in 0..p.c {
        let b = bias.map_or(0.0, |b| b[c]);
        for y in 0..p.h {
            phases.fill(0.0);
            for &(ki, i) in &ki_rows[ki_start[y]..ki_start[y + 1]] {
                for &(kj, j0, j1, d0) in &kj_runs {
                    let row = (c * p.k + ki) * p.k + kj;
                    let at = row * ld + i * ow;
                    let src = &col[at + j0..at + j1];
                    for (d, v) in phases[d0..d0 + src.len()].iter_mut().zip(src) {
                        *d += v;
                    }
                }
            }
            let dst = &mut img[(c * p.h + y) * p.w..(c * p.h + y + 1) * p.w];
            let act = |v: f32| if relu { (v + b).max(0.0) } else { v + b };
            if s == 1 {
                for (d, v) in dst.iter_mut().zip(&phases) {
                    *d = act(*v);
                }
            } else if s == 2 {
                // x = 2n is phase 0 entry n, x = 2n + 1 phase 1 entry n.
                let (even, odd) = phases.split_at(stride_len);
                let mut pairs = dst.chunks_exact_mut(2);
                for ((d, e), o) in (&mut pairs).zip(even).zip(odd) {
                    d[0] = act(*e);
                    d[1] = act(*o);
                }
                if let [last] = pairs.into_remainder() {
                    *last = act(even[p.w / 2]);
                }
            } else {
                for (x, d) in dst.iter_mut().enumerate() {
                    let v = phases[(x % s) * stride_len + x / s] + b;
                    *d = if relu { v.max(0.0) } else { v };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive_im2col(p: &Patch, img: &[f32]) -> Vec<f32> {
        let (oh, ow) = (p.oh(), p.ow());
        let mut col = vec![0.0; p.col_rows() * oh * ow];
        for c in 0..p.c {
            for ki in 0..p.k {
                for kj in 0..p.k {
                    let row = (c * p.k + ki) * p.k + kj;
                    for i in 0..oh {
                        for j in 0..ow {
                            let y = (i * p.stride + ki) as isize - p.pad as isize;
                            let x = (j * p.stride + kj) as isize - p.pad as isize;
                            if y >= 0 && x >= 0 && (y as usize) < p.h && (x as usize) < p.w {
                                col[row * oh * ow + i * ow + j] =
                                    img[(c * p.h + y as usize) * p.w + x as usize];
                            }
                        }
                    }
                }
            }
        }
        col
    }

    #[test]
    fn col2im_bias_act_equals_col2im_then_bias_and_relu() {
        for &(h, w, k, stride, pad) in &[
            (10, 10, 4, 2, 1),
            (9, 7, 4, 2, 1),
            (7, 6, 3, 1, 1),
            (11, 8, 5, 3, 2),
            (6, 9, 2, 2, 0),
        ] {
            let p = Patch {
                c: 3,
                h,
                w,
                k,
                stride,
                pad,
            };
            let col: Vec<f32> = (0..p.col_rows() * p.col_cols())
                .map(|i| (i as f32 * 0.37).sin())
                .collect();
            let bias = [0.3f32, -0.2, 0.05];
            for relu in [true, false] {
                let mut want = vec![0.0f32; 3 * h * w];
                col2im_add(&p, &col, &mut want);
                super::super::bias_relu::bias_act(&mut want, Some(&bias), h * w, relu);
                let mut got = vec![f32::NAN; 3 * h * w];
                col2im_bias_act(&p, &col, &mut got, Some(&bias), relu);
                assert_eq!(got, want, "{p:?} relu {relu}");
            }
        }
    }

    #[test]
    fn im2col_matches_naive_and_col2im_is_adjoint() {
        for &(h, w, k, stride, pad) in &[
            (7, 6, 3, 1, 1),
            (10, 10, 4, 2, 1),
            (9, 8, 5, 1, 0),
            (5, 5, 4, 2, 1),
            (6, 9, 5, 1, 2),
            (1, 4, 3, 1, 1),
            (2, 2, 5, 1, 2),
            (11, 7, 4, 2, 1),
            (12, 9, 3, 2, 1),
        ] {
            let p = Patch {
                c: 2,
                h,
                w,
                k,
                stride,
                pad,
            };
            let img: Vec<f32> = (0..2 * h * w).map(|i| (i as f32 * 0.37).sin()).collect();
            let mut col = vec![f32::NAN; p.col_rows() * p.col_cols()];
            im2col(&p, &img, &mut col);
            assert_eq!(col, naive_im2col(&p, &img), "{p:?}");
            // <im2col(x), y> == <x, col2im(y)>
            let y: Vec<f32> = (0..col.len()).map(|i| (i as f32 * 0.11).cos()).collect();
            let lhs: f64 = col.iter().zip(&y).map(|(a, b)| (a * b) as f64).sum();
            let mut back = vec![0.0; img.len()];
            col2im_add(&p, &y, &mut back);
            let rhs: f64 = img.iter().zip(&back).map(|(a, b)| (a * b) as f64).sum();
            assert!(
                (lhs - rhs).abs() < 1e-3 * lhs.abs().max(1.0),
                "{p:?}: {lhs} vs {rhs}"
            );
        }
    }
}
