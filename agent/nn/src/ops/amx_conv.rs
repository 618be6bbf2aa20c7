//! The decoder's convolutions on AMX tiles, without im2col or col2im.
//!
//! A 3x3 convolution (stride 1, pad 1) is a sum over its nine taps of
//! `W_tap (c_out x c_in) * x shifted by the tap`; a 4x4 conv-transpose of
//! stride 2 and pad 1 splits by output parity into four 2x2 convolutions of
//! its input (output row `2i` takes kernel rows 1 and 3 from input rows `i`
//! and `i - 1`, row `2i + 1` kernel rows 2 and 0 from rows `i` and `i + 1`;
//! the same for columns). With the input stored as bf16 channel pairs on
//! planes with a zero border ([`PairPlanes`]), the shifted input of a tap
//! is a tile load at an offset: its 16 rows are 16 channel pairs one plane
//! apart, its 64 bytes 16 consecutive pixels. The outputs are computed on
//! the padded grid (the border columns are wasted work and never read).

use super::amx::{PackedA, TileSession, bf16, round_bf16};
use super::gemm::MatRef;

/// Channel block of one tile: 16 pairs.
const PAIRS: usize = 16;
/// Output block of one kernel call (output channels and pixels).
const BLOCK: usize = 32;

/// One sample's activations as the AMX convolutions read them: channel
/// pairs packed as bf16 into one `u32`, each pair on a plane with a one-pixel
/// zero border, channels padded with zeros to a multiple of 32.
#[derive(Clone, Debug)]
pub struct PairPlanes {
    data: Vec<u32>,
    c: usize,
    pairs: usize,
    h: usize,
    w: usize,
}

impl PairPlanes {
    /// Zeroed planes for `c` channels of `h x w`.
    pub fn new(c: usize, h: usize, w: usize) -> Self {
        let pairs = c.div_ceil(2 * PAIRS) * PAIRS;
        let (wp, sp) = (w + 2, (h + 2) * (w + 2));
        // Tile loads of the last pair block run past its plane by up to a
        // block of outputs plus the largest tap offset.
        let len = pairs * sp + positions(h, w).div_ceil(BLOCK) * BLOCK + 2 * wp + 2;
        Self {
            data: vec![0; len],
            c,
            pairs,
            h,
            w,
        }
    }

    fn wp(&self) -> usize {
        self.w + 2
    }

    fn sp(&self) -> usize {
        (self.h + 2) * self.wp()
    }

    /// Writes the interior from `src` (borders and padding channels stay
    /// zero). Inlined, so that a caller compiled for AVX-512 gets its loops
    /// vectorised for that.
    #[inline(always)]
    pub fn fill(&mut self, src: &RowSource<'_>) {
        let (wp, sp, w) = (self.wp(), self.sp(), self.w);
        let mut r0 = vec![0.0f32; w];
        let mut r1 = vec![0.0f32; w];
        for cp in 0..self.c.div_ceil(2) {
            let (c0, c1) = (2 * cp, 2 * cp + 1);
            for y in 0..self.h {
                src.row(c0, y, &mut r0);
                if c1 < self.c {
                    src.row(c1, y, &mut r1);
                } else {
                    r1.fill(0.0);
                }
                pack_pairs(&mut self.data[cp * sp + (y + 1) * wp + 1..][..w], &r0, &r1);
            }
        }
    }
}

/// Where [`PairPlanes::fill`] reads its rows.
pub enum RowSource<'a> {
    /// A channel-major `(c, h, w)` activation of width `w`.
    Chw {
        /// The data.
        x: &'a [f32],
        /// Its height.
        h: usize,
        /// Its width.
        w: usize,
    },
    /// The bf16x3 split of a channel-major `(c, h, w)` activation for a
    /// convolution built with [`TapConv::split_weights`]: channels `0..c`
    /// and `2c..3c` read `x` (rounded to bf16: its high part), `c..2c` read
    /// `x` minus its high part (rounded again: the low part).
    Split {
        /// The data.
        x: &'a [f32],
        /// Its channels.
        c: usize,
        /// Its height.
        h: usize,
        /// Its width.
        w: usize,
    },
    /// A convolution's output plus a bias per channel, through a ReLU if
    /// `relu`: a layer's primal output.
    Biased {
        /// The output.
        out: &'a TapOutput,
        /// One bias per output channel.
        bias: &'a [f32],
        /// Whether the layer has a ReLU.
        relu: bool,
    },
    /// A convolution's output, zeroed where `mask` (same shape, channel
    /// major) is not positive: a ReLU's tangent rule.
    Masked {
        /// The output.
        out: &'a TapOutput,
        /// The primal activation whose sign masks it, if the layer has a ReLU.
        mask: Option<&'a [f32]>,
    },
}

impl RowSource<'_> {
    /// Channel `c`'s row `y` into `dst`.
    #[inline(always)]
    pub fn row(&self, c: usize, y: usize, dst: &mut [f32]) {
        match *self {
            Self::Chw { x, h, w } => dst.copy_from_slice(&x[(c * h + y) * w..][..w]),
            Self::Split { x, c: n, h, w } => {
                dst.copy_from_slice(&x[((c % n) * h + y) * w..][..w]);
                if c / n == 1 {
                    for v in dst.iter_mut() {
                        *v -= round_bf16(*v);
                    }
                }
            }
            Self::Biased { out, bias, relu } => {
                out.read_row(c, y, dst);
                let b = bias[c];
                for v in dst.iter_mut() {
                    *v += b;
                    if relu {
                        *v = v.max(0.0);
                    }
                }
            }
            Self::Masked { out, mask } => {
                out.read_row(c, y, dst);
                if let Some(m) = mask {
                    let (_, oh, ow) = out.dims();
                    for (v, &p) in dst.iter_mut().zip(&m[(c * oh + y) * ow..][..ow]) {
                        *v = if p > 0.0 { *v } else { 0.0 };
                    }
                }
            }
        }
    }
}

/// `dst[i] = (bf16(hi[i]) << 16) | bf16(lo[i])`.
#[inline(always)]
fn pack_pairs(dst: &mut [u32], lo: &[f32], hi: &[f32]) {
    for ((d, &l), &h) in dst.iter_mut().zip(lo).zip(hi) {
        *d = bf16(l) as u32 | (bf16(h) as u32) << 16;
    }
}

/// Output positions of one plane computed on the padded grid: from the
/// first interior pixel to the last, border columns included.
fn positions(h: usize, w: usize) -> usize {
    if h == 0 || w == 0 {
        0
    } else {
        (h - 1) * (w + 2) + w
    }
}

/// A convolution as groups of taps: each group sums `A_tap * x shifted by
/// (dy, dx)` over its taps into one output plane set.
#[derive(Clone)]
pub struct TapConv {
    c_in: usize,
    c_out: usize,
    /// 1 for a convolution, 2 for the conv-transpose (output pixel of group
    /// `py * 2 + px` at input-grid `(i, j)` is `(2i + py, 2j + px)`).
    stride: usize,
    groups: Vec<Vec<(isize, isize, PackedA)>>,
}

impl TapConv {
    /// A 3x3 convolution, stride 1, pad 1, from its weight `(c_out, c_in, 3, 3)`.
    pub fn conv3x3(w: &[f32], c_in: usize, c_out: usize) -> Self {
        assert_eq!(w.len(), c_out * c_in * 9, "conv3x3 weight shape");
        let taps = (0..9)
            .map(|t| {
                let a = MatRef {
                    data: &w[t..],
                    rs: c_in * 9,
                    cs: 9,
                };
                (
                    t as isize / 3 - 1,
                    t as isize % 3 - 1,
                    PackedA::pack(a, c_out, c_in),
                )
            })
            .collect();
        Self {
            c_in,
            c_out,
            stride: 1,
            groups: vec![taps],
        }
    }

    /// A 4x4 conv-transpose, stride 2, pad 1, from its weight `(c_in, c_out, 4, 4)`.
    pub fn conv_t4x4s2(w: &[f32], c_in: usize, c_out: usize) -> Self {
        assert_eq!(w.len(), c_in * c_out * 16, "conv-transpose weight shape");
        // (kernel index, input offset) feeding output parity 0 and 1.
        const TAPS: [[(usize, isize); 2]; 2] = [[(1, 0), (3, -1)], [(2, 0), (0, 1)]];
        let groups = (0..4)
            .map(|g| {
                let (py, px) = (g / 2, g % 2);
                let mut taps = Vec::with_capacity(4);
                for &(ky, dy) in &TAPS[py] {
                    for &(kx, dx) in &TAPS[px] {
                        let a = MatRef {
                            data: &w[ky * 4 + kx..],
                            rs: 16,
                            cs: c_out * 16,
                        };
                        taps.push((dy, dx, PackedA::pack(a, c_out, c_in)));
                    }
                }
                taps
            })
            .collect();
        Self {
            c_in,
            c_out,
            stride: 2,
            groups,
        }
    }

    /// The weight of a layer with input channels `[x_hi, x_lo, x_hi]` (see
    /// [`RowSource::Split`]) whose products sum to `x W` to ~2^-16 instead of
    /// bf16's 2^-8: input channel blocks `[W, W, W - W_hi]`, which pack to
    /// `[W_hi, W_hi, W_lo]`, so the sum is `x_hi W_hi + x_lo W_hi + x_hi W_lo`
    /// (the dropped `x_lo W_lo` is ~2^-16 of the product). `w` holds
    /// `outer` blocks of `block` weights per input channel group: `c_out`
    /// blocks of `c_in * 9` for a convolution `(c_out, c_in, 3, 3)`, one
    /// block of `c_in * c_out * 16` for a conv-transpose `(c_in, c_out, 4, 4)`.
    pub fn split_weights(w: &[f32], outer: usize) -> Vec<f32> {
        let block = w.len() / outer.max(1);
        let mut out = Vec::with_capacity(3 * w.len());
        for b in w.chunks_exact(block) {
            out.extend_from_slice(b);
            out.extend_from_slice(b);
            out.extend(b.iter().map(|&v| v - round_bf16(v)));
        }
        out
    }

    /// Output channels.
    pub fn c_out(&self) -> usize {
        self.c_out
    }

    /// The pre-activation output of `x` (no bias) into `out`, whose
    /// [`TapOutput::get`] then reads it.
    pub(crate) fn run(&self, session: &TileSession, x: &PairPlanes, out: &mut TapOutput) {
        assert_eq!(x.c, self.c_in, "AMX convolution input channels");
        let (wp, sp) = (x.wp(), x.sp());
        let blocks = positions(x.h, x.w).div_ceil(BLOCK);
        let npos = blocks * BLOCK;
        let co_blocks = self.c_out.div_ceil(BLOCK);
        let kt = x.pairs / PAIRS;
        out.data
            .resize(self.groups.len() * co_blocks * BLOCK * npos, 0.0);
        (out.c_out, out.npos, out.wp, out.stride, out.h, out.w) =
            (self.c_out, npos, wp, self.stride, x.h, x.w);
        out.co_pad = co_blocks * BLOCK;
        let base = x.data.as_ptr().cast::<u8>();
        let start = wp + 1;
        for (g, taps) in self.groups.iter().enumerate() {
            for cb in 0..co_blocks {
                // A last block of at most 16 channels takes one row tile.
                let half = self.c_out - cb * BLOCK <= PAIRS;
                for sb in 0..blocks {
                    session.zero();
                    for (dy, dx, a) in taps {
                        let off = (start + sb * BLOCK) as isize + dy * wp as isize + dx;
                        debug_assert!(off >= 0);
                        // SAFETY: `a` is packed for c_out rows (padded to
                        // whole 32-row blocks) and c_in = 16 * kt pairs'
                        // worth of columns; the b tiles of pair block kb
                        // start kb * 16 planes in, at a pixel offset inside
                        // the plane, and the buffer's tail covers the last
                        // block's overrun (see `PairPlanes::new`).
                        unsafe {
                            let b0 = base.add(off as usize * 4);
                            let b1 = b0.add(PAIRS * 4);
                            let (bs, step) = (sp * 4, PAIRS * sp * 4);
                            if half {
                                session.accumulate_half(a.row_tile(2 * cb), b0, b1, bs, step, kt);
                            } else {
                                let a1 = a.row_tile(2 * cb + 1);
                                session.accumulate(a.row_tile(2 * cb), a1, b0, b1, bs, step, kt);
                            }
                        }
                    }
                    let at = ((g * co_blocks + cb) * BLOCK) * npos + sb * BLOCK;
                    // SAFETY: `out.data` holds co_pad rows of npos floats per
                    // group, so the 32 x 32 block at `at` lies inside it.
                    unsafe {
                        let c = out.data.as_mut_ptr().add(at);
                        if half {
                            session.store_half(c, npos);
                        } else {
                            session.store(c, npos);
                        }
                    }
                }
            }
        }
    }
}

/// The output of `TapConv::run`, on the padded grid.
#[derive(Clone, Debug, Default)]
pub struct TapOutput {
    data: Vec<f32>,
    c_out: usize,
    co_pad: usize,
    npos: usize,
    wp: usize,
    stride: usize,
    h: usize,
    w: usize,
}

impl TapOutput {
    /// Output `(channels, height, width)`.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.c_out, self.h * self.stride, self.w * self.stride)
    }

    /// Output channel `c` at output pixel `(y, x)`.
    pub fn get(&self, c: usize, y: usize, x: usize) -> f32 {
        let s = self.stride;
        let g = (y % s) * s + x % s;
        self.data[(g * self.co_pad + c) * self.npos + (y / s) * self.wp + x / s]
    }

    /// Output channel `c`'s row `y` into `dst` (the output width).
    #[inline(always)]
    pub fn read_row(&self, c: usize, y: usize, dst: &mut [f32]) {
        let (s, w) = (self.stride, self.w);
        assert_eq!(dst.len(), w * s, "TapOutput row width");
        let src =
            |g: usize| &self.data[(g * self.co_pad + c) * self.npos + (y / s) * self.wp..][..w];
        if s == 1 {
            dst.copy_from_slice(src(0));
        } else {
            let (even, odd) = (src((y % 2) * 2), src((y % 2) * 2 + 1));
            for ((d, &e), &o) in dst.chunks_exact_mut(2).zip(even).zip(odd) {
                d[0] = e;
                d[1] = o;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::amx;
    use crate::ops::conv_transpose2d::{self, ConvTSpec};
    use crate::ops::conv2d::{self, ConvSpec};
    use crate::ops::tests_util::rand_vec;

    fn rounded(v: &[f32]) -> Vec<f32> {
        v.iter().map(|&x| round_bf16(x)).collect()
    }

    fn check(out: &TapOutput, want: &[f32], what: &str) {
        // The f32 reference of bf16-rounded operands: only the summation
        // order differs.
        check_within(out, want, 1e-5, what);
    }

    fn check_within(out: &TapOutput, want: &[f32], tol: f32, what: &str) {
        let (c, h, w) = out.dims();
        assert_eq!(want.len(), c * h * w);
        let mut worst = 0.0f32;
        let mut row = vec![0.0f32; w];
        for ci in 0..c {
            for y in 0..h {
                out.read_row(ci, y, &mut row);
                for x in 0..w {
                    let (g, r) = (out.get(ci, y, x), want[(ci * h + y) * w + x]);
                    assert_eq!(g, row[x], "read_row disagrees with get");
                    worst = worst.max((g - r).abs() / (1.0 + r.abs()));
                }
            }
        }
        assert!(worst < tol, "{what}: worst relative difference {worst}");
    }

    #[test]
    fn split_weights_reproduce_the_f32_convolutions_to_about_2_to_the_minus_16() {
        if !amx::available() {
            eprintln!("no AMX on this machine: the tile convolutions are not exercised");
            return;
        }
        let (c_in, c_out, hw) = (32, 16, 20);
        let x = rand_vec(c_in * hw * hw, 7);
        // SAFETY: AMX is available (checked above).
        let session = unsafe { TileSession::start() };
        let split = |planes: &mut PairPlanes| {
            planes.fill(&RowSource::Split {
                x: &x,
                c: c_in,
                h: hw,
                w: hw,
            })
        };
        let w = rand_vec(c_out * c_in * 9, 8);
        let spec = ConvSpec {
            batch: 1,
            c_in,
            h: hw,
            w: hw,
            c_out,
            k: 3,
            stride: 1,
            pad: 1,
        };
        let want = conv2d::forward(&spec, &x, &w, None, false);
        let mut planes = PairPlanes::new(3 * c_in, hw, hw);
        split(&mut planes);
        let mut out = TapOutput::default();
        TapConv::conv3x3(&TapConv::split_weights(&w, c_out), 3 * c_in, c_out)
            .run(&session, &planes, &mut out);
        check_within(&out, &want, 2e-4, "split conv");
        let w = rand_vec(c_in * c_out * 16, 9);
        let spec = ConvTSpec {
            batch: 1,
            c_in,
            h: hw,
            w: hw,
            c_out,
            k: 4,
            stride: 2,
            pad: 1,
        };
        let want = conv_transpose2d::forward(&spec, &x, &w, None, false);
        TapConv::conv_t4x4s2(&TapConv::split_weights(&w, 1), 3 * c_in, c_out)
            .run(&session, &planes, &mut out);
        check_within(&out, &want, 2e-4, "split conv-transpose");
    }

    #[test]
    fn tap_convolutions_match_the_f32_kernels_on_rounded_operands() {
        if !amx::available() {
            eprintln!("no AMX on this machine: the tile convolutions are not exercised");
            return;
        }
        // The decoder's shapes and ragged ones (channels not a multiple of
        // 32, odd planes).
        for &(c_in, c_out, hw) in &[(64, 64, 10), (16, 16, 40), (3, 5, 7), (40, 33, 6)] {
            let (x, w) = (rand_vec(c_in * hw * hw, 3), rand_vec(c_out * c_in * 9, 4));
            let spec = ConvSpec {
                batch: 1,
                c_in,
                h: hw,
                w: hw,
                c_out,
                k: 3,
                stride: 1,
                pad: 1,
            };
            let want = conv2d::forward(&spec, &rounded(&x), &rounded(&w), None, false);
            let mut planes = PairPlanes::new(c_in, hw, hw);
            planes.fill(&RowSource::Chw {
                x: &x,
                h: hw,
                w: hw,
            });
            let mut out = TapOutput::default();
            // SAFETY: AMX is available (checked above).
            let session = unsafe { TileSession::start() };
            TapConv::conv3x3(&w, c_in, c_out).run(&session, &planes, &mut out);
            check(&out, &want, &format!("conv {c_in}->{c_out} at {hw}"));
        }
        for &(c_in, c_out, hw) in &[(128, 64, 5), (16, 3, 40), (32, 16, 20), (5, 7, 3)] {
            let (x, w) = (rand_vec(c_in * hw * hw, 5), rand_vec(c_in * c_out * 16, 6));
            let spec = ConvTSpec {
                batch: 1,
                c_in,
                h: hw,
                w: hw,
                c_out,
                k: 4,
                stride: 2,
                pad: 1,
            };
            let want = conv_transpose2d::forward(&spec, &rounded(&x), &rounded(&w), None, false);
            let mut planes = PairPlanes::new(c_in, hw, hw);
            planes.fill(&RowSource::Chw {
                x: &x,
                h: hw,
                w: hw,
            });
            let mut out = TapOutput::default();
            // SAFETY: as above.
            let session = unsafe { TileSession::start() };
            TapConv::conv_t4x4s2(&w, c_in, c_out).run(&session, &planes, &mut out);
            check(
                &out,
                &want,
                &format!("conv-transpose {c_in}->{c_out} at {hw}"),
            );
        }
    }
}
