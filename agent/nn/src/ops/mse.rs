//! Mean squared error as one fused op: `mean((pred - target)^2)` forward and
//! `2 (pred - target) / n` backward in one pass each, instead of candle's
//! sub/sqr/mean chain and its backward (five passes over the batch).

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};

use super::cpu_slice;

/// The fused MSE op on two tensors of equal shape.
#[derive(Debug, Clone, Copy, Default)]
pub struct Mse;

impl CustomOp2 for Mse {
    fn name(&self) -> &'static str {
        "aifnav-mse"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        if l1.dims() != l2.dims() {
            candle_core::bail!("mse: shapes {:?} and {:?} differ", l1.dims(), l2.dims());
        }
        let (p, t) = (cpu_slice(s1, l1)?, cpu_slice(s2, l2)?);
        // f64 accumulation: millions of terms.
        let sum: f64 = p.iter().zip(t).map(|(a, b)| ((a - b) as f64).powi(2)).sum();
        let mean = (sum / p.len().max(1) as f64) as f32;
        Ok((CpuStorage::F32(vec![mean]), Shape::from(())))
    }

    fn bwd(
        &self,
        pred: &Tensor,
        target: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let g = grad.to_scalar::<f32>()?;
        let n = pred.elem_count().max(1) as f32;
        let k = 2.0 * g / n;
        let diff = |sign: f32| -> candle_core::Result<Tensor> {
            let v = super::with_slice(pred, |p| {
                super::with_slice(target, |t| {
                    p.iter()
                        .zip(t)
                        .map(|(a, b)| sign * k * (a - b))
                        .collect::<Vec<f32>>()
                })
            })??;
            Tensor::from_vec(v, pred.shape(), pred.device())
        };
        let dp = pred.track_op().then(|| diff(1.0)).transpose()?;
        let dt = target.track_op().then(|| diff(-1.0)).transpose()?;
        Ok((dp, dt))
    }
}

/// `mean((pred - target)^2)` as a scalar tensor, differentiable.
pub fn mse(pred: &Tensor, target: &Tensor) -> candle_core::Result<Tensor> {
    let (p, t) = (pred.contiguous()?, target.contiguous()?);
    if p.track_op() || t.track_op() {
        p.apply_op2(&t, Mse)
    } else {
        p.apply_op2_no_bwd(&t, &Mse)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::{assert_close, rand_tensor};
    use candle_core::Var;

    #[test]
    fn matches_stock_mse_and_its_gradient() {
        let p = Var::from_tensor(&rand_tensor(&[3, 2, 5, 5], 41)).unwrap();
        let t = rand_tensor(&[3, 2, 5, 5], 42);
        let ours = mse(&p, &t).unwrap();
        let stock = (p.as_tensor() - &t)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap();
        assert_close(&ours, &stock, 1e-6, "value");
        let (g1, g2) = (ours.backward().unwrap(), stock.backward().unwrap());
        assert_close(g1.get(&p).unwrap(), g2.get(&p).unwrap(), 1e-6, "gradient");
    }
}
