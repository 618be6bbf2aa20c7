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
use crate::free_energy::{self, FreeEnergyParams, is_finite2};
use crate::record::PolicyRecord;

/// Active inference on the free energy of eq. 5 (see the module docs).
#[derive(Debug, Clone)]
pub struct ActiveInference {
    space: ActionSpace,
    params: FreeEnergyParams,
    action: [f64; 2],
}

impl ActiveInference {
    /// The policy over `space` with the scalars `params` (`Sigma_o`, `dt`).
    pub fn new(space: ActionSpace, params: FreeEnergyParams) -> Self {
        Self {
            space,
            params,
            action: [0.5, 0.5],
        }
    }
}

impl Policy for ActiveInference {
    fn reset(&mut self, action: [f64; 2]) {
        self.action = action;
    }

    fn act(&mut self, input: PolicyInput<'_>) -> Result<Decision> {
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
        let rate = [-j[0] / self.params.sigma_o, -j[1] / self.params.sigma_o];
        if p.hypotheses[p.best].discarded || !is_finite2(rate) {
            return Ok(Decision {
                nonfinite: true,
                ..Decision::default()
            });
        }
        // Eq. 7.
        let dt = self.params.dt;
        let action = match self.space.mode {
            ActionMode::Pose => {
                let (a, action) = self
                    .space
                    .absolute(free_energy::euler(self.action, rate, dt));
                self.action = a;
                action
            }
            // The env's position integrates relative moves; `a` is unused.
            ActionMode::Delta => self.space.delta([dt * rate[0], dt * rate[1]]).1,
        };
        Ok(Decision {
            action: Some(action),
            nonfinite: false,
            motion: [0.0, 0.0],
            record: PolicyRecord::default(),
        })
    }

    fn action_state(&self) -> [f64; 2] {
        self.action
    }

    fn clone_box(&self) -> Box<dyn super::Policy> {
        Box::new(self.clone())
    }
}
