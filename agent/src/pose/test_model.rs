//! A generative model of a 3-DoF pose for the tests: linear in the encoded
//! input, `g(u) = b + W u` with `u = (x, y, cos h, sin h)`, so non-linear
//! (periodic) in the heading, with an exact pose Jacobian `dg/dmu = W E`
//! (`E` the encoding's Jacobian, read off the input as the decoder does:
//! the heading's column is `(0, 0, -u_3, u_2)`).

use aifnav_nn::models::GenerativeModel;
use candle_core::{DType, Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::pose::PoseSpace;

/// `g(u) = b + W u` over a `[C, H, W]` image and the 4 inputs of a 3-DoF pose.
pub(crate) struct LinearInputModel {
    shape: [usize; 3],
    bias: Vec<f64>,
    /// `N` rows of 4.
    weights: Vec<[f64; 4]>,
}

impl LinearInputModel {
    /// Seeded weights in `[-1, 1]`, bias in `[0, 1]`.
    pub(crate) fn random(shape: [usize; 3], seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = shape.iter().product();
        Self {
            shape,
            bias: (0..n).map(|_| rng.random::<f64>()).collect(),
            weights: (0..n)
                .map(|_| std::array::from_fn(|_| rng.random::<f64>() * 2.0 - 1.0))
                .collect(),
        }
    }

    /// The image of the encoded input `u`, in f64.
    pub(crate) fn image_of_input(&self, u: &[f64]) -> Vec<f64> {
        self.bias
            .iter()
            .zip(&self.weights)
            .map(|(b, w)| b + (0..4).map(|i| w[i] * u[i]).sum::<f64>())
            .collect()
    }

    /// The image of the normalised 3-DoF pose `mu`, in f64.
    pub(crate) fn image(&self, mu: [f64; 3]) -> Vec<f64> {
        self.image_of_input(&PoseSpace::<3>::encode(&mu))
    }

    /// The image of `mu` as a `(1, C, H, W)` f32 tensor.
    pub(crate) fn image_tensor(&self, mu: [f64; 3]) -> Tensor {
        let data: Vec<f32> = self.image(mu).iter().map(|&v| v as f32).collect();
        let [c, h, w] = self.shape;
        Tensor::from_vec(data, (1, c, h, w), &Device::Cpu).unwrap()
    }

    fn inputs(mu: &Tensor) -> Result<Vec<Vec<f64>>> {
        assert_eq!(mu.dim(1)?, 4, "the test model takes (K, 4) inputs");
        Ok(mu.to_dtype(DType::F64)?.to_vec2::<f64>()?)
    }

    /// `r E`: a row over the 4 inputs as one over the 3 pose coordinates.
    fn pose_row(r: &[f64; 4], u: &[f64]) -> [f64; 3] {
        [r[0], r[1], -u[3] * r[2] + u[2] * r[3]]
    }
}

impl GenerativeModel for LinearInputModel {
    fn image_shape(&self) -> [usize; 3] {
        self.shape
    }

    fn pose_dim(&self) -> usize {
        3
    }

    fn predict(&self, mu: &Tensor) -> Result<Tensor> {
        let rows = Self::inputs(mu)?;
        let data: Vec<f32> = rows
            .iter()
            .flat_map(|u| self.image_of_input(u))
            .map(|v| v as f32)
            .collect();
        let [c, h, w] = self.shape;
        Ok(Tensor::from_vec(data, (rows.len(), c, h, w), &Device::Cpu)?)
    }

    fn vjp(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor> {
        let rows = Self::inputs(mu)?;
        let e = e.to_dtype(DType::F64)?.flatten_from(1)?.to_vec2::<f64>()?;
        let data: Vec<f32> = e
            .iter()
            .zip(&rows)
            .flat_map(|(er, u)| {
                let mut g = [0.0f64; 4];
                for (w, ev) in self.weights.iter().zip(er) {
                    for i in 0..4 {
                        g[i] += w[i] * ev;
                    }
                }
                Self::pose_row(&g, u).map(|v| v as f32)
            })
            .collect();
        Ok(Tensor::from_vec(data, (rows.len(), 3), &Device::Cpu)?)
    }

    fn jacobian(&self, mu: &Tensor) -> Result<(Tensor, Tensor)> {
        let rows = Self::inputs(mu)?;
        let (k, n) = (rows.len(), self.weights.len());
        let data: Vec<f32> = rows
            .iter()
            .flat_map(|u| {
                self.weights
                    .iter()
                    .flat_map(|w| Self::pose_row(w, u).map(|v| v as f32))
            })
            .collect();
        Ok((
            self.predict(mu)?,
            Tensor::from_vec(data, (k, n, 3), &Device::Cpu)?,
        ))
    }
}
