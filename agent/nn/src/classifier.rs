//! The thesis' context classifier c(o): image `(K, 3, 80, 80)` -> world
//! class logits `(K, N)`.
//!
//! Conv(3->6,k5)-ReLU-MaxPool2, Conv(6->12,k5)-ReLU-MaxPool2,
//! Conv(12->18,k5)-ReLU-MaxPool2, FC 648->128-ReLU->64-ReLU->N raw logits.

use candle_core::Tensor;
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};
use crate::init::ParamSet;
use crate::layers::{Layer, LayerKind};
use crate::models::ContextModel;
use crate::ops::conv2d::ConvSpec;
use crate::ops::linear::LinearSpec;
use crate::ops::maxpool::max_pool2;

/// Architecture tag stored in checkpoints.
pub const CLASSIFIER_ARCH: &str = "aifnav-classifier-v1: 3x[Conv(k5)-ReLU-MaxPool2](3-6-12-18)-\
Linear(648,128)-ReLU-Linear(128,64)-ReLU-Linear(64,N)";

/// Input image shape `[C, H, W]`.
pub const INPUT_SHAPE: [usize; 3] = [3, 80, 80];

/// Number of convolution layers (each followed by a max-pool).
const CONVS: usize = 3;

fn classifier_layers(num_classes: usize) -> Vec<Layer> {
    let conv = |name, c_in, hw, c_out| Layer {
        name,
        kind: LayerKind::Conv(ConvSpec {
            batch: 1,
            c_in,
            h: hw,
            w: hw,
            c_out,
            k: 5,
            stride: 1,
            pad: 0,
        }),
        relu: true,
    };
    let lin = |name, inp, out, relu| Layer {
        name,
        kind: LayerKind::Linear(LinearSpec { batch: 1, inp, out }),
        relu,
    };
    vec![
        conv("conv1", 3, 80, 6),
        conv("conv2", 6, 38, 12),
        conv("conv3", 12, 17, 18),
        lin("fc1", 648, 128, true),
        lin("fc2", 128, 64, true),
        lin("fc3", 64, num_classes, false),
    ]
}

/// The classifier: layers plus their parameters.
#[derive(Debug, Clone)]
pub struct Classifier {
    layers: Vec<Layer>,
    params: ParamSet,
    num_classes: usize,
}

impl Classifier {
    /// A freshly initialised classifier over `num_classes >= 1` classes.
    pub fn new(num_classes: usize, rng: &mut ChaCha8Rng) -> Result<Self> {
        if num_classes == 0 {
            return Err(AgentError::Invalid(
                "classifier needs at least one class".into(),
            ));
        }
        let layers = classifier_layers(num_classes);
        let specs: Vec<_> = layers.iter().flat_map(Layer::param_specs).collect();
        let params = ParamSet::pytorch_default(&specs, rng)?;
        Ok(Self {
            layers,
            params,
            num_classes,
        })
    }

    /// The trainable parameters.
    pub fn params(&self) -> &ParamSet {
        &self.params
    }

    /// The layers in order (each convolution is followed by a 2x2 max-pool).
    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    /// Differentiable forward (for training): logits `(n, N)`.
    pub fn forward_t(&self, images: &Tensor) -> Result<Tensor> {
        self.forward_with(images, &self.params.tensors())
    }

    fn forward_with(&self, images: &Tensor, p: &[Tensor]) -> Result<Tensor> {
        match images.dims() {
            [_, c, h, w] if [*c, *h, *w] == INPUT_SHAPE => {}
            d => {
                return Err(AgentError::Invalid(format!(
                    "classifier input must be (K, 3, 80, 80), got {d:?}"
                )));
            }
        }
        let mut x = images.to_dtype(candle_core::DType::F32)?;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward_graph(&x, &p[2 * i], &p[2 * i + 1])?;
            if i < CONVS {
                x = max_pool2(&x)?;
            }
        }
        Ok(x)
    }
}

impl ContextModel for Classifier {
    fn num_classes(&self) -> usize {
        self.num_classes
    }

    fn logits(&self, images: &Tensor) -> Result<Tensor> {
        self.forward_with(images, &self.params.detached())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::{assert_close, rand_tensor};
    use candle_core::Var;
    use rand::SeedableRng;

    #[test]
    fn logits_have_n_classes_and_match_the_stock_network() {
        let c = Classifier::new(3, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let x = (rand_tensor(&[2, 3, 80, 80], 2).affine(0.5, 0.5)).unwrap();
        let ours = c.logits(&x).unwrap();
        assert_eq!(ours.dims(), &[2, 3]);
        // Stock candle ops (forward only: candle's max-pool backward is wrong).
        let p = c.params().detached();
        let mut h = x.clone();
        for i in 0..3 {
            let b = p[2 * i + 1].reshape((1, (), 1, 1)).unwrap();
            h = h
                .conv2d(&p[2 * i], 0, 1, 1, 1)
                .unwrap()
                .broadcast_add(&b)
                .unwrap();
            h = h.relu().unwrap().max_pool2d(2).unwrap();
        }
        h = h.flatten_from(1).unwrap();
        for i in 3..6 {
            h = h
                .matmul(&p[2 * i].t().unwrap())
                .unwrap()
                .broadcast_add(&p[2 * i + 1])
                .unwrap();
            if i < 5 {
                h = h.relu().unwrap();
            }
        }
        assert_close(&ours, &h, 1e-5, "logits");
    }

    /// The classifier from stock candle ops in f64 on the same weights.
    fn stock_f64(c: &Classifier, x: &Tensor) -> Tensor {
        let p: Vec<Tensor> = c
            .params()
            .detached()
            .iter()
            .map(|t| t.to_dtype(candle_core::DType::F64).unwrap())
            .collect();
        let mut h = x.clone();
        for i in 0..3 {
            let b = p[2 * i + 1].reshape((1, (), 1, 1)).unwrap();
            h = h
                .conv2d(&p[2 * i], 0, 1, 1, 1)
                .unwrap()
                .broadcast_add(&b)
                .unwrap();
            h = h.relu().unwrap().max_pool2d(2).unwrap();
        }
        h = h.flatten_from(1).unwrap();
        for i in 3..6 {
            h = h
                .matmul(&p[2 * i].t().unwrap())
                .unwrap()
                .broadcast_add(&p[2 * i + 1])
                .unwrap();
            if i < 5 {
                h = h.relu().unwrap();
            }
        }
        h
    }

    #[test]
    fn input_gradient_matches_finite_differences() {
        // Our conv + odd-size max-pool + linear backward end to end, against
        // the directional derivative of an f64 copy of the network.
        let c = Classifier::new(2, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        let x0 = rand_tensor(&[1, 3, 80, 80], 4).affine(0.5, 0.5).unwrap();
        let x = Var::from_tensor(&x0).unwrap();
        let l = c.forward_t(&x).unwrap();
        let obj = (l.narrow(1, 0, 1).unwrap() - l.narrow(1, 1, 1).unwrap()).unwrap();
        let g = obj.sum_all().unwrap().backward().unwrap();
        let ga = g
            .get(&x)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let x64 = x0.to_dtype(candle_core::DType::F64).unwrap();
        let dir = rand_tensor(&[1, 3, 80, 80], 5)
            .to_dtype(candle_core::DType::F64)
            .unwrap();
        let dv = dir.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let eps = 1e-6;
        let at = |s: f64| {
            let l = stock_f64(&c, &(&x64 + (&dir * s).unwrap()).unwrap())
                .to_vec2::<f64>()
                .unwrap();
            l[0][0] - l[0][1]
        };
        let fd = (at(eps) - at(-eps)) / (2.0 * eps);
        let an: f64 = ga.iter().zip(&dv).map(|(g, d)| (*g as f64) * d).sum();
        assert!(
            (fd - an).abs() < 1e-4 * fd.abs(),
            "fd {fd} vs analytic {an}"
        );
    }
}
