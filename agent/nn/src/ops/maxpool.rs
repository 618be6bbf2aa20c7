//! 2x2 max-pooling with stride 2 (floor on odd sizes, like PyTorch's
//! `MaxPool2d(2)`) and a correct gradient: each output gradient goes to the
//! first maximum of its window. (candle 0.11's `max_pool2d` backward scales
//! by the fraction of maxima and misplaces gradients on odd sizes.)

use candle_core::{CpuStorage, CustomOp1, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::{chunk_len, cpu_slice};

/// The 2x2 / stride-2 max-pool op on `(B, C, H, W)` tensors.
#[derive(Debug, Clone, Copy, Default)]
pub struct MaxPool2;

/// Index within the plane of the first maximum of window `(i, j)`.
#[inline]
fn argmax(plane: &[f32], w: usize, i: usize, j: usize) -> usize {
    let base = 2 * i * w + 2 * j;
    let mut best = base;
    for idx in [base + 1, base + w, base + w + 1] {
        if plane[idx] > plane[best] {
            best = idx;
        }
    }
    best
}

fn dims4(d: &[usize]) -> candle_core::Result<(usize, usize, usize, usize)> {
    match d {
        &[b, c, h, w] if h >= 2 && w >= 2 => Ok((b, c, h, w)),
        _ => candle_core::bail!("max_pool2: expected (B, C, H>=2, W>=2), got {d:?}"),
    }
}

impl CustomOp1 for MaxPool2 {
    fn name(&self) -> &'static str {
        "aifnav-maxpool2"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (b, c, h, w) = dims4(l.dims())?;
        let x = cpu_slice(s, l)?;
        let (oh, ow) = (h / 2, w / 2);
        let mut out = vec![0.0f32; b * c * oh * ow];
        let planes = b * c;
        let cl = chunk_len(planes);
        out.par_chunks_mut(cl * oh * ow)
            .zip(x.par_chunks(cl * h * w))
            .for_each(|(oc, xc)| {
                for (o, p) in oc.chunks_mut(oh * ow).zip(xc.chunks(h * w)) {
                    for i in 0..oh {
                        for j in 0..ow {
                            o[i * ow + j] = p[argmax(p, w, i, j)];
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, c, oh, ow))))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let (b, c, h, w) = dims4(arg.dims())?;
        let (oh, ow) = (h / 2, w / 2);
        let x = super::to_vec(arg)?;
        let g = super::to_vec(grad)?;
        let mut dx = vec![0.0f32; b * c * h * w];
        let cl = chunk_len(b * c);
        dx.par_chunks_mut(cl * h * w)
            .zip(x.par_chunks(cl * h * w))
            .zip(g.par_chunks(cl * oh * ow))
            .for_each(|((dc, xc), gc)| {
                for ((d, p), gp) in dc
                    .chunks_mut(h * w)
                    .zip(xc.chunks(h * w))
                    .zip(gc.chunks(oh * ow))
                {
                    for i in 0..oh {
                        for j in 0..ow {
                            d[argmax(p, w, i, j)] += gp[i * ow + j];
                        }
                    }
                }
            });
        Ok(Some(Tensor::from_vec(dx, arg.shape(), arg.device())?))
    }
}

/// 2x2 max-pool with stride 2 on a `(B, C, H, W)` tensor, differentiable.
pub fn max_pool2(x: &Tensor) -> candle_core::Result<Tensor> {
    let x = x.contiguous()?;
    if x.track_op() {
        x.apply_op1(MaxPool2)
    } else {
        x.apply_op1_no_bwd(&MaxPool2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::{assert_close, rand_tensor};
    use candle_core::Var;

    #[test]
    fn forward_matches_stock_on_even_and_odd_sizes() {
        for dims in [[2, 3, 8, 8], [1, 2, 13, 13], [2, 1, 7, 6]] {
            let x = rand_tensor(&dims, 21);
            let stock = x.max_pool2d(2).unwrap();
            assert_close(&max_pool2(&x).unwrap(), &stock, 0.0, "forward");
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        // Odd size (the classifier's 13 -> 6 pool) where stock candle is wrong.
        let x0 = rand_tensor(&[1, 2, 13, 13], 22);
        let up = rand_tensor(&[1, 2, 6, 6], 23);
        let x = Var::from_tensor(&x0).unwrap();
        let g = (max_pool2(&x).unwrap() * &up)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let ga = g
            .get(&x)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let xv = x0.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let upv = up.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        // f(x) = sum(pool(x) * up) in f64, central differences.
        let f = |v: &[f32]| -> f64 {
            let (h, w) = (13, 13);
            let mut s = 0.0;
            for c in 0..2 {
                for i in 0..6 {
                    for j in 0..6 {
                        let p = &v[c * h * w..];
                        let m = [
                            p[2 * i * w + 2 * j],
                            p[2 * i * w + 2 * j + 1],
                            p[(2 * i + 1) * w + 2 * j],
                            p[(2 * i + 1) * w + 2 * j + 1],
                        ]
                        .into_iter()
                        .fold(f32::NEG_INFINITY, f32::max);
                        s += m as f64 * upv[c * 36 + i * 6 + j] as f64;
                    }
                }
            }
            s
        };
        let eps = 1e-3f32;
        for i in 0..xv.len() {
            let mut p = xv.clone();
            p[i] += eps;
            let mut m = xv.clone();
            m[i] -= eps;
            let fd = (f(&p) - f(&m)) / (2.0 * eps as f64);
            assert!(
                (fd - ga[i] as f64).abs() < 1e-3,
                "pixel {i}: fd {fd} vs {}",
                ga[i]
            );
        }
    }
}
