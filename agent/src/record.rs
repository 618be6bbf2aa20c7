//! What one [`crate::Agent::step`] produced: the [`StepRecord`] (the fields
//! every perception and policy share, once) with the context's, each
//! hypothesis' and the policy's own parts.

use serde::{Deserialize, Serialize};

use crate::free_energy::FreeEnergy;
use crate::uncertainty::{Ellipse, Mat2};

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
    /// always; thesis mode with [`crate::AgentConfig::uncertainty`]); `None` when
    /// `J^T J` is singular.
    #[serde(default)]
    pub covariance_m: Option<Mat2>,
    /// The 95% ellipse of `covariance_m` around `belief_m`.
    #[serde(default)]
    pub ellipse_95: Option<Ellipse>,
    /// The policy's own part.
    #[serde(flatten)]
    pub policy: PolicyRecord,
}

/// What the policy reports beyond the action.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PolicyRecord {
    /// The goal-seeking policy with a goal: the goal image's own
    /// localization, metres.
    #[serde(default)]
    pub goal_belief_m: Option<[f64; 2]>,
}
