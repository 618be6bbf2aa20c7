//! Navigation from anywhere (beyond the thesis): the goal image is first
//! localized by the multi-hypothesis search ([`GlobalConfig::goal_steps`]
//! steps, cached per goal image and decoder), giving the goal pose `mu_g`.
//! The belief `mu` comes from the observation alone (eq. 3): in pose space
//! the goal needs no image attractor in the belief, which is what drags the
//! thesis' belief away from the robot.
//!
//! The action keeps the free-energy rule of eq. 6,
//! `a_dot = -J^T (o - g(mu_d)) / Sigma_o`, for the desired belief
//! `mu_d = mu + clip(mu_g - mu)` (the pose-space attractor, at most
//! [`GlobalConfig::max_move_m`] metres from `mu`), evaluated as a
//! Gauss-Newton step: linearising the observation about the belief,
//! `o - g(mu_d) ~ J (mu - mu_d)`, and preconditioning by
//! `(J^T J / Sigma_o)^-1` gives `Delta a = mu_d - mu = clip(mu_g - mu)`. So
//! the robot moves along the straight line from its belief to the goal's,
//! `max_move_m` per step, and stops at the goal (no move within
//! [`GlobalConfig::arrive_m`] of it). It is integrated as eq. 7 with
//! `dt = 1`: `a += Delta a` (clipped to the action bounds) for absolute
//! actions, the offset `Delta a` (clipped to `max_delta`) for relative
//! moves. For the first [`GlobalConfig::settle_steps`] steps `Delta a = 0`
//! (perception first). Every commanded move is handed to the perception as
//! its motion prediction.
//!
//! Driving (3-DoF poses, drive actions) replaces the straight line by a
//! turn toward the goal and a move along the heading
//! ([`crate::driving`]); the motion prediction is that drive's offset.

use super::{ActionSpace, Decision, Policy, PolicyInput};
use crate::config::{ActionMode, GlobalConfig};
use crate::driving::drive_offset;
use crate::error::{AgentError, Result};
use crate::perception::localize;
use crate::pose::{HEADING, POSITION, PoseSpace};
use crate::record::{AgentAction, PolicyRecord};

/// The goal image's own localization, cached per goal image and decoder.
#[derive(Debug, Clone)]
struct GoalEstimate<const D: usize> {
    image: Vec<f32>,
    context: usize,
    belief: [f64; D],
}

/// Localize the goal, then go there (see the module docs).
#[derive(Debug, Clone)]
pub struct GoalSeeking<const D: usize = 2> {
    space: ActionSpace<D>,
    config: GlobalConfig,
    action: [f64; D],
    goal: Option<GoalEstimate<D>>,
}

impl<const D: usize> GoalSeeking<D> {
    /// The policy over `space` with the navigation parameters of `config`.
    pub fn new(space: ActionSpace<D>, config: GlobalConfig) -> Self {
        Self {
            space,
            config,
            action: PoseSpace::<D>::centre(),
            goal: None,
        }
    }

    /// The action toward the goal belief `goal` from the belief `belief`
    /// (both normalised), and the commanded move (normalised).
    fn toward(
        &mut self,
        goal: [f64; D],
        belief: [f64; D],
        steps: usize,
    ) -> Result<(AgentAction<D>, [f64; D])> {
        let g = &self.config;
        let (w, h) = self.space.area.extent();
        if self.space.mode == ActionMode::Drive {
            if D != 3 {
                return Err(AgentError::Invalid(format!(
                    "drive actions need a pose with a heading (3 coordinates), not {D}"
                )));
            }
            let poses = PoseSpace::<D>::new(self.space.area);
            let (b, q) = (poses.denormalize(belief), poses.denormalize(goal));
            let (forward_m, turn_rad) = if steps < g.settle_steps {
                (0.0, 0.0)
            } else {
                g.drive.step([b[0], b[1], b[2]], [q[0], q[1], q[2]])
            };
            let o = drive_offset(b[HEADING], forward_m, turn_rad);
            let motion = std::array::from_fn(|i| match i {
                0 => o[0] / w,
                1 => o[1] / h,
                _ => o[2],
            });
            return Ok((
                AgentAction::Drive {
                    forward_m,
                    turn_rad,
                },
                motion,
            ));
        }
        let mut d = PoseSpace::<D>::difference(goal, belief);
        // Perception first: no move until the belief has settled.
        if steps < g.settle_steps {
            d = [0.0; D];
        }
        let len_m = (d[0] * w).hypot(d[1] * h);
        // Arrived: stop (see `GlobalConfig::arrive_m`).
        if len_m < g.arrive_m {
            d = [0.0; D];
        }
        // At most `max_move_m` of travel; a heading turns along with it.
        if len_m > g.max_move_m {
            let s = g.max_move_m / len_m;
            for v in &mut d[..POSITION] {
                *v *= s;
            }
        }
        Ok(match self.space.mode {
            ActionMode::Absolute => {
                let before = self.action;
                let (a, action) = self.space.absolute(PoseSpace::<D>::translate(before, d));
                self.action = a;
                (action, PoseSpace::<D>::difference(a, before))
            }
            ActionMode::Delta | ActionMode::Drive => {
                let (d, action) = self.space.delta(d);
                (action, d)
            }
        })
    }
}

impl<const D: usize> Policy<D> for GoalSeeking<D> {
    fn reset(&mut self, action: [f64; D]) {
        self.action = action;
        self.goal = None;
    }

    fn act(&mut self, input: PolicyInput<'_, D>) -> Result<Decision<D>> {
        let Some(goal) = input.goal else {
            self.goal = None;
            return Ok(Decision::default());
        };
        let image = goal.image().flatten_all()?.to_vec1::<f32>()?;
        let cached = self
            .goal
            .as_ref()
            .is_some_and(|e| e.context == input.context && e.image == image);
        let est = match &self.goal {
            Some(e) if cached => e.belief,
            _ => {
                let gm = localize(
                    input.model,
                    goal.image(),
                    &self.config,
                    self.config.goal_steps,
                )?;
                let belief = gm.best_belief();
                self.goal = Some(GoalEstimate {
                    image,
                    context: input.context,
                    belief,
                });
                belief
            }
        };
        let (action, motion) = self.toward(est, input.percept.best_belief(), input.steps)?;
        Ok(Decision {
            action: Some(action),
            nonfinite: false,
            motion,
            record: PolicyRecord {
                goal_belief_m: Some(PoseSpace::<D>::new(self.space.area).denormalize(est)),
                efe: None,
            },
        })
    }

    fn action_state(&self) -> [f64; D] {
        self.action
    }

    fn clone_box(&self) -> Box<dyn Policy<D>> {
        Box::new(self.clone())
    }
}
