//! The agent's configuration: the thesis' scalars (appendix A), how actions
//! are expressed, which perception and policy run ([`InferenceMode`]) and
//! the parameters of the multi-hypothesis search ([`GlobalConfig`]).
//!
//! [`InferenceMode`] is read once, by `Agent::new`, to build the agent's
//! parts: `thesis` is the perception `GradientDescent` with the policy
//! `ActiveInference` (eqs. 3-7), `global` is `MultiHypothesisSearch` with
//! `GoalSeeking`.

use serde::{Deserialize, Serialize};

use crate::context::EvidenceConfig;
use crate::driving::DriveParams;
use crate::error::{AgentError, Result};
use crate::free_energy::FreeEnergyParams;
use crate::gauss_newton::LmParams;
use crate::hypotheses::ResampleParams;
use crate::hypothesis_weights::HypothesisFilter;
pub use crate::policy_rule::PolicyRule;
use crate::uncertainty::Calibration;
use aifnav_nn::jacobian_pass::JacobianPrecision;

/// How the action of eqs. 6-7 is handed to the world: the env's own action
/// modes, `Absolute` (the thesis: `a` is the absolute target position, the
/// agent's default) or `Delta` (a relative move `dt * a_dot`, in metres).
pub use aifnav_env::ActionMode;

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

/// Whether a normalised belief's position lies within the excursion box (a
/// heading is wrapped, never out of range).
pub(crate) fn within_excursion<const D: usize>(u: [f64; D]) -> bool {
    u[..crate::pose::POSITION]
        .iter()
        .all(|v| (-MAX_BELIEF_EXCURSION..=1.0 + MAX_BELIEF_EXCURSION).contains(v))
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
    /// How the active context is chosen ([`ContextRule`]).
    pub context: ContextRule,
    /// The temperature `T` of the classifier's probabilities in the
    /// evidence filter (`softmax(logits / T)`, fitted on held-out frames so
    /// that they are calibrated; 1 = as trained). The vote uses labels only.
    pub classifier_temperature: f64,
    /// Global mode: the temperature `tau` of the hypotheses' weights (a
    /// tempered likelihood, the noise model's pixel variance times `tau`,
    /// in the weights and in the expected-free-energy policy's predicted
    /// outcomes): a decoder's errors are not independent pixel noise, and
    /// between aliased poses its bias alone would pick a mode. Fitted on
    /// held-out frames by held-out NLL (`aifnav reproduce --only active`);
    /// 1 = the calibrated noise model as it is.
    pub hypothesis_temperature: f64,
    /// Global mode: the hypotheses' weights as a filter over steps
    /// ([`HypothesisFilter`]: the last weights and a motion model as the
    /// prior); `None` (the default) = the weights of each frame alone.
    pub hypothesis_filter: Option<HypothesisFilter>,
    /// How actions are chosen ([`PolicyRule`]).
    pub policy: PolicyRule,
}

/// How the agent chooses its context among the bank's decoders.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "rule", deny_unknown_fields)]
pub enum ContextRule {
    /// The thesis mode's rule is the vote; the global mode's the evidence
    /// filter (default settings) when every decoder's calibration has its
    /// fit statistics, else the vote.
    #[default]
    Auto,
    /// The thesis (eqs. 8-9): the mode of the classifier's last `memory`
    /// labels ([`crate::context::ClassifierVote`]).
    Vote,
    /// The posterior of the evidence filter ([`crate::context::EvidenceFilter`]):
    /// needs every decoder's calibration with its fit statistics.
    Evidence(EvidenceConfig),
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
            context: ContextRule::Auto,
            classifier_temperature: 1.0,
            hypothesis_temperature: 1.0,
            hypothesis_filter: None,
            policy: PolicyRule::Auto,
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
        if let ContextRule::Evidence(e) = &self.context {
            e.validate()?;
        }
        if let PolicyRule::ExpectedFreeEnergy(e) = &self.policy {
            e.validate()?;
            if self.mode != InferenceMode::Global {
                return Err(AgentError::Invalid(
                    "the expected-free-energy policy weighs the global mode's hypotheses: \
                     it needs mode = global"
                        .into(),
                ));
            }
        }
        if let PolicyRule::ScriptedMoves(m) = &self.policy {
            m.validate()?;
        }
        if self.policy != PolicyRule::Auto && self.action_mode != ActionMode::Delta {
            return Err(AgentError::Invalid(format!(
                "the {} policy moves by relative steps: it needs action_mode = delta, not {:?}",
                self.policy.name(),
                self.action_mode
            )));
        }
        if !(self.hypothesis_temperature.is_finite() && self.hypothesis_temperature > 0.0) {
            return Err(AgentError::Invalid(format!(
                "hypothesis_temperature must be finite and > 0, got {}",
                self.hypothesis_temperature
            )));
        }
        if let Some(f) = &self.hypothesis_filter {
            f.validate()?;
        }
        if !(self.classifier_temperature.is_finite() && self.classifier_temperature > 0.0) {
            return Err(AgentError::Invalid(format!(
                "classifier_temperature must be finite and > 0, got {}",
                self.classifier_temperature
            )));
        }
        Ok(())
    }

    /// Sets the context rule.
    #[must_use]
    pub fn with_context(mut self, rule: ContextRule) -> Self {
        self.context = rule;
        self
    }

    /// Sets the filter of the hypotheses' weights.
    #[must_use]
    pub fn with_hypothesis_filter(mut self, filter: Option<HypothesisFilter>) -> Self {
        self.hypothesis_filter = filter;
        self
    }

    /// Sets the temperature of the hypotheses' weights.
    #[must_use]
    pub fn with_hypothesis_temperature(mut self, tau: f64) -> Self {
        self.hypothesis_temperature = tau;
        self
    }

    /// Sets the policy rule.
    #[must_use]
    pub fn with_policy(mut self, rule: PolicyRule) -> Self {
        self.policy = rule;
        self
    }
}

/// Which inference [`crate::Agent::step`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InferenceMode {
    /// The thesis: Euler steps of eqs. 3-7 from the given beliefs.
    #[default]
    Thesis,
    /// Multi-hypothesis LM inference and goal localization ([`GlobalConfig`]).
    Global,
}

/// The most LM steps per frame [`GlobalConfig::validate`] accepts (each is
/// one decoder call on the `K` hypotheses).
pub const MAX_LM_STEPS_PER_FRAME: usize = 100;

/// Parameters of the global mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GlobalConfig {
    /// Number of hypotheses `K` of the cover (>= 1; 16-64 are sensible).
    pub hypotheses: usize,
    /// Seed of the cover's rotation.
    pub seed: u64,
    /// Levenberg-Marquardt parameters.
    pub lm: LmParams,
    /// Pruning and resampling.
    pub resample: ResampleParams,
    /// LM steps of the hypotheses on each frame (>= 1; 1 = one step per
    /// frame, the reproduction's setting). The weights are a posterior over
    /// modes only where each mode's fit has converged: after one step from
    /// the cover the best-converged hypothesis takes all the weight even
    /// where the frame fits two poses equally (in `marked_wall` the weights'
    /// entropy at the first frame was below 0.1 nats in 95 of 100 runs), so
    /// the active-localization section takes 4.
    pub lm_steps_per_frame: usize,
    /// Steps of the goal image's own localization (navigation).
    pub goal_steps: usize,
    /// Navigation: largest move per step, metres.
    pub max_move_m: f64,
    /// Navigation: steps of perception before the first move (the belief
    /// must have found the robot before it can steer it).
    pub settle_steps: usize,
    /// Navigation: no move while the belief is closer than this to the
    /// goal's, metres (the robot has arrived; it then stops instead of
    /// chasing millimetre jitter of the beliefs, and an unchanged frame costs
    /// no relinearisation). 0 = always move.
    pub arrive_m: f64,
    /// Navigation by driving (3-DoF poses, `action_mode = drive`).
    pub drive: DriveParams,
    /// How the decoders compute the Jacobian of the LM steps: `auto` (on
    /// AMX tiles where the CPU has them, else f32) or `f32`. `Agent::new`
    /// sets it on its decoders; the functions taking a model use the model
    /// as it is.
    pub jacobian: JacobianPrecision,
}

impl Default for GlobalConfig {
    /// 32 hypotheses, seed 0, default LM and resampling, 20 goal steps,
    /// moves of at most 2 m after 10 steps of perception, arrived within
    /// 1 cm, the Jacobian on AMX where present.
    fn default() -> Self {
        Self {
            hypotheses: 32,
            seed: 0,
            lm: LmParams::default(),
            resample: ResampleParams::default(),
            lm_steps_per_frame: 1,
            goal_steps: 20,
            max_move_m: 2.0,
            settle_steps: 10,
            arrive_m: 0.01,
            drive: DriveParams::default(),
            jacobian: JacobianPrecision::Auto,
        }
    }
}

impl GlobalConfig {
    /// Checks `hypotheses >= 1`, the LM and resampling parameters,
    /// `max_move_m` finite and `> 0` and `arrive_m` finite and `>= 0`.
    pub fn validate(&self) -> Result<()> {
        if self.hypotheses == 0 {
            return Err(AgentError::Invalid("global.hypotheses must be >= 1".into()));
        }
        if !(1..=MAX_LM_STEPS_PER_FRAME).contains(&self.lm_steps_per_frame) {
            return Err(AgentError::Invalid(format!(
                "global.lm_steps_per_frame must be in 1..={MAX_LM_STEPS_PER_FRAME}, got {}",
                self.lm_steps_per_frame
            )));
        }
        self.lm.validate()?;
        self.resample.validate()?;
        if !(self.max_move_m.is_finite() && self.max_move_m > 0.0) {
            return Err(AgentError::Invalid(format!(
                "global.max_move_m must be finite and > 0, got {}",
                self.max_move_m
            )));
        }
        if !(self.arrive_m.is_finite() && self.arrive_m >= 0.0) {
            return Err(AgentError::Invalid(format!(
                "global.arrive_m must be finite and >= 0, got {}",
                self.arrive_m
            )));
        }
        self.drive.validate()?;
        Ok(())
    }
}
