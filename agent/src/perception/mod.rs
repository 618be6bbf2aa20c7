//! Perception: from an observation to updated pose beliefs, by minimising
//! free energy under one context's generative model.
//!
//! - [`GradientDescent`]: the thesis' perceptual inference, one Euler step of
//!   the free-energy gradient per observation (eqs. 3-5).
//! - [`MultiHypothesisSearch`]: beyond the thesis, `K` beliefs from a cover
//!   of the area under batched Levenberg-Marquardt steps with resampling.
//!
//! Beliefs are normalised poses of `D` coordinates ([`crate::pose`]: the
//! position in `[0, 1]^2` over the area, the thesis' `(p + 8) / 16`, then a
//! heading for `D = 3`); the agent speaks metres at its edges.

mod gradient_descent;
mod multi_hypothesis;

pub use gradient_descent::GradientDescent;
pub use multi_hypothesis::{MultiHypothesis, MultiHypothesisSearch, MultiStep, localize};

use candle_core::Tensor;

use crate::error::Result;
use crate::free_energy::FreeEnergy;
use crate::gauss_newton::Linearisation;
use aifnav_nn::models::GenerativeModel;

/// How a run's beliefs start.
#[derive(Debug, Clone, PartialEq)]
pub enum BeliefStart<const D: usize = 2> {
    /// Exactly these hypotheses, normalised.
    Given(Vec<[f64; D]>),
    /// The perception's own start for a run whose start position (normalised)
    /// is this: one belief there ([`GradientDescent`]), or the seeded cover
    /// of the whole area, ignoring it ([`MultiHypothesisSearch`]).
    From([f64; D]),
}

/// What a perception step is given.
#[derive(Clone, Copy)]
pub struct PerceptionInput<'a> {
    /// The active context's generative model.
    pub model: &'a dyn GenerativeModel,
    /// The active context (decoder index): a perception that keeps state
    /// built on one decoder rebuilds it when this changes.
    pub context: usize,
    /// The observation, `(1, C, H, W)` f32.
    pub obs: &'a Tensor,
    /// The goal image, `(1, C, H, W)` f32, with a goal.
    pub goal: Option<&'a Tensor>,
    /// Steps taken since the reset (before this one).
    pub steps: usize,
}

/// One hypothesis after a perception step, normalised.
#[derive(Debug, Clone, PartialEq)]
pub struct HypothesisPercept<const D: usize = 2> {
    /// The belief `g` was evaluated at before the update.
    pub prior: [f64; D],
    /// The updated belief.
    pub belief: [f64; D],
    /// The free energy the step reports for it.
    pub free_energy: FreeEnergy,
    /// Image MSE `|o - g|^2 / N` behind that free energy.
    pub mse: f64,
    /// The update was non-finite or diverged and was discarded.
    pub discarded: bool,
    /// Replaced by a fresh start this step.
    pub resampled: bool,
}

/// What a perception step produced.
#[derive(Debug, Clone)]
pub struct Percept<const D: usize = 2> {
    /// Every hypothesis.
    pub hypotheses: Vec<HypothesisPercept<D>>,
    /// Index of the reported (lowest free energy, healthy) hypothesis.
    pub best: usize,
    /// `g` of the best hypothesis, `(1, C, H, W)`.
    pub prediction: Tensor,
    /// Image MSE of the goal against the best prediction, with a goal.
    pub goal_mse: Option<f64>,
    /// `J^T (o - g)` of the best hypothesis at the belief it was evaluated
    /// at, when the step computed it (the thesis' action rate, eq. 6).
    pub sensory_gradient: Option<[f64; D]>,
    /// The fit at the best updated belief, for its Laplace covariance, when
    /// the step has it (or was asked for it).
    pub linearisation: Option<Linearisation<D>>,
    /// Hypotheses whose free energy, gradient or new belief was non-finite.
    pub nonfinite: Vec<usize>,
    /// Hypotheses whose finite update left the excursion box.
    pub diverged: Vec<usize>,
}

impl<const D: usize> Percept<D> {
    /// The best updated belief, normalised.
    pub fn best_belief(&self) -> [f64; D] {
        self.hypotheses[self.best].belief
    }
}

/// Updates pose beliefs from observations (see the module docs).
///
/// The agent steps a clone ([`Perception::clone_box`]) and keeps it only
/// when the whole step succeeds, so an error leaves the state as it was.
pub trait Perception<const D: usize = 2>: Send + Sync {
    /// Starts a run.
    fn reset(&mut self, start: BeliefStart<D>);

    /// One inference step on `input.obs`.
    fn perceive(&mut self, input: PerceptionInput<'_>) -> Result<Percept<D>>;

    /// The robot was commanded to move by `delta` (normalised): the motion
    /// prediction for the next step's beliefs. Perceptions that do not track
    /// motion ignore it.
    fn predict_motion(&mut self, delta: [f64; D]);

    /// The current beliefs, normalised.
    fn beliefs(&self) -> &[[f64; D]];

    /// Index of the reported belief.
    fn best(&self) -> usize;

    /// A boxed copy of the current state.
    fn clone_box(&self) -> Box<dyn Perception<D>>;
}
