//! Small analytic models with exact, closed-form Jacobians, for tests and
//! benchmarks of the inference code without trained networks.
//!
//! - [`LinearImageModel`]: `g(mu) = b + W mu`. Free energy is quadratic in
//!   `mu`, so the optimum is the least-squares solution
//!   ([`LinearImageModel::least_squares`]) and one gradient step has a closed
//!   form.
//! - [`GaussianBlobModel`]: an isotropic Gaussian blob whose centre is the
//!   normalised belief, on a constant background: a smooth, non-linear image
//!   family whose prediction error has a single basin around the true centre
//!   (for starts within a few blob widths).
//! - [`PeriodicBlobModel`]: a periodic texture plus a blob, a multi-modal
//!   family (a lattice of local minima, one global) for global inference.
//! - [`ChannelClassifier`]: a context model whose logit `k` is a scaled mean
//!   of image channel `k`, so "world k" is the world whose images are
//!   dominated by channel `k`.
//!
//! All models evaluate in `f64` on the host and return `f32` tensors, as the
//! [`GenerativeModel`] contract asks; the `f64` helpers ([`image`] and
//! [`jacobian_rows`] methods) let tests compute expected values without
//! tensor round-off.
//!
//! [`image`]: GaussianBlobModel::image
//! [`jacobian_rows`]: GaussianBlobModel::jacobian_rows

use aifnav_nn::error::{AgentError, Result};
use aifnav_nn::models::{ContextModel, GenerativeModel};
use candle_core::{DType, Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Reads a `(K, 2)` belief tensor into host rows.
fn beliefs(mu: &Tensor) -> Result<Vec<[f64; 2]>> {
    let rows = mu.to_dtype(DType::F64)?.to_vec2::<f64>()?;
    rows.into_iter()
        .map(|r| {
            <[f64; 2]>::try_from(r.as_slice()).map_err(|_| {
                AgentError::Invalid(format!("beliefs must be (K, 2), got {:?}", mu.dims()))
            })
        })
        .collect()
}

/// Reads a `(K, C, H, W)` error tensor into `K` flat host rows of `n` values.
fn error_rows(e: &Tensor, k: usize, n: usize) -> Result<Vec<f64>> {
    if e.elem_count() != k * n || e.dim(0)? != k {
        return Err(AgentError::Invalid(format!(
            "error tensor {:?} does not match {k} images of {n} values",
            e.dims()
        )));
    }
    Ok(e.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?)
}

/// Shared tensor plumbing of the analytic models: each supplies per-belief
/// `f64` images and Jacobian rows.
trait Analytic {
    fn shape(&self) -> [usize; 3];
    fn image_f64(&self, mu: [f64; 2]) -> Vec<f64>;
    fn jacobian_f64(&self, mu: [f64; 2]) -> Vec<[f64; 2]>;

    fn n(&self) -> usize {
        self.shape().iter().product()
    }

    fn predict_t(&self, mu: &Tensor) -> Result<Tensor> {
        let rows = beliefs(mu)?;
        let data: Vec<f32> = rows
            .iter()
            .flat_map(|&m| self.image_f64(m))
            .map(|v| v as f32)
            .collect();
        let [c, h, w] = self.shape();
        Ok(Tensor::from_vec(data, (rows.len(), c, h, w), &Device::Cpu)?)
    }

    fn vjp_t(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor> {
        let rows = beliefs(mu)?;
        let n = self.n();
        let e = error_rows(e, rows.len(), n)?;
        let mut out = Vec::with_capacity(2 * rows.len());
        for (k, &m) in rows.iter().enumerate() {
            let jac = self.jacobian_f64(m);
            let (mut gx, mut gy) = (0.0, 0.0);
            for (j, ev) in jac.iter().zip(&e[k * n..(k + 1) * n]) {
                gx += j[0] * ev;
                gy += j[1] * ev;
            }
            out.extend([gx as f32, gy as f32]);
        }
        Ok(Tensor::from_vec(out, (rows.len(), 2), &Device::Cpu)?)
    }

    fn jacobian_t(&self, mu: &Tensor) -> Result<(Tensor, Tensor)> {
        let rows = beliefs(mu)?;
        let n = self.n();
        let data: Vec<f32> = rows
            .iter()
            .flat_map(|&m| self.jacobian_f64(m))
            .flat_map(|j| [j[0] as f32, j[1] as f32])
            .collect();
        let jac = Tensor::from_vec(data, (rows.len(), n, 2), &Device::Cpu)?;
        Ok((self.predict_t(mu)?, jac))
    }
}

macro_rules! impl_generative {
    ($t:ty) => {
        impl GenerativeModel for $t {
            fn image_shape(&self) -> [usize; 3] {
                Analytic::shape(self)
            }
            fn predict(&self, mu: &Tensor) -> Result<Tensor> {
                self.predict_t(mu)
            }
            fn vjp(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor> {
                self.vjp_t(mu, e)
            }
            fn jacobian(&self, mu: &Tensor) -> Result<(Tensor, Tensor)> {
                self.jacobian_t(mu)
            }
        }
    };
}

/// `g(mu) = b + W mu` on a `[C, H, W]` image: a generative model whose
/// free energy is exactly quadratic in the belief.
#[derive(Debug, Clone)]
pub struct LinearImageModel {
    shape: [usize; 3],
    bias: Vec<f64>,
    weights: Vec<[f64; 2]>,
}

impl LinearImageModel {
    /// A model with the given bias image and per-pixel weight rows (both of
    /// length `C * H * W`, CHW order). `None` on a length mismatch.
    pub fn new(shape: [usize; 3], bias: Vec<f64>, weights: Vec<[f64; 2]>) -> Option<Self> {
        let n: usize = shape.iter().product();
        (n > 0 && bias.len() == n && weights.len() == n).then_some(Self {
            shape,
            bias,
            weights,
        })
    }

    /// A model with bias in `[0.2, 0.8]` and weights in `[-0.5, 0.5]`, drawn
    /// from a seeded ChaCha8 stream (reproducible).
    pub fn random(shape: [usize; 3], seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n: usize = shape.iter().product();
        let bias = (0..n).map(|_| rng.random_range(0.2..0.8)).collect();
        let weights = (0..n)
            .map(|_| [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)])
            .collect();
        Self {
            shape,
            bias,
            weights,
        }
    }

    /// `g(mu)` in `f64`, CHW order.
    pub fn image(&self, mu: [f64; 2]) -> Vec<f64> {
        self.bias
            .iter()
            .zip(&self.weights)
            .map(|(b, w)| b + w[0] * mu[0] + w[1] * mu[1])
            .collect()
    }

    /// The (constant) Jacobian rows `d g_i / d mu`, one per pixel.
    pub fn jacobian_rows(&self) -> &[[f64; 2]] {
        &self.weights
    }

    /// The belief minimising `|o - g(mu)|^2`: `(W^T W)^-1 W^T (o - b)`.
    /// `None` when `W^T W` is singular or `obs` has the wrong length.
    pub fn least_squares(&self, obs: &[f64]) -> Option<[f64; 2]> {
        if obs.len() != self.bias.len() {
            return None;
        }
        let (mut a, mut b, mut d, mut r0, mut r1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for ((w, o), bias) in self.weights.iter().zip(obs).zip(&self.bias) {
            a += w[0] * w[0];
            b += w[0] * w[1];
            d += w[1] * w[1];
            r0 += w[0] * (o - bias);
            r1 += w[1] * (o - bias);
        }
        let det = a * d - b * b;
        (det.abs() > 1e-12 * (a * d).max(1e-300))
            .then(|| [(d * r0 - b * r1) / det, (a * r1 - b * r0) / det])
    }
}

impl Analytic for LinearImageModel {
    fn shape(&self) -> [usize; 3] {
        self.shape
    }
    fn image_f64(&self, mu: [f64; 2]) -> Vec<f64> {
        self.image(mu)
    }
    fn jacobian_f64(&self, _mu: [f64; 2]) -> Vec<[f64; 2]> {
        self.weights.clone()
    }
}
impl_generative!(LinearImageModel);

/// A Gaussian blob centred at the normalised belief on a constant
/// background: `g_c(i, j) = bg_c + amp_c exp(-((x_j - mu_0)^2 + (y_i - mu_1)^2) / (2 s^2))`
/// with pixel centres `x_j = (j + 0.5) / W`, `y_i = (i + 0.5) / H`. Image
/// right is `mu_0` (world x), image down is `mu_1`.
#[derive(Debug, Clone)]
pub struct GaussianBlobModel {
    shape: [usize; 3],
    width: f64,
    amplitude: Vec<f64>,
    background: Vec<f64>,
}

impl GaussianBlobModel {
    /// A blob of width `width` (normalised units, > 0) with one amplitude and
    /// one background level per channel. `None` on a channel-count mismatch,
    /// an empty shape, or a non-positive or non-finite width.
    pub fn new(
        shape: [usize; 3],
        width: f64,
        amplitude: Vec<f64>,
        background: Vec<f64>,
    ) -> Option<Self> {
        let ok = shape.iter().all(|&s| s > 0)
            && amplitude.len() == shape[0]
            && background.len() == shape[0]
            && width.is_finite()
            && width > 0.0;
        ok.then_some(Self {
            shape,
            width,
            amplitude,
            background,
        })
    }

    /// A grey-background blob whose amplitude is `1 - bg` in channel
    /// `channel` and 0 elsewhere (so [`ChannelClassifier`] labels its images
    /// `channel`).
    pub fn coloured(shape: [usize; 3], width: f64, channel: usize) -> Option<Self> {
        let c = shape[0];
        let background = vec![0.1; c];
        let amplitude = (0..c)
            .map(|k| if k == channel { 0.8 } else { 0.0 })
            .collect();
        if channel >= c {
            return None;
        }
        Self::new(shape, width, amplitude, background)
    }

    /// Blob width in normalised units.
    pub fn width(&self) -> f64 {
        self.width
    }

    fn pixel_centres(&self) -> (Vec<f64>, Vec<f64>) {
        let [_, h, w] = self.shape;
        let xs = (0..w).map(|j| (j as f64 + 0.5) / w as f64).collect();
        let ys = (0..h).map(|i| (i as f64 + 0.5) / h as f64).collect();
        (xs, ys)
    }

    /// `g(mu)` in `f64`, CHW order.
    pub fn image(&self, mu: [f64; 2]) -> Vec<f64> {
        let (xs, ys) = self.pixel_centres();
        let s2 = 2.0 * self.width * self.width;
        let mut out = Vec::with_capacity(self.shape.iter().product());
        for (amp, bg) in self.amplitude.iter().zip(&self.background) {
            for y in &ys {
                for x in &xs {
                    let r2 = (x - mu[0]).powi(2) + (y - mu[1]).powi(2);
                    out.push(bg + amp * (-r2 / s2).exp());
                }
            }
        }
        out
    }

    /// `g(mu)` as a `(1, C, H, W)` f32 tensor: the observation a camera at
    /// the normalised position `mu` would give in this analytic world.
    pub fn frame(&self, mu: [f64; 2]) -> Result<Tensor> {
        let [c, h, w] = self.shape;
        let v: Vec<f32> = self.image(mu).iter().map(|&x| x as f32).collect();
        Ok(Tensor::from_vec(v, (1, c, h, w), &Device::Cpu)?)
    }

    /// Exact Jacobian rows `d g_i / d mu = amp exp(..) (p_i - mu) / s^2`.
    pub fn jacobian_rows(&self, mu: [f64; 2]) -> Vec<[f64; 2]> {
        let (xs, ys) = self.pixel_centres();
        let s2 = self.width * self.width;
        let mut out = Vec::with_capacity(self.shape.iter().product());
        for amp in &self.amplitude {
            for y in &ys {
                for x in &xs {
                    let (dx, dy) = (x - mu[0], y - mu[1]);
                    let blob = amp * (-(dx * dx + dy * dy) / (2.0 * s2)).exp();
                    out.push([blob * dx / s2, blob * dy / s2]);
                }
            }
        }
        out
    }
}

impl Analytic for GaussianBlobModel {
    fn shape(&self) -> [usize; 3] {
        self.shape
    }
    fn image_f64(&self, mu: [f64; 2]) -> Vec<f64> {
        self.image(mu)
    }
    fn jacobian_f64(&self, mu: [f64; 2]) -> Vec<[f64; 2]> {
        self.jacobian_rows(mu)
    }
}
impl_generative!(GaussianBlobModel);

/// A multi-modal image family: channel 0 is a periodic texture moving with
/// the belief, `0.5 + a cos(2 pi k (x_j - mu_0)) cos(2 pi k (y_i - mu_1))`,
/// channel 1 a Gaussian blob of width `s` and amplitude `b` centred at the
/// belief on a 0.1 background, further channels a constant 0.5. The texture
/// makes the prediction error a lattice of local minima `1/k` apart; the
/// blob makes the one at the true pose the global minimum. Gradient descent
/// from far starts ends in the wrong cell, as the thesis' does in its lim-8
/// runs.
#[derive(Debug, Clone)]
pub struct PeriodicBlobModel {
    shape: [usize; 3],
    freq: f64,
    wave: f64,
    width: f64,
    blob: f64,
}

impl PeriodicBlobModel {
    /// `k = freq` periods per area side, texture amplitude `wave`, blob
    /// width `width` (normalised) and amplitude `blob`. `None` with fewer
    /// than 2 channels, an empty shape, or a non-positive or non-finite
    /// parameter.
    pub fn new(shape: [usize; 3], freq: f64, wave: f64, width: f64, blob: f64) -> Option<Self> {
        let ok = shape[0] >= 2
            && shape.iter().all(|&s| s > 0)
            && [freq, wave, width, blob]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0);
        ok.then_some(Self {
            shape,
            freq,
            wave,
            width,
            blob,
        })
    }

    fn eval(&self, mu: [f64; 2], jac: bool) -> (Vec<f64>, Vec<[f64; 2]>) {
        let [c, h, w] = self.shape;
        let tk = std::f64::consts::TAU * self.freq;
        let s2 = self.width * self.width;
        let (mut img, mut j) = (Vec::with_capacity(c * h * w), Vec::new());
        if jac {
            j.reserve(c * h * w);
        }
        for ch in 0..c {
            for i in 0..h {
                let y = (i as f64 + 0.5) / h as f64;
                for jx in 0..w {
                    let x = (jx as f64 + 0.5) / w as f64;
                    let (dx, dy) = (x - mu[0], y - mu[1]);
                    match ch {
                        0 => {
                            let (cx, cy) = ((tk * dx).cos(), (tk * dy).cos());
                            img.push(0.5 + self.wave * cx * cy);
                            if jac {
                                // d/dmu of cos(tk (x - mu)) is tk sin(tk (x - mu)).
                                j.push([
                                    self.wave * tk * (tk * dx).sin() * cy,
                                    self.wave * tk * cx * (tk * dy).sin(),
                                ]);
                            }
                        }
                        1 => {
                            let b = self.blob * (-(dx * dx + dy * dy) / (2.0 * s2)).exp();
                            img.push(0.1 + b);
                            if jac {
                                j.push([b * dx / s2, b * dy / s2]);
                            }
                        }
                        _ => {
                            img.push(0.5);
                            if jac {
                                j.push([0.0, 0.0]);
                            }
                        }
                    }
                }
            }
        }
        (img, j)
    }

    /// `g(mu)` in `f64`, CHW order.
    pub fn image(&self, mu: [f64; 2]) -> Vec<f64> {
        self.eval(mu, false).0
    }

    /// Exact Jacobian rows `d g_i / d mu`.
    pub fn jacobian_rows(&self, mu: [f64; 2]) -> Vec<[f64; 2]> {
        self.eval(mu, true).1
    }
}

impl Analytic for PeriodicBlobModel {
    fn shape(&self) -> [usize; 3] {
        self.shape
    }
    fn image_f64(&self, mu: [f64; 2]) -> Vec<f64> {
        self.image(mu)
    }
    fn jacobian_f64(&self, mu: [f64; 2]) -> Vec<[f64; 2]> {
        self.jacobian_rows(mu)
    }
}
impl_generative!(PeriodicBlobModel);

/// A context model labelling an image by its brightest channel: logit `k` is
/// `scale * mean(channel k)` for `k < num_classes`.
#[derive(Debug, Clone)]
pub struct ChannelClassifier {
    num_classes: usize,
    scale: f64,
}

impl ChannelClassifier {
    /// A classifier over the first `num_classes` channels (>= 1); `scale`
    /// sharpens the softmax.
    pub fn new(num_classes: usize, scale: f64) -> Option<Self> {
        (num_classes >= 1 && scale.is_finite()).then_some(Self { num_classes, scale })
    }
}

impl ContextModel for ChannelClassifier {
    fn num_classes(&self) -> usize {
        self.num_classes
    }

    fn logits(&self, images: &Tensor) -> Result<Tensor> {
        let (k, c, _, _) = images.dims4()?;
        if c < self.num_classes {
            return Err(AgentError::Invalid(format!(
                "{} classes need at least as many channels, got {c}",
                self.num_classes
            )));
        }
        let means = images
            .to_dtype(DType::F64)?
            .flatten_from(2)?
            .mean(2)?
            .narrow(1, 0, self.num_classes)?
            .affine(self.scale, 0.0)?;
        Ok(means.to_dtype(DType::F32)?.reshape((k, self.num_classes))?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central finite differences of `image` at `mu`, one row per pixel.
    fn fd_jacobian(image: impl Fn([f64; 2]) -> Vec<f64>, mu: [f64; 2], h: f64) -> Vec<[f64; 2]> {
        let px = image([mu[0] + h, mu[1]]);
        let mx = image([mu[0] - h, mu[1]]);
        let py = image([mu[0], mu[1] + h]);
        let my = image([mu[0], mu[1] - h]);
        (0..px.len())
            .map(|i| [(px[i] - mx[i]) / (2.0 * h), (py[i] - my[i]) / (2.0 * h)])
            .collect()
    }

    fn max_abs_diff(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x[0] - y[0]).abs().max((x[1] - y[1]).abs()))
            .fold(0.0, f64::max)
    }

    #[test]
    fn blob_jacobian_matches_finite_differences() {
        let m = GaussianBlobModel::new([2, 12, 10], 0.2, vec![0.7, -0.3], vec![0.1, 0.5]).unwrap();
        for mu in [[0.5, 0.5], [0.21, 0.83], [-0.1, 1.2]] {
            let exact = m.jacobian_rows(mu);
            let fd = fd_jacobian(|p| m.image(p), mu, 1e-5);
            let scale = exact
                .iter()
                .map(|j| j[0].abs().max(j[1].abs()))
                .fold(0.0, f64::max);
            // Central differences: error O(h^2 g''') ~ 1e-9 relative here.
            assert!(
                max_abs_diff(&exact, &fd) < 1e-8 * scale.max(1.0),
                "mu {mu:?}"
            );
        }
    }

    #[test]
    fn periodic_jacobian_matches_finite_differences() {
        let m = PeriodicBlobModel::new([3, 10, 12], 3.0, 0.3, 0.1, 0.7).unwrap();
        for mu in [[0.5, 0.5], [0.13, 0.77], [0.9, 0.05]] {
            let exact = m.jacobian_rows(mu);
            let fd = fd_jacobian(|p| m.image(p), mu, 1e-5);
            let scale = exact
                .iter()
                .map(|j| j[0].abs().max(j[1].abs()))
                .fold(0.0, f64::max);
            assert!(scale > 1.0, "non-trivial Jacobian at {mu:?}");
            assert!(max_abs_diff(&exact, &fd) < 1e-8 * scale, "mu {mu:?}");
        }
        assert!(PeriodicBlobModel::new([1, 4, 4], 3.0, 0.3, 0.1, 0.7).is_none());
        assert!(PeriodicBlobModel::new([2, 4, 4], 0.0, 0.3, 0.1, 0.7).is_none());
    }

    #[test]
    fn linear_jacobian_matches_finite_differences_and_least_squares_is_exact() {
        let m = LinearImageModel::random([3, 4, 5], 7);
        let fd = fd_jacobian(|p| m.image(p), [0.3, 0.6], 1e-4);
        assert!(max_abs_diff(m.jacobian_rows(), &fd) < 1e-10);
        let truth = [0.37, 0.71];
        let est = m.least_squares(&m.image(truth)).unwrap();
        assert!((est[0] - truth[0]).abs() < 1e-12 && (est[1] - truth[1]).abs() < 1e-12);
        assert!(m.least_squares(&[0.0; 3]).is_none());
    }

    #[test]
    fn tensor_methods_agree_with_the_f64_helpers() {
        let m = GaussianBlobModel::new([3, 8, 8], 0.25, vec![0.8, 0.4, 0.0], vec![0.1, 0.2, 0.3])
            .unwrap();
        let mus = [[0.4, 0.6], [0.7, 0.2]];
        let mu = Tensor::from_vec(vec![0.4f32, 0.6, 0.7, 0.2], (2, 2), &Device::Cpu).unwrap();
        let img = m.predict(&mu).unwrap();
        assert_eq!(img.dims(), &[2, 3, 8, 8]);
        let flat = img.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        // Beliefs pass through f32, so compare with the f32-rounded belief.
        let mu32 = |p: [f64; 2]| [p[0] as f32 as f64, p[1] as f32 as f64];
        for (k, &p) in mus.iter().enumerate() {
            for (i, v) in m.image(mu32(p)).iter().enumerate() {
                assert!((flat[k * 192 + i] as f64 - v).abs() < 1e-6);
            }
        }
        // vjp == J^T e with the full Jacobian.
        let e_data: Vec<f32> = (0..2 * 192)
            .map(|i| ((i * 37 % 101) as f32 / 101.0) - 0.5)
            .collect();
        let e = Tensor::from_vec(e_data.clone(), (2, 3, 8, 8), &Device::Cpu).unwrap();
        let v = m.vjp(&mu, &e).unwrap().to_vec2::<f32>().unwrap();
        let (pred, jac) = m.jacobian(&mu).unwrap();
        assert_eq!(pred.dims(), &[2, 3, 8, 8]);
        assert_eq!(jac.dims(), &[2, 192, 2]);
        for (k, &p) in mus.iter().enumerate() {
            let rows = m.jacobian_rows(mu32(p));
            let mut want = [0.0f64; 2];
            for (j, ev) in rows.iter().zip(&e_data[k * 192..(k + 1) * 192]) {
                want[0] += j[0] * *ev as f64;
                want[1] += j[1] * *ev as f64;
            }
            assert!((v[k][0] as f64 - want[0]).abs() < 1e-5 * want[0].abs().max(1.0));
            assert!((v[k][1] as f64 - want[1]).abs() < 1e-5 * want[1].abs().max(1.0));
        }
        assert!(m.vjp(&mu, &e.narrow(0, 0, 1).unwrap()).is_err());
    }

    #[test]
    fn channel_classifier_picks_the_brightest_channel() {
        let c = ChannelClassifier::new(2, 10.0).unwrap();
        let red = GaussianBlobModel::coloured([3, 6, 6], 0.3, 0).unwrap();
        let green = GaussianBlobModel::coloured([3, 6, 6], 0.3, 1).unwrap();
        let mu = Tensor::from_vec(vec![0.5f32, 0.5], (1, 2), &Device::Cpu).unwrap();
        for (model, want) in [(&red, 0usize), (&green, 1)] {
            let logits = c
                .logits(&model.predict(&mu).unwrap())
                .unwrap()
                .to_vec2::<f32>()
                .unwrap();
            let got = if logits[0][1] > logits[0][0] { 1 } else { 0 };
            assert_eq!(got, want);
        }
        assert!(
            ChannelClassifier::new(4, 1.0)
                .unwrap()
                .logits(&red.predict(&mu).unwrap())
                .is_err()
        );
        assert!(GaussianBlobModel::coloured([3, 6, 6], 0.3, 3).is_none());
        assert!(GaussianBlobModel::new([3, 6, 6], 0.0, vec![0.0; 3], vec![0.0; 3]).is_none());
    }
}
