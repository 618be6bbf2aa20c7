//! Adam (Kingma & Ba) exactly as `torch.optim.Adam` without weight decay.

use candle_core::Var;
use candle_core::backprop::GradStore;

use super::{Optimizer, apply};
use crate::error::Result;

/// Adam with bias correction; betas (0.9, 0.999), eps 1e-8 by default.
#[derive(Debug)]
pub struct Adam {
    vars: Vec<Var>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    t: u64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    /// Adam over `vars` with learning rate `lr` and PyTorch's defaults.
    pub fn new(vars: Vec<Var>, lr: f64) -> Self {
        let m = vars.iter().map(|v| vec![0.0; v.elem_count()]).collect();
        let v = vars.iter().map(|v| vec![0.0; v.elem_count()]).collect();
        Self {
            vars,
            m,
            v,
            t: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// Number of steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The first and second moments, one per variable in order.
    pub fn moments(&self) -> (&[Vec<f32>], &[Vec<f32>]) {
        (&self.m, &self.v)
    }

    /// Restores the state of another run of the same variables (its step
    /// count and [`Adam::moments`]); an error if a moment has the wrong size.
    pub fn restore(&mut self, steps: u64, m: Vec<Vec<f32>>, v: Vec<Vec<f32>>) -> Result<()> {
        let fits = |x: &[Vec<f32>]| {
            x.len() == self.vars.len()
                && x.iter()
                    .zip(&self.vars)
                    .all(|(a, var)| a.len() == var.elem_count())
        };
        if !(fits(&m) && fits(&v)) {
            return Err(crate::error::AgentError::Invalid(
                "Adam state does not match the variables".into(),
            ));
        }
        (self.t, self.m, self.v) = (steps, m, v);
        Ok(())
    }
}

impl Optimizer for Adam {
    fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.t += 1;
        let (b1, b2) = (self.beta1 as f32, self.beta2 as f32);
        // 1 - beta in f64 first: 1 - 0.999f32 is off by 1.3e-5 relative.
        let (c1, c2) = ((1.0 - self.beta1) as f32, (1.0 - self.beta2) as f32);
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2 = 1.0 - self.beta2.powi(self.t as i32);
        // p -= lr / bc1 * m / (sqrt(v) / sqrt(bc2) + eps), as PyTorch does.
        let step = (self.lr / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        let eps = self.eps as f32;
        let k = AdamConsts {
            b1,
            b2,
            c1,
            c2,
            step,
            inv_sqrt_bc2,
            eps,
        };
        let (ms, vs) = (&mut self.m, &mut self.v);
        apply(&self.vars, grads, |i, p, g| {
            update(&k, p, g, &mut ms[i], &mut vs[i])
        })
    }

    fn lr(&self) -> f64 {
        self.lr
    }

    fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }
}

/// The per-step constants of the update.
struct AdamConsts {
    b1: f32,
    b2: f32,
    c1: f32,
    c2: f32,
    step: f32,
    inv_sqrt_bc2: f32,
    eps: f32,
}

/// The new parameters from `p` and `g`, updating the moments `m` and `v`.
/// Runs compiled for AVX2 when the CPU has it: the same operations in the
/// same order (IEEE square root and division are exact in every width), so
/// the same results, eight at a time.
fn update(k: &AdamConsts, p: &[f32], g: &[f32], m: &mut [f32], v: &mut [f32]) -> Vec<f32> {
    #[cfg(target_arch = "x86_64")]
    if aifnav_nn::ops::has_avx2_fma() {
        // SAFETY: the CPU supports the features the function is compiled for.
        return unsafe { update_avx2(k, p, g, m, v) };
    }
    update_impl(k, p, g, m, v)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn update_avx2(k: &AdamConsts, p: &[f32], g: &[f32], m: &mut [f32], v: &mut [f32]) -> Vec<f32> {
    update_impl(k, p, g, m, v)
}

#[inline(always)]
fn update_impl(k: &AdamConsts, p: &[f32], g: &[f32], m: &mut [f32], v: &mut [f32]) -> Vec<f32> {
    let n = p.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    let mut out = vec![0.0f32; n];
    for j in 0..n {
        m[j] = k.b1 * m[j] + k.c1 * g[j];
        v[j] = k.b2 * v[j] + k.c2 * g[j] * g[j];
        out[j] = p[j] - k.step * m[j] / (v[j].sqrt() * k.inv_sqrt_bc2 + k.eps);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};

    #[test]
    fn two_steps_match_hand_computed_values() {
        let x = Var::from_tensor(&Tensor::new(&[1.0f32, -2.0], &Device::Cpu).unwrap()).unwrap();
        let mut opt = Adam::new(vec![x.clone()], 0.1);
        // loss = sum(x^2) -> g = 2x
        for _ in 0..2 {
            let g = x
                .as_tensor()
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            opt.step(&g).unwrap();
        }
        // Step 1: m = 0.1 g, v = 0.001 g^2 -> update = lr * sign(g) (|g| >> eps).
        // x1 = (0.9, -1.9). Step 2 with g2 = 2 x1:
        let mut want = Vec::new();
        for (x0, x1) in [(1.0f64, 0.9f64), (-2.0, -1.9)] {
            let (g1, g2) = (2.0 * x0, 2.0 * x1);
            let m = 0.9 * (0.1 * g1) + 0.1 * g2;
            let v = 0.999 * (0.001 * g1 * g1) + 0.001 * g2 * g2;
            let (bc1, bc2) = (1.0 - 0.81, 1.0 - 0.999f64.powi(2));
            want.push(x1 - 0.1 / bc1 * m / (v.sqrt() / bc2.sqrt() + 1e-8));
        }
        let got = x.as_tensor().to_vec1::<f32>().unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!((*g as f64 - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
        assert_eq!(opt.steps(), 2);
    }
}
