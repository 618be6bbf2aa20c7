//! What the networks' passes cost by their layer shapes alone: floating-point
//! operations and bytes moved, the two numbers a roofline bound is made of
//! (`time >= max(flops / peak, bytes / bandwidth)`).
//!
//! The counts are those of the kernels as they run: a convolution is its
//! im2col GEMM (padding taps included) and a transposed convolution its
//! GEMM before col2im (every tap, also those falling outside the image),
//! one multiply-add = 2 FLOPs. Bias, ReLU and the element-wise extras
//! (loss, dropout, max-pool, the optimizer's arithmetic) add no FLOPs here.
//! Bytes are the compulsory f32 traffic of each pass: every layer's weights
//! (and bias) once, its input and output once, nothing assumed to stay in
//! cache from one pass to the next; the element-wise extras' traffic is
//! left out. Both are thus lower bounds, and so is the time bound made of
//! them: a measured time can only approach it.

use std::ops::Add;

use crate::layers::{Layer, LayerKind};

/// Bytes of one f32.
const F32: u64 = 4;

/// FLOPs and bytes of one pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cost {
    /// Floating-point operations (a multiply-add is 2).
    pub flops: u64,
    /// Bytes read plus bytes written.
    pub bytes: u64,
}

impl Add for Cost {
    type Output = Cost;

    fn add(self, o: Cost) -> Cost {
        Cost {
            flops: self.flops + o.flops,
            bytes: self.bytes + o.bytes,
        }
    }
}

impl std::iter::Sum for Cost {
    fn sum<I: Iterator<Item = Cost>>(it: I) -> Cost {
        it.fold(Cost::default(), Add::add)
    }
}

impl Cost {
    /// FLOPs per byte.
    pub fn intensity(&self) -> f64 {
        self.flops as f64 / self.bytes.max(1) as f64
    }
}

/// Multiply-adds of one sample through `layer` as its GEMM runs them.
pub fn macs_per_sample(layer: &Layer) -> u64 {
    let m = match layer.kind {
        LayerKind::Linear(s) => s.inp * s.out,
        LayerKind::Conv(s) => s.c_out * s.oh() * s.ow() * s.c_in * s.k * s.k,
        LayerKind::ConvT(s) => s.c_in * s.h * s.w * s.c_out * s.k * s.k,
    };
    m as u64
}

/// Parameters of `layer` (weight and bias elements).
pub fn params(layer: &Layer) -> u64 {
    (layer.weight_dims().iter().product::<usize>() + layer.channels()) as u64
}

/// Activation elements one sample reads and writes in one pass of `layer`.
fn activations(layer: &Layer) -> u64 {
    (layer.in_len() + layer.out_len()) as u64
}

/// The forward pass of `batch` samples: weights once, activations once.
pub fn forward(layers: &[Layer], batch: u64) -> Cost {
    layers
        .iter()
        .map(|l| Cost {
            flops: 2 * macs_per_sample(l) * batch,
            bytes: F32 * (params(l) + batch * activations(l)),
        })
        .sum()
}

/// The reverse-mode input gradient after a forward pass (`J^T e`): the
/// forward, then per layer but the first the input-gradient GEMM (weights
/// again; the output's ReLU mask and gradient read, the input gradient
/// written).
pub fn vjp(layers: &[Layer], batch: u64) -> Cost {
    forward(layers, batch)
        + layers
            .iter()
            .skip(1)
            .map(|l| Cost {
                flops: 2 * macs_per_sample(l) * batch,
                bytes: F32 * (params(l) + batch * (2 * l.out_len() + l.in_len()) as u64),
            })
            .sum()
}

/// The forward-mode Jacobian with `tangents` tangents per sample: the primal
/// and every tangent through every layer, the weights read once.
pub fn jacobian(layers: &[Layer], batch: u64, tangents: u64) -> Cost {
    let passes = 1 + tangents;
    layers
        .iter()
        .map(|l| Cost {
            flops: 2 * macs_per_sample(l) * batch * passes,
            bytes: F32 * (params(l) + batch * passes * activations(l)),
        })
        .sum()
}

/// The backward pass of one layer on `batch` samples after its forward:
/// the weight gradient (input and output gradient read, the output's ReLU
/// mask read, the gradient written) and, with `input_grad`, the input
/// gradient (as in [`vjp`]: weights read, input gradient written).
pub fn backward(layer: &Layer, batch: u64, input_grad: bool) -> Cost {
    let l = layer;
    let dw = Cost {
        flops: 2 * macs_per_sample(l) * batch,
        bytes: F32 * (params(l) + batch * (l.in_len() + 2 * l.out_len()) as u64),
    };
    let dx = if input_grad {
        Cost {
            flops: 2 * macs_per_sample(l) * batch,
            bytes: F32 * (params(l) + batch * l.in_len() as u64),
        }
    } else {
        Cost::default()
    };
    dw + dx
}

/// One training step on `batch` samples with an optimizer keeping
/// `state_per_param` f32 per parameter (Adam 2, SGD with momentum 1): the
/// forward, every layer's [`backward`] (the first without an input
/// gradient), then the update (parameter and state read and written,
/// gradient read).
pub fn training_step(layers: &[Layer], batch: u64, state_per_param: u64) -> Cost {
    let backward: Cost = layers
        .iter()
        .enumerate()
        .map(|(i, l)| backward(l, batch, i > 0))
        .sum();
    let p: u64 = layers.iter().map(params).sum();
    let update = Cost {
        flops: 0,
        bytes: F32 * p * (3 + 2 * state_per_param),
    };
    forward(layers, batch) + backward + update
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classifier::Classifier;
    use crate::decoder::Decoder;
    use crate::ops::conv_transpose2d::ConvTSpec;
    use crate::ops::conv2d::ConvSpec;
    use crate::ops::linear::LinearSpec;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn linear(inp: usize, out: usize) -> Layer {
        Layer {
            name: "fc",
            kind: LayerKind::Linear(LinearSpec { batch: 1, inp, out }),
            relu: true,
        }
    }

    #[test]
    fn a_tiny_linear_layer_by_hand() {
        // Linear(3 -> 2), batch 4: 6 multiply-adds a sample, 6 + 2 parameters,
        // 3 + 2 activations a sample.
        let l = [linear(3, 2)];
        assert_eq!(macs_per_sample(&l[0]), 6);
        assert_eq!(params(&l[0]), 8);
        let f = forward(&l, 4);
        assert_eq!(f.flops, 2 * 6 * 4);
        assert_eq!(f.bytes, 4 * (8 + 4 * 5));
        // Jacobian with 2 tangents: 3 passes of the activations, weights once.
        let j = jacobian(&l, 4, 2);
        assert_eq!(j.flops, 3 * 48);
        assert_eq!(j.bytes, 4 * (8 + 3 * 4 * 5));
        // The first layer has no input gradient: the VJP is its forward.
        assert_eq!(vjp(&l, 4), f);
        // Training with Adam: forward, weight gradient (x, 2 x out read,
        // dW written), update 7 f32 per parameter.
        let t = training_step(&l, 4, 2);
        assert_eq!(t.flops, 2 * 48);
        assert_eq!(t.bytes, f.bytes + 4 * (8 + 4 * (3 + 2 * 2)) + 4 * 8 * 7);
    }

    #[test]
    fn a_second_layer_adds_its_input_gradient() {
        let l = [linear(3, 2), linear(2, 5)];
        // Second layer: 10 macs, 15 parameters, input 2, output 5.
        let v = vjp(&l, 1);
        assert_eq!(v.flops, forward(&l, 1).flops + 2 * 10);
        assert_eq!(v.bytes, forward(&l, 1).bytes + 4 * (15 + 2 * 5 + 2));
        let t = training_step(&l, 1, 1);
        let dw = 4 * (8 + (3 + 2 * 2)) + 4 * (15 + (2 + 2 * 5));
        let dx = 4 * (15 + 2);
        assert_eq!(t.flops, 3 * forward(&l, 1).flops - 2 * 6);
        assert_eq!(t.bytes, forward(&l, 1).bytes + dw + dx + 4 * 23 * 5);
    }

    #[test]
    fn tiny_convolutions_count_their_gemm() {
        // Conv 1 -> 2 channels, 3x3 image, k3 'same': 2 x 9 outputs, 9 taps each.
        let c = Layer {
            name: "conv",
            kind: LayerKind::Conv(ConvSpec {
                batch: 1,
                c_in: 1,
                h: 3,
                w: 3,
                c_out: 2,
                k: 3,
                stride: 1,
                pad: 1,
            }),
            relu: true,
        };
        assert_eq!(macs_per_sample(&c), 2 * 9 * 9);
        assert_eq!(params(&c), 18 + 2);
        assert_eq!(forward(&[c], 1).bytes, 4 * (20 + 9 + 18));
        // ConvT 1 -> 1, 2x2 input, k4 s2 p1 -> 4x4: every input pixel times 16 taps.
        let t = Layer {
            name: "up",
            kind: LayerKind::ConvT(ConvTSpec {
                batch: 1,
                c_in: 1,
                h: 2,
                w: 2,
                c_out: 1,
                k: 4,
                stride: 2,
                pad: 1,
            }),
            relu: true,
        };
        assert_eq!(macs_per_sample(&t), 4 * 16);
        assert_eq!(forward(&[t], 2).flops, 2 * 64 * 2);
        assert_eq!(forward(&[t], 2).bytes, 4 * (17 + 2 * (4 + 16)));
    }

    #[test]
    fn the_counted_parameters_are_the_networks_own() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let d = Decoder::new(&mut rng).unwrap();
        let c = Classifier::new(2, &mut rng).unwrap();
        for (layers, n) in [
            (d.layers(), d.params().num_elements()),
            (c.layers(), c.params().num_elements()),
        ] {
            assert_eq!(layers.iter().map(params).sum::<u64>(), n as u64);
        }
        // The decoder's fc2 alone: 1024 x 3200 + 3200 f32, ~13 MB a forward reads.
        assert_eq!(params(&d.layers()[1]), 1024 * 3200 + 3200);
    }
}
