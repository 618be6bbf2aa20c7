//! What one [`crate::Agent::step`] produced: the [`StepRecord`] (the fields
//! every perception and policy share, once) with the context's, each
//! hypothesis' and the policy's own parts.

use serde::{Deserialize, Serialize};

use crate::context::EvidenceStep;
use crate::free_energy::FreeEnergy;
use crate::pose::PoseSpace;
use crate::pose::linalg::Mat;
use crate::uncertainty::Ellipse;

/// The action of one step, over `D`-coordinate poses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentAction<const D: usize = 2> {
    /// Go to an absolute pose (eq. 7's `a`).
    Absolute {
        /// `a`, normalised.
        #[serde(with = "crate::pose::serde_arrays::vector")]
        normalised: [f64; D],
        /// `a` in metres (and radians): where to teleport the robot.
        #[serde(with = "crate::pose::serde_arrays::vector")]
        target_m: [f64; D],
    },
    /// Move by an offset.
    Delta {
        /// `dt * a_dot`, normalised, the position clipped to `+-max_delta`.
        #[serde(with = "crate::pose::serde_arrays::vector")]
        normalised: [f64; D],
        /// The offset in metres (and radians).
        #[serde(with = "crate::pose::serde_arrays::vector")]
        offset_m: [f64; D],
    },
    /// Drive (3-DoF poses): turn in place, then move along the new heading.
    Drive {
        /// Metres along the heading after the turn.
        forward_m: f64,
        /// Radians, counter-clockwise.
        turn_rad: f64,
    },
}

impl<const D: usize> AgentAction<D> {
    /// The metric pose this action aims for from `current_m`.
    pub fn target_m(&self, current_m: [f64; D]) -> [f64; D] {
        match *self {
            AgentAction::Absolute { target_m, .. } => target_m,
            AgentAction::Delta { offset_m, .. } => PoseSpace::<D>::translate(current_m, offset_m),
            AgentAction::Drive {
                forward_m,
                turn_rad,
            } => {
                let yaw = if D == 3 {
                    current_m[crate::pose::HEADING]
                } else {
                    0.0
                };
                let o = crate::driving::drive_offset(yaw, forward_m, turn_rad);
                let offset: [f64; D] = std::array::from_fn(|i| o[i]);
                PoseSpace::<D>::translate(current_m, offset)
            }
        }
    }

    /// The equivalent env action: `Goto` the target position (the env keeps
    /// the heading), or `Delta` by the offset, turning by its heading change
    /// when the pose has one.
    pub fn to_env(&self) -> aifnav_env::Action {
        match *self {
            AgentAction::Absolute { target_m, .. } => aifnav_env::Action::Goto {
                x: target_m[0],
                y: target_m[1],
                // A 3-DoF target carries its heading.
                yaw: target_m.get(2).copied(),
            },
            AgentAction::Drive {
                forward_m,
                turn_rad,
            } => aifnav_env::Action::Drive {
                forward: forward_m,
                turn: turn_rad,
            },
            AgentAction::Delta { offset_m, .. } => aifnav_env::Action::Delta {
                dx: offset_m[0],
                dy: offset_m[1],
                dyaw: if D == 3 {
                    offset_m[crate::pose::HEADING]
                } else {
                    0.0
                },
            },
        }
    }
}

/// One hypothesis after a step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HypothesisRecord<const D: usize = 2> {
    /// The belief `g` was evaluated at (before the update), normalised.
    #[serde(with = "crate::pose::serde_arrays::vector")]
    pub prior: [f64; D],
    /// `prior` in metres (and radians).
    #[serde(with = "crate::pose::serde_arrays::vector")]
    pub prior_m: [f64; D],
    /// The updated belief `mu_{t+1}`, normalised.
    #[serde(with = "crate::pose::serde_arrays::vector")]
    pub belief: [f64; D],
    /// The updated belief in metres.
    #[serde(with = "crate::pose::serde_arrays::vector")]
    pub belief_m: [f64; D],
    /// Free energy at `prior`.
    pub free_energy: FreeEnergy,
    /// Image MSE `|o - g(prior)|^2 / N`.
    pub mse: f64,
    /// Distance in metres of `belief_m`'s position to the true position,
    /// when given.
    pub pose_error_m: Option<f64>,
    /// `false` when the update was non-finite (or, thesis mode, diverged)
    /// and discarded.
    pub finite: bool,
    /// Global mode: replaced by a fresh cover point this step (`belief` is
    /// the new point).
    #[serde(default)]
    pub resampled: bool,
    /// Global mode: the normalised posterior weight of this hypothesis, from
    /// its free energy under the calibrated noise model
    /// ([`crate::hypothesis_weights`]); `None` in thesis mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f64>,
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
    /// The evidence filter's step (posterior, evidence per context, the
    /// `unknown` flag), under [`crate::ContextRule::Evidence`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evidence: Option<EvidenceStep>,
}

impl ContextRecord {
    /// The evidence filter called the frame unexplained by every known
    /// context.
    pub fn unknown(&self) -> bool {
        self.evidence.as_ref().is_some_and(|e| e.unknown)
    }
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
    /// [`crate::config::MAX_BELIEF_EXCURSION`] box; the previous belief was kept.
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

/// Everything one step produced: the reported belief and what it rests on,
/// the action, the context, every hypothesis and the policy's details.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord<const D: usize = 2> {
    /// Steps since the last reset, from 1.
    pub step: usize,
    /// Index of the reported (lowest free energy) hypothesis.
    pub best: usize,
    /// The best updated belief, normalised.
    #[serde(with = "crate::pose::serde_arrays::vector")]
    pub belief: [f64; D],
    /// The best updated belief, metres.
    #[serde(with = "crate::pose::serde_arrays::vector")]
    pub belief_m: [f64; D],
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
    pub action: Option<AgentAction<D>>,
    /// Context memory and classifier output.
    pub context: ContextRecord,
    /// Every hypothesis.
    pub hypotheses: Vec<HypothesisRecord<D>>,
    /// What was discarded as non-finite.
    pub health: Health,
    /// Laplace posterior covariance of `belief_m`, metres^2 (global mode
    /// always; thesis mode with [`crate::AgentConfig::uncertainty`]); `None` when
    /// `J^T J` is singular.
    #[serde(default, with = "crate::pose::serde_arrays::option_matrix")]
    pub covariance_m: Option<Mat<D>>,
    /// The 95% ellipse of `covariance_m` around `belief_m`.
    #[serde(default)]
    pub ellipse_95: Option<Ellipse>,
    /// Global mode: the entropy of the hypotheses' weights, nats
    /// ([`HypothesisRecord::weight`]); `None` in thesis mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hypothesis_entropy: Option<f64>,
    /// The policy's own part.
    #[serde(flatten)]
    pub policy: PolicyRecord<D>,
}

/// What the policy reports beyond the action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyRecord<const D: usize = 2> {
    /// The goal-seeking policy with a goal: the goal image's own
    /// localization, metres.
    #[serde(default, with = "crate::pose::serde_arrays::option_vector")]
    pub goal_belief_m: Option<[f64; D]>,
    /// The expected-free-energy policy: every candidate's `G` split into
    /// risk and ambiguity, and the choice.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub efe: Option<EfeRecord>,
}

impl<const D: usize> Default for PolicyRecord<D> {
    fn default() -> Self {
        Self {
            goal_belief_m: None,
            efe: None,
        }
    }
}

/// One candidate action of the expected-free-energy policy
/// (`policy::ExpectedFreeEnergy`), as its first step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateRecord {
    /// The move, metres (and radians for a heading): `[dx, dy(, dyaw)]`.
    pub move_m: Vec<f64>,
    /// Its one-step risk: the expected divergence of the predicted frames
    /// from the goal image (0 without a goal), nats.
    pub risk: f64,
    /// Its one-step ambiguity: minus the expected information gain about
    /// the hypotheses, nats (`<= 0`).
    pub ambiguity: f64,
    /// `risk + ambiguity`.
    pub g: f64,
    /// With a horizon above 1: the lowest `G` summed over the searched
    /// sequences that start with this move (`None` when pruned).
    pub plan_g: Option<f64>,
}

/// What the expected-free-energy policy weighed and chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EfeRecord {
    /// Every candidate, in the configured order.
    pub candidates: Vec<CandidateRecord>,
    /// Index of the chosen candidate.
    pub chosen: usize,
    /// The search depth.
    pub horizon: usize,
    /// When every candidate tied within the horizon while the modes
    /// disagreed: the repeats `k` of the straight line ("this move, `k`
    /// times") whose end first told them apart, the choice then.
    #[serde(default)]
    pub reach: Option<usize>,
    /// Hypotheses the prediction used (after merging and dropping the
    /// negligible).
    pub modes: usize,
}
