//! The free-energy agent: context -> perception -> policy.
//!
//! One [`Agent::step`] does, in the thesis' order:
//! 1. **context** ([`crate::context`]): which decoder explains the
//!    observation; the thesis labels it with the classifier (eq. 9) and votes
//!    over the last `n` labels (eq. 8);
//! 2. **perception** ([`crate::perception`]): update the pose beliefs under
//!    that decoder by descending free energy (eqs. 3-5, or the
//!    multi-hypothesis Levenberg-Marquardt search);
//! 3. **policy** ([`crate::policy`]): with a goal, choose the action (eqs.
//!    6-7, or localize the goal and move towards it).
//!
//! [`AgentConfig::mode`] picks the perception and policy once, in
//! [`Agent::new`]; `step` is the same for every choice and builds the
//! [`StepRecord`] once from the parts' outputs.
//!
//! The agent is generic over the pose dimension `D` ([`crate::pose`]):
//! [`Agent`] is the thesis' `D = 2` (position), `Agent<3>` adds the heading.
//! Beliefs are kept in normalised coordinates ([`PoseSpace`]: the position
//! in `[0, 1]^2` over the area, the thesis' `(p + 8) / 16`) in `f64`;
//! [`Agent::reset`] and the records also speak metres (and radians).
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
//! state, context memory included, unchanged: the parts step copies that are
//! kept only when the whole step succeeded.

use std::sync::Arc;

use aifnav_env::{Area, Frame};
use candle_core::Tensor;

use crate::config::{
    AgentConfig, InferenceMode, MAX_BELIEF_EXCURSION, PolicyRule, within_excursion,
};
mod evidence_step;
mod models;

pub use models::AgentModels;

use crate::context::{
    ClassifierVote, ContextInference, ContextMemory, ContextNoise, EvidenceFilter, FixedContext,
};
use crate::error::{AgentError, Result};
use crate::free_energy::{belief_tensor, is_finite};
use crate::gauss_newton::Linearisation;
use crate::hypothesis_weights::HypothesisWeights;
use crate::observation::{Goal, ObservedImage, prediction_frame};
use crate::perception::{
    BeliefStart, GradientDescent, MultiHypothesisSearch, Percept, Perception, PerceptionInput,
};
use crate::policy::{
    ActionSpace, ActiveInference, Decision, ExpectedFreeEnergy, GoalSeeking, Policy, PolicyInput,
    ScriptedMoves,
};
use crate::pose::PoseSpace;
use crate::pose::linalg::Mat;
use crate::record::{ContextRecord, Health, HypothesisRecord, StepRecord};
use crate::uncertainty;
use evidence_step::evidence_filter;

/// The free-energy agent over `D`-coordinate poses (see the module docs).
pub struct Agent<const D: usize = 2> {
    models: AgentModels,
    config: AgentConfig,
    shape: [usize; 3],
    area: Area,
    space: PoseSpace<D>,
    context: Box<dyn ContextInference>,
    /// The evidence filter, under [`crate::ContextRule::Evidence`] (then `context`
    /// is unused).
    evidence: Option<EvidenceFilter>,
    /// Under the evidence filter: each inactive context's own perception
    /// state, kept from when it was last active (`None`: never active since
    /// the reset, or the active one).
    parked: Vec<Option<Box<dyn Perception<D>>>>,
    perception: Box<dyn Perception<D>>,
    policy: Box<dyn Policy<D>>,
    steps: usize,
    prediction: Option<Tensor>,
    /// The hypotheses' last weights and the context they were of (the
    /// prior of [`crate::hypothesis_weights::HypothesisFilter`]).
    last_weights: Option<(usize, Vec<f64>)>,
}

impl<const D: usize> std::fmt::Debug for Agent<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("models", &self.models)
            .field("config", &self.config)
            .field("mu", &self.perception.beliefs())
            .field("action", &self.policy.action_state())
            .field("context", &self.context.active())
            .field("steps", &self.steps)
            .finish()
    }
}

impl Agent {
    /// The thesis' agent over positions `(x, y)` on `models` with `config`:
    /// [`Agent::for_poses`] with `D = 2`.
    pub fn new(models: AgentModels, config: AgentConfig) -> Result<Self> {
        Self::for_poses(models, config)
    }
}

impl<const D: usize> Agent<D> {
    /// An agent over `D`-coordinate poses on `models` with `config`, its
    /// belief and action at the centre of the area until [`Agent::reset`].
    ///
    /// Errors ([`AgentError::Invalid`]) on an invalid config, no decoders,
    /// decoders of different image shapes or of poses of other than `D`
    /// coordinates ([`aifnav_nn::models::GenerativeModel::pose_dim`]), an `initial_context`
    /// without a decoder, a classifier with more classes than decoders, or
    /// a degenerate area.
    pub fn for_poses(mut models: AgentModels, config: AgentConfig) -> Result<Self> {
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
        if let Some(i) = models.decoders.iter().position(|d| d.pose_dim() != D) {
            return Err(AgentError::Invalid(format!(
                "pose dimension mismatch: decoder {i} takes {}-coordinate poses, \
                 the agent infers {D}",
                models.decoders[i].pose_dim()
            )));
        }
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
        let context: Box<dyn ContextInference> = match &models.classifier {
            Some(c) if c.num_classes() == 0 || c.num_classes() > models.decoders.len() => {
                return Err(AgentError::Invalid(format!(
                    "the classifier has {} classes for {} decoders",
                    c.num_classes(),
                    models.decoders.len()
                )));
            }
            Some(c) => Box::new(ClassifierVote::new(
                Arc::clone(c),
                config.memory,
                config.initial_context,
            )?),
            None => Box::new(FixedContext(config.initial_context)),
        };
        let a = models.area.as_array();
        if !(a.iter().all(|v| v.is_finite()) && a[0] < a[1] && a[2] < a[3]) {
            return Err(AgentError::Invalid(format!("degenerate area {a:?}")));
        }
        let evidence = evidence_filter(&config, models.decoders.len(), shape.iter().product())?;
        // The one place the mode is read: it picks the parts.
        let params = config.params();
        let space = ActionSpace::new(&config, models.area);
        let perception: Box<dyn Perception<D>> = match config.mode {
            InferenceMode::Thesis => Box::new(GradientDescent::new(params, config.uncertainty)),
            InferenceMode::Global => Box::new(MultiHypothesisSearch::new(config.global, params)),
        };
        let policy: Box<dyn Policy<D>> = match (&config.policy, config.mode) {
            (PolicyRule::ExpectedFreeEnergy(e), _) => {
                Box::new(ExpectedFreeEnergy::new(space, e.clone(), config.global)?)
            }
            (PolicyRule::ScriptedMoves(m), _) => Box::new(ScriptedMoves::new(space, m)?),
            (PolicyRule::Auto, InferenceMode::Thesis) => {
                Box::new(ActiveInference::new(space, params))
            }
            (PolicyRule::Auto, InferenceMode::Global) => {
                Box::new(GoalSeeking::new(space, config.global))
            }
        };
        Ok(Self {
            parked: (0..models.decoders.len()).map(|_| None).collect(),
            area: models.area,
            space: PoseSpace::new(models.area),
            models,
            config,
            shape,
            context,
            evidence,
            perception,
            policy,
            steps: 0,
            prediction: None,
            last_weights: None,
        })
    }

    /// Starts a run: one belief at `belief_m` (metres) and the action at the
    /// same position (the thesis starts `mu` and `a` at the true start pose);
    /// empties the context memory.
    ///
    /// Global mode: the beliefs are the `K` points of the seeded cover
    /// ([`crate::GlobalConfig::hypotheses`], [`crate::GlobalConfig::seed`]),
    /// whatever `belief_m` is; only the action starts at `belief_m`.
    ///
    /// Errors ([`AgentError::Invalid`]) on a non-finite position or one
    /// beyond the [`MAX_BELIEF_EXCURSION`] box.
    pub fn reset(&mut self, belief_m: [f64; D]) -> Result<()> {
        let mu = self.checked_beliefs(&[belief_m], belief_m)?;
        self.start(BeliefStart::From(mu[0]), belief_m);
        Ok(())
    }

    /// Starts a run with `K >= 1` belief hypotheses (metres) and the action
    /// at `action_m` (metres, clipped to the action bounds).
    ///
    /// Errors ([`AgentError::Invalid`]) on no hypotheses, a non-finite
    /// position, or a belief beyond the [`MAX_BELIEF_EXCURSION`] box.
    pub fn reset_hypotheses(&mut self, beliefs_m: &[[f64; D]], action_m: [f64; D]) -> Result<()> {
        let mu = self.checked_beliefs(beliefs_m, action_m)?;
        self.start(BeliefStart::Given(mu), action_m);
        Ok(())
    }

    /// The beliefs `beliefs_m`, normalised, after checking them and the
    /// action position `action_m`.
    fn checked_beliefs(&self, beliefs_m: &[[f64; D]], action_m: [f64; D]) -> Result<Vec<[f64; D]>> {
        if beliefs_m.is_empty() {
            return Err(AgentError::Invalid(
                "at least one belief hypothesis is needed".into(),
            ));
        }
        if let Some(b) = beliefs_m
            .iter()
            .chain([&action_m])
            .find(|b| !is_finite(**b))
        {
            return Err(AgentError::Invalid(format!("non-finite position {b:?}")));
        }
        let mu: Vec<[f64; D]> = beliefs_m.iter().map(|b| self.space.normalize(*b)).collect();
        if let Some(i) = mu.iter().position(|u| !within_excursion(*u)) {
            return Err(AgentError::Invalid(format!(
                "belief {:?} m is more than {MAX_BELIEF_EXCURSION} area extents outside the area {:?}",
                beliefs_m[i],
                self.area.as_array()
            )));
        }
        Ok(mu)
    }

    /// Resets every part for a run from `start` with the action at
    /// `action_m`.
    fn start(&mut self, start: BeliefStart<D>, action_m: [f64; D]) {
        let space = ActionSpace::<D>::new(&self.config, self.area);
        self.perception.reset(start);
        self.policy
            .reset(space.clip(self.space.normalize(action_m)));
        self.context.reset();
        if let Some(f) = &mut self.evidence {
            f.reset();
        }
        self.parked.iter_mut().for_each(|p| *p = None);
        self.steps = 0;
        self.prediction = None;
        self.last_weights = None;
    }

    /// One step without ground truth (see the module docs). `goal = None` is
    /// perceptual inference (eqs. 3-4) and returns no action; a goal adds the
    /// attractor and the action (eqs. 5-7).
    pub fn step<'a>(
        &mut self,
        obs: impl Into<ObservedImage<'a>>,
        goal: Option<&Goal>,
    ) -> Result<StepRecord<D>> {
        self.step_inner(obs.into(), goal, None)
    }

    /// [`Agent::step`], also reporting the belief's position error in metres
    /// against the true pose `truth_m`.
    pub fn step_with_truth<'a>(
        &mut self,
        obs: impl Into<ObservedImage<'a>>,
        goal: Option<&Goal>,
        truth_m: [f64; D],
    ) -> Result<StepRecord<D>> {
        if !is_finite(truth_m) {
            let what = if D == 2 {
                "position"
            } else {
                "position and heading"
            };
            return Err(AgentError::Invalid(format!(
                "non-finite true {what} {truth_m:?}"
            )));
        }
        self.step_inner(obs.into(), goal, Some(truth_m))
    }

    fn step_inner(
        &mut self,
        obs: ObservedImage<'_>,
        goal: Option<&Goal>,
        truth_m: Option<[f64; D]>,
    ) -> Result<StepRecord<D>> {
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
        // Each part steps a copy; the copies are kept at the end, so an `Err`
        // leaves the agent as it was.
        let previous = self.context();
        let mut context = self.context.clone_box();
        let mut parked: Vec<Option<Box<dyn Perception<D>>>> = self
            .parked
            .iter()
            .map(|p| p.as_ref().map(|p| p.clone_box()))
            .collect();
        let (c, mut perception, evidence) = match &self.evidence {
            None => (context.infer(&o)?, self.perception.clone_box(), None),
            Some(filter) => {
                let (c, perception, filter) = self.infer_by_evidence(filter, &o, &mut parked)?;
                (c, perception, Some(filter))
            }
        };
        let unknown = evidence.as_ref().is_some_and(EvidenceFilter::is_unknown);
        let model = Arc::clone(&self.models.decoders[c.active]);
        let percept = perception.perceive(PerceptionInput {
            model: model.as_ref(),
            context: c.active,
            obs: &o,
            goal: goal.map(Goal::image),
            steps: self.steps,
        })?;
        let weights = match self.config.mode {
            InferenceMode::Global => self.hypothesis_weights(c.active, &percept),
            InferenceMode::Thesis => None,
        };
        let mut policy = self.policy.clone_box();
        // A frame no known context explains moves nothing: no action (the
        // perception searches on; the last explaining state is parked).
        let decision = if unknown {
            Decision::default()
        } else {
            policy.act(PolicyInput {
                model: model.as_ref(),
                context: c.active,
                goal,
                percept: &percept,
                steps: self.steps,
                weights: weights.as_ref(),
            })?
        };
        perception.predict_motion(decision.motion);
        for p in parked.iter_mut().flatten() {
            p.predict_motion(decision.motion);
        }
        let covariance_m = percept
            .linearisation
            .as_ref()
            .and_then(|l| self.covariance_m(c.active, l));
        let hypotheses: Vec<HypothesisRecord<D>> = percept
            .hypotheses
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let belief_m = self.space.denormalize(h.belief);
                HypothesisRecord {
                    prior: h.prior,
                    prior_m: self.space.denormalize(h.prior),
                    belief: h.belief,
                    belief_m,
                    free_energy: h.free_energy,
                    mse: h.mse,
                    pose_error_m: truth_m.map(|t| PoseSpace::<D>::position_distance(&belief_m, &t)),
                    finite: !h.discarded,
                    resampled: h.resampled,
                    weight: weights.as_ref().map(|w| w.weights[i]),
                }
            })
            .collect();
        let health = Health {
            nonfinite_hypotheses: percept.nonfinite,
            diverged_hypotheses: percept.diverged,
            nonfinite_action: decision.nonfinite,
            nonfinite_classifier: c.nonfinite,
        };

        // Commit.
        self.context = context;
        if let Some(f) = evidence {
            self.evidence = Some(f);
        }
        self.parked = parked;
        self.perception = perception;
        if !unknown {
            self.policy = policy;
        }
        self.prediction = Some(percept.prediction);
        self.last_weights = weights.as_ref().map(|w| (c.active, w.weights.clone()));
        self.steps += 1;
        let best = percept.best;
        let h = &hypotheses[best];
        Ok(StepRecord {
            step: self.steps,
            best,
            belief: h.belief,
            belief_m: h.belief_m,
            free_energy: h.free_energy,
            mse: h.mse,
            goal_mse: percept.goal_mse,
            pose_error_m: h.pose_error_m,
            action: decision.action,
            context: ContextRecord {
                active: c.active,
                switched: c.active != previous,
                label: c.label,
                probabilities: c.probabilities,
                ratios: c.ratios,
                evidence: c.evidence,
            },
            health,
            ellipse_95: covariance_m.and_then(|cov| uncertainty::ellipse(h.belief_m, cov, 0.95)),
            hypothesis_entropy: weights.as_ref().map(|w| w.entropy),
            covariance_m,
            policy: decision.record,
            hypotheses,
        })
    }

    /// The weights of the percept's hypotheses under decoder `context`'s
    /// noise model ([`ContextNoise::for_fits`]: the evidence filter's
    /// likelihood), tempered by `hypothesis_temperature`; `None` when no
    /// hypothesis fits finitely.
    fn hypothesis_weights(
        &self,
        context: usize,
        percept: &Percept<D>,
    ) -> Option<HypothesisWeights> {
        let mse: Vec<f64> = percept.hypotheses.iter().map(|h| h.mse).collect();
        let discarded: Vec<bool> = percept.hypotheses.iter().map(|h| h.discarded).collect();
        let n = self.shape.iter().product();
        let mut noise =
            ContextNoise::for_fits(&self.config.calibration_for(context), n, &mse, &discarded)
                .ok()?;
        noise.pixel_variance *= self.config.hypothesis_temperature;
        let log_prior = self.config.hypothesis_filter.and_then(|f| {
            let (c, last) = self.last_weights.as_ref()?;
            if *c != context || last.len() != percept.hypotheses.len() {
                return None;
            }
            // The last poses moved by the commanded move (each
            // hypothesis' `prior`, resampled or not), stopped at the area's
            // edge as the env stops the robot (the LM's bounds), and the
            // poses now after this frame's LM steps.
            let bounds = self.config.global.lm.bounds;
            let moved: Vec<[f64; D]> = percept
                .hypotheses
                .iter()
                .map(|h| {
                    self.space
                        .denormalize(PoseSpace::<D>::clamp_position(h.prior, bounds))
                })
                .collect();
            let now: Vec<[f64; D]> = percept
                .hypotheses
                .iter()
                .map(|h| self.space.denormalize(h.belief))
                .collect();
            Some(f.log_prior(last, &moved, &now))
        });
        HypothesisWeights::with_prior(noise, &mse, &discarded, log_prior.as_deref()).ok()
    }

    /// The calibrated Laplace covariance (metres^2) of a fit by decoder
    /// `context`.
    fn covariance_m(&self, context: usize, lin: &Linearisation<D>) -> Option<Mat<D>> {
        let n = self.shape.iter().product();
        self.config
            .calibration_for(context)
            .covariance(lin, n)
            .map(|c| uncertainty::to_metres(c, &self.area))
    }

    /// The reported belief (lowest free energy at the last step), normalised.
    pub fn belief(&self) -> [f64; D] {
        self.perception.beliefs()[self.perception.best()]
    }

    /// The reported belief in metres.
    pub fn belief_m(&self) -> [f64; D] {
        self.space.denormalize(self.belief())
    }

    /// All belief hypotheses, normalised.
    pub fn hypotheses(&self) -> &[[f64; D]] {
        self.perception.beliefs()
    }

    /// The pose space of the beliefs (normalisation over the area).
    pub fn pose_space(&self) -> &PoseSpace<D> {
        &self.space
    }

    /// The absolute action `a`, normalised (unused in `Delta` mode).
    pub fn action(&self) -> [f64; D] {
        self.policy.action_state()
    }

    /// The active context (decoder index); under the evidence filter the
    /// most probable known context.
    pub fn context(&self) -> usize {
        match &self.evidence {
            Some(f) => f.best_known(),
            None => self.context.active(),
        }
    }

    /// The evidence filter called the last frame unexplained by every
    /// known context (always `false` under the vote).
    pub fn context_unknown(&self) -> bool {
        self.evidence
            .as_ref()
            .is_some_and(EvidenceFilter::is_unknown)
    }

    /// The evidence filter, under [`crate::ContextRule::Evidence`] (or `Auto` in
    /// the global mode with calibrated fits).
    pub fn evidence_filter(&self) -> Option<&EvidenceFilter> {
        self.evidence.as_ref()
    }

    /// The context memory, with a classifier.
    pub fn memory(&self) -> Option<&ContextMemory> {
        self.context.memory()
    }

    /// The best hypothesis' prediction `g(mu_t)` of the last step,
    /// `(1, C, H, W)`.
    pub fn last_prediction(&self) -> Option<&Tensor> {
        self.prediction.as_ref()
    }

    /// What context `context`'s decoder expects to see at `pose_m` (metres,
    /// and radians for a heading), as a camera frame: `g(mu)` of eq. 1 at
    /// `mu = normalize(pose_m)`.
    ///
    /// Errors on a context the bank lacks or a non-finite pose.
    pub fn predict_at(&self, context: usize, pose_m: [f64; D]) -> Result<Frame> {
        let decoder = self.models.decoders.get(context).ok_or_else(|| {
            let n = self.models.decoders.len();
            AgentError::Invalid(format!(
                "context {context} is not in the bank: its contexts are 0 to {}",
                n.saturating_sub(1)
            ))
        })?;
        if pose_m.iter().any(|v| !v.is_finite()) {
            return Err(AgentError::Invalid(format!(
                "a pose to predict at must be finite, got {pose_m:?}"
            )));
        }
        let mu = self.space.normalize(pose_m);
        prediction_frame(&decoder.predict(&belief_tensor(&[mu])?)?)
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

/// Localizes one observation from anywhere through the agent: an [`Agent`]
/// on `models` with `config` in the global mode (`config.mode` is set to
/// [`InferenceMode::Global`]; everything else, e.g. `config.global` and
/// `config.calibration`, is used as given), reset to the seeded cover, then
/// `steps` perception steps on `obs` (classifier and context memory
/// included). Returns every step's record: the best belief (metres), its
/// Laplace covariance and 95% ellipse, all hypotheses, and with `truth_m`
/// the errors. The run is deterministic given `config.global.seed`.
pub fn global_localize<const D: usize>(
    models: &AgentModels,
    obs: ObservedImage<'_>,
    config: &AgentConfig,
    steps: usize,
    truth_m: Option<[f64; D]>,
) -> Result<Vec<StepRecord<D>>> {
    let config = config.clone().with_mode(InferenceMode::Global);
    let mut agent = Agent::<D>::for_poses(models.clone(), config)?;
    // The beliefs come from the cover; the action state is unused.
    agent.reset(agent.pose_space().denormalize(PoseSpace::<D>::centre()))?;
    let obs = obs.to_tensor()?;
    (0..steps)
        .map(|_| match truth_m {
            Some(t) => agent.step_with_truth(&obs, None, t),
            None => agent.step(&obs, None),
        })
        .collect()
}

#[cfg(test)]
mod tests;
