//! Policies: from the step's percept (and a goal image) to an action.
//!
//! - [`ActiveInference`]: the thesis' action, descending the same free
//!   energy as perception, `a_dot = -J^T (o - g(mu)) / Sigma_o` (eq. 6),
//!   integrated by Euler (eq. 7).
//! - [`GoalSeeking`]: beyond the thesis, localize the goal image with the
//!   multi-hypothesis search, then move from the belief towards it; with a
//!   heading it can drive there ([`crate::driving`]: turn, then forward).
//!
//! - [`ExpectedFreeEnergy`]: beyond the thesis, the move of least expected
//!   free energy over the global mode's weighted hypotheses (risk towards
//!   the goal image plus ambiguity, minus the expected information gain):
//!   it moves to find out where it is, then to the goal.
//!
//! - [`ScriptedMoves`]: a fixed sequence of relative moves, blind to the
//!   frames (the baselines: standing still, a random walk, a sweep).
//!
//! They express their action through the agent's [`ActionSpace`]: an
//! absolute normalised position clipped to the action bounds, or a relative
//! move clipped to `max_delta` and scaled to metres.

mod action_space;
mod active_inference;
mod expected_free_energy;
mod goal_seeking;
mod scripted_moves;

pub use crate::policy_rule::{EfeConfig, MAX_HORIZON, MovesConfig};
pub use action_space::ActionSpace;
pub use active_inference::ActiveInference;
pub use expected_free_energy::ExpectedFreeEnergy;
pub use goal_seeking::GoalSeeking;
pub use scripted_moves::ScriptedMoves;

use crate::error::Result;
use crate::hypothesis_weights::HypothesisWeights;
use crate::observation::Goal;
use crate::perception::Percept;
use crate::record::{AgentAction, PolicyRecord};
use aifnav_nn::models::GenerativeModel;

/// What a policy step is given.
#[derive(Clone, Copy)]
pub struct PolicyInput<'a, const D: usize = 2> {
    /// The active context's generative model.
    pub model: &'a dyn GenerativeModel,
    /// The active context (decoder index).
    pub context: usize,
    /// The goal, when navigating; without one no action is taken.
    pub goal: Option<&'a Goal>,
    /// This step's percept.
    pub percept: &'a Percept<D>,
    /// Steps taken since the reset (before this one).
    pub steps: usize,
    /// The global mode's hypothesis weights (and their noise model); `None`
    /// in thesis mode.
    pub weights: Option<&'a HypothesisWeights>,
}

/// What a policy decided.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<const D: usize = 2> {
    /// The action; `None` without a goal or when its rate was non-finite.
    pub action: Option<AgentAction<D>>,
    /// The action rate was non-finite: no action, the state unchanged.
    pub nonfinite: bool,
    /// The commanded move, normalised, for the perception's motion
    /// prediction (zero when the policy does not predict motion).
    pub motion: [f64; D],
    /// The policy's own details for the step record.
    pub record: PolicyRecord<D>,
}

impl<const D: usize> Default for Decision<D> {
    /// No action, no motion.
    fn default() -> Self {
        Self {
            action: None,
            nonfinite: false,
            motion: [0.0; D],
            record: PolicyRecord::default(),
        }
    }
}

/// Chooses actions (see the module docs).
///
/// The agent steps a clone ([`Policy::clone_box`]) and keeps it only when
/// the whole step succeeds.
pub trait Policy<const D: usize = 2>: Send + Sync {
    /// Starts a run with the absolute action state at `action` (normalised,
    /// within the action bounds).
    fn reset(&mut self, action: [f64; D]);

    /// One decision.
    fn act(&mut self, input: PolicyInput<'_, D>) -> Result<Decision<D>>;

    /// The absolute action state `a`, normalised (unused by relative moves).
    fn action_state(&self) -> [f64; D];

    /// A boxed copy of the current state.
    fn clone_box(&self) -> Box<dyn Policy<D>>;
}
