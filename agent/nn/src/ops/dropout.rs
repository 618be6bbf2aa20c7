//! Dropout as one op with its mask inside: forward `x * mask`, backward
//! `grad * mask`. (As a candle `mul` by a mask tensor, the backward also
//! computes and accumulates a gradient for the mask, two wasted passes over
//! the largest activation of the decoder.)

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp1, Layout, Shape, Tensor};
use rand::RngCore;
use rand_chacha::ChaCha8Rng;

use super::cpu_slice;

/// Multiplication by a fixed mask (`0` or `1 / (1 - p)` per element).
#[derive(Debug, Clone)]
pub struct MaskMul {
    mask: Arc<Vec<f32>>,
}

impl MaskMul {
    /// A Dropout(p) mask for `n` elements drawn from `rng`.
    pub fn dropout(rng: &mut ChaCha8Rng, n: usize, p: f32) -> Self {
        // Compare raw u32 draws against a threshold: cheaper than floats.
        let threshold = (p as f64 * u32::MAX as f64) as u32;
        let scale = 1.0 / (1.0 - p);
        let mask = (0..n)
            .map(|_| {
                if rng.next_u32() < threshold {
                    0.0
                } else {
                    scale
                }
            })
            .collect();
        Self {
            mask: Arc::new(mask),
        }
    }

    /// The mask values.
    pub fn mask(&self) -> &[f32] {
        &self.mask
    }
}

impl CustomOp1 for MaskMul {
    fn name(&self) -> &'static str {
        "aifnav-mask-mul"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = cpu_slice(s, l)?;
        if x.len() != self.mask.len() {
            candle_core::bail!(
                "mask-mul: {} elements, mask has {}",
                x.len(),
                self.mask.len()
            );
        }
        let y = x.iter().zip(self.mask.iter()).map(|(a, m)| a * m).collect();
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let g = super::with_slice(grad, |g| {
            g.iter()
                .zip(self.mask.iter())
                .map(|(a, m)| a * m)
                .collect::<Vec<f32>>()
        })?;
        Ok(Some(Tensor::from_vec(g, arg.shape(), arg.device())?))
    }
}

/// `x * mask`, differentiable in `x`.
pub fn mask_mul(x: &Tensor, op: MaskMul) -> candle_core::Result<Tensor> {
    let x = x.contiguous()?;
    if x.track_op() {
        x.apply_op1(op)
    } else {
        x.apply_op1_no_bwd(&op)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::{assert_close, rand_tensor};
    use candle_core::Var;
    use rand::SeedableRng;

    #[test]
    fn matches_stock_mul_by_the_mask_and_drops_about_p() {
        let x = Var::from_tensor(&rand_tensor(&[4, 2, 50, 50], 51)).unwrap();
        let op = MaskMul::dropout(&mut ChaCha8Rng::seed_from_u64(1), 20_000, 0.1);
        let zeros = op.mask().iter().filter(|&&m| m == 0.0).count();
        assert!((1700..2300).contains(&zeros), "{zeros} of 20000 dropped");
        let mask = Tensor::from_vec(op.mask().to_vec(), (4, 2, 50, 50), x.device()).unwrap();
        let up = rand_tensor(&[4, 2, 50, 50], 52);
        let ours = mask_mul(&x, op).unwrap();
        let stock = (x.as_tensor() * &mask).unwrap();
        assert_close(&ours, &stock, 0.0, "forward");
        let g1 = (ours * &up).unwrap().sum_all().unwrap().backward().unwrap();
        let g2 = (stock * &up)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        assert_close(g1.get(&x).unwrap(), g2.get(&x).unwrap(), 0.0, "gradient");
    }
}
