//! Gauss-Newton / Levenberg-Marquardt steps on the sensory free energy,
//! batched over `K` hypotheses.
//!
//! The thesis descends `F(mu) = 1/2 |o - g(mu)|^2 / Sigma_o` (eq. 3) with a
//! fixed Euler step `mu += dt J^T e / Sigma_o` (eq. 4). Near the answer the
//! curvature of the fit is so high that `dt * lambda_max(J^T J) / Sigma_o > 2`
//! and the belief oscillates (docs/thesis.md, 'Method'); far away the same
//! `dt` crawls. Here the same gradient `J^T e` is preconditioned by the
//! Gauss-Newton Hessian `H = J^T J` (`D x D` for a pose of `D` coordinates)
//! with Levenberg-Marquardt damping:
//!
//! ```text
//! (H + lambda M) delta = J^T e,   M = diag(H)   (Marquardt scaling)
//! mu' = mu + delta                (accepted when F(mu') < F(mu))
//! ```
//!
//! `lambda` adapts per hypothesis by Nielsen's rule from the gain ratio
//! `rho = (F(mu) - F(mu')) / (L(0) - L(delta))` of the actual to the
//! quadratic model's reduction: accepted steps shrink it (towards
//! Gauss-Newton), rejected ones grow it (towards short, diagonally scaled
//! gradient steps). The step is independent of `Sigma_o` (it cancels), so
//! nothing needs tuning to the decoder's sharpness. A trust cap
//! ([`LmParams::max_step`]) bounds `|delta|`: a Gauss-Newton step is only
//! meaningful within about the blur width of the image edges, so LM is a
//! refiner and many starts are the global part (the agent's multi-hypothesis perception).
//!
//! # Cost
//! [`LmState`] caches the linearisation (`g`, `J^T e`, `J^T J`) at every
//! accepted belief. A step is one [`GenerativeModel::jacobian`] call on the
//! candidates (which is both the trial evaluation and, if accepted, the
//! next linearisation) of the hypotheses that still move (step at least
//! [`LmParams::min_step`]); a new observation costs one more call to
//! relinearise all `K`.
//!
//! # Pose dimension
//! Everything is generic over the pose dimension `D` ([`crate::pose`]):
//! `J = dg/dmu` is the model's pose Jacobian (the decoder takes its
//! tangents through the encoding, [`GenerativeModel`]), the position is projected into
//! [`LmParams::bounds`] and a heading is wrapped into `[-pi, pi)` instead.
//! Step lengths (the trust cap, [`LmParams::min_step`]) are Euclidean in the
//! normalised pose, a heading counting in radians. For `D = 2` the
//! arithmetic is the closed-form 2x2 one, operation for operation; other
//! sizes solve by Cholesky.

use aifnav_nn::models::GenerativeModel;
use candle_core::{DType, Tensor};
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::free_energy::{belief_tensor, check_images};
use crate::pose::linalg::{self, Mat};
use crate::pose::{PoseSpace, serde_arrays};

/// The Levenberg-Marquardt parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LmParams {
    /// Initial damping `lambda` (relative to `diag(H)`).
    pub lambda_init: f64,
    /// Lower clamp of `lambda`.
    pub lambda_min: f64,
    /// Upper clamp of `lambda`.
    pub lambda_max: f64,
    /// Largest step length `|delta|`, normalised units (1 = the area's side).
    pub max_step: f64,
    /// `[lo, hi]`: candidates are projected into this box on both position
    /// axes (`[0, 1]` = the area: the robot is known to be in it); a heading
    /// is wrapped into `[-pi, pi)` instead.
    pub bounds: [f64; 2],
    /// Steps shorter than this (normalised) are not tried: the hypothesis has
    /// converged (or its damping has grown at an optimum) and costs no
    /// decoder row this step.
    pub min_step: f64,
}

impl Default for LmParams {
    /// `lambda` from `1e-2` in `[1e-9, 1e9]`; steps of at most 0.05 (0.8 m on
    /// the thesis' 16 m area); beliefs kept in the area; steps under 1e-5
    /// (0.16 mm) skipped.
    fn default() -> Self {
        Self {
            lambda_init: 1e-2,
            lambda_min: 1e-9,
            lambda_max: 1e9,
            max_step: 0.05,
            bounds: [0.0, 1.0],
            min_step: 1e-5,
        }
    }
}

impl LmParams {
    /// Checks that every value is finite and `> 0` (`min_step >= 0`),
    /// `lambda_min <= lambda_init <= lambda_max` and the bounds finite with
    /// `lo < hi`.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("lambda_init", self.lambda_init),
            ("lambda_min", self.lambda_min),
            ("lambda_max", self.lambda_max),
            ("max_step", self.max_step),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(AgentError::Invalid(format!(
                    "lm.{name} must be finite and > 0, got {v}"
                )));
            }
        }
        if !(self.min_step.is_finite() && self.min_step >= 0.0) {
            return Err(AgentError::Invalid(format!(
                "lm.min_step must be finite and >= 0, got {}",
                self.min_step
            )));
        }
        let [lo, hi] = self.bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(AgentError::Invalid(format!(
                "lm.bounds must be finite with lo < hi, got [{lo}, {hi}]"
            )));
        }
        if !(self.lambda_min <= self.lambda_init && self.lambda_init <= self.lambda_max) {
            return Err(AgentError::Invalid(format!(
                "lm needs lambda_min <= lambda_init <= lambda_max, got {} {} {}",
                self.lambda_min, self.lambda_init, self.lambda_max
            )));
        }
        Ok(())
    }
}

/// The fit of one hypothesis (a pose of `D` coordinates) to an
/// observation, to first order in `mu`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Linearisation<const D: usize = 2> {
    /// `|o - g(mu)|^2` over all pixels.
    pub sq_error: f64,
    /// `J^T (o - g(mu))`, `-Sigma_o dF/dmu` (eq. 3).
    #[serde(with = "serde_arrays::vector")]
    pub jt_e: [f64; D],
    /// `J^T J`, the Gauss-Newton Hessian of `1/2 |o - g(mu)|^2`.
    #[serde(with = "serde_arrays::matrix")]
    pub jtj: Mat<D>,
}

impl<const D: usize> Linearisation<D> {
    /// `true` when every value is finite.
    pub fn is_finite(&self) -> bool {
        self.sq_error.is_finite()
            && self.jt_e.iter().all(|v| v.is_finite())
            && self.jtj.iter().flatten().all(|v| v.is_finite())
    }
}

/// The observation as host rows: `(rows, N)` f32 with `rows` 1 or `K`.
fn obs_rows(obs: &Tensor) -> Result<Vec<f32>> {
    Ok(obs.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
}

/// Linearises `g` at every belief against `obs` (`(1 or K, C, H, W)`): one
/// [`GenerativeModel::jacobian`] call on the `(K, input_width)` batch of
/// encoded beliefs, which gives the `(K, N, D)` pose Jacobian (through the
/// encoding for the heading). Also returns the `(1, C, H, W)`
/// prediction of each hypothesis.
pub fn linearise<const D: usize>(
    model: &dyn GenerativeModel,
    mu: &[[f64; D]],
    obs: &Tensor,
) -> Result<(Vec<Linearisation<D>>, Vec<Tensor>)> {
    let k = mu.len();
    if k == 0 {
        return Err(AgentError::Invalid("no belief hypotheses".into()));
    }
    let shape = model.image_shape();
    check_images("observation", obs, k, shape)?;
    let o = obs_rows(obs)?;
    linearise_rows(model, mu, &o, obs.dim(0)? == 1)
}

fn linearise_rows<const D: usize>(
    model: &dyn GenerativeModel,
    mu: &[[f64; D]],
    o: &[f32],
    shared: bool,
) -> Result<(Vec<Linearisation<D>>, Vec<Tensor>)> {
    let k = mu.len();
    let n: usize = model.image_shape().iter().product();
    let (pred, jac) = model.jacobian(&belief_tensor(mu)?)?;
    if pred.elem_count() != k * n || pred.dim(0)? != k || jac.dims() != [k, n, D] {
        return Err(AgentError::Invalid(format!(
            "model jacobian returned {:?} and {:?} for {k} beliefs of {n} pixels",
            pred.dims(),
            jac.dims()
        )));
    }
    let g = pred.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let j = jac.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let mut out = Vec::with_capacity(k);
    for h in 0..k {
        let orow = if shared {
            &o[..n]
        } else {
            &o[h * n..(h + 1) * n]
        };
        let grow = &g[h * n..(h + 1) * n];
        let jrow = &j[D * h * n..D * (h + 1) * n];
        // One sum per coordinate (and pair), each in pixel order.
        let (mut sq, mut jt_e, mut jtj) = (0.0f64, [0.0f64; D], [[0.0f64; D]; D]);
        for ((&ov, &gv), jp) in orow.iter().zip(grow).zip(jrow.chunks_exact(D)) {
            let e = ov as f64 - gv as f64;
            // The pixel's row of the pose Jacobian.
            let jd: [f64; D] = std::array::from_fn(|c| jp[c] as f64);
            sq += e * e;
            for a in 0..D {
                jt_e[a] += jd[a] * e;
                for b in a..D {
                    jtj[a][b] += jd[a] * jd[b];
                }
            }
        }
        // The lower triangle mirrors the upper.
        let jtj: Mat<D> = std::array::from_fn(|a| {
            std::array::from_fn(|b| if b < a { jtj[b][a] } else { jtj[a][b] })
        });
        out.push(Linearisation {
            sq_error: sq,
            jt_e,
            jtj,
        });
    }
    let preds = (0..k)
        .map(|h| pred.narrow(0, h, 1))
        .collect::<candle_core::Result<Vec<_>>>()?;
    Ok((out, preds))
}

/// LM from `start` (one belief per observation row of `obs`, or all
/// against one shared observation) for `steps` steps: the linearisation at
/// the starts and the final state. From the true poses this is the local
/// optimum of the decoder next to the truth, the one a successful global
/// search converges to (calibration and the bias floor use it).
pub fn refine<const D: usize>(
    model: &dyn GenerativeModel,
    start: &[[f64; D]],
    obs: &Tensor,
    params: &LmParams,
    steps: usize,
) -> Result<(Vec<Linearisation<D>>, LmState<D>)> {
    let mut lm = LmState::new(model, start, obs, params)?;
    let initial = lm.linearisations().to_vec();
    for _ in 0..steps {
        lm.step(model, params)?;
    }
    Ok((initial, lm))
}

/// Solves the damped system `(H + lambda M) delta = g` with `M = diag(H)`
/// (floored so a rank-deficient `H` stays solvable); zero when it is
/// singular or not finite. `D = 2` in closed form, larger by Cholesky.
pub fn damped_step<const D: usize>(jtj: Mat<D>, jt_e: [f64; D], lambda: f64) -> [f64; D] {
    let floor = 1e-12 * linalg::trace(&jtj).abs();
    if D != 2 {
        let mut a = jtj;
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = jtj[i][i] + lambda * jtj[i][i].max(floor);
        }
        return linalg::spd_solve(&a, &jt_e).unwrap_or([0.0; D]);
    }
    let (jtj, jt_e) = (as_2x2(&jtj), [jt_e[0], jt_e[1]]);
    let a = jtj[0][0] + lambda * jtj[0][0].max(floor);
    let d = jtj[1][1] + lambda * jtj[1][1].max(floor);
    let b = jtj[0][1];
    let det = a * d - b * b;
    if !(det.is_finite() && det > 0.0) {
        return [0.0; D];
    }
    let s = [
        (d * jt_e[0] - b * jt_e[1]) / det,
        (a * jt_e[1] - b * jt_e[0]) / det,
    ];
    if s[0].is_finite() && s[1].is_finite() {
        std::array::from_fn(|i| s[i])
    } else {
        [0.0; D]
    }
}

/// The `2 x 2` matrix a `D = 2` one is (for the closed forms).
fn as_2x2<const D: usize>(m: &Mat<D>) -> [[f64; 2]; 2] {
    [[m[0][0], m[0][1]], [m[1][0], m[1][1]]]
}

/// What one LM step did to one hypothesis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LmOutcome<const D: usize = 2> {
    /// The tried step `delta` (after the trust cap and the projection into
    /// the bounds), normalised.
    #[serde(with = "serde_arrays::vector")]
    pub step: [f64; D],
    /// `true` when the trial lowered `F` and became the new belief.
    pub accepted: bool,
    /// Gain ratio `rho` (actual / predicted reduction); NaN without a step.
    pub gain_ratio: f64,
    /// The damping after the step.
    pub lambda: f64,
}

/// `K` hypotheses (poses of `D` coordinates) under LM descent, with their
/// cached linearisations.
#[derive(Debug, Clone)]
pub struct LmState<const D: usize = 2> {
    mu: Vec<[f64; D]>,
    lin: Vec<Linearisation<D>>,
    predictions: Vec<Tensor>,
    lambda: Vec<f64>,
    nu: Vec<f64>,
    obs: Vec<f32>,
    shared: bool,
    rows: usize,
}

impl<const D: usize> LmState<D> {
    /// Starts LM at the beliefs `mu` against `obs` (`(1 or K, C, H, W)`):
    /// one Jacobian call.
    pub fn new(
        model: &dyn GenerativeModel,
        mu: &[[f64; D]],
        obs: &Tensor,
        params: &LmParams,
    ) -> Result<Self> {
        params.validate()?;
        let (lin, predictions) = linearise(model, mu, obs)?;
        Ok(Self {
            mu: mu.to_vec(),
            lin,
            predictions,
            lambda: vec![params.lambda_init; mu.len()],
            nu: vec![2.0; mu.len()],
            obs: obs_rows(obs)?,
            shared: obs.dim(0)? == 1,
            rows: mu.len(),
        })
    }

    /// Makes `obs` the observation: relinearises every hypothesis (one
    /// Jacobian call) unless it equals the current one. Returns whether it
    /// relinearised. Damping is kept (the fit's sharpness does not change
    /// with the robot's small moves).
    pub fn set_observation(&mut self, model: &dyn GenerativeModel, obs: &Tensor) -> Result<bool> {
        check_images("observation", obs, self.mu.len(), model.image_shape())?;
        let o = obs_rows(obs)?;
        let shared = obs.dim(0)? == 1;
        if shared == self.shared && o == self.obs {
            return Ok(false);
        }
        let (lin, predictions) = linearise_rows(model, &self.mu, &o, shared)?;
        self.rows += self.mu.len();
        self.lin = lin;
        self.predictions = predictions;
        self.obs = o;
        self.shared = shared;
        Ok(true)
    }

    /// Moves every hypothesis by `shift` (a motion prediction; a heading
    /// wrapped) and relinearises against `obs` (one Jacobian call).
    pub fn shift(
        &mut self,
        model: &dyn GenerativeModel,
        shift: [f64; D],
        obs: &Tensor,
    ) -> Result<()> {
        check_images("observation", obs, self.mu.len(), model.image_shape())?;
        let o = obs_rows(obs)?;
        let shared = obs.dim(0)? == 1;
        let mu: Vec<[f64; D]> = self
            .mu
            .iter()
            .map(|m| PoseSpace::<D>::translate(*m, shift))
            .collect();
        let (lin, predictions) = linearise_rows(model, &mu, &o, shared)?;
        self.rows += mu.len();
        self.mu = mu;
        self.lin = lin;
        self.predictions = predictions;
        self.obs = o;
        self.shared = shared;
        Ok(())
    }

    /// One LM step of every hypothesis (one Jacobian call on the `K`
    /// candidates); see the module docs.
    pub fn step(
        &mut self,
        model: &dyn GenerativeModel,
        params: &LmParams,
    ) -> Result<Vec<LmOutcome<D>>> {
        let k = self.mu.len();
        let mut steps = Vec::with_capacity(k);
        let mut predicted = Vec::with_capacity(k);
        let mut candidates = Vec::with_capacity(k);
        for h in 0..k {
            let l = &self.lin[h];
            let mut s = if l.is_finite() {
                damped_step(l.jtj, l.jt_e, self.lambda[h])
            } else {
                [0.0; D]
            };
            let len = linalg::norm(&s);
            if len > params.max_step {
                s = s.map(|v| v * params.max_step / len);
            }
            // Projection of the position into the box (a projected LM step);
            // a heading is wrapped with the candidate instead.
            let [lo, hi] = params.bounds;
            let m = self.mu[h];
            for c in 0..D {
                if !PoseSpace::<D>::is_heading(c) {
                    s[c] = (m[c] + s[c]).clamp(lo, hi) - m[c];
                }
            }
            if !linalg::is_finite(&s) {
                s = [0.0; D];
            }
            // L(0) - L(delta) of the model 1/2|e - J delta|^2.
            let quad = linalg::quadratic_form(&s, &l.jtj);
            predicted.push(linalg::dot(&s, &l.jt_e) - 0.5 * quad);
            steps.push(s);
            candidates.push(PoseSpace::<D>::wrap(std::array::from_fn(|c| m[c] + s[c])));
        }
        // Only hypotheses with a step worth trying cost a decoder row.
        let active: Vec<usize> = (0..k)
            .filter(|&h| {
                let (pr, s) = (predicted[h], steps[h]);
                pr > 0.0 && pr.is_finite() && linalg::norm(&s) >= params.min_step
            })
            .collect();
        let mut trial: Vec<Option<(Linearisation<D>, Tensor)>> = vec![None; k];
        if !active.is_empty() {
            let cand: Vec<[f64; D]> = active.iter().map(|&h| candidates[h]).collect();
            let o = self.gather(model, &active);
            let (lin, preds) = linearise_rows(model, &cand, &o, self.shared)?;
            self.rows += cand.len();
            for ((&h, l), p) in active.iter().zip(lin).zip(preds) {
                trial[h] = Some((l, p));
            }
        }
        let mut out = Vec::with_capacity(k);
        for h in 0..k {
            let (pr, s) = (predicted[h], steps[h]);
            let Some((lin_h, pred_h)) = trial[h].take() else {
                // No step to take (converged, flat or non-finite): keep all.
                out.push(LmOutcome {
                    step: s,
                    accepted: false,
                    gain_ratio: f64::NAN,
                    lambda: self.lambda[h],
                });
                continue;
            };
            let actual = 0.5 * (self.lin[h].sq_error - lin_h.sq_error);
            let rho = actual / pr;
            let accepted = lin_h.is_finite() && actual > 0.0;
            if accepted {
                self.mu[h] = candidates[h];
                self.lin[h] = lin_h;
                self.predictions[h] = pred_h;
                self.lambda[h] *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                self.nu[h] = 2.0;
            } else {
                self.lambda[h] *= self.nu[h];
                self.nu[h] *= 2.0;
            }
            self.lambda[h] = self.lambda[h].clamp(params.lambda_min, params.lambda_max);
            out.push(LmOutcome {
                step: s,
                accepted,
                gain_ratio: rho,
                lambda: self.lambda[h],
            });
        }
        Ok(out)
    }

    /// Replaces hypotheses `idx` by the beliefs `new_mu` with fresh damping
    /// (one Jacobian call on the replaced subset).
    pub fn replace(
        &mut self,
        model: &dyn GenerativeModel,
        idx: &[usize],
        new_mu: &[[f64; D]],
        params: &LmParams,
    ) -> Result<()> {
        if idx.len() != new_mu.len() || idx.iter().any(|&i| i >= self.mu.len()) {
            return Err(AgentError::Invalid(format!(
                "replace: {} indices for {} beliefs, K = {}",
                idx.len(),
                new_mu.len(),
                self.mu.len()
            )));
        }
        if idx.is_empty() {
            return Ok(());
        }
        let o = self.gather(model, idx);
        let (lin, preds) = linearise_rows(model, new_mu, &o, self.shared)?;
        self.rows += new_mu.len();
        for (j, &i) in idx.iter().enumerate() {
            self.mu[i] = new_mu[j];
            self.lin[i] = lin[j];
            self.predictions[i] = preds[j].clone();
            self.lambda[i] = params.lambda_init;
            self.nu[i] = 2.0;
        }
        Ok(())
    }

    /// The observation rows of hypotheses `idx` (all of it when shared).
    fn gather(&self, model: &dyn GenerativeModel, idx: &[usize]) -> Vec<f32> {
        if self.shared {
            return self.obs.clone();
        }
        let n: usize = model.image_shape().iter().product();
        idx.iter()
            .flat_map(|&i| self.obs[i * n..(i + 1) * n].iter().copied())
            .collect()
    }

    /// The beliefs, normalised.
    pub fn beliefs(&self) -> &[[f64; D]] {
        &self.mu
    }

    /// The linearisation at every belief.
    pub fn linearisations(&self) -> &[Linearisation<D>] {
        &self.lin
    }

    /// `g` at every belief, `(1, C, H, W)` each.
    pub fn predictions(&self) -> &[Tensor] {
        &self.predictions
    }

    /// The damping of every hypothesis.
    pub fn lambdas(&self) -> &[f64] {
        &self.lambda
    }

    /// Decoder rows (beliefs through [`GenerativeModel::jacobian`]) spent so
    /// far, the initial linearisation included: the real work, since
    /// converged hypotheses cost no row in a step.
    pub fn decoder_rows(&self) -> usize {
        self.rows
    }

    /// Index of the lowest-error finite hypothesis (first on ties; 0 if none
    /// is finite).
    pub fn best(&self) -> usize {
        let mut best: Option<usize> = None;
        for (i, l) in self.lin.iter().enumerate() {
            if !l.sq_error.is_finite() {
                continue;
            }
            if best.is_none_or(|b| l.sq_error < self.lin[b].sq_error) {
                best = Some(i);
            }
        }
        best.unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::pose::test_model::LinearInputModel;

    const SHAPE: [usize; 3] = [3, 8, 8];

    #[test]
    fn a_three_dof_linearisation_sums_the_pose_jacobian() {
        let m = LinearInputModel::random(SHAPE, 4);
        let mu = [[0.3, 0.6, 2.5], [0.7, 0.2, -1.0]];
        let obs = m.image_tensor([0.5, 0.5, 0.3]);
        let (lin, preds) = linearise(&m, &mu, &obs).unwrap();
        assert_eq!(preds.len(), 2);
        let o: Vec<f64> = obs
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|&v| v as f64)
            .collect();
        let jac = m.jacobian(&belief_tensor(&mu).unwrap()).unwrap();
        let (g, j) = (
            jac.0.flatten_from(1).unwrap().to_vec2::<f32>().unwrap(),
            jac.1.to_vec3::<f32>().unwrap(),
        );
        for h in 0..2 {
            let (mut sq, mut jt_e, mut jtj) = (0.0, [0.0; 3], [[0.0; 3]; 3]);
            for (i, row) in j[h].iter().enumerate() {
                let jd: Vec<f64> = row.iter().map(|&v| v as f64).collect();
                let err = o[i] - g[h][i] as f64;
                sq += err * err;
                for a in 0..3 {
                    jt_e[a] += jd[a] * err;
                    for b in 0..3 {
                        jtj[a][b] += jd[a] * jd[b];
                    }
                }
            }
            let l = lin[h];
            assert_eq!(l.sq_error, sq);
            let pairs = l.jt_e.iter().zip(&jt_e);
            for (got, want) in pairs.chain(l.jtj.iter().flatten().zip(jtj.iter().flatten())) {
                assert!((got - want).abs() < 1e-12 * (1.0 + want.abs()), "{l:?}");
            }
            assert_eq!(l.jtj, linalg::transpose(&l.jtj));
            // J^T e is -1/2 the gradient of |o - g(mu)|^2: finite differences
            // of the exact (f64) image.
            let f = |p: [f64; 3]| {
                m.image(p)
                    .iter()
                    .zip(&o)
                    .map(|(a, b)| (b - a) * (b - a))
                    .sum::<f64>()
            };
            for d in 0..3 {
                let (mut a, mut b) = (mu[h], mu[h]);
                a[d] += 1e-6;
                b[d] -= 1e-6;
                let fd = -0.5 * (f(a) - f(b)) / 2e-6;
                assert!(
                    (fd - l.jt_e[d]).abs() < 1e-4 * (1.0 + fd.abs()),
                    "{fd} vs {l:?}"
                );
            }
        }
    }

    #[test]
    fn lm_finds_a_three_dof_pose_across_the_heading_seam() {
        let m = LinearInputModel::random(SHAPE, 6);
        let truth = [0.55, 0.4, PI - 0.05];
        let obs = m.image_tensor(truth);
        let params = LmParams::default();
        // The start is 0.17 rad away the short way, across +-pi.
        let start = [[0.5, 0.45, -PI + 0.12]];
        let (initial, lm) = refine(&m, &start, &obs, &params, 40).unwrap();
        let b = lm.beliefs()[0];
        let d = PoseSpace::<3>::difference(b, truth);
        assert!(linalg::norm(&d) < 1e-4, "{b:?} vs {truth:?}");
        assert!((-PI..PI).contains(&b[2]));
        assert!(lm.linearisations()[0].sq_error < 1e-3 * initial[0].sq_error);
        // Position steps are projected into the bounds, a heading never is.
        let tight = LmParams {
            bounds: [0.0, 0.5],
            ..params
        };
        let (_, lm) = refine(
            &m,
            &[[0.45, 0.45, 3.0]],
            &m.image_tensor([0.9, 0.1, -3.0]),
            &tight,
            30,
        )
        .unwrap();
        let b = lm.beliefs()[0];
        assert!(
            (0.0..=0.5).contains(&b[0]) && (0.0..=0.5).contains(&b[1]),
            "{b:?}"
        );
        assert!((-PI..PI).contains(&b[2]));
        // A shift wraps the heading.
        let mut lm = LmState::new(&m, &[[0.5, 0.5, 3.0]], &obs, &params).unwrap();
        lm.shift(&m, [0.01, 0.0, 0.5], &obs).unwrap();
        assert!((lm.beliefs()[0][2] - (3.5 - 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn a_three_dof_damped_step_solves_the_damped_system() {
        let h = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let g = [1.0, -2.0, 0.5];
        let lambda = 0.3;
        let s = damped_step(h, g, lambda);
        for i in 0..3 {
            let r: f64 = (0..3).map(|j| h[i][j] * s[j]).sum::<f64>() + lambda * h[i][i] * s[i];
            assert!((r - g[i]).abs() < 1e-13, "{s:?}");
        }
        assert_eq!(damped_step([[0.0; 3]; 3], [1.0; 3], 1.0), [0.0; 3]);
        assert_eq!(damped_step([[f64::NAN; 3]; 3], [1.0; 3], 1.0), [0.0; 3]);
    }

    #[test]
    fn two_dof_values_serialise_as_they_always_did() {
        let lin = Linearisation {
            sq_error: 2.5,
            jt_e: [0.25, -1.0],
            jtj: [[4.0, 0.5], [0.5, 3.0]],
        };
        let json = serde_json::to_string(&lin).unwrap();
        assert_eq!(
            json,
            r#"{"sq_error":2.5,"jt_e":[0.25,-1.0],"jtj":[[4.0,0.5],[0.5,3.0]]}"#
        );
        assert_eq!(serde_json::from_str::<Linearisation>(&json).unwrap(), lin);
        let out = LmOutcome {
            step: [0.125, 0.0],
            accepted: true,
            gain_ratio: 0.75,
            lambda: 0.01,
        };
        let json = serde_json::to_string(&out).unwrap();
        assert_eq!(
            json,
            r#"{"step":[0.125,0.0],"accepted":true,"gain_ratio":0.75,"lambda":0.01}"#
        );
        assert_eq!(serde_json::from_str::<LmOutcome>(&json).unwrap(), out);
        let three: Linearisation<3> = serde_json::from_str(
            r#"{"sq_error":1.0,"jt_e":[1.0,2.0,3.0],"jtj":[[1,0,0],[0,1,0],[0,0,1]]}"#,
        )
        .unwrap();
        assert_eq!(three.jt_e, [1.0, 2.0, 3.0]);
    }
}
