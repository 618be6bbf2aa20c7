//! SGD with momentum exactly as `torch.optim.SGD` (dampening 0, no
//! Nesterov, no weight decay): `buf = momentum * buf + g` (`buf = g` on the
//! first step), `p -= lr * buf`.

use candle_core::Var;
use candle_core::backprop::GradStore;

use super::{Optimizer, apply};
use crate::error::Result;

/// SGD with heavy-ball momentum.
#[derive(Debug)]
pub struct Sgd {
    vars: Vec<Var>,
    buf: Vec<Option<Vec<f32>>>,
    lr: f64,
    momentum: f64,
}

impl Sgd {
    /// SGD over `vars` with learning rate `lr` and `momentum`.
    pub fn new(vars: Vec<Var>, lr: f64, momentum: f64) -> Self {
        let buf = vars.iter().map(|_| None).collect();
        Self {
            vars,
            buf,
            lr,
            momentum,
        }
    }
}

impl Optimizer for Sgd {
    fn step(&mut self, grads: &GradStore) -> Result<()> {
        let (lr, mom) = (self.lr as f32, self.momentum as f32);
        let bufs = &mut self.buf;
        apply(&self.vars, grads, |i, p, g| {
            let b = match &mut bufs[i] {
                Some(b) => {
                    for (bv, gv) in b.iter_mut().zip(g) {
                        *bv = mom * *bv + gv;
                    }
                    b
                }
                slot @ None => slot.insert(g.to_vec()),
            };
            p.iter().zip(b.iter()).map(|(p, b)| p - lr * b).collect()
        })
    }

    fn lr(&self) -> f64 {
        self.lr
    }

    fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};

    #[test]
    fn three_steps_match_hand_computed_values() {
        let x = Var::from_tensor(&Tensor::new(&[1.0f32, -2.0], &Device::Cpu).unwrap()).unwrap();
        let mut opt = Sgd::new(vec![x.clone()], 0.1, 0.9);
        let mut want = [1.0f64, -2.0];
        let mut buf = [0.0f64; 2];
        for step in 0..3 {
            // loss = sum(x^2) -> g = 2x
            let g = x
                .as_tensor()
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            opt.step(&g).unwrap();
            for j in 0..2 {
                let gj = 2.0 * want[j];
                buf[j] = if step == 0 { gj } else { 0.9 * buf[j] + gj };
                want[j] -= 0.1 * buf[j];
            }
        }
        // x: 1 -> 0.8 -> 0.46 -> 0.062 (and the same scaled by -2)
        assert!((want[0] - 0.062).abs() < 1e-12);
        let got = x.as_tensor().to_vec1::<f32>().unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!((*g as f64 - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
    }
}
