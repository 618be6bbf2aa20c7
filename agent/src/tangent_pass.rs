//! The decoder's forward-mode tangents on AMX tiles.
//!
//! The Jacobian `dg/dmu` of the Gauss-Newton steps is the decoder's image
//! pushed forward along the two input directions. Each tangent is linear in
//! the layer weights, masked by the primal's ReLU pattern and without
//! biases; that is two thirds of the Jacobian's work and all of it
//! multiply-adds. Here it runs on bf16 tiles with f32 sums
//! ([`crate::ops::amx`], [`crate::ops::amx_conv`]): the fully connected
//! layers as one product for all tangents, the convolutions per tangent on
//! channel-pair planes without im2col. The primal stays on the f32 kernels,
//! so the predicted image, the prediction error and the free energy are
//! exactly those of the f32 path; only `J` carries the bf16 rounding
//! (relative error ~4e-3 against the f32 Jacobian on the thesis decoders,
//! measured by the tests and `aifnav bench models`).

use rayon::prelude::*;

use crate::layers::{Layer, LayerKind};
use crate::ops::amx::{self, PackedA, PackedB, TileSession};
use crate::ops::amx_conv::{PairPlanes, TapConv, TapOutput};
use crate::ops::gemm::MatRef;

/// How the decoder computes the Jacobian's tangent columns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JacobianPrecision {
    /// f32 throughout (the same kernels as the image).
    F32,
    /// bf16 operands with f32 sums on AMX where the CPU has it, else f32.
    #[default]
    Auto,
}

impl JacobianPrecision {
    /// Whether the AMX tangent pass runs under this setting on this CPU.
    pub fn uses_amx(self) -> bool {
        self == Self::Auto && amx::available()
    }

    /// What runs here, for reports: `"bf16 (AMX)"` or `"f32"`.
    pub fn describe(self) -> &'static str {
        if self.uses_amx() {
            "bf16 tangents (AMX)"
        } else {
            "f32"
        }
    }
}

/// One layer of the tangent pass.
enum Stage {
    /// The first fully connected layer: its tangent along input `c` is
    /// column `c` of the weight (kept as `(out, inp)` row-major).
    Input { w: Vec<f32>, inp: usize, out: usize },
    /// A later fully connected layer: `W^T` packed as the right operand.
    Linear { wt: PackedB, inp: usize, out: usize },
    /// A convolution or conv-transpose on channel-pair planes.
    Conv {
        conv: TapConv,
        c_in: usize,
        h: usize,
        w: usize,
    },
}

/// The decoder's weights prepared for the tangent pass (rebuilt whenever
/// the parameters change, like the decoder's other derived weights).
pub(crate) struct TangentPass {
    stages: Vec<Stage>,
    relu: Vec<bool>,
}

impl TangentPass {
    /// Prepares `layers` with weights `ws` (weight, bias, ... in layer
    /// order), or `None` if AMX is absent or the network is not fully
    /// connected layers followed by 3x3 convolutions and 4x4 stride-2
    /// conv-transposes (the only shapes the tile convolutions implement).
    pub(crate) fn new(layers: &[Layer], ws: &[&[f32]]) -> Option<Self> {
        if !amx::available() || layers.is_empty() {
            return None;
        }
        let mut stages = Vec::with_capacity(layers.len());
        let mut seen_conv = false;
        for (i, layer) in layers.iter().enumerate() {
            let w = ws[2 * i];
            stages.push(match layer.kind {
                LayerKind::Linear(s) if i == 0 && s.inp == 2 => Stage::Input {
                    w: w.to_vec(),
                    inp: s.inp,
                    out: s.out,
                },
                LayerKind::Linear(s) if i > 0 && !seen_conv => Stage::Linear {
                    wt: PackedB::pack(MatRef::rows_t(w, s.inp), s.inp, s.out),
                    inp: s.inp,
                    out: s.out,
                },
                LayerKind::Conv(s) if (s.k, s.stride, s.pad) == (3, 1, 1) && i > 0 => {
                    seen_conv = true;
                    Stage::Conv {
                        conv: TapConv::conv3x3(w, s.c_in, s.c_out),
                        c_in: s.c_in,
                        h: s.h,
                        w: s.w,
                    }
                }
                LayerKind::ConvT(s) if (s.k, s.stride, s.pad) == (4, 2, 1) && i > 0 => {
                    seen_conv = true;
                    Stage::Conv {
                        conv: TapConv::conv_t4x4s2(w, s.c_in, s.c_out),
                        c_in: s.c_in,
                        h: s.h,
                        w: s.w,
                    }
                }
                _ => return None,
            });
        }
        // A convolution must read what the layer before it wrote.
        for (i, st) in stages.iter().enumerate().skip(1) {
            if let Stage::Conv { c_in, h, w, .. } = st
                && layers[i - 1].out_len() != c_in * h * w
            {
                return None;
            }
        }
        Some(Self {
            stages,
            relu: layers.iter().map(|l| l.relu).collect(),
        })
    }

    /// The Jacobian `(k, n, 2)` (pixel-major, the two input directions
    /// innermost) into `jac`, given every primal activation: `acts[i + 1]`
    /// is layer `i`'s output for all `k` beliefs.
    pub(crate) fn jacobian_into(&self, acts: &[Vec<f32>], k: usize, jac: &mut [f32]) {
        let last = self.stages.len() - 1;
        let n = acts[last + 1].len() / k;
        assert_eq!(jac.len(), k * n * 2, "Jacobian buffer");
        // The fully connected layers: all 2k tangents (direction-major, as
        // rows c * k + s) at once.
        let mut t: Vec<f32> = Vec::new();
        let mut first_conv = self.stages.len();
        for (i, st) in self.stages.iter().enumerate() {
            match st {
                Stage::Input { w, inp, out } => {
                    t = (0..*inp)
                        .flat_map(|c| {
                            (0..k).flat_map(move |_| (0..*out).map(move |o| w[o * inp + c]))
                        })
                        .collect();
                }
                Stage::Linear { wt, inp, out } => {
                    let a = PackedA::pack(MatRef::rows(&t, *inp), 2 * k, *inp);
                    let mut y = vec![0.0f32; 2 * k * out];
                    amx::matmul(&mut y, *out, &a, wt);
                    t = y;
                }
                Stage::Conv { .. } => {
                    first_conv = i;
                    break;
                }
            }
            self.mask(i, &mut t, &acts[i + 1]);
        }
        if first_conv > last {
            interleave(&t, k, n, jac);
            return;
        }
        let tl = t.len() / (2 * k);
        // The convolutions: one task per belief, both directions, straight
        // into that belief's rows of the Jacobian.
        jac.par_chunks_mut(2 * n).enumerate().for_each_init(
            || self.buffers(first_conv),
            |(planes, out), (s, js)| {
                // SAFETY: a TangentPass exists only when AMX is available.
                let session = unsafe { TileSession::start() };
                let (_, h0, w0) = self.stage_input(first_conv);
                for c in 0..2 {
                    let src = &t[(c * k + s) * tl..][..tl];
                    planes[0]
                        .fill_rows(|ch, y, r| r.copy_from_slice(&src[(ch * h0 + y) * w0..][..w0]));
                    for i in first_conv..=last {
                        let Stage::Conv { conv, .. } = &self.stages[i] else {
                            unreachable!("convolutions only after the first")
                        };
                        conv.run(&session, &planes[i - first_conv], out);
                        let (co, oh, ow) = out.dims();
                        let primal = &acts[i + 1][s * co * oh * ow..][..co * oh * ow];
                        let relu = self.relu[i];
                        // The tangent row of channel ch, masked by the ReLU.
                        let tangent_row = |ch: usize, y: usize, r: &mut [f32]| {
                            out.read_row(ch, y, r);
                            if relu {
                                for (v, &p) in r.iter_mut().zip(&primal[(ch * oh + y) * ow..][..ow])
                                {
                                    if p <= 0.0 {
                                        *v = 0.0;
                                    }
                                }
                            }
                        };
                        if i < last {
                            planes[i + 1 - first_conv].fill_rows(tangent_row);
                        } else {
                            let mut r = vec![0.0f32; ow];
                            for ch in 0..co {
                                for y in 0..oh {
                                    tangent_row(ch, y, &mut r);
                                    let at = (ch * oh + y) * ow;
                                    for (x, &v) in r.iter().enumerate() {
                                        js[(at + x) * 2 + c] = v;
                                    }
                                }
                            }
                        }
                    }
                }
            },
        );
    }

    /// `(c, h, w)` read by stage `i` (a convolution).
    fn stage_input(&self, i: usize) -> (usize, usize, usize) {
        match &self.stages[i] {
            Stage::Conv { c_in, h, w, .. } => (*c_in, *h, *w),
            _ => unreachable!("stage_input of a fully connected stage"),
        }
    }

    /// Per-thread scratch: one plane set per convolution's input and an
    /// output buffer.
    fn buffers(&self, first_conv: usize) -> (Vec<PairPlanes>, TapOutput) {
        let planes = (first_conv..self.stages.len())
            .map(|i| {
                let (c, h, w) = self.stage_input(i);
                PairPlanes::new(c, h, w)
            })
            .collect();
        (planes, TapOutput::default())
    }

    /// Zeroes the tangents (`2k` rows) where layer `i`'s primal output is
    /// not positive, if the layer has a ReLU.
    fn mask(&self, i: usize, t: &mut [f32], primal: &[f32]) {
        if !self.relu[i] {
            return;
        }
        for rows in t.chunks_exact_mut(primal.len()) {
            for (tv, &p) in rows.iter_mut().zip(primal) {
                if p <= 0.0 {
                    *tv = 0.0;
                }
            }
        }
    }
}

/// Direction-major tangents `(2, k, n)` to the Jacobian layout `(k, n, 2)`.
fn interleave(t: &[f32], k: usize, n: usize, jac: &mut [f32]) {
    for (idx, pair) in jac.chunks_exact_mut(2).enumerate() {
        pair[0] = t[idx];
        pair[1] = t[k * n + idx];
    }
}
