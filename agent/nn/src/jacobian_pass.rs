//! The decoder's Jacobian on AMX tiles.
//!
//! The Gauss-Newton steps need the image `g(mu)` and `J = dg/dmu`: the
//! image and its tangents, one per pose coordinate (two, or three with the
//! heading: [`crate::pose_input`]), pushed through the network (forward mode;
//! each tangent is linear in the weights, masked by the primal's ReLU
//! pattern, without biases). On AMX ([`crate::ops::amx`],
//! [`crate::ops::amx_conv`]) the fully connected tangents run as one bf16
//! product for all beliefs, then each belief runs its primal and
//! the tangents through the convolutions on channel-pair planes, without
//! im2col and with every activation of that belief in cache. The precision
//! differs by part:
//!
//! - the tangents use bf16 operands with f32 sums: `J` is within ~0.5% of
//!   the f32 Jacobian (relative Frobenius distance, measured by the tests and
//!   in `docs/results/amx/`);
//! - the primal of the convolutions uses three bf16 products per product
//!   (`x_hi w_hi + x_lo w_hi + x_hi w_lo`), ~2^-16 relative, so the image
//!   (and with it the prediction error, the free energy and the ReLU masks)
//!   agrees with the f32 kernels to ~4e-6 (relative distance on the trained
//!   decoders); the fully connected primal is the f32 kernels' own.

use candle_core::Tensor;
use rayon::prelude::*;

use crate::error::{AgentError, Result};
use crate::layers::{Layer, LayerKind};
use crate::ops::amx::{self, PackedA, PackedB, TileSession};
use crate::ops::amx_conv::{PairPlanes, RowSource, TapConv, TapOutput};
use crate::ops::bias_relu::mask_by_primal;
use crate::ops::gemm::MatRef;
use crate::ops::kernel_isa::{self, KernelIsa};
use crate::ops::linear;
use crate::pose_input;

/// How the decoder computes [`crate::GenerativeModel::jacobian`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JacobianPrecision {
    /// The f32 kernels throughout (those of `predict`).
    F32,
    /// On AMX where the CPU has it (see the module doc), else f32.
    #[default]
    Auto,
}

impl JacobianPrecision {
    /// Whether the AMX pass runs under this setting on this CPU (and the
    /// kernel choice, `AIFNAV_KERNELS`, allows it: [`kernel_isa`]).
    pub fn uses_amx(self) -> bool {
        self == Self::Auto && kernel_isa::allowed() >= KernelIsa::Amx
    }

    /// What runs here, for reports.
    pub fn describe(self) -> &'static str {
        if self.uses_amx() {
            "AMX (bf16 tangents, bf16x3 image)"
        } else {
            "f32"
        }
    }
}

/// `|a - b| / |b|` over all elements (Frobenius norms, in f64): how far the
/// AMX image or Jacobian is from the f32 one (tests, `aifnav bench models`).
pub fn relative_distance(a: &Tensor, b: &Tensor) -> Result<f64> {
    let a = a.flatten_all()?.to_vec1::<f32>()?;
    let b = b.flatten_all()?.to_vec1::<f32>()?;
    if a.len() != b.len() {
        return Err(AgentError::Invalid(format!(
            "relative_distance of {} and {} elements",
            a.len(),
            b.len()
        )));
    }
    let num: f64 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum();
    let den: f64 = b.iter().map(|y| (*y as f64).powi(2)).sum();
    Ok((num / den).sqrt())
}

/// One layer of the pass.
enum Stage {
    /// The first fully connected layer: its tangent along position
    /// coordinate `c` is column `c` of the weight (kept as `(out, inp)`
    /// row-major); with the heading (`inp = 4`), that of the heading is
    /// `-sin h` column 2 `+ cos h` column 3.
    Input { w: Vec<f32>, inp: usize, out: usize },
    /// A later fully connected layer: `W^T` packed as the right operand.
    Linear { wt: PackedB, inp: usize, out: usize },
    /// A convolution or conv-transpose on channel-pair planes: the tangent
    /// on bf16 weights, the primal on split ones (three input channel
    /// blocks, [`TapConv::split_weights`]) plus the bias.
    Conv(ConvStage),
}

/// A convolution stage's prepared weights and shapes.
struct ConvStage {
    tangent: TapConv,
    primal: TapConv,
    bias: Vec<f32>,
    /// Input channels, height, width.
    input: (usize, usize, usize),
    out_len: usize,
}

/// Per-thread scratch of the per-belief work.
struct Scratch {
    /// Input planes of each convolution: tangent, and split primal.
    tangent_in: Vec<PairPlanes>,
    primal_in: Vec<PairPlanes>,
    /// Each convolution's primal output for the current belief.
    acts: Vec<Vec<f32>>,
    out: TapOutput,
}

/// The decoder's weights prepared for the AMX Jacobian (rebuilt whenever
/// the parameters change, like the decoder's other derived weights).
pub(crate) struct JacobianPass {
    stages: Vec<Stage>,
    relu: Vec<bool>,
    first_conv: usize,
}

impl JacobianPass {
    /// Prepares `layers` with parameters `ws` (weight, bias, ... in layer
    /// order), or `None` if AMX is absent or the network is not fully
    /// connected layers (the first of input 2 or 4) followed by at least one of
    /// 3x3 convolutions and 4x4 stride-2 conv-transposes (the only shapes the
    /// tile convolutions implement), each reading what the one before wrote.
    pub(crate) fn new(layers: &[Layer], ws: &[&[f32]]) -> Option<Self> {
        if !amx::available() || layers.is_empty() {
            return None;
        }
        let mut stages = Vec::with_capacity(layers.len());
        let mut first_conv = None;
        for (i, layer) in layers.iter().enumerate() {
            let (w, b) = (ws[2 * i], ws[2 * i + 1]);
            let conv = |tangent: TapConv, primal: TapConv, c_in, h, w| {
                Stage::Conv(ConvStage {
                    tangent,
                    primal,
                    bias: b.to_vec(),
                    input: (c_in, h, w),
                    out_len: layer.out_len(),
                })
            };
            stages.push(match layer.kind {
                LayerKind::Linear(s) if i == 0 && (s.inp == 2 || s.inp == 4) => Stage::Input {
                    w: w.to_vec(),
                    inp: s.inp,
                    out: s.out,
                },
                LayerKind::Linear(s) if i > 0 && first_conv.is_none() => Stage::Linear {
                    wt: PackedB::pack_rows(
                        &linear::transpose(w, s.out, s.inp),
                        s.inp,
                        s.out,
                        s.out,
                    ),
                    inp: s.inp,
                    out: s.out,
                },
                LayerKind::Conv(s) if (s.k, s.stride, s.pad) == (3, 1, 1) && i > 0 => {
                    first_conv.get_or_insert(i);
                    let split = TapConv::split_weights(w, s.c_out);
                    conv(
                        TapConv::conv3x3(w, s.c_in, s.c_out),
                        TapConv::conv3x3(&split, 3 * s.c_in, s.c_out),
                        s.c_in,
                        s.h,
                        s.w,
                    )
                }
                LayerKind::ConvT(s) if (s.k, s.stride, s.pad) == (4, 2, 1) && i > 0 => {
                    first_conv.get_or_insert(i);
                    let split = TapConv::split_weights(w, 1);
                    conv(
                        TapConv::conv_t4x4s2(w, s.c_in, s.c_out),
                        TapConv::conv_t4x4s2(&split, 3 * s.c_in, s.c_out),
                        s.c_in,
                        s.h,
                        s.w,
                    )
                }
                _ => return None,
            });
        }
        let first_conv = first_conv?;
        // Convolutions only from the first on, each reading what the layer
        // before it wrote.
        for (i, st) in stages.iter().enumerate().skip(first_conv) {
            match st {
                Stage::Conv(c) if layers[i - 1].out_len() == c.input.0 * c.input.1 * c.input.2 => {}
                _ => return None,
            }
        }
        Some(Self {
            stages,
            relu: layers.iter().map(|l| l.relu).collect(),
            first_conv,
        })
    }

    /// Layers before the first convolution: the caller runs their primal
    /// (the f32 kernels) for [`Self::jacobian_into`].
    pub(crate) fn first_conv(&self) -> usize {
        self.first_conv
    }

    /// The pose dimension: 2, or 3 for a 4-wide input.
    fn pose_dim(&self) -> usize {
        match self.stages[0] {
            Stage::Input { inp: 4, .. } => pose_input::WITH_HEADING,
            _ => pose_input::POSITION_ONLY,
        }
    }

    /// The image `(k, n)` into `img` and the Jacobian `(k, n, d)` (`d` the
    /// pose dimension; pixel-major, the pose directions innermost) into
    /// `jac`, given the input `acts[0]` (`k` rows) and the primal outputs of
    /// the fully connected layers: `acts[i + 1]` is layer `i`'s output for
    /// all `k` beliefs, `i < first_conv`.
    pub(crate) fn jacobian_into(
        &self,
        acts: &[Vec<f32>],
        k: usize,
        img: &mut [f32],
        jac: &mut [f32],
    ) {
        let (u, fc) = (&acts[0], &acts[1..]);
        let d = self.pose_dim();
        let n = img.len() / k.max(1);
        assert!(fc.len() == self.first_conv && img.len() == k * n && jac.len() == d * k * n);
        // The fully connected tangents: all d k (direction-major, as rows
        // c * k + s) at once.
        let mut t: Vec<f32> = Vec::new();
        for (i, st) in self.stages[..self.first_conv].iter().enumerate() {
            match st {
                Stage::Input { w, inp, out } => {
                    // x and y: weight columns, the same for every belief.
                    t = (0..2)
                        .flat_map(|c| {
                            (0..k).flat_map(move |_| (0..*out).map(move |o| w[o * inp + c]))
                        })
                        .collect();
                    if d == pose_input::WITH_HEADING {
                        for s in 0..k {
                            let [a, b] = pose_input::heading_tangent(&u[s * inp..][..*inp]);
                            t.extend((0..*out).map(|o| a * w[o * inp + 2] + b * w[o * inp + 3]));
                        }
                    }
                }
                Stage::Linear { wt, inp, out } => {
                    let a = PackedA::pack(MatRef::rows(&t, *inp), d * k, *inp);
                    let mut y = vec![0.0f32; d * k * out];
                    amx::matmul(&mut y, *out, &a, wt);
                    t = y;
                }
                Stage::Conv(_) => unreachable!("no convolution before first_conv"),
            }
            if self.relu[i] {
                mask_by_primal(&mut t, &fc[i]);
            }
        }
        // The convolutions: one task per belief, its primal and its d
        // tangents, straight into its rows of the image and the Jacobian.
        #[cfg(target_arch = "x86_64")]
        let wide = crate::ops::has_avx512();
        let fc_last = &fc[self.first_conv - 1];
        img.par_chunks_mut(n)
            .zip(jac.par_chunks_mut(d * n))
            .enumerate()
            .for_each_init(
                || self.scratch(),
                |scratch, (s, (img_s, jac_s))| {
                    let tl = fc_last.len() / k;
                    let x = &fc_last[s * tl..][..tl];
                    let ts: Vec<&[f32]> = (0..d).map(|c| &t[(c * k + s) * tl..][..tl]).collect();
                    #[cfg(target_arch = "x86_64")]
                    if wide {
                        // SAFETY: the CPU has the features `belief_avx512`
                        // is compiled for (checked above).
                        unsafe { self.belief_avx512(scratch, x, &ts, img_s, jac_s) };
                        return;
                    }
                    self.belief(scratch, x, &ts, img_s, jac_s);
                },
            );
    }

    /// [`Self::belief`] compiled for AVX-512 (its row loops vectorise).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw")]
    fn belief_avx512(
        &self,
        scratch: &mut Scratch,
        x: &[f32],
        ts: &[&[f32]],
        img: &mut [f32],
        jac: &mut [f32],
    ) {
        self.belief(scratch, x, ts, img, jac);
    }

    /// One belief through the convolutions: the primal from the last fully
    /// connected output `x` into `img`, then the tangents `ts` (masked by
    /// that primal's ReLUs) into `jac`.
    #[inline(always)]
    fn belief(
        &self,
        scratch: &mut Scratch,
        x: &[f32],
        ts: &[&[f32]],
        img: &mut [f32],
        jac: &mut [f32],
    ) {
        let Scratch {
            tangent_in,
            primal_in,
            acts,
            out,
        } = scratch;
        let (f, last) = (self.first_conv, self.stages.len() - 1);
        // SAFETY: a JacobianPass exists only when AMX is available.
        let session = unsafe { TileSession::start() };
        let (c0, h0, w0) = self.conv(f).input;
        primal_in[0].fill(&RowSource::Split {
            x,
            c: c0,
            h: h0,
            w: w0,
        });
        for i in f..=last {
            let ConvStage { primal, bias, .. } = self.conv(i);
            primal.run(&session, &primal_in[i - f], out);
            let (co, oh, ow) = out.dims();
            let src = RowSource::Biased {
                out,
                bias,
                relu: self.relu[i],
            };
            let act = &mut acts[i - f];
            for ch in 0..co {
                for y in 0..oh {
                    src.row(ch, y, &mut act[(ch * oh + y) * ow..][..ow]);
                }
            }
            if i < last {
                primal_in[i + 1 - f].fill(&RowSource::Split {
                    x: act,
                    c: co,
                    h: oh,
                    w: ow,
                });
            }
        }
        img.copy_from_slice(&acts[last - f]);
        let d = ts.len();
        for (c, t) in ts.iter().enumerate() {
            tangent_in[0].fill(&RowSource::Chw { x: t, h: h0, w: w0 });
            for i in f..=last {
                let tangent = &self.conv(i).tangent;
                tangent.run(&session, &tangent_in[i - f], out);
                let (co, oh, ow) = out.dims();
                let src = RowSource::Masked {
                    out,
                    mask: self.relu[i].then_some(&acts[i - f][..]),
                };
                if i < last {
                    tangent_in[i + 1 - f].fill(&src);
                } else {
                    let mut r = vec![0.0f32; ow];
                    for ch in 0..co {
                        for y in 0..oh {
                            src.row(ch, y, &mut r);
                            let at = (ch * oh + y) * ow;
                            for (px, &v) in jac[d * at..][..d * ow].chunks_exact_mut(d).zip(&r) {
                                px[c] = v;
                            }
                        }
                    }
                }
            }
        }
    }

    /// Stage `i`, a convolution (every stage from `first_conv` on).
    fn conv(&self, i: usize) -> &ConvStage {
        match &self.stages[i] {
            Stage::Conv(c) => c,
            _ => unreachable!("stage {i} is fully connected"),
        }
    }

    fn scratch(&self) -> Scratch {
        let convs = self.first_conv..self.stages.len();
        let input = |i| self.conv(i).input;
        Scratch {
            tangent_in: convs
                .clone()
                .map(|i| {
                    let (c, h, w) = input(i);
                    PairPlanes::new(c, h, w)
                })
                .collect(),
            primal_in: convs
                .clone()
                .map(|i| {
                    let (c, h, w) = input(i);
                    PairPlanes::new(3 * c, h, w)
                })
                .collect(),
            acts: convs.map(|i| vec![0.0; self.conv(i).out_len]).collect(),
            out: TapOutput::default(),
        }
    }
}
