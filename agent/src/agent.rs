//! The free-energy agent: perceptual and active inference (thesis eqs. 3-7)
//! on a bank of generative models, switched by a context classifier
//! (eqs. 8-9).
//!
//! One [`Agent::step`] does, in the thesis' order:
//! 1. label the observation with the classifier (eq. 9) and push the label
//!    into the context memory; the active decoder is the window's mode (eq. 8);
//! 2. evaluate `g(mu)` of the active decoder at every belief hypothesis and
//!    the free energy there ([`crate::free_energy`]);
//! 3. update the beliefs by one Euler step of eq. 3 (no goal) or eq. 5 (with
//!    a goal image), eq. 4;
//! 4. with a goal, update the action by eqs. 6-7 and return it.
//!
//! Beliefs are kept in normalised coordinates (`[0, 1]^2` over the area, the
//! thesis' `(p + 8) / 16`) in `f64`; [`Agent::reset`] and the records also
//! speak metres. Beliefs are not clipped (thesis-facts).
//!
//! # Actions
//! - [`ActionMode::Absolute`] (the thesis): the action `a` is an absolute
//!   normalised position, `a += dt * a_dot`, clipped to
//!   [`AgentConfig::action_bounds`]; the robot is to be teleported to its
//!   metric image ([`AgentAction::Absolute`]). `a` starts at the reset
//!   position. The original code clipped to `[-1, 1]`, which lets targets
//!   leave the area (x < -24 m is reachable); the default `[0, 1]` keeps
//!   them in the area, which the env requires. Set `[-1, 1]` for the literal
//!   original.
//! - [`ActionMode::Delta`]: a relative move for any env action space: the
//!   increment `dt * a_dot` (normalised, clipped componentwise to
//!   `+-max_delta`) scaled by the area's extent to metres
//!   ([`AgentAction::Delta`]). If the env executes moves exactly, this moves
//!   the robot as the absolute mode would (without its bounds); the env's own
//!   position is the integrator, so blocked moves do not make `a` drift.
//!
//! # Several hypotheses
//! The agent holds `K >= 1` beliefs ([`Agent::reset_hypotheses`]), all
//! updated in one batch. The reported belief is the hypothesis of lowest free
//! energy (evaluated this step), and with `K > 1` the action follows that
//! hypothesis' `J^T e_o`. With `K = 1` this is exactly the thesis.
//!
//! # Non-finite guard
//! A hypothesis whose free energy, rate or new belief is not finite keeps its
//! previous belief and is listed in [`Health::nonfinite_hypotheses`]; a
//! non-finite action rate leaves the action unchanged; non-finite classifier
//! logits leave the context memory unchanged. Nothing non-finite enters the
//! state. Non-finite *inputs* (a tensor observation or goal) are
//! [`AgentError::Invalid`]. A step that returns an `Err` (bad input, a
//! failing model) leaves the agent's state, context memory included,
//! unchanged.

use std::sync::Arc;

use aifnav_env::{Area, Frame};
use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::context::ContextMemory;
use crate::error::{AgentError, Result};
use crate::free_energy::{self, FreeEnergy, FreeEnergyParams, is_finite2};
use crate::models::{ContextModel, GenerativeModel};

/// How the action of eqs. 6-7 is handed to the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// The thesis: `a` is the absolute normalised target position.
    #[default]
    Absolute,
    /// A relative move `dt * a_dot`, in metres.
    Delta,
}

/// Parameters of the agent; `Default` is the thesis appendix A.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// Sensory variance `Sigma_o` (eqs. 3, 5, 6). Thesis 5000; its
    /// localization runs used 1000.
    pub sigma_o: f64,
    /// Attractor variance `Sigma_mu` (eq. 5). Thesis 1000.
    pub sigma_mu: f64,
    /// Attractor weight `beta` (eq. 5). Thesis 1.
    pub beta: f64,
    /// Euler step `Delta_t` (eqs. 4, 7). Thesis 0.02.
    pub dt: f64,
    /// Context memory length `n` (eq. 8). Thesis 10.
    pub memory: usize,
    /// How actions are expressed.
    pub action_mode: ActionMode,
    /// `[lo, hi]` clip range of the absolute normalised action (eq. 7);
    /// `[0, 1]` is the area.
    pub action_bounds: [f64; 2],
    /// Largest normalised increment per step and axis in `Delta` mode.
    pub max_delta: f64,
    /// Decoder used without a classifier, and index of the decoder bank.
    pub initial_context: usize,
}

impl Default for AgentConfig {
    fn default() -> Self {
        let p = FreeEnergyParams::default();
        Self {
            sigma_o: p.sigma_o,
            sigma_mu: p.sigma_mu,
            beta: p.beta,
            dt: p.dt,
            memory: 10,
            action_mode: ActionMode::Absolute,
            action_bounds: [0.0, 1.0],
            max_delta: 1.0,
            initial_context: 0,
        }
    }
}

impl AgentConfig {
    /// The thesis appendix A (same as `Default`).
    pub fn thesis() -> Self {
        Self::default()
    }

    /// Sets `Sigma_o`.
    #[must_use]
    pub fn with_sigma_o(mut self, v: f64) -> Self {
        self.sigma_o = v;
        self
    }

    /// Sets `Sigma_mu`.
    #[must_use]
    pub fn with_sigma_mu(mut self, v: f64) -> Self {
        self.sigma_mu = v;
        self
    }

    /// Sets `beta`.
    #[must_use]
    pub fn with_beta(mut self, v: f64) -> Self {
        self.beta = v;
        self
    }

    /// Sets `dt`.
    #[must_use]
    pub fn with_dt(mut self, v: f64) -> Self {
        self.dt = v;
        self
    }

    /// Sets the memory length `n`.
    #[must_use]
    pub fn with_memory(mut self, n: usize) -> Self {
        self.memory = n;
        self
    }

    /// Sets the action mode.
    #[must_use]
    pub fn with_action_mode(mut self, mode: ActionMode) -> Self {
        self.action_mode = mode;
        self
    }

    /// Sets the absolute-action clip range.
    #[must_use]
    pub fn with_action_bounds(mut self, lo: f64, hi: f64) -> Self {
        self.action_bounds = [lo, hi];
        self
    }

    /// Sets the `Delta`-mode increment cap.
    #[must_use]
    pub fn with_max_delta(mut self, v: f64) -> Self {
        self.max_delta = v;
        self
    }

    /// Sets the initial (or fixed, without a classifier) context.
    #[must_use]
    pub fn with_initial_context(mut self, c: usize) -> Self {
        self.initial_context = c;
        self
    }

    /// The scalars of the update rules.
    pub fn params(&self) -> FreeEnergyParams {
        FreeEnergyParams {
            sigma_o: self.sigma_o,
            sigma_mu: self.sigma_mu,
            beta: self.beta,
            dt: self.dt,
        }
    }

    /// Checks every value: variances and `dt` finite and `> 0`, `beta`
    /// finite and `>= 0`, `memory >= 1`, finite bounds with `lo < hi`,
    /// `max_delta` finite and `> 0`.
    pub fn validate(&self) -> Result<()> {
        self.params().validate()?;
        if self.memory == 0 {
            return Err(AgentError::Invalid("memory must be >= 1".into()));
        }
        let [lo, hi] = self.action_bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(AgentError::Invalid(format!(
                "action_bounds must be finite with lo < hi, got [{lo}, {hi}]"
            )));
        }
        if !(self.max_delta.is_finite() && self.max_delta > 0.0) {
            return Err(AgentError::Invalid(format!(
                "max_delta must be finite and > 0, got {}",
                self.max_delta
            )));
        }
        Ok(())
    }
}

/// The models an agent runs on.
#[derive(Clone)]
pub struct AgentModels {
    /// One generative model per context class (index = class).
    pub decoders: Vec<Arc<dyn GenerativeModel>>,
    /// The context classifier (eq. 9); `None` keeps
    /// [`AgentConfig::initial_context`] fixed.
    pub classifier: Option<Arc<dyn ContextModel>>,
    /// The area the normalised coordinates span.
    pub area: Area,
}

impl AgentModels {
    /// A single decoder without a classifier.
    pub fn single(decoder: Arc<dyn GenerativeModel>, area: Area) -> Self {
        Self {
            decoders: vec![decoder],
            classifier: None,
            area,
        }
    }
}

impl std::fmt::Debug for AgentModels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AgentModels")
            .field("decoders", &self.decoders.len())
            .field(
                "classifier",
                &self.classifier.as_ref().map(|c| c.num_classes()),
            )
            .field("area", &self.area)
            .finish()
    }
}

/// An observation: a camera frame (8-bit HWC) or a prepared float CHW tensor
/// in `[0, 1]`, `(C, H, W)` or `(1, C, H, W)`.
#[derive(Debug, Clone, Copy)]
pub enum Observation<'a> {
    /// A camera frame, converted by [`Frame::write_chw_f32`].
    Frame(&'a Frame),
    /// A CHW tensor.
    Tensor(&'a Tensor),
}

impl<'a> From<&'a Frame> for Observation<'a> {
    fn from(f: &'a Frame) -> Self {
        Observation::Frame(f)
    }
}

impl<'a> From<&'a Tensor> for Observation<'a> {
    fn from(t: &'a Tensor) -> Self {
        Observation::Tensor(t)
    }
}

impl Observation<'_> {
    /// The observation as a finite `(1, C, H, W)` f32 tensor.
    pub fn to_tensor(&self) -> Result<Tensor> {
        match *self {
            Observation::Frame(f) => {
                let mut buf = vec![0f32; 3 * f.width() * f.height()];
                f.write_chw_f32(&mut buf);
                Ok(Tensor::from_vec(
                    buf,
                    (1, 3, f.height(), f.width()),
                    &Device::Cpu,
                )?)
            }
            Observation::Tensor(t) => {
                let t = match t.rank() {
                    3 => t.unsqueeze(0)?,
                    4 if t.dim(0)? == 1 => t.clone(),
                    _ => {
                        return Err(AgentError::Invalid(format!(
                            "an observation tensor must be (C, H, W) or (1, C, H, W), got {:?}",
                            t.dims()
                        )));
                    }
                };
                if !t.dtype().is_float() {
                    return Err(AgentError::Invalid(format!(
                        "an observation tensor must be float in [0, 1], got {:?}",
                        t.dtype()
                    )));
                }
                let t = t.to_dtype(DType::F32)?;
                let finite = t
                    .flatten_all()?
                    .to_vec1::<f32>()?
                    .iter()
                    .all(|v| v.is_finite());
                if !finite {
                    return Err(AgentError::Invalid(
                        "observation has non-finite values".into(),
                    ));
                }
                Ok(t)
            }
        }
    }
}

/// A goal image (the attractor `o_goal` of eq. 5), prepared once per run.
#[derive(Debug, Clone)]
pub struct Goal {
    image: Tensor,
}

impl Goal {
    /// A goal from a camera frame or CHW tensor (see [`Observation`]).
    pub fn new<'a>(obs: impl Into<Observation<'a>>) -> Result<Self> {
        Ok(Self {
            image: obs.into().to_tensor()?,
        })
    }

    /// The goal as a `(1, C, H, W)` f32 tensor.
    pub fn image(&self) -> &Tensor {
        &self.image
    }
}

/// The action of one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentAction {
    /// Go to an absolute position (eq. 7's `a`).
    Absolute {
        /// `a`, normalised.
        normalised: [f64; 2],
        /// `a` in metres: where to teleport the robot.
        target_m: [f64; 2],
    },
    /// Move by an offset.
    Delta {
        /// `dt * a_dot`, normalised, clipped to `+-max_delta`.
        normalised: [f64; 2],
        /// The offset in metres.
        offset_m: [f64; 2],
    },
}

impl AgentAction {
    /// The metric position this action aims for from `current_m`.
    pub fn target_m(&self, current_m: [f64; 2]) -> [f64; 2] {
        match *self {
            AgentAction::Absolute { target_m, .. } => target_m,
            AgentAction::Delta { offset_m, .. } => {
                [current_m[0] + offset_m[0], current_m[1] + offset_m[1]]
            }
        }
    }

    /// The equivalent env action (`Goto` or `Delta` without turning).
    pub fn to_env(&self) -> aifnav_env::Action {
        match *self {
            AgentAction::Absolute { target_m, .. } => aifnav_env::Action::Goto {
                x: target_m[0],
                y: target_m[1],
            },
            AgentAction::Delta { offset_m, .. } => aifnav_env::Action::Delta {
                dx: offset_m[0],
                dy: offset_m[1],
                dyaw: 0.0,
            },
        }
    }
}

/// One hypothesis after a step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HypothesisRecord {
    /// The belief `g` was evaluated at (before the update), normalised.
    pub prior: [f64; 2],
    /// The updated belief `mu_{t+1}`, normalised.
    pub belief: [f64; 2],
    /// The updated belief in metres.
    pub belief_m: [f64; 2],
    /// Free energy at `prior`.
    pub free_energy: FreeEnergy,
    /// Image MSE `|o - g(prior)|^2 / N`.
    pub mse: f64,
    /// Distance in metres of `belief_m` to the true pose, when given.
    pub pose_error_m: Option<f64>,
    /// `false` when the update was non-finite and discarded.
    pub finite: bool,
}

/// The context part of a step record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContextRecord {
    /// The decoder used this step.
    pub active: usize,
    /// `true` when `active` differs from the previous step's.
    pub switched: bool,
    /// The classifier's label of this observation (eq. 9).
    pub label: Option<usize>,
    /// The classifier's softmax probabilities.
    pub probabilities: Option<Vec<f64>>,
    /// Share of each class in the memory window (fig. 14); empty without a
    /// classifier.
    pub ratios: Vec<f64>,
}

/// Which parts of a step were non-finite and discarded.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Health {
    /// Hypotheses whose update was discarded.
    pub nonfinite_hypotheses: Vec<usize>,
    /// The action rate was non-finite; the action was not updated.
    pub nonfinite_action: bool,
    /// The classifier logits were non-finite; the memory was not updated.
    pub nonfinite_classifier: bool,
}

impl Health {
    /// `true` when nothing was discarded.
    pub fn is_ok(&self) -> bool {
        self.nonfinite_hypotheses.is_empty() && !self.nonfinite_action && !self.nonfinite_classifier
    }
}

/// Everything one step produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Steps since the last reset, from 1.
    pub step: usize,
    /// Index of the reported (lowest free energy) hypothesis.
    pub best: usize,
    /// The best updated belief, normalised.
    pub belief: [f64; 2],
    /// The best updated belief, metres.
    pub belief_m: [f64; 2],
    /// The best hypothesis' free energy (at its prior belief).
    pub free_energy: FreeEnergy,
    /// The best hypothesis' image MSE.
    pub mse: f64,
    /// Image MSE of the goal against the best prediction, with a goal.
    pub goal_mse: Option<f64>,
    /// The best belief's distance to the true pose, metres, when given.
    pub pose_error_m: Option<f64>,
    /// The action (with a goal), `None` for perception-only steps or when
    /// the action rate was non-finite.
    pub action: Option<AgentAction>,
    /// Context memory and classifier output.
    pub context: ContextRecord,
    /// Every hypothesis.
    pub hypotheses: Vec<HypothesisRecord>,
    /// What was discarded as non-finite.
    pub health: Health,
}

/// The free-energy agent (see the module docs).
pub struct Agent {
    models: AgentModels,
    config: AgentConfig,
    params: FreeEnergyParams,
    shape: [usize; 3],
    mu: Vec<[f64; 2]>,
    action: [f64; 2],
    best: usize,
    memory: Option<ContextMemory>,
    context: usize,
    steps: usize,
    prediction: Option<Tensor>,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("models", &self.models)
            .field("config", &self.config)
            .field("mu", &self.mu)
            .field("action", &self.action)
            .field("context", &self.context)
            .field("steps", &self.steps)
            .finish()
    }
}

fn softmax(logits: &[f64]) -> Vec<f64> {
    let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let exp: Vec<f64> = logits.iter().map(|l| (l - max).exp()).collect();
    let sum: f64 = exp.iter().sum();
    exp.iter().map(|e| e / sum).collect()
}

/// Index of the first maximum.
fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

impl Agent {
    /// An agent on `models` with `config`, its belief and action at the
    /// centre of the area until [`Agent::reset`].
    ///
    /// Errors ([`AgentError::Invalid`]) on an invalid config, no decoders,
    /// decoders of different image shapes, an `initial_context` without a
    /// decoder, a classifier with more classes than decoders, or a
    /// degenerate area.
    pub fn new(models: AgentModels, config: AgentConfig) -> Result<Self> {
        config.validate()?;
        let first = models
            .decoders
            .first()
            .ok_or_else(|| AgentError::Invalid("at least one decoder is needed".into()))?;
        let shape = first.image_shape();
        if let Some(i) = models
            .decoders
            .iter()
            .position(|d| d.image_shape() != shape)
        {
            return Err(AgentError::Invalid(format!(
                "decoder {i} predicts {:?} images, decoder 0 {shape:?}",
                models.decoders[i].image_shape()
            )));
        }
        if config.initial_context >= models.decoders.len() {
            return Err(AgentError::Invalid(format!(
                "initial_context {} but only {} decoders",
                config.initial_context,
                models.decoders.len()
            )));
        }
        let memory = match &models.classifier {
            Some(c) if c.num_classes() == 0 || c.num_classes() > models.decoders.len() => {
                return Err(AgentError::Invalid(format!(
                    "the classifier has {} classes for {} decoders",
                    c.num_classes(),
                    models.decoders.len()
                )));
            }
            Some(c) => Some(ContextMemory::new(config.memory, c.num_classes())?),
            None => None,
        };
        let a = models.area.as_array();
        if !(a.iter().all(|v| v.is_finite()) && a[0] < a[1] && a[2] < a[3]) {
            return Err(AgentError::Invalid(format!("degenerate area {a:?}")));
        }
        let context = config.initial_context;
        Ok(Self {
            params: config.params(),
            models,
            config,
            shape,
            mu: vec![[0.5, 0.5]],
            action: [0.5, 0.5],
            best: 0,
            memory,
            context,
            steps: 0,
            prediction: None,
        })
    }

    /// Starts a run: one belief at `belief_m` (metres) and the action at the
    /// same position (the thesis starts `mu` and `a` at the true start pose);
    /// empties the context memory.
    pub fn reset(&mut self, belief_m: [f64; 2]) -> Result<()> {
        self.reset_hypotheses(&[belief_m], belief_m)
    }

    /// Starts a run with `K >= 1` belief hypotheses (metres) and the action
    /// at `action_m` (metres, clipped to the action bounds).
    pub fn reset_hypotheses(&mut self, beliefs_m: &[[f64; 2]], action_m: [f64; 2]) -> Result<()> {
        if beliefs_m.is_empty() {
            return Err(AgentError::Invalid(
                "at least one belief hypothesis is needed".into(),
            ));
        }
        if let Some(b) = beliefs_m
            .iter()
            .chain([&action_m])
            .find(|b| !is_finite2(**b))
        {
            return Err(AgentError::Invalid(format!("non-finite position {b:?}")));
        }
        self.mu = beliefs_m.iter().map(|b| self.normalize(*b)).collect();
        let [lo, hi] = self.config.action_bounds;
        let a = self.normalize(action_m);
        self.action = [a[0].clamp(lo, hi), a[1].clamp(lo, hi)];
        self.best = 0;
        if let Some(m) = &mut self.memory {
            m.clear();
        }
        self.context = self.config.initial_context;
        self.steps = 0;
        self.prediction = None;
        Ok(())
    }

    /// One step without ground truth (see the module docs). `goal = None` is
    /// perceptual inference (eqs. 3-4) and returns no action; a goal adds the
    /// attractor and the action (eqs. 5-7).
    pub fn step<'a>(
        &mut self,
        obs: impl Into<Observation<'a>>,
        goal: Option<&Goal>,
    ) -> Result<StepRecord> {
        self.step_inner(obs.into(), goal, None)
    }

    /// [`Agent::step`], also reporting the belief error in metres against the
    /// true position `truth_m`.
    pub fn step_with_truth<'a>(
        &mut self,
        obs: impl Into<Observation<'a>>,
        goal: Option<&Goal>,
        truth_m: [f64; 2],
    ) -> Result<StepRecord> {
        if !is_finite2(truth_m) {
            return Err(AgentError::Invalid(format!(
                "non-finite true position {truth_m:?}"
            )));
        }
        self.step_inner(obs.into(), goal, Some(truth_m))
    }

    fn step_inner(
        &mut self,
        obs: Observation<'_>,
        goal: Option<&Goal>,
        truth_m: Option<[f64; 2]>,
    ) -> Result<StepRecord> {
        let o = obs.to_tensor()?;
        let shape = self.shape;
        let check = |what: &str, t: &Tensor| {
            if t.dims()[1..] != shape {
                return Err(AgentError::Invalid(format!(
                    "{what} is {:?}, the decoders predict {shape:?}",
                    &t.dims()[1..]
                )));
            }
            Ok(())
        };
        check("observation", &o)?;
        if let Some(g) = goal {
            check("goal", g.image())?;
        }
        let mut health = Health::default();
        // Everything below works on copies and commits them at the end, so an
        // `Err` leaves the agent as it was.

        // Eqs. 8-9: label, remember, pick the decoder.
        let previous = self.context;
        let mut context = self.context;
        let mut memory = self.memory.clone();
        let (mut label, mut probabilities) = (None, None);
        if let (Some(c), Some(memory)) = (&self.models.classifier, &mut memory) {
            let logits = c
                .logits(&o)?
                .to_dtype(DType::F64)?
                .flatten_all()?
                .to_vec1::<f64>()?;
            if logits.len() != c.num_classes() {
                return Err(AgentError::Invalid(format!(
                    "classifier returned {} logits for {} classes",
                    logits.len(),
                    c.num_classes()
                )));
            }
            if logits.iter().all(|l| l.is_finite()) {
                let p = softmax(&logits);
                let l = argmax(&p);
                context = memory.push(l)?;
                label = Some(l);
                probabilities = Some(p);
            } else {
                health.nonfinite_classifier = true;
            }
        }
        let decoder = Arc::clone(&self.models.decoders[context]);

        // Eqs. 3-5 and 4.
        let eval = free_energy::evaluate(
            decoder.as_ref(),
            &self.mu,
            &o,
            goal.map(Goal::image),
            &self.params,
        )?;
        let rates = free_energy::belief_rate(&eval, &self.params);
        let mut mu = self.mu.clone();
        for (i, (m, r)) in mu.iter_mut().zip(&rates).enumerate() {
            let next = free_energy::euler(*m, *r, self.params.dt);
            if eval.free_energy[i].total.is_finite() && is_finite2(*r) && is_finite2(next) {
                *m = next;
            } else {
                health.nonfinite_hypotheses.push(i);
            }
        }
        let finite = |i: usize| !health.nonfinite_hypotheses.contains(&i);
        let best = (0..mu.len())
            .filter(|&i| finite(i))
            .min_by(|&a, &b| {
                eval.free_energy[a]
                    .total
                    .total_cmp(&eval.free_energy[b].total)
            })
            .unwrap_or(self.best);

        // Eqs. 6-7.
        let mut next_action = self.action;
        let action = match goal {
            Some(_) => {
                let rate = free_energy::action_rate(&eval, &self.params)[best];
                if finite(best) && is_finite2(rate) {
                    let (a, action) = self.next_action(rate);
                    next_action = a;
                    Some(action)
                } else {
                    health.nonfinite_action = true;
                    None
                }
            }
            None => None,
        };

        let hypotheses: Vec<HypothesisRecord> = (0..mu.len())
            .map(|i| {
                let belief = mu[i];
                let belief_m = self.denormalize(belief);
                HypothesisRecord {
                    prior: self.mu[i],
                    belief,
                    belief_m,
                    free_energy: eval.free_energy[i],
                    mse: eval.mse[i],
                    pose_error_m: truth_m.map(|t| (belief_m[0] - t[0]).hypot(belief_m[1] - t[1])),
                    finite: finite(i),
                }
            })
            .collect();
        let prediction = eval.prediction.narrow(0, best, 1)?;
        let ratios = memory
            .as_ref()
            .map(ContextMemory::ratios)
            .unwrap_or_default();

        // Commit.
        self.mu = mu;
        self.best = best;
        self.action = next_action;
        self.memory = memory;
        self.context = context;
        self.prediction = Some(prediction);
        self.steps += 1;
        let h = &hypotheses[best];
        Ok(StepRecord {
            step: self.steps,
            best,
            belief: h.belief,
            belief_m: h.belief_m,
            free_energy: h.free_energy,
            mse: h.mse,
            goal_mse: eval.goal_mse.as_ref().map(|g| g[best]),
            pose_error_m: h.pose_error_m,
            action,
            context: ContextRecord {
                active: context,
                switched: context != previous,
                label,
                probabilities,
                ratios,
            },
            health,
            hypotheses,
        })
    }

    /// Eq. 7 in the configured mode, from a finite `a_dot`: the next
    /// absolute action state and the action to report.
    fn next_action(&self, rate: [f64; 2]) -> ([f64; 2], AgentAction) {
        let dt = self.params.dt;
        match self.config.action_mode {
            ActionMode::Absolute => {
                let [lo, hi] = self.config.action_bounds;
                let a = free_energy::euler(self.action, rate, dt);
                let a = [a[0].clamp(lo, hi), a[1].clamp(lo, hi)];
                let action = AgentAction::Absolute {
                    normalised: a,
                    target_m: self.denormalize(a),
                };
                (a, action)
            }
            ActionMode::Delta => {
                let m = self.config.max_delta;
                let d = [(dt * rate[0]).clamp(-m, m), (dt * rate[1]).clamp(-m, m)];
                let (w, h) = self.models.area.extent();
                let action = AgentAction::Delta {
                    normalised: d,
                    offset_m: [d[0] * w, d[1] * h],
                };
                // The env's position integrates delta moves; `a` is unused.
                (self.action, action)
            }
        }
    }

    fn normalize(&self, p: [f64; 2]) -> [f64; 2] {
        self.models.area.normalize(p[0], p[1])
    }

    fn denormalize(&self, u: [f64; 2]) -> [f64; 2] {
        let (x, y) = self.models.area.denormalize(u[0], u[1]);
        [x, y]
    }

    /// The reported belief (lowest free energy at the last step), normalised.
    pub fn belief(&self) -> [f64; 2] {
        self.mu[self.best]
    }

    /// The reported belief in metres.
    pub fn belief_m(&self) -> [f64; 2] {
        self.denormalize(self.belief())
    }

    /// All belief hypotheses, normalised.
    pub fn hypotheses(&self) -> &[[f64; 2]] {
        &self.mu
    }

    /// The absolute action `a`, normalised (unused in `Delta` mode).
    pub fn action(&self) -> [f64; 2] {
        self.action
    }

    /// The active context (decoder index).
    pub fn context(&self) -> usize {
        self.context
    }

    /// The context memory, with a classifier.
    pub fn memory(&self) -> Option<&ContextMemory> {
        self.memory.as_ref()
    }

    /// The best hypothesis' prediction `g(mu_t)` of the last step,
    /// `(1, C, H, W)`.
    pub fn last_prediction(&self) -> Option<&Tensor> {
        self.prediction.as_ref()
    }

    /// Steps since the last reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.config
    }

    /// The models.
    pub fn models(&self) -> &AgentModels {
        &self.models
    }

    /// `[C, H, W]` of observations and predictions.
    pub fn image_shape(&self) -> [usize; 3] {
        self.shape
    }
}
