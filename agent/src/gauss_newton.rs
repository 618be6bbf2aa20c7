//! Gauss-Newton / Levenberg-Marquardt steps on the sensory free energy,
//! batched over `K` hypotheses.
//!
//! The thesis descends `F(mu) = 1/2 |o - g(mu)|^2 / Sigma_o` (eq. 3) with a
//! fixed Euler step `mu += dt J^T e / Sigma_o` (eq. 4). Near the answer the
//! curvature of the fit is so high that `dt * lambda_max(J^T J) / Sigma_o > 2`
//! and the belief oscillates (docs/thesis.md, 'Method'); far away the same
//! `dt` crawls. Here the same gradient `J^T e` is preconditioned by the Gauss-Newton
//! Hessian `H = J^T J` (2x2) with Levenberg-Marquardt damping:
//!
//! ```text
//! (H + lambda D) delta = J^T e,   D = diag(H)   (Marquardt scaling)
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

use aifnav_nn::models::GenerativeModel;
use candle_core::{DType, Tensor};
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::free_energy::{belief_tensor, check_images};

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
    /// `[lo, hi]`: candidates are projected into this box on both axes
    /// (`[0, 1]` = the area: the robot is known to be in it).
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

/// The fit of one hypothesis to an observation, to first order in `mu`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Linearisation {
    /// `|o - g(mu)|^2` over all pixels.
    pub sq_error: f64,
    /// `J^T (o - g(mu))`, `-Sigma_o dF/dmu` (eq. 3).
    pub jt_e: [f64; 2],
    /// `J^T J`, the Gauss-Newton Hessian of `1/2 |o - g(mu)|^2`.
    pub jtj: [[f64; 2]; 2],
}

impl Linearisation {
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
/// [`GenerativeModel::jacobian`] call on the `(K, 2)` batch. Also returns the
/// `(1, C, H, W)` prediction of each hypothesis.
pub fn linearise(
    model: &dyn GenerativeModel,
    mu: &[[f64; 2]],
    obs: &Tensor,
) -> Result<(Vec<Linearisation>, Vec<Tensor>)> {
    let k = mu.len();
    if k == 0 {
        return Err(AgentError::Invalid("no belief hypotheses".into()));
    }
    let shape = model.image_shape();
    check_images("observation", obs, k, shape)?;
    let o = obs_rows(obs)?;
    linearise_rows(model, mu, &o, obs.dim(0)? == 1)
}

fn linearise_rows(
    model: &dyn GenerativeModel,
    mu: &[[f64; 2]],
    o: &[f32],
    shared: bool,
) -> Result<(Vec<Linearisation>, Vec<Tensor>)> {
    let k = mu.len();
    let n: usize = model.image_shape().iter().product();
    let (pred, jac) = model.jacobian(&belief_tensor(mu)?)?;
    if pred.elem_count() != k * n || pred.dim(0)? != k || jac.dims() != [k, n, 2] {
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
        let jrow = &j[2 * h * n..2 * (h + 1) * n];
        let (mut sq, mut jx, mut jy, mut a, mut b, mut d) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
        for ((&ov, &gv), jp) in orow.iter().zip(grow).zip(jrow.chunks_exact(2)) {
            let e = ov as f64 - gv as f64;
            let (j0, j1) = (jp[0] as f64, jp[1] as f64);
            sq += e * e;
            jx += j0 * e;
            jy += j1 * e;
            a += j0 * j0;
            b += j0 * j1;
            d += j1 * j1;
        }
        out.push(Linearisation {
            sq_error: sq,
            jt_e: [jx, jy],
            jtj: [[a, b], [b, d]],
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
pub fn refine(
    model: &dyn GenerativeModel,
    start: &[[f64; 2]],
    obs: &Tensor,
    params: &LmParams,
    steps: usize,
) -> Result<(Vec<Linearisation>, LmState)> {
    let mut lm = LmState::new(model, start, obs, params)?;
    let initial = lm.linearisations().to_vec();
    for _ in 0..steps {
        lm.step(model, params)?;
    }
    Ok((initial, lm))
}

/// Solves the damped system `(H + lambda D) delta = g` with `D = diag(H)`
/// (floored so a rank-deficient `H` stays solvable); `[0, 0]` when it is
/// singular or not finite.
pub fn damped_step(jtj: [[f64; 2]; 2], jt_e: [f64; 2], lambda: f64) -> [f64; 2] {
    let floor = 1e-12 * (jtj[0][0] + jtj[1][1]).abs();
    let a = jtj[0][0] + lambda * jtj[0][0].max(floor);
    let d = jtj[1][1] + lambda * jtj[1][1].max(floor);
    let b = jtj[0][1];
    let det = a * d - b * b;
    if !(det.is_finite() && det > 0.0) {
        return [0.0, 0.0];
    }
    let s = [
        (d * jt_e[0] - b * jt_e[1]) / det,
        (a * jt_e[1] - b * jt_e[0]) / det,
    ];
    if s[0].is_finite() && s[1].is_finite() {
        s
    } else {
        [0.0, 0.0]
    }
}

/// What one LM step did to one hypothesis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LmOutcome {
    /// The tried step `delta` (after the trust cap), normalised.
    pub step: [f64; 2],
    /// `true` when the trial lowered `F` and became the new belief.
    pub accepted: bool,
    /// Gain ratio `rho` (actual / predicted reduction); NaN without a step.
    pub gain_ratio: f64,
    /// The damping after the step.
    pub lambda: f64,
}

/// `K` hypotheses under LM descent, with their cached linearisations.
#[derive(Debug, Clone)]
pub struct LmState {
    mu: Vec<[f64; 2]>,
    lin: Vec<Linearisation>,
    predictions: Vec<Tensor>,
    lambda: Vec<f64>,
    nu: Vec<f64>,
    obs: Vec<f32>,
    shared: bool,
    rows: usize,
}

impl LmState {
    /// Starts LM at the beliefs `mu` against `obs` (`(1 or K, C, H, W)`):
    /// one Jacobian call.
    pub fn new(
        model: &dyn GenerativeModel,
        mu: &[[f64; 2]],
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

    /// Moves every hypothesis by `shift` (a motion prediction) and
    /// relinearises against `obs` (one Jacobian call).
    pub fn shift(
        &mut self,
        model: &dyn GenerativeModel,
        shift: [f64; 2],
        obs: &Tensor,
    ) -> Result<()> {
        check_images("observation", obs, self.mu.len(), model.image_shape())?;
        let o = obs_rows(obs)?;
        let shared = obs.dim(0)? == 1;
        let mu: Vec<[f64; 2]> = self
            .mu
            .iter()
            .map(|m| [m[0] + shift[0], m[1] + shift[1]])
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
    ) -> Result<Vec<LmOutcome>> {
        let k = self.mu.len();
        let mut steps = Vec::with_capacity(k);
        let mut predicted = Vec::with_capacity(k);
        let mut candidates = Vec::with_capacity(k);
        for h in 0..k {
            let l = &self.lin[h];
            let mut s = if l.is_finite() {
                damped_step(l.jtj, l.jt_e, self.lambda[h])
            } else {
                [0.0, 0.0]
            };
            let len = s[0].hypot(s[1]);
            if len > params.max_step {
                s = [s[0] * params.max_step / len, s[1] * params.max_step / len];
            }
            // Projection into the box (a projected LM step).
            let [lo, hi] = params.bounds;
            let m = self.mu[h];
            s = [
                (m[0] + s[0]).clamp(lo, hi) - m[0],
                (m[1] + s[1]).clamp(lo, hi) - m[1],
            ];
            if !(s[0].is_finite() && s[1].is_finite()) {
                s = [0.0, 0.0];
            }
            // L(0) - L(delta) of the model 1/2|e - J delta|^2.
            let quad = s[0] * (l.jtj[0][0] * s[0] + l.jtj[0][1] * s[1])
                + s[1] * (l.jtj[1][0] * s[0] + l.jtj[1][1] * s[1]);
            predicted.push(s[0] * l.jt_e[0] + s[1] * l.jt_e[1] - 0.5 * quad);
            steps.push(s);
            candidates.push([self.mu[h][0] + s[0], self.mu[h][1] + s[1]]);
        }
        // Only hypotheses with a step worth trying cost a decoder row.
        let active: Vec<usize> = (0..k)
            .filter(|&h| {
                let (pr, s) = (predicted[h], steps[h]);
                pr > 0.0 && pr.is_finite() && s[0].hypot(s[1]) >= params.min_step
            })
            .collect();
        let mut trial: Vec<Option<(Linearisation, Tensor)>> = vec![None; k];
        if !active.is_empty() {
            let cand: Vec<[f64; 2]> = active.iter().map(|&h| candidates[h]).collect();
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
        new_mu: &[[f64; 2]],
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
    pub fn beliefs(&self) -> &[[f64; 2]] {
        &self.mu
    }

    /// The linearisation at every belief.
    pub fn linearisations(&self) -> &[Linearisation] {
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
