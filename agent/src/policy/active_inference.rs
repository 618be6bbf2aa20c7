//! The thesis' action (eqs. 6-7): the action descends the same free energy
//! as the belief, `a_dot = -J^T (o - g(mu)) / Sigma_o` with `do/da`
//! approximated by the decoder Jacobian (as the original code did), at the
//! reported hypothesis, integrated as `a += dt * a_dot`.
//!
//! - Absolute actions (the thesis): `a` is an absolute normalised position,
//!   clipped to the action bounds; the robot is to go to its metric image.
//!   `a` starts at the reset position. The original code clipped to
//!   `[-1, 1]`, which lets targets leave the area (x < -24 m is reachable);
//!   the default `[0, 1]` keeps them in the area, which the env requires.
//! - Relative moves: the increment `dt * a_dot` (normalised, clipped per
//!   axis to `max_delta`) scaled by the area's extent to metres. If the env
//!   executes moves exactly, this moves the robot as the absolute mode would
//!   (without its bounds); the env's own position is the integrator, so
//!   blocked moves do not make `a` drift.

use super::{ActionSpace, Decision, Policy, PolicyInput};
use crate::config::ActionMode;
use crate::error::{AgentError, Result};
use crate::free_energy::{self, FreeEnergyParams, is_finite};
use crate::pose::PoseSpace;
use crate::record::PolicyRecord;

/// Active inference on the free energy of eq. 5 (see the module docs).
#[derive(Debug, Clone)]
pub struct ActiveInference<const D: usize = 2> {
    space: ActionSpace<D>,
    params: FreeEnergyParams,
    action: [f64; D],
}

impl<const D: usize> ActiveInference<D> {
    /// The policy over `space` with the scalars `params` (`Sigma_o`, `dt`).
    pub fn new(space: ActionSpace<D>, params: FreeEnergyParams) -> Self {
        Self {
            space,
            params,
            action: PoseSpace::<D>::centre(),
        }
    }
}

impl<const D: usize> Policy<D> for ActiveInference<D> {
    fn reset(&mut self, action: [f64; D]) {
        self.action = action;
    }

    fn act(&mut self, input: PolicyInput<'_, D>) -> Result<Decision<D>> {
        if input.goal.is_none() {
            return Ok(Decision::default());
        }
        let p = input.percept;
        let j = p.sensory_gradient.ok_or_else(|| {
            AgentError::Invalid(
                "the active-inference policy needs a perception that reports J^T e".into(),
            )
        })?;
        // Eq. 6.
        let rate: [f64; D] = std::array::from_fn(|i| -j[i] / self.params.sigma_o);
        if p.hypotheses[p.best].discarded || !is_finite(rate) {
            return Ok(Decision {
                nonfinite: true,
                ..Decision::default()
            });
        }
        // Eq. 7.
        let dt = self.params.dt;
        let action = match self.space.mode {
            ActionMode::Absolute => {
                let (a, action) = self
                    .space
                    .absolute(free_energy::euler(self.action, rate, dt));
                self.action = a;
                action
            }
            // The env's position integrates relative moves; `a` is unused.
            ActionMode::Delta => self.space.delta(rate.map(|r| dt * r)).1,
            ActionMode::Drive => {
                return Err(AgentError::Invalid(
                    "the thesis' action (eqs. 6-7) is an absolute or a relative move: \
                     drive actions need the global mode's navigation"
                        .into(),
                ));
            }
        };
        Ok(Decision {
            action: Some(action),
            nonfinite: false,
            motion: [0.0; D],
            record: PolicyRecord::default(),
        })
    }

    fn action_state(&self) -> [f64; D] {
        self.action
    }

    fn clone_box(&self) -> Box<dyn super::Policy<D>> {
        Box::new(self.clone())
    }
}
