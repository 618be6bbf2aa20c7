//! The thesis' perceptual inference: one Euler step of the free-energy
//! gradient per observation, `mu += dt * J^T (o - g(mu)) / Sigma_o` (eqs.
//! 3-4), with the goal image's attractor `beta J^T (o_goal - g(mu)) /
//! Sigma_mu` when navigating (eq. 5). With `K > 1` beliefs every one takes
//! the same step in one batch and the reported one is the lowest in free
//! energy; with `K = 1` this is exactly the thesis.
//!
//! Beliefs are not clipped (as in the original code; docs/thesis.md,
//! 'Inference loop'), but an
//! update that would carry a belief more than
//! [`crate::config::MAX_BELIEF_EXCURSION`] area extents beyond the area is
//! discarded as diverged, and a non-finite one as non-finite: the belief
//! keeps its previous value.

use super::{BeliefStart, HypothesisPercept, Percept, Perception, PerceptionInput};
use crate::config::within_excursion;
use crate::error::Result;
use crate::free_energy::{self, FreeEnergyParams, is_finite};
use crate::gauss_newton;
use crate::pose::PoseSpace;

/// Gradient descent on free energy (see the module docs).
#[derive(Debug, Clone)]
pub struct GradientDescent<const D: usize = 2> {
    params: FreeEnergyParams,
    uncertainty: bool,
    mu: Vec<[f64; D]>,
    best: usize,
}

impl<const D: usize> GradientDescent<D> {
    /// Descent with the scalars `params`; `uncertainty` also linearises the
    /// decoder at the reported belief for its Laplace covariance (one more
    /// Jacobian call per step; not part of the thesis update).
    pub fn new(params: FreeEnergyParams, uncertainty: bool) -> Self {
        Self {
            params,
            uncertainty,
            mu: vec![PoseSpace::<D>::centre()],
            best: 0,
        }
    }
}

impl<const D: usize> Perception<D> for GradientDescent<D> {
    fn reset(&mut self, start: BeliefStart<D>) {
        self.mu = match start {
            BeliefStart::Given(mu) => mu,
            BeliefStart::From(u) => vec![u],
        };
        self.best = 0;
    }

    fn perceive(&mut self, input: PerceptionInput<'_>) -> Result<Percept<D>> {
        let p = &self.params;
        // Eqs. 3-5 and 4.
        let eval = free_energy::evaluate(input.model, &self.mu, input.obs, input.goal, p)?;
        let rates = free_energy::belief_rate(&eval, p);
        let mut mu = self.mu.clone();
        let (mut nonfinite, mut diverged) = (Vec::new(), Vec::new());
        for (i, (m, r)) in mu.iter_mut().zip(&rates).enumerate() {
            let next = free_energy::euler(*m, *r, p.dt);
            if !(eval.free_energy[i].total.is_finite() && is_finite(*r) && is_finite(next)) {
                nonfinite.push(i);
            } else if !within_excursion(next) {
                diverged.push(i);
            } else {
                *m = next;
            }
        }
        let discarded = |i: usize| nonfinite.contains(&i) || diverged.contains(&i);
        let best = (0..mu.len())
            .filter(|&i| !discarded(i))
            .min_by(|&a, &b| {
                eval.free_energy[a]
                    .total
                    .total_cmp(&eval.free_energy[b].total)
            })
            .unwrap_or(self.best);
        let linearisation = if self.uncertainty {
            let (lin, _) = gauss_newton::linearise(input.model, &[mu[best]], input.obs)?;
            Some(lin[0])
        } else {
            None
        };
        let hypotheses = (0..mu.len())
            .map(|i| HypothesisPercept {
                prior: self.mu[i],
                belief: mu[i],
                free_energy: eval.free_energy[i],
                mse: eval.mse[i],
                discarded: discarded(i),
                resampled: false,
            })
            .collect();
        let percept = Percept {
            hypotheses,
            best,
            prediction: eval.prediction.narrow(0, best, 1)?,
            goal_mse: eval.goal_mse.as_ref().map(|g| g[best]),
            sensory_gradient: Some(eval.jt_sensory[best]),
            linearisation,
            nonfinite,
            diverged,
        };
        self.mu = mu;
        self.best = best;
        Ok(percept)
    }

    /// The thesis' beliefs do not follow the commanded moves.
    fn predict_motion(&mut self, _delta: [f64; D]) {}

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
