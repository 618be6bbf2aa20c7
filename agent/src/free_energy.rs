//! Free energy under the Laplace approximation and the thesis' gradient
//! update rules (eqs. 3-7), batched over `K` belief hypotheses.
//!
//! # The free energy we compute
//!
//! With a Gaussian likelihood `p(o | mu) = N(o; g(mu), Sigma_o I)` over the
//! `N = C * H * W` pixels, a Gaussian attractor (the goal image, thesis
//! eq. 5) `N(o_goal; g(mu), (Sigma_mu / beta) I)` acting as the prior (no
//! goal: a flat prior), and the Laplace approximation (thesis ref. \[7\]:
//! `q(x)` Gaussian around the mode `mu`), the variational free energy of
//! eq. 2 is `F = -ln p(o, mu) + 1/2 ln |H| + const`, with `H` the curvature
//! at `mu`. As in the thesis and PixelAI, the `mu`-dependence of the
//! curvature term is ignored (it is dropped with the constants), leaving
//!
//! ```text
//! F(mu) = 1/2 e_o^T e_o / Sigma_o               (sensory term)
//!       + 1/2 beta e_g^T e_g / Sigma_mu         (goal term, active inference only)
//!       + 1/2 N ln(2 pi Sigma_o)                (log normaliser of the likelihood)
//!       + 1/2 N ln(2 pi Sigma_mu / beta)        (of the attractor; only with a goal, beta > 0)
//! e_o = o - g(mu),  e_g = o_goal - g(mu)
//! ```
//!
//! Its negative gradient is exactly the thesis' belief dynamics:
//! `-dF/dmu = J^T e_o / Sigma_o + beta J^T e_g / Sigma_mu` (eq. 5; eq. 3
//! without a goal), with `J = dg/dmu`. The action enters `F` through the
//! observation `o(a)`; approximating `do/da` by `J` (as the original code
//! did) gives `-dF/da = -J^T e_o / Sigma_o` (eq. 6). Both are integrated
//! by an Euler step (eqs. 4 and 7). Sigmas are variances, used as
//! `1 / Sigma` (docs/thesis.md, 'Inference loop').
//!
//! The log normalisers do not depend on `mu` and dwarf the error terms for
//! 80x80x3 images (about 1e5 against 1e-2), so [`FreeEnergy`] reports every
//! term separately as well as the total.
//!
//! # Pose dimension
//! Every function is generic over the pose dimension `D` (2: `(x, y)`, 3:
//! with the heading; [`crate::pose`]). The model takes the encoded pose
//! `u = encode(mu)` and gives its derivatives with respect to the pose,
//! `J = dg/dmu = (dg/du) (du/dmu)` ([`GenerativeModel`]: the decoder pushes
//! the encoding's tangents through itself); for `D = 2` the encoding is the
//! identity.

use aifnav_nn::models::GenerativeModel;
use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::pose::PoseSpace;
use crate::pose::linalg::{self, Mat};

/// The scalars of the update rules (thesis appendix A).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FreeEnergyParams {
    /// Sensory variance `Sigma_o` (eqs. 3, 5, 6).
    pub sigma_o: f64,
    /// Attractor variance `Sigma_mu` (eq. 5).
    pub sigma_mu: f64,
    /// Attractor weight `beta` (eq. 5).
    pub beta: f64,
    /// Euler step `Delta_t` (eqs. 4, 7).
    pub dt: f64,
}

impl Default for FreeEnergyParams {
    /// The thesis appendix: `Sigma_o = 5000, Sigma_mu = 1000, beta = 1, dt = 0.02`.
    fn default() -> Self {
        Self {
            sigma_o: 5000.0,
            sigma_mu: 1000.0,
            beta: 1.0,
            dt: 0.02,
        }
    }
}

impl FreeEnergyParams {
    /// Checks that the variances and `dt` are finite and `> 0` and `beta` is
    /// finite and `>= 0`.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("sigma_o", self.sigma_o),
            ("sigma_mu", self.sigma_mu),
            ("dt", self.dt),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(AgentError::Invalid(format!(
                    "{name} must be finite and > 0, got {v}"
                )));
            }
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return Err(AgentError::Invalid(format!(
                "beta must be finite and >= 0, got {}",
                self.beta
            )));
        }
        Ok(())
    }
}

/// The terms of the free energy of one hypothesis (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FreeEnergy {
    /// `1/2 e_o^T e_o / Sigma_o`.
    pub sensory: f64,
    /// `1/2 beta e_g^T e_g / Sigma_mu`; 0 without a goal.
    pub goal: f64,
    /// The `mu`-independent log normalisers.
    pub log_normaliser: f64,
    /// `sensory + goal + log_normaliser`.
    pub total: f64,
}

impl FreeEnergy {
    /// The free energy from the squared error norms `|e_o|^2` and (with a
    /// goal) `|e_g|^2` over `n` pixels.
    pub fn from_squared_errors(
        sq_o: f64,
        sq_g: Option<f64>,
        n: usize,
        p: &FreeEnergyParams,
    ) -> Self {
        let tau = std::f64::consts::TAU;
        let n = n as f64;
        let sensory = 0.5 * sq_o / p.sigma_o;
        let mut log_normaliser = 0.5 * n * (tau * p.sigma_o).ln();
        let goal = match sq_g {
            Some(sq) if p.beta > 0.0 => {
                log_normaliser += 0.5 * n * (tau * p.sigma_mu / p.beta).ln();
                0.5 * p.beta * sq / p.sigma_mu
            }
            _ => 0.0,
        };
        Self {
            sensory,
            goal,
            log_normaliser,
            total: sensory + goal + log_normaliser,
        }
    }

    /// The `mu`-dependent part, `sensory + goal`.
    pub fn energy(&self) -> f64 {
        self.sensory + self.goal
    }
}

/// Everything one evaluation of the generative model at `K` beliefs of `D`
/// coordinates yields.
#[derive(Debug, Clone)]
pub struct Evaluation<const D: usize = 2> {
    /// `g(mu)`, `(K, C, H, W)`.
    pub prediction: Tensor,
    /// `J^T e_o` per hypothesis (summed over all pixels), `J = dg/dmu`.
    pub jt_sensory: Vec<[f64; D]>,
    /// `J^T e_g` per hypothesis, with a goal.
    pub jt_goal: Option<Vec<[f64; D]>>,
    /// Free energy per hypothesis.
    pub free_energy: Vec<FreeEnergy>,
    /// Mean squared sensory error `|e_o|^2 / N` per hypothesis.
    pub mse: Vec<f64>,
    /// Mean squared goal error `|e_g|^2 / N` per hypothesis, with a goal.
    pub goal_mse: Option<Vec<f64>>,
}

/// The `(K, input_width)` f32 tensor of the encoded beliefs the
/// [`GenerativeModel`] takes ([`PoseSpace::encode`]; `(K, 2)`, the beliefs
/// as they are, for `D = 2`).
pub fn belief_tensor<const D: usize>(mu: &[[f64; D]]) -> Result<Tensor> {
    let data: Vec<f32> = mu
        .iter()
        .flat_map(PoseSpace::<D>::encode)
        .map(|v| v as f32)
        .collect();
    Ok(Tensor::from_vec(
        data,
        (mu.len(), PoseSpace::<D>::input_width()),
        &Device::Cpu,
    )?)
}

/// The rows of a `(R, D)` product `J^T e` (the model's derivatives are
/// with respect to the pose, [`GenerativeModel`]) as pose gradients.
fn pose_rows<const D: usize>(t: &Tensor) -> Result<Vec<[f64; D]>> {
    if t.dims().len() != 2 || t.dim(1)? != D {
        return Err(AgentError::Invalid(format!(
            "model vjp returned {:?}, expected (rows, {D}) for {D}-coordinate poses",
            t.dims()
        )));
    }
    let rows = t.to_dtype(DType::F64)?.to_vec2::<f64>()?;
    Ok(rows
        .iter()
        .map(|row| std::array::from_fn(|d| row[d]))
        .collect())
}

/// Row-wise `|e|^2` in f64 of a `(K, ...)` tensor.
fn squared_norms(e: &Tensor) -> Result<Vec<f64>> {
    Ok(e.to_dtype(DType::F64)?
        .sqr()?
        .flatten_from(1)?
        .sum(1)?
        .to_vec1::<f64>()?)
}

/// Checks that an image batch has `1` or `k` rows of `shape`.
pub(crate) fn check_images(what: &str, t: &Tensor, k: usize, shape: [usize; 3]) -> Result<()> {
    let d = t.dims();
    if d.len() != 4 || d[1..] != shape || (d[0] != 1 && d[0] != k) {
        return Err(AgentError::Invalid(format!(
            "{what} must be (1 or {k}, {}, {}, {}), got {d:?}",
            shape[0], shape[1], shape[2]
        )));
    }
    Ok(())
}

/// `g(mu_t)` for `k` encoded beliefs, checked to be `(k, C, H, W)` of the
/// model's image shape.
fn checked_prediction(model: &dyn GenerativeModel, mu_t: &Tensor, k: usize) -> Result<Tensor> {
    let shape = model.image_shape();
    let prediction = model.predict(mu_t)?;
    let pd = prediction.dims();
    if pd.len() != 4 || pd[0] != k || pd[1..] != shape {
        return Err(AgentError::Invalid(format!(
            "model predicted {pd:?} for {k} beliefs, expected ({k}, {}, {}, {})",
            shape[0], shape[1], shape[2]
        )));
    }
    Ok(prediction)
}

/// Evaluates `g` at the beliefs `mu` (normalised, one row per hypothesis)
/// against the observation `obs` and optional goal image: the prediction,
/// errors, `J^T e` products (with respect to the pose) and free energies.
///
/// `obs` and `goal` are f32 `(1, C, H, W)` (shared by all hypotheses) or
/// `(K, C, H, W)` (one per hypothesis, e.g. independent runs batched
/// together). With a goal, the two products are one model call on a `2K`
/// batch.
pub fn evaluate<const D: usize>(
    model: &dyn GenerativeModel,
    mu: &[[f64; D]],
    obs: &Tensor,
    goal: Option<&Tensor>,
    params: &FreeEnergyParams,
) -> Result<Evaluation<D>> {
    let k = mu.len();
    if k == 0 {
        return Err(AgentError::Invalid("no belief hypotheses".into()));
    }
    let shape = model.image_shape();
    let n: usize = shape.iter().product();
    check_images("observation", obs, k, shape)?;
    if let Some(g) = goal {
        check_images("goal", g, k, shape)?;
    }
    let mu_t = belief_tensor(mu)?;
    let prediction = checked_prediction(model, &mu_t, k)?;
    let prediction_f32 = prediction.to_dtype(DType::F32)?;
    let e_o = obs.to_dtype(DType::F32)?.broadcast_sub(&prediction_f32)?;
    let sq_o = squared_norms(&e_o)?;
    let (jt_sensory, jt_goal, sq_g) = match goal {
        None => (pose_rows(&model.vjp(&mu_t, &e_o)?)?, None, None),
        Some(g) => {
            let e_g = g.to_dtype(DType::F32)?.broadcast_sub(&prediction_f32)?;
            let sq_g = squared_norms(&e_g)?;
            // vjp is linear in e and per-row: one 2K call gives J^T e_o and J^T e_g.
            let both = model.vjp(
                &Tensor::cat(&[&mu_t, &mu_t], 0)?,
                &Tensor::cat(&[&e_o, &e_g], 0)?,
            )?;
            let rows = pose_rows(&both)?;
            (rows[..k].to_vec(), Some(rows[k..].to_vec()), Some(sq_g))
        }
    };
    if jt_sensory.len() != k || jt_goal.as_ref().is_some_and(|g| g.len() != k) {
        return Err(AgentError::Invalid(
            "model vjp returned the wrong number of rows".into(),
        ));
    }
    let free_energy = (0..k)
        .map(|i| FreeEnergy::from_squared_errors(sq_o[i], sq_g.as_ref().map(|s| s[i]), n, params))
        .collect();
    Ok(Evaluation {
        prediction,
        jt_sensory,
        jt_goal,
        free_energy,
        mse: sq_o.iter().map(|s| s / n as f64).collect(),
        goal_mse: sq_g.map(|s| s.iter().map(|v| v / n as f64).collect()),
    })
}

/// The image MSE `|o - g(mu)|^2 / N` of every belief of `mu` against the
/// one observation `obs` (`(1, C, H, W)` f32): one forward call of `model`
/// on the batch, no derivatives.
pub fn image_mse<const D: usize>(
    model: &dyn GenerativeModel,
    mu: &[[f64; D]],
    obs: &Tensor,
) -> Result<Vec<f64>> {
    let k = mu.len();
    if k == 0 {
        return Err(AgentError::Invalid("no belief hypotheses".into()));
    }
    let shape = model.image_shape();
    check_images("observation", obs, 1, shape)?;
    let prediction = predict_images(model, mu)?;
    let e = obs
        .to_dtype(DType::F32)?
        .broadcast_sub(&prediction.to_dtype(DType::F32)?)?;
    let n: usize = shape.iter().product();
    Ok(squared_norms(&e)?.iter().map(|s| s / n as f64).collect())
}

/// `g(mu)` of every belief of `mu` (normalised), `(K, C, H, W)`: one
/// forward call of `model` on the batch, its shape checked.
pub fn predict_images<const D: usize>(
    model: &dyn GenerativeModel,
    mu: &[[f64; D]],
) -> Result<Tensor> {
    checked_prediction(model, &belief_tensor(mu)?, mu.len())
}

/// The belief rate `mu_dot = J^T e_o / Sigma_o + beta J^T e_g / Sigma_mu`
/// (eq. 5; eq. 3 when the evaluation had no goal): `-dF/dmu`.
pub fn belief_rate<const D: usize>(eval: &Evaluation<D>, p: &FreeEnergyParams) -> Vec<[f64; D]> {
    let mut rate: Vec<[f64; D]> = eval
        .jt_sensory
        .iter()
        .map(|j| j.map(|v| v / p.sigma_o))
        .collect();
    if let Some(goal) = &eval.jt_goal {
        let w = p.beta / p.sigma_mu;
        for (r, j) in rate.iter_mut().zip(goal) {
            for (rd, jd) in r.iter_mut().zip(j) {
                *rd += w * jd;
            }
        }
    }
    rate
}

/// The action rate `a_dot = -J^T e_o / Sigma_o` (eq. 6): `-dF/da` with
/// `do/da` approximated by the decoder Jacobian `J`.
pub fn action_rate<const D: usize>(eval: &Evaluation<D>, p: &FreeEnergyParams) -> Vec<[f64; D]> {
    eval.jt_sensory
        .iter()
        .map(|j| j.map(|v| -v / p.sigma_o))
        .collect()
}

/// One Euler step `x + dt * rate` (eqs. 4 and 7), per coordinate (a heading
/// is not wrapped here; [`perceptual_step`] wraps its beliefs).
pub fn euler<const D: usize>(x: [f64; D], rate: [f64; D], dt: f64) -> [f64; D] {
    std::array::from_fn(|i| x[i] + dt * rate[i])
}

/// One perceptual-inference step (eqs. 3-4) for every hypothesis:
/// `mu + dt * J^T (o - g(mu)) / Sigma_o` (a heading wrapped into
/// `[-pi, pi)`), with the evaluation it used. Non-finite results are
/// returned as they are; callers guard them.
pub fn perceptual_step<const D: usize>(
    model: &dyn GenerativeModel,
    mu: &[[f64; D]],
    obs: &Tensor,
    params: &FreeEnergyParams,
) -> Result<(Vec<[f64; D]>, Evaluation<D>)> {
    let eval = evaluate(model, mu, obs, None, params)?;
    let next = mu
        .iter()
        .zip(belief_rate(&eval, params))
        .map(|(&m, r)| PoseSpace::<D>::wrap(euler(m, r, params.dt)))
        .collect();
    Ok((next, eval))
}

/// The Gauss-Newton curvature of `F` (the Hessian `H` of the Laplace
/// approximation without second derivatives of `g`) at every belief:
/// `H = J^T J (1 / Sigma_o + [with a goal] beta / Sigma_mu)`, a symmetric
/// `D x D` matrix per hypothesis from the full pose Jacobian `J = dg/dmu`
/// (the model's own, through the encoding for the heading). For a `g` linear
/// in the pose this is the exact Hessian; its inverse is the Laplace
/// posterior covariance under this noise model.
pub fn gauss_newton_curvature<const D: usize>(
    model: &dyn GenerativeModel,
    mu: &[[f64; D]],
    with_goal: bool,
    params: &FreeEnergyParams,
) -> Result<Vec<Mat<D>>> {
    let k = mu.len();
    let n: usize = model.image_shape().iter().product();
    let (_, jac) = model.jacobian(&belief_tensor(mu)?)?;
    if jac.dims() != [k, n, D] {
        return Err(AgentError::Invalid(format!(
            "model Jacobian is {:?}, expected ({k}, {n}, {D})",
            jac.dims()
        )));
    }
    // J^T J per hypothesis in f64: (K, D, N) x (K, N, D).
    let jac = jac.to_dtype(DType::F64)?;
    let jtj = jac.transpose(1, 2)?.contiguous()?.matmul(&jac)?;
    let w = 1.0 / params.sigma_o
        + if with_goal {
            params.beta / params.sigma_mu
        } else {
            0.0
        };
    Ok(jtj
        .to_vec3::<f64>()?
        .into_iter()
        .map(|m| std::array::from_fn(|a| std::array::from_fn(|b| w * m[a][b])))
        .collect())
}

/// `true` when every component is finite.
pub fn is_finite<const D: usize>(v: [f64; D]) -> bool {
    linalg::is_finite(&v)
}

/// `true` when both components of a 2-D pose are finite ([`is_finite`]).
pub fn is_finite2(v: [f64; 2]) -> bool {
    is_finite(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aifnav_testkit::analytic::{GaussianBlobModel, LinearImageModel};

    const SHAPE: [usize; 3] = [3, 6, 5];
    const N: usize = 90;

    fn image_tensor(v: &[f64]) -> Tensor {
        let data: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        Tensor::from_vec(data, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap()
    }

    /// The beliefs as the model sees them (rounded to f32).
    fn f32_round(p: [f64; 2]) -> [f64; 2] {
        [p[0] as f32 as f64, p[1] as f32 as f64]
    }

    fn params() -> FreeEnergyParams {
        FreeEnergyParams {
            sigma_o: 2.0,
            sigma_mu: 3.0,
            beta: 0.5,
            dt: 0.1,
        }
    }

    /// |x - y| within `rel` of the larger magnitude (at least 1).
    fn close(x: f64, y: f64, rel: f64) -> bool {
        (x - y).abs() <= rel * x.abs().max(y.abs()).max(1.0)
    }

    #[test]
    fn one_step_equals_the_hand_computed_update() {
        let m = LinearImageModel::random(SHAPE, 3);
        let p = params();
        let mu0 = [0.3, 0.55];
        let o = m.image([0.6, 0.4]);
        let og = m.image([0.8, 0.9]);
        let (obs, goal) = (image_tensor(&o), image_tensor(&og));
        // Hand computation in f64 from the observation as the code sees it
        // (f32-rounded): J^T e over all pixels, eqs. 3-7.
        let o32: Vec<f64> = o.iter().map(|&v| v as f32 as f64).collect();
        let og32: Vec<f64> = og.iter().map(|&v| v as f32 as f64).collect();
        let g = m.image(f32_round(mu0));
        let (mut jo, mut jg, mut sq_o, mut sq_g) = ([0.0; 2], [0.0; 2], 0.0, 0.0);
        for i in 0..N {
            let w = m.jacobian_rows()[i];
            let (eo, eg) = (o32[i] - g[i], og32[i] - g[i]);
            jo = [jo[0] + w[0] * eo, jo[1] + w[1] * eo];
            jg = [jg[0] + w[0] * eg, jg[1] + w[1] * eg];
            sq_o += eo * eo;
            sq_g += eg * eg;
        }
        // Eqs. 3-4.
        let (next, eval) = perceptual_step(&m, &[mu0], &obs, &p).unwrap();
        for d in 0..2 {
            let want = mu0[d] + p.dt * jo[d] / p.sigma_o;
            assert!(close(next[0][d], want, 1e-6), "{} vs {want}", next[0][d]);
        }
        assert!(close(eval.mse[0], sq_o / N as f64, 1e-5));
        assert!(eval.jt_goal.is_none() && eval.free_energy[0].goal == 0.0);
        // Eqs. 5-7.
        let eval = evaluate(&m, &[mu0], &obs, Some(&goal), &p).unwrap();
        let mu_dot = belief_rate(&eval, &p)[0];
        let a_dot = action_rate(&eval, &p)[0];
        for d in 0..2 {
            let want_mu = jo[d] / p.sigma_o + p.beta * jg[d] / p.sigma_mu;
            assert!(
                close(mu_dot[d], want_mu, 1e-5),
                "{} vs {want_mu}",
                mu_dot[d]
            );
            assert!(close(a_dot[d], -jo[d] / p.sigma_o, 1e-5));
        }
        let f = eval.free_energy[0];
        let tau = std::f64::consts::TAU;
        let n = N as f64;
        assert!(close(f.sensory, 0.5 * sq_o / p.sigma_o, 1e-5));
        assert!(close(f.goal, 0.5 * p.beta * sq_g / p.sigma_mu, 1e-5));
        let log_z = 0.5 * n * (tau * p.sigma_o).ln() + 0.5 * n * (tau * p.sigma_mu / p.beta).ln();
        assert!(close(f.log_normaliser, log_z, 1e-12));
        assert_eq!(f.total, f.sensory + f.goal + f.log_normaliser);
        assert_eq!(euler([1.0, 2.0], [3.0, -4.0], 0.5), [2.5, 0.0]);
    }

    #[test]
    fn belief_rate_is_the_negative_free_energy_gradient() {
        // Finite differences of F (computed in f64 from the exact blob) against
        // the rate the code computes.
        let m =
            GaussianBlobModel::new(SHAPE, 0.3, vec![0.6, 0.2, -0.4], vec![0.2, 0.3, 0.5]).unwrap();
        let p = params();
        let mu0 = [0.4375, 0.5625]; // exact in f32
        let o = m.image([0.5, 0.5]);
        let og = m.image([0.7, 0.3]);
        let o32: Vec<f64> = o.iter().map(|&v| v as f32 as f64).collect();
        let og32: Vec<f64> = og.iter().map(|&v| v as f32 as f64).collect();
        let f = |mu: [f64; 2]| {
            let g = m.image(mu);
            let sq = |t: &[f64]| {
                t.iter()
                    .zip(&g)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
            };
            FreeEnergy::from_squared_errors(sq(&o32), Some(sq(&og32)), N, &p).energy()
        };
        let h = 1e-5;
        let grad = [
            (f([mu0[0] + h, mu0[1]]) - f([mu0[0] - h, mu0[1]])) / (2.0 * h),
            (f([mu0[0], mu0[1] + h]) - f([mu0[0], mu0[1] - h])) / (2.0 * h),
        ];
        let eval = evaluate(&m, &[mu0], &image_tensor(&o), Some(&image_tensor(&og)), &p).unwrap();
        let rate = belief_rate(&eval, &p)[0];
        let scale = grad[0].abs().max(grad[1].abs());
        for d in 0..2 {
            // f32 predictions inside `evaluate`: ~1e-6 relative to the gradient scale.
            assert!(
                (rate[d] + grad[d]).abs() < 1e-5 * scale,
                "{rate:?} vs -{grad:?}"
            );
        }
        assert!(
            scale > 1e-3,
            "the test point must have a non-trivial gradient"
        );
    }

    #[test]
    fn batched_hypotheses_equal_single_runs() {
        let m =
            GaussianBlobModel::new(SHAPE, 0.25, vec![0.9, 0.0, 0.5], vec![0.1, 0.1, 0.1]).unwrap();
        let p = params();
        let obs = image_tensor(&m.image([0.5, 0.45]));
        let goal = image_tensor(&m.image([0.2, 0.8]));
        let mus = [[0.3, 0.3], [0.6, 0.5], [0.55, 0.7], [0.1, 0.9]];
        let batch = evaluate(&m, &mus, &obs, Some(&goal), &p).unwrap();
        for (k, &mu) in mus.iter().enumerate() {
            let single = evaluate(&m, &[mu], &obs, Some(&goal), &p).unwrap();
            assert_eq!(batch.jt_sensory[k], single.jt_sensory[0]);
            assert_eq!(
                batch.jt_goal.as_ref().unwrap()[k],
                single.jt_goal.as_ref().unwrap()[0]
            );
            assert_eq!(batch.free_energy[k], single.free_energy[0]);
            assert_eq!(batch.mse[k], single.mse[0]);
        }
        // Many 20-step runs batched give the same trajectories as run alone.
        let mut batched = mus.to_vec();
        let mut alone = mus.to_vec();
        for _ in 0..20 {
            batched = perceptual_step(&m, &batched, &obs, &p).unwrap().0;
            for a in alone.iter_mut() {
                *a = perceptual_step(&m, &[*a], &obs, &p).unwrap().0[0];
            }
        }
        assert_eq!(batched, alone);
        // One observation per hypothesis (independent runs in one batch).
        let per_row = Tensor::cat(&[&obs, &goal, &obs, &goal], 0).unwrap();
        let rows = evaluate(&m, &mus, &per_row, None, &p).unwrap();
        let second = evaluate(&m, &mus[1..2], &goal, None, &p).unwrap();
        assert_eq!(rows.jt_sensory[1], second.jt_sensory[0]);
    }

    #[test]
    fn perception_converges_to_the_true_belief() {
        // Linear model: F is quadratic, gradient descent converges to the
        // least-squares optimum (here the truth).
        let m = LinearImageModel::random(SHAPE, 11);
        let truth = [0.62, 0.27];
        let obs = image_tensor(&m.image(truth));
        let target = m.least_squares(&m.image(truth)).unwrap();
        let p = FreeEnergyParams {
            sigma_o: 1.0,
            dt: 0.05,
            ..params()
        };
        let mut mu = vec![[0.1, 0.9]];
        for _ in 0..400 {
            mu = perceptual_step(&m, &mu, &obs, &p).unwrap().0;
        }
        // Limited by the f32 observation and prediction (~1e-7).
        assert!(
            (mu[0][0] - target[0]).abs() < 1e-4 && (mu[0][1] - target[1]).abs() < 1e-4,
            "{mu:?}"
        );
        // Blob: a non-linear model with a basin around the true centre.
        let blob =
            GaussianBlobModel::new(SHAPE, 0.3, vec![0.8, 0.5, 0.3], vec![0.1, 0.1, 0.1]).unwrap();
        let truth = [0.45, 0.6];
        let obs = image_tensor(&blob.image(truth));
        let mut mu = vec![[0.25, 0.35], [0.7, 0.8]];
        for _ in 0..400 {
            mu = perceptual_step(&blob, &mu, &obs, &p).unwrap().0;
        }
        for m in mu {
            assert!((m[0] - truth[0]).hypot(m[1] - truth[1]) < 1e-3, "{m:?}");
        }
    }

    #[test]
    fn gauss_newton_curvature_is_the_exact_hessian_of_a_linear_model() {
        let m = LinearImageModel::random(SHAPE, 5);
        let p = params();
        let w = m.jacobian_rows();
        let mut jtj = [[0.0; 2]; 2];
        for r in w {
            for a in 0..2 {
                for b in 0..2 {
                    jtj[a][b] += r[a] * r[b];
                }
            }
        }
        let mus = [[0.2, 0.3], [0.9, 0.1]];
        let perception = gauss_newton_curvature(&m, &mus, false, &p).unwrap();
        let active = gauss_newton_curvature(&m, &mus, true, &p).unwrap();
        let wg = 1.0 / p.sigma_o + p.beta / p.sigma_mu;
        for k in 0..2 {
            for a in 0..2 {
                for b in 0..2 {
                    // Weights pass through f32: 1e-6 relative.
                    assert!(close(perception[k][a][b], jtj[a][b] / p.sigma_o, 1e-6));
                    assert!(close(active[k][a][b], jtj[a][b] * wg, 1e-6));
                }
            }
        }
        // It is the curvature of F: finite differences of the rate.
        let obs = image_tensor(&m.image([0.5, 0.5]));
        let h = 1.0 / 64.0; // exact in f32
        let rate = |mu: [f64; 2]| belief_rate(&evaluate(&m, &[mu], &obs, None, &p).unwrap(), &p)[0];
        let (r0, rx) = (rate([0.25, 0.25]), rate([0.25 + h, 0.25]));
        assert!(close(-(rx[0] - r0[0]) / h, perception[0][0][0], 1e-4));
        assert!(close(-(rx[1] - r0[1]) / h, perception[0][1][0], 1e-4));
    }

    #[test]
    fn invalid_params_and_shapes_are_errors() {
        let ok = params();
        assert!(ok.validate().is_ok() && FreeEnergyParams::default().validate().is_ok());
        for bad in [
            FreeEnergyParams { sigma_o: 0.0, ..ok },
            FreeEnergyParams {
                sigma_mu: -1.0,
                ..ok
            },
            FreeEnergyParams { dt: f64::NAN, ..ok },
            FreeEnergyParams {
                sigma_o: f64::INFINITY,
                ..ok
            },
            FreeEnergyParams { beta: -0.1, ..ok },
        ] {
            assert!(
                matches!(bad.validate(), Err(AgentError::Invalid(_))),
                "{bad:?}"
            );
        }
        let m = LinearImageModel::random(SHAPE, 1);
        let obs = image_tensor(&m.image([0.5, 0.5]));
        assert!(evaluate::<2>(&m, &[], &obs, None, &ok).is_err());
        let wrong = Tensor::zeros((1, 3, 5, 6), DType::F32, &Device::Cpu).unwrap();
        assert!(evaluate(&m, &[[0.5, 0.5]], &wrong, None, &ok).is_err());
        let two = Tensor::cat(&[&obs, &obs], 0).unwrap();
        assert!(evaluate(&m, &[[0.5, 0.5]; 3], &two, None, &ok).is_err());
    }

    #[test]
    fn three_dof_rate_and_curvature_follow_the_chain_rule() {
        use crate::pose::test_model::LinearInputModel;
        use std::f64::consts::PI;
        let m = LinearInputModel::random(SHAPE, 9);
        let p = params();
        let mu0: [f64; 3] = [0.4375, 0.5625, 2.9]; // x, y exact in f32
        let o = m.image([0.5, 0.5, -3.0]);
        let og = m.image([0.7, 0.3, 1.0]);
        let o32: Vec<f64> = o.iter().map(|&v| v as f32 as f64).collect();
        let og32: Vec<f64> = og.iter().map(|&v| v as f32 as f64).collect();
        let f = |mu: [f64; 3]| {
            let g = m.image(mu);
            let sq = |t: &[f64]| {
                t.iter()
                    .zip(&g)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
            };
            FreeEnergy::from_squared_errors(sq(&o32), Some(sq(&og32)), N, &p).energy()
        };
        let h = 1e-5;
        let grad: [f64; 3] = std::array::from_fn(|d| {
            let (mut a, mut b) = (mu0, mu0);
            a[d] += h;
            b[d] -= h;
            (f(a) - f(b)) / (2.0 * h)
        });
        let (obs, goal) = (
            m.image_tensor([0.5, 0.5, -3.0]),
            m.image_tensor([0.7, 0.3, 1.0]),
        );
        let eval = evaluate(&m, &[mu0], &obs, Some(&goal), &p).unwrap();
        let rate = belief_rate(&eval, &p)[0];
        let scale = grad.iter().fold(0.0f64, |s, g| s.max(g.abs()));
        assert!(scale > 1e-3);
        for d in 0..3 {
            // The f32 input (cos h, sin h rounded) and predictions: ~1e-6.
            assert!(
                (rate[d] + grad[d]).abs() < 1e-5 * scale,
                "{rate:?} vs -{grad:?}"
            );
        }
        // The curvature is J^T J / Sigma_o with the model's pose Jacobian
        // J = W E(h), by hand in f64.
        let curv = gauss_newton_curvature(&m, &[mu0], false, &p).unwrap()[0];
        let mut want = [[0.0; 3]; 3];
        let jac = m.jacobian(&belief_tensor(&[mu0]).unwrap()).unwrap().1;
        assert_eq!(jac.dims(), [1, SHAPE.iter().product::<usize>(), 3]);
        let rows = jac.squeeze(0).unwrap().to_vec2::<f32>().unwrap();
        for r in &rows {
            let j: Vec<f64> = r.iter().map(|&v| v as f64).collect();
            for a in 0..3 {
                for b in 0..3 {
                    want[a][b] += j[a] * j[b];
                }
            }
        }
        for a in 0..3 {
            for b in 0..3 {
                assert!(close(curv[a][b], want[a][b] / p.sigma_o, 1e-12), "{curv:?}");
            }
        }
        // A step keeps the heading wrapped; the input tensor is (K, 4).
        assert_eq!(belief_tensor(&[mu0, mu0]).unwrap().dims(), [2, 4]);
        let big = FreeEnergyParams { dt: 1e4, ..p };
        let (next, _) = perceptual_step(&m, &[[0.5, 0.5, PI - 1e-3]], &obs, &big).unwrap();
        assert!((-PI..PI).contains(&next[0][2]), "{next:?}");
        assert!(is_finite(next[0]) && !is_finite([0.0, f64::NAN, 0.0]));
        // A 2-input model cannot take 3-DoF beliefs.
        let m2 = LinearImageModel::random(SHAPE, 3);
        assert!(evaluate(&m2, &[mu0], &obs, None, &p).is_err());
        assert!(gauss_newton_curvature(&m2, &[mu0], false, &p).is_err());
    }
}
