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
//! speak metres. Beliefs are not clipped (thesis-facts), but a thesis-mode
//! update that would carry a belief more than [`MAX_BELIEF_EXCURSION`] area
//! extents beyond the area is treated as diverged (see "Non-finite guard").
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
//! # Global mode (beyond the thesis)
//! With [`AgentConfig::mode`] = [`InferenceMode::Global`] the same `step`
//! runs [`crate::global`]: `K` hypotheses (after [`Agent::reset`] the seeded
//! low-discrepancy cover of the area; after [`Agent::reset_hypotheses`] the
//! given beliefs) take one batched Levenberg-Marquardt step on the sensory
//! free energy of eq. 3 per `step` (one decoder Jacobian call on the `(K, 2)`
//! batch; one more when the observation changed), with pruning and
//! resampling by free energy. The reported belief is the lowest-free-energy
//! hypothesis, with its Laplace covariance ([`crate::uncertainty`], the
//! calibration of the active decoder from [`AgentConfig::calibration`]) and
//! 95% ellipse. Hypothesis records hold the free energy at the *updated*
//! belief (LM evaluates it to accept the step).
//!
//! Navigation from anywhere: the goal image is first localized by the same
//! multi-hypothesis inference ([`GlobalConfig::goal_steps`] steps, cached
//! per goal image and decoder), giving the goal pose `mu_g`. The belief
//! `mu` is inferred from the observation alone (eq. 3): in pose space the
//! goal needs no image attractor in the belief, which is what drags the
//! thesis' belief away from the robot. The action keeps the free-energy rule
//! of eq. 6, `a_dot = -J^T (o - g(mu_d)) / Sigma_o`, for the desired belief
//! `mu_d = mu + clip(mu_g - mu)` (the pose-space attractor, at most
//! [`GlobalConfig::max_move_m`] metres from `mu`), evaluated as a
//! Gauss-Newton step: linearising the observation about the belief,
//! `o - g(mu_d) ~ J (mu - mu_d)`, and preconditioning by
//! `(J^T J / Sigma_o)^-1` gives `Delta a = mu_d - mu = clip(mu_g - mu)`. So
//! the robot moves along the straight line from its belief to the goal's,
//! `max_move_m` per step, and stops at the goal (no move within
//! [`GlobalConfig::arrive_m`] of it). It is integrated as eq. 7
//! with `dt = 1`: `a += Delta a` (clipped to the action bounds) in
//! `Absolute` mode, the offset `Delta a` (clipped to `max_delta`) in `Delta`
//! mode. For the first [`GlobalConfig::settle_steps`] steps `Delta a = 0`
//! (perception first). Every commanded move also shifts all hypotheses by
//! the same amount before the next step (the motion prediction of a Bayes
//! filter), so they track the robot.
//!
//! # Non-finite guard
//! A hypothesis whose free energy, rate (the gradient `J^T e`) or new belief
//! is not finite keeps its previous belief and is listed in
//! [`Health::nonfinite_hypotheses`]; in thesis mode, one whose finite new
//! belief would leave the box of [`MAX_BELIEF_EXCURSION`] area extents around
//! the area keeps its previous belief and is listed in
//! [`Health::diverged_hypotheses`] (the global mode bounds its beliefs by
//! `lm.bounds` and resamples non-finite hypotheses instead). Neither kind is
//! reported as the best belief while another hypothesis is healthy. A
//! non-finite action rate leaves the action unchanged
//! ([`Health::nonfinite_action`], no action returned); non-finite
//! classifier logits leave the context memory unchanged. Nothing non-finite
//! enters the state, so a NaN never reaches the next step's belief.
//! Non-finite *inputs* (a tensor observation or goal, a reset position) and
//! reset beliefs beyond the excursion box are [`AgentError::Invalid`]. A step
//! that returns an `Err` (bad input, a failing model) leaves the agent's
//! state, context memory included, unchanged.

use std::sync::Arc;

use aifnav_env::{Area, Frame};
use aifnav_nn::models::{ContextModel, GenerativeModel};
use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::context::ContextMemory;
use crate::error::{AgentError, Result};
use crate::free_energy::{self, FreeEnergy, FreeEnergyParams, is_finite2};
use crate::gauss_newton;
use crate::global::{self, GlobalConfig, InferenceMode, MultiHypothesis};
use crate::hypotheses::Cover;
use crate::uncertainty::{self, Calibration, Ellipse, Mat2};

/// Longest context memory accepted (the window is allocated up front).
pub const MAX_MEMORY: usize = 1 << 20;

/// Most belief hypotheses a config may ask for (`global.hypotheses`; each
/// is a decoder evaluation per step, and they are allocated up front).
pub const MAX_HYPOTHESES: usize = 1 << 16;

/// How far a belief may go beyond the area, in area extents per axis: a
/// normalised coordinate must stay within `[-M, 1 + M]` (with the thesis'
/// 16 m area, 160 m beyond its edge). Reset beliefs beyond it are refused;
/// thesis-mode updates beyond it are discarded as diverged.
pub const MAX_BELIEF_EXCURSION: f64 = 10.0;

/// Whether a normalised belief lies within the excursion box.
fn within_excursion(u: [f64; 2]) -> bool {
    u.iter()
        .all(|v| (-MAX_BELIEF_EXCURSION..=1.0 + MAX_BELIEF_EXCURSION).contains(v))
}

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
    /// The inference: `thesis` (default) or `global`.
    pub mode: InferenceMode,
    /// Parameters of the `global` mode.
    pub global: GlobalConfig,
    /// Noise models of the Laplace covariance: none (uncalibrated), one for
    /// every decoder, or one per decoder (index = context).
    pub calibration: Vec<Calibration>,
    /// Thesis mode: also report the Laplace covariance (one more Jacobian
    /// call per step). The global mode always reports it.
    pub uncertainty: bool,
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
            mode: InferenceMode::Thesis,
            global: GlobalConfig::default(),
            calibration: Vec::new(),
            uncertainty: false,
        }
    }
}

impl AgentConfig {
    /// The thesis appendix A (same as `Default`).
    pub fn thesis() -> Self {
        Self::default()
    }

    /// The `global` mode with default [`GlobalConfig`] (the thesis' scalars
    /// otherwise; `Sigma_o` only scales the reported free energy there).
    pub fn global() -> Self {
        Self::default().with_mode(InferenceMode::Global)
    }

    /// Sets the inference mode.
    #[must_use]
    pub fn with_mode(mut self, mode: InferenceMode) -> Self {
        self.mode = mode;
        self
    }

    /// Sets the global-mode parameters.
    #[must_use]
    pub fn with_global(mut self, global: GlobalConfig) -> Self {
        self.global = global;
        self
    }

    /// Sets the noise models (see [`AgentConfig::calibration`]).
    #[must_use]
    pub fn with_calibration(mut self, calibration: Vec<Calibration>) -> Self {
        self.calibration = calibration;
        self
    }

    /// Sets whether the thesis mode reports the covariance.
    #[must_use]
    pub fn with_uncertainty(mut self, on: bool) -> Self {
        self.uncertainty = on;
        self
    }

    /// The noise model of decoder `context`.
    pub fn calibration_for(&self, context: usize) -> Calibration {
        match self.calibration.len() {
            0 => Calibration::default(),
            1 => self.calibration[0].clone(),
            _ => self.calibration.get(context).cloned().unwrap_or_default(),
        }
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
    /// `max_delta` finite and `> 0`, the global parameters (at most
    /// [`MAX_HYPOTHESES`] hypotheses) and every calibration.
    pub fn validate(&self) -> Result<()> {
        self.params().validate()?;
        if self.memory == 0 || self.memory > MAX_MEMORY {
            return Err(AgentError::Invalid(format!(
                "memory = {} must be within 1..={MAX_MEMORY}",
                self.memory
            )));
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
        self.global.validate()?;
        if self.global.hypotheses > MAX_HYPOTHESES {
            return Err(AgentError::Invalid(format!(
                "global.hypotheses = {} exceeds the limit of {MAX_HYPOTHESES}",
                self.global.hypotheses
            )));
        }
        for c in &self.calibration {
            c.validate()?;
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
    /// `false` when the update was non-finite (or, thesis mode, diverged)
    /// and discarded.
    pub finite: bool,
    /// Global mode: replaced by a fresh cover point this step (`belief` is
    /// the new point).
    #[serde(default)]
    pub resampled: bool,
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

/// Which parts of a step were non-finite (or diverged) and discarded: the
/// error state of a step record. [`Health::is_ok`] is `false` when anything
/// was.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Health {
    /// Hypotheses whose update was discarded because its free energy, its
    /// gradient (the belief rate) or its new belief was not finite.
    pub nonfinite_hypotheses: Vec<usize>,
    /// Thesis mode: hypotheses whose finite update would have left the
    /// [`MAX_BELIEF_EXCURSION`] box; the previous belief was kept.
    #[serde(default)]
    pub diverged_hypotheses: Vec<usize>,
    /// The action rate was non-finite; the action was not updated.
    pub nonfinite_action: bool,
    /// The classifier logits were non-finite; the memory was not updated.
    pub nonfinite_classifier: bool,
}

impl Health {
    /// `true` when nothing was discarded.
    pub fn is_ok(&self) -> bool {
        self.nonfinite_hypotheses.is_empty()
            && self.diverged_hypotheses.is_empty()
            && !self.nonfinite_action
            && !self.nonfinite_classifier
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
    /// Laplace posterior covariance of `belief_m`, metres^2 (global mode
    /// always; thesis mode with [`AgentConfig::uncertainty`]); `None` when
    /// `J^T J` is singular.
    #[serde(default)]
    pub covariance_m: Option<Mat2>,
    /// The 95% ellipse of `covariance_m` around `belief_m`.
    #[serde(default)]
    pub ellipse_95: Option<Ellipse>,
    /// Global mode with a goal: the goal image's own localization, metres.
    #[serde(default)]
    pub goal_belief_m: Option<[f64; 2]>,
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
    global: GlobalState,
}

/// The goal image's own localization (global mode), cached per goal image
/// and decoder.
#[derive(Debug, Clone)]
struct GoalEstimate {
    image: Vec<f32>,
    context: usize,
    belief: [f64; 2],
}

/// State of the global mode between steps.
#[derive(Debug, Clone, Default)]
struct GlobalState {
    /// The hypotheses under LM descent, and the decoder they were built on;
    /// `None` until the first step after a reset.
    mh: Option<(MultiHypothesis, usize)>,
    /// Start from the seeded cover (after [`Agent::reset`]) instead of the
    /// given beliefs (after [`Agent::reset_hypotheses`]).
    from_cover: bool,
    /// The commanded move of the last step, normalised: the motion
    /// prediction applied to every hypothesis before the next step.
    pending_shift: [f64; 2],
    goal: Option<GoalEstimate>,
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
    pub fn new(mut models: AgentModels, config: AgentConfig) -> Result<Self> {
        config.validate()?;
        // The global mode's Jacobian setting, on every model that has one.
        for d in &mut models.decoders {
            if let Some(m) = d.with_jacobian_precision(config.global.jacobian) {
                *d = m;
            }
        }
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
        let nc = config.calibration.len();
        if nc > 1 && nc != models.decoders.len() {
            return Err(AgentError::Invalid(format!(
                "{nc} calibrations for {} decoders (give 0, 1 or one per decoder)",
                models.decoders.len()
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
            global: GlobalState::default(),
        })
    }

    /// Starts a run: one belief at `belief_m` (metres) and the action at the
    /// same position (the thesis starts `mu` and `a` at the true start pose);
    /// empties the context memory.
    ///
    /// Global mode: the beliefs are the `K` points of the seeded cover
    /// ([`GlobalConfig::hypotheses`], [`GlobalConfig::seed`]), whatever
    /// `belief_m` is; only the action starts at `belief_m`.
    pub fn reset(&mut self, belief_m: [f64; 2]) -> Result<()> {
        self.reset_hypotheses(&[belief_m], belief_m)?;
        if self.config.mode == InferenceMode::Global {
            let g = &self.config.global;
            self.mu = Cover::new(g.seed).take(g.hypotheses);
            self.global.from_cover = true;
        }
        Ok(())
    }

    /// Starts a run with `K >= 1` belief hypotheses (metres) and the action
    /// at `action_m` (metres, clipped to the action bounds).
    ///
    /// Errors ([`AgentError::Invalid`]) on no hypotheses, a non-finite
    /// position, or a belief beyond the [`MAX_BELIEF_EXCURSION`] box.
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
        let mu: Vec<[f64; 2]> = beliefs_m.iter().map(|b| self.normalize(*b)).collect();
        if let Some(i) = mu.iter().position(|u| !within_excursion(*u)) {
            return Err(AgentError::Invalid(format!(
                "belief {:?} m is more than {MAX_BELIEF_EXCURSION} area extents outside the area {:?}",
                beliefs_m[i],
                self.models.area.as_array()
            )));
        }
        self.mu = mu;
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
        self.global = GlobalState::default();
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
        let context_record = |ratios| ContextRecord {
            active: context,
            switched: context != previous,
            label,
            probabilities: probabilities.clone(),
            ratios,
        };
        if self.config.mode == InferenceMode::Global {
            return self.step_global(
                decoder.as_ref(),
                &o,
                goal,
                truth_m,
                (context, memory, &context_record),
                health,
            );
        }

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
            if !(eval.free_energy[i].total.is_finite() && is_finite2(*r) && is_finite2(next)) {
                health.nonfinite_hypotheses.push(i);
            } else if !within_excursion(next) {
                health.diverged_hypotheses.push(i);
            } else {
                *m = next;
            }
        }
        let finite = |i: usize| {
            !health.nonfinite_hypotheses.contains(&i) && !health.diverged_hypotheses.contains(&i)
        };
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
                    resampled: false,
                }
            })
            .collect();
        let prediction = eval.prediction.narrow(0, best, 1)?;
        let ratios = memory
            .as_ref()
            .map(ContextMemory::ratios)
            .unwrap_or_default();
        // Optional Laplace covariance at the reported belief (not part of the
        // thesis update: one more Jacobian call).
        let covariance_m = if self.config.uncertainty {
            let (lin, _) = gauss_newton::linearise(decoder.as_ref(), &[mu[best]], &o)?;
            self.covariance_m(context, &lin[0])
        } else {
            None
        };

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
            context: context_record(ratios),
            health,
            ellipse_95: covariance_m.and_then(|c| uncertainty::ellipse(h.belief_m, c, 0.95)),
            covariance_m,
            goal_belief_m: None,
            hypotheses,
        })
    }

    /// The calibrated Laplace covariance (metres^2) of a fit by decoder
    /// `context`.
    fn covariance_m(&self, context: usize, lin: &gauss_newton::Linearisation) -> Option<Mat2> {
        let n = self.shape.iter().product();
        self.config
            .calibration_for(context)
            .covariance(lin, n)
            .map(|c| uncertainty::to_metres(c, &self.models.area))
    }

    /// One step of the global mode (see [`crate::global`] and the module
    /// docs): works on copies and commits them at the end.
    fn step_global(
        &mut self,
        decoder: &dyn GenerativeModel,
        o: &Tensor,
        goal: Option<&Goal>,
        truth_m: Option<[f64; 2]>,
        (context, memory, context_record): (
            usize,
            Option<ContextMemory>,
            &dyn Fn(Vec<f64>) -> ContextRecord,
        ),
        mut health: Health,
    ) -> Result<StepRecord> {
        let gcfg = self.config.global;
        let n: usize = self.shape.iter().product();
        let mut state = self.global.clone();
        // The hypotheses: continue, or (after a reset or a context switch)
        // start from the cover or the current beliefs. The motion prediction
        // of the last commanded move shifts them and relinearises on `o`.
        let mut mh = match state.mh.take() {
            Some((mut mh, c)) if c == context => {
                if state.pending_shift != [0.0, 0.0] {
                    mh.shift(decoder, state.pending_shift, o)?;
                }
                mh
            }
            _ => {
                let shifted: Vec<[f64; 2]> = self
                    .mu
                    .iter()
                    .map(|m| [m[0] + state.pending_shift[0], m[1] + state.pending_shift[1]])
                    .collect();
                let initial = (!state.from_cover || self.steps > 0).then_some(shifted.as_slice());
                MultiHypothesis::new(decoder, o, &gcfg, initial)?
            }
        };
        state.pending_shift = [0.0, 0.0];
        let prior = mh.state().beliefs().to_vec();

        // The goal's own localization, once per goal image and decoder.
        if let Some(g) = goal {
            let image = g.image().flatten_all()?.to_vec1::<f32>()?;
            let cached = state
                .goal
                .as_ref()
                .is_some_and(|e| e.context == context && e.image == image);
            if !cached {
                let gm = global::localize(decoder, g.image(), &gcfg, gcfg.goal_steps)?;
                state.goal = Some(GoalEstimate {
                    image,
                    context,
                    belief: gm.best_belief(),
                });
            }
        } else {
            state.goal = None;
        }

        // Perception: one batched LM step on eq. 3's free energy (no goal
        // attractor: the goal acts through the action only).
        let multi = mh.step(decoder, o)?;
        let best = mh.best();
        let st = mh.state();
        let mu = st.beliefs().to_vec();
        let lins = st.linearisations();
        let fe = |sq: f64| FreeEnergy::from_squared_errors(sq, None, n, &self.params);
        for (i, l) in lins.iter().enumerate() {
            if !(l.is_finite() && is_finite2(mu[i])) {
                health.nonfinite_hypotheses.push(i);
            }
        }

        // The action (see the module docs, "Global mode").
        let mut next_action = self.action;
        let mut goal_belief_m = None;
        let action = match (&state.goal, goal) {
            (Some(est), Some(_)) => {
                goal_belief_m = Some(self.denormalize(est.belief));
                let (a, action, shift) = self.global_action(est.belief, mu[best], &gcfg);
                next_action = a;
                state.pending_shift = shift;
                Some(action)
            }
            _ => None,
        };
        let goal_mse = match goal {
            Some(g) => {
                let e = g.image().broadcast_sub(&st.predictions()[best])?;
                Some(
                    e.sqr()?
                        .sum_all()?
                        .to_dtype(DType::F64)?
                        .to_scalar::<f64>()?
                        / n as f64,
                )
            }
            None => None,
        };

        let hypotheses: Vec<HypothesisRecord> = (0..mu.len())
            .map(|i| {
                let belief_m = self.denormalize(mu[i]);
                HypothesisRecord {
                    prior: prior[i],
                    belief: mu[i],
                    belief_m,
                    free_energy: fe(lins[i].sq_error),
                    mse: lins[i].sq_error / n as f64,
                    pose_error_m: truth_m.map(|t| (belief_m[0] - t[0]).hypot(belief_m[1] - t[1])),
                    finite: !health.nonfinite_hypotheses.contains(&i),
                    resampled: multi.resampled.contains(&i),
                }
            })
            .collect();
        let covariance_m = self.covariance_m(context, &lins[best]);
        let prediction = st.predictions()[best].clone();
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
        state.mh = Some((mh, context));
        self.global = state;
        let h = &hypotheses[best];
        Ok(StepRecord {
            step: self.steps,
            best,
            belief: h.belief,
            belief_m: h.belief_m,
            free_energy: h.free_energy,
            mse: h.mse,
            goal_mse,
            pose_error_m: h.pose_error_m,
            action,
            context: context_record(ratios),
            ellipse_95: covariance_m.and_then(|c| uncertainty::ellipse(h.belief_m, c, 0.95)),
            covariance_m,
            goal_belief_m,
            health,
            hypotheses,
        })
    }

    /// Global-mode action toward the localized goal `goal` from the belief
    /// `belief` (both normalised): the next absolute action state, the
    /// action, and the commanded move (normalised) for the motion
    /// prediction. See the module docs, "Global mode".
    fn global_action(
        &self,
        goal: [f64; 2],
        belief: [f64; 2],
        gcfg: &GlobalConfig,
    ) -> ([f64; 2], AgentAction, [f64; 2]) {
        let (w, h) = self.models.area.extent();
        let mut d = [goal[0] - belief[0], goal[1] - belief[1]];
        // Perception first: no move until the belief has settled.
        if self.steps < gcfg.settle_steps {
            d = [0.0, 0.0];
        }
        let len_m = (d[0] * w).hypot(d[1] * h);
        // Arrived: stop (see `GlobalConfig::arrive_m`).
        if len_m < gcfg.arrive_m {
            d = [0.0, 0.0];
        }
        if len_m > gcfg.max_move_m {
            let s = gcfg.max_move_m / len_m;
            d = [d[0] * s, d[1] * s];
        }
        match self.config.action_mode {
            ActionMode::Absolute => {
                let [lo, hi] = self.config.action_bounds;
                let a = [
                    (self.action[0] + d[0]).clamp(lo, hi),
                    (self.action[1] + d[1]).clamp(lo, hi),
                ];
                let shift = [a[0] - self.action[0], a[1] - self.action[1]];
                let action = AgentAction::Absolute {
                    normalised: a,
                    target_m: self.denormalize(a),
                };
                (a, action, shift)
            }
            ActionMode::Delta => {
                let m = self.config.max_delta;
                let d = [d[0].clamp(-m, m), d[1].clamp(-m, m)];
                let action = AgentAction::Delta {
                    normalised: d,
                    offset_m: [d[0] * w, d[1] * h],
                };
                (self.action, action, d)
            }
        }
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
