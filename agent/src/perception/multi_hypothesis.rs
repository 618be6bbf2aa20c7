//! Multi-hypothesis search (beyond the thesis): `K` beliefs start on a
//! low-discrepancy cover of the area ([`crate::hypotheses::Cover`]), all
//! descend the sensory free energy of eq. 3 together by Levenberg-Marquardt
//! steps ([`crate::gauss_newton`]), one decoder call on the `K` beliefs
//! per step, and every [`crate::hypotheses::ResampleParams::every`] steps
//! duplicates and the worst are replaced by fresh cover points
//! ([`crate::hypotheses::select_for_resampling`]). The reported belief is
//! the hypothesis of lowest free energy. Plain gradient descent from one
//! start ends in local minima from far starts; LM from one start moves only
//! about an edge-blur width per step; the many starts are the global part
//! and LM the refiner (docs/thesis.md, 'Method').
//!
//! [`MultiHypothesisSearch`] is this search as the agent's perception: the
//! free energy it reports is eq. 3's at the *updated* beliefs (LM evaluates
//! it to accept the step), and every commanded move shifts all hypotheses
//! before the next step (the motion prediction of a Bayes filter), so they
//! track the robot.

use candle_core::{DType, Tensor};

use super::{BeliefStart, HypothesisPercept, Percept, Perception, PerceptionInput};
use crate::config::GlobalConfig;
use crate::error::Result;
use crate::free_energy::{FreeEnergy, FreeEnergyParams, is_finite};
use crate::gauss_newton::{LmOutcome, LmState};
use crate::hypotheses::{Cover, select_for_resampling};
use crate::pose::PoseSpace;
use aifnav_nn::models::GenerativeModel;

/// What one [`MultiHypothesis::step`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStep<const D: usize = 2> {
    /// The LM outcome of every hypothesis.
    pub outcomes: Vec<LmOutcome<D>>,
    /// Hypotheses replaced by fresh cover points after the LM step.
    pub resampled: Vec<usize>,
}

/// `K` hypotheses under LM descent with pruning and resampling.
#[derive(Debug, Clone)]
pub struct MultiHypothesis<const D: usize = 2> {
    lm: LmState<D>,
    cover: Cover<D>,
    config: GlobalConfig,
    steps: usize,
}

impl MultiHypothesis {
    /// [`MultiHypothesis::start`] over positions (`D = 2`).
    pub fn new(
        model: &dyn GenerativeModel,
        obs: &Tensor,
        config: &GlobalConfig,
        initial: Option<&[[f64; 2]]>,
    ) -> Result<Self> {
        Self::start(model, obs, config, initial)
    }
}

impl<const D: usize> MultiHypothesis<D> {
    /// Starts at `initial` beliefs (normalised), or at the first
    /// `config.hypotheses` points of the seeded cover; resampling continues
    /// the cover. One Jacobian call.
    pub fn start(
        model: &dyn GenerativeModel,
        obs: &Tensor,
        config: &GlobalConfig,
        initial: Option<&[[f64; D]]>,
    ) -> Result<Self> {
        config.validate()?;
        let mut cover = Cover::seeded(config.seed);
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
    pub fn step(&mut self, model: &dyn GenerativeModel, obs: &Tensor) -> Result<MultiStep<D>> {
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
        shift: [f64; D],
        obs: &Tensor,
    ) -> Result<()> {
        self.lm.shift(model, shift, obs)
    }

    /// The LM state (beliefs, linearisations, predictions, damping).
    pub fn state(&self) -> &LmState<D> {
        &self.lm
    }

    /// Index of the lowest free-energy hypothesis.
    pub fn best(&self) -> usize {
        self.lm.best()
    }

    /// The best belief, normalised.
    pub fn best_belief(&self) -> [f64; D] {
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
pub fn localize<const D: usize>(
    model: &dyn GenerativeModel,
    obs: &Tensor,
    config: &GlobalConfig,
    steps: usize,
) -> Result<MultiHypothesis<D>> {
    let mut mh = MultiHypothesis::start(model, obs, config, None)?;
    for _ in 0..steps {
        mh.step(model, obs)?;
    }
    Ok(mh)
}

/// The multi-hypothesis search as the agent's perception (see the module
/// docs).
#[derive(Debug, Clone)]
pub struct MultiHypothesisSearch<const D: usize = 2> {
    config: GlobalConfig,
    params: FreeEnergyParams,
    mu: Vec<[f64; D]>,
    best: usize,
    /// The hypotheses under LM descent and the context they were built on;
    /// `None` until the first step after a reset.
    search: Option<(MultiHypothesis<D>, usize)>,
    /// Start from the seeded cover instead of the given beliefs.
    from_cover: bool,
    /// The commanded move since the last step, normalised.
    pending_shift: [f64; D],
}

impl<const D: usize> MultiHypothesisSearch<D> {
    /// The search of `config`; `params` only scale the reported free energy
    /// (`Sigma_o`).
    pub fn new(config: GlobalConfig, params: FreeEnergyParams) -> Self {
        Self {
            config,
            params,
            mu: vec![PoseSpace::<D>::centre()],
            best: 0,
            search: None,
            from_cover: false,
            pending_shift: [0.0; D],
        }
    }
}

impl<const D: usize> Perception<D> for MultiHypothesisSearch<D> {
    fn reset(&mut self, start: BeliefStart<D>) {
        (self.mu, self.from_cover) = match start {
            BeliefStart::Given(mu) => (mu, false),
            BeliefStart::From(_) => (
                Cover::seeded(self.config.seed).take(self.config.hypotheses),
                true,
            ),
        };
        self.best = 0;
        self.search = None;
        self.pending_shift = [0.0; D];
    }

    fn perceive(&mut self, input: PerceptionInput<'_>) -> Result<Percept<D>> {
        let (model, obs) = (input.model, input.obs);
        let n: usize = model.image_shape().iter().product();
        let shift = self.pending_shift;
        // Continue, or (after a reset or a context switch) start from the
        // cover or the current beliefs; the motion prediction of the last
        // commanded move shifts them and relinearises on `obs`.
        let mut mh = match self.search.take() {
            Some((mut mh, c)) if c == input.context => {
                if shift != [0.0; D] {
                    mh.shift(model, shift, obs)?;
                }
                mh
            }
            _ => {
                let shifted: Vec<[f64; D]> = self
                    .mu
                    .iter()
                    .map(|m| PoseSpace::<D>::translate(*m, shift))
                    .collect();
                let initial = (!self.from_cover || input.steps > 0).then_some(shifted.as_slice());
                MultiHypothesis::start(model, obs, &self.config, initial)?
            }
        };
        self.pending_shift = [0.0; D];
        let prior = mh.state().beliefs().to_vec();

        // Batched LM steps on eq. 3's free energy (no goal attractor: the
        // goal acts through the policy only), `lm_steps_per_frame` of them.
        let mut resampled = Vec::new();
        for _ in 0..self.config.lm_steps_per_frame.max(1) {
            resampled.extend(mh.step(model, obs)?.resampled);
        }
        let best = mh.best();
        let st = mh.state();
        let mu = st.beliefs().to_vec();
        let lins = st.linearisations();
        let nonfinite: Vec<usize> = (0..lins.len())
            .filter(|&i| !(lins[i].is_finite() && is_finite(mu[i])))
            .collect();
        let goal_mse = match input.goal {
            Some(g) => {
                let e = g.broadcast_sub(&st.predictions()[best])?;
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
        let hypotheses = (0..mu.len())
            .map(|i| HypothesisPercept {
                prior: prior[i],
                belief: mu[i],
                free_energy: FreeEnergy::from_squared_errors(
                    lins[i].sq_error,
                    None,
                    n,
                    &self.params,
                ),
                mse: lins[i].sq_error / n as f64,
                discarded: nonfinite.contains(&i),
                resampled: resampled.contains(&i),
            })
            .collect();
        let percept = Percept {
            hypotheses,
            best,
            prediction: st.predictions()[best].clone(),
            goal_mse,
            sensory_gradient: None,
            linearisation: Some(lins[best]),
            nonfinite,
            diverged: Vec::new(),
        };
        self.mu = mu;
        self.best = best;
        self.search = Some((mh, input.context));
        Ok(percept)
    }

    fn predict_motion(&mut self, delta: [f64; D]) {
        self.pending_shift = delta;
    }

    fn beliefs(&self) -> &[[f64; D]] {
        &self.mu
    }

    fn best(&self) -> usize {
        self.best
    }

    fn clone_box(&self) -> Box<dyn Perception<D>> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::test_model::LinearInputModel;

    /// `n` LM steps on one frame are `n` one-step frames of the same image,
    /// resampling included (it counts steps, not frames).
    #[test]
    fn several_lm_steps_per_frame_are_that_many_one_step_frames() {
        let m = LinearInputModel::random([3, 8, 8], 5);
        let obs = m.image_tensor([0.3, 0.7, 1.0]);
        let run = |lm_steps_per_frame: usize, frames: usize| {
            let config = GlobalConfig {
                hypotheses: 8,
                lm_steps_per_frame,
                ..GlobalConfig::default()
            };
            let mut p = MultiHypothesisSearch::<3>::new(config, FreeEnergyParams::default());
            p.reset(BeliefStart::From([0.5; 3]));
            let mut last = None;
            for steps in 0..frames {
                let input = PerceptionInput {
                    model: &m,
                    context: 0,
                    obs: &obs,
                    goal: None,
                    steps,
                };
                last = Some(p.perceive(input).unwrap());
            }
            let percept = last.unwrap();
            let resampled = percept.hypotheses.iter().filter(|h| h.resampled).count();
            (p.beliefs().to_vec(), resampled)
        };
        let (one_step_frames, _) = run(1, 5);
        let (one_frame, resampled) = run(5, 1);
        assert_eq!(one_frame, one_step_frames);
        assert!(resampled > 0, "the fourth step resampled");
        assert_ne!(run(1, 1).0, one_frame, "the steps moved the beliefs");
        let zero = GlobalConfig {
            lm_steps_per_frame: 0,
            ..GlobalConfig::default()
        };
        assert!(
            zero.validate()
                .unwrap_err()
                .to_string()
                .contains("lm_steps_per_frame")
        );
    }
}
