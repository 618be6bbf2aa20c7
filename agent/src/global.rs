//! Global (multi-hypothesis, second-order) inference: the `global` mode of
//! the agent, beyond the thesis.
//!
//! `K` beliefs start on a low-discrepancy cover of the area
//! ([`crate::hypotheses::Cover`]), all descend the sensory free energy of
//! eq. 3 together by Levenberg-Marquardt steps ([`crate::gauss_newton`]),
//! one decoder call on the `(K, 2)` batch per step, and every
//! [`ResampleParams::every`] steps duplicates and the worst are replaced by
//! fresh cover points ([`crate::hypotheses::select_for_resampling`]). The
//! reported belief is the hypothesis of lowest free energy. Plain gradient
//! descent from one start ends in local minima from far starts; LM from one
//! start moves only about an edge-blur width per step; the many starts are
//! the global part and LM the refiner (method-notes).

use aifnav_nn::jacobian_pass::JacobianPrecision;
use aifnav_nn::models::GenerativeModel;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use crate::agent::{Agent, AgentConfig, AgentModels, Observation, StepRecord};
use crate::error::{AgentError, Result};
use crate::gauss_newton::{LmOutcome, LmParams, LmState};
use crate::hypotheses::{Cover, ResampleParams, select_for_resampling};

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
            goal_steps: 20,
            max_move_m: 2.0,
            settle_steps: 10,
            arrive_m: 0.01,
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
        Ok(())
    }
}

/// What one [`MultiHypothesis::step`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStep {
    /// The LM outcome of every hypothesis.
    pub outcomes: Vec<LmOutcome>,
    /// Hypotheses replaced by fresh cover points after the LM step.
    pub resampled: Vec<usize>,
}

/// `K` hypotheses under LM descent with pruning and resampling.
#[derive(Debug, Clone)]
pub struct MultiHypothesis {
    lm: LmState,
    cover: Cover,
    config: GlobalConfig,
    steps: usize,
}

impl MultiHypothesis {
    /// Starts at `initial` beliefs (normalised), or at the first
    /// `config.hypotheses` points of the seeded cover; resampling continues
    /// the cover. One Jacobian call.
    pub fn new(
        model: &dyn GenerativeModel,
        obs: &Tensor,
        config: &GlobalConfig,
        initial: Option<&[[f64; 2]]>,
    ) -> Result<Self> {
        config.validate()?;
        let mut cover = Cover::new(config.seed);
        let start = match initial {
            Some(m) => m.to_vec(),
            None => cover.take(config.hypotheses),
        };
        Ok(Self {
            lm: LmState::new(model, &start, obs, &config.lm)?,
            cover,
            config: *config,
            steps: 0,
        })
    }

    /// One LM step of all hypotheses against `obs` (relinearising first if
    /// it changed), then resampling when due.
    pub fn step(&mut self, model: &dyn GenerativeModel, obs: &Tensor) -> Result<MultiStep> {
        self.lm.set_observation(model, obs)?;
        let outcomes = self.lm.step(model, &self.config.lm)?;
        self.steps += 1;
        let mut resampled = Vec::new();
        let r = &self.config.resample;
        if r.every > 0 && self.steps.is_multiple_of(r.every) {
            let energy: Vec<f64> = self
                .lm
                .linearisations()
                .iter()
                .map(|l| l.sq_error)
                .collect();
            resampled = select_for_resampling(self.lm.beliefs(), &energy, r);
            let fresh = self.cover.take(resampled.len());
            self.lm
                .replace(model, &resampled, &fresh, &self.config.lm)?;
        }
        Ok(MultiStep {
            outcomes,
            resampled,
        })
    }

    /// Moves every hypothesis by `shift` (normalised; the motion prediction
    /// of a commanded move) and relinearises against `obs`.
    pub fn shift(
        &mut self,
        model: &dyn GenerativeModel,
        shift: [f64; 2],
        obs: &Tensor,
    ) -> Result<()> {
        self.lm.shift(model, shift, obs)
    }

    /// The LM state (beliefs, linearisations, predictions, damping).
    pub fn state(&self) -> &LmState {
        &self.lm
    }

    /// Index of the lowest free-energy hypothesis.
    pub fn best(&self) -> usize {
        self.lm.best()
    }

    /// The best belief, normalised.
    pub fn best_belief(&self) -> [f64; 2] {
        self.lm.beliefs()[self.best()]
    }

    /// Steps taken.
    pub fn steps(&self) -> usize {
        self.steps
    }
}

/// Localizes one observation from the whole area: `steps` steps of
/// [`MultiHypothesis`] from the seeded cover; returns the final state (its
/// [`MultiHypothesis::best_belief`] is the answer). `steps * K`
/// hypothesis-steps in `steps + 1 + resamplings` decoder calls.
pub fn localize(
    model: &dyn GenerativeModel,
    obs: &Tensor,
    config: &GlobalConfig,
    steps: usize,
) -> Result<MultiHypothesis> {
    let mut mh = MultiHypothesis::new(model, obs, config, None)?;
    for _ in 0..steps {
        mh.step(model, obs)?;
    }
    Ok(mh)
}

/// Localizes one observation from anywhere through the agent: an [`Agent`]
/// on `models` with `config` in the global mode (`config.mode` is set to
/// [`InferenceMode::Global`]; everything else, e.g. `config.global` and
/// `config.calibration`, is used as given), reset to the seeded cover, then
/// `steps` perception steps on `obs` (classifier and context memory
/// included). Returns every step's record: the best belief (metres), its
/// Laplace covariance and 95% ellipse, all hypotheses, and with `truth_m`
/// the errors. The run is deterministic given `config.global.seed`.
pub fn global_localize(
    models: &AgentModels,
    obs: Observation<'_>,
    config: &AgentConfig,
    steps: usize,
    truth_m: Option<[f64; 2]>,
) -> Result<Vec<StepRecord>> {
    let config = config.clone().with_mode(InferenceMode::Global);
    let mut agent = Agent::new(models.clone(), config)?;
    // The beliefs come from the cover; the action state is unused.
    let (x, y) = models.area.denormalize(0.5, 0.5);
    agent.reset([x, y])?;
    let obs = obs.to_tensor()?;
    (0..steps)
        .map(|_| match truth_m {
            Some(t) => agent.step_with_truth(&obs, None, t),
            None => agent.step(&obs, None),
        })
        .collect()
}
