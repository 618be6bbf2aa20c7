//! A fixed sequence of relative moves, blind to what the agent sees: the
//! baselines the expected-free-energy policy is measured against (standing
//! still, a seeded random walk, a fixed sweep). Step `t` takes move
//! `t mod n` of the sequence; the perception is told of each move (its
//! motion prediction), as it is of the other policies' moves.

use super::{ActionSpace, Decision, Policy, PolicyInput};
use crate::config::ActionMode;
use crate::error::{AgentError, Result};
use crate::policy_rule::MovesConfig;
use crate::pose::PoseSpace;
use crate::record::PolicyRecord;

/// Plays [`MovesConfig::moves`] in order, cycling (see the module docs).
#[derive(Debug, Clone)]
pub struct ScriptedMoves<const D: usize = 2> {
    space: ActionSpace<D>,
    /// The moves normalised (as the action space clips them).
    moves: Vec<[f64; D]>,
    action: [f64; D],
}

impl<const D: usize> ScriptedMoves<D> {
    /// The policy over `space` (relative moves only). Errors on an invalid
    /// config, a move of another dimension than `D`, or an action space of
    /// absolute targets or drives.
    pub fn new(space: ActionSpace<D>, config: &MovesConfig) -> Result<Self> {
        config.validate()?;
        if space.mode != ActionMode::Delta {
            return Err(AgentError::Invalid(format!(
                "the scripted-moves policy moves by relative steps: it needs action_mode = \
                 delta, not {:?}",
                space.mode
            )));
        }
        let (w, h) = space.area.extent();
        let moves = config
            .moves
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let mut d = <[f64; D]>::try_from(m.as_slice()).map_err(|_| {
                    AgentError::Invalid(format!(
                        "policy (scripted moves): move {i} {m:?} has {} values, a move of a \
                         {D}-coordinate pose has {D}",
                        m.len()
                    ))
                })?;
                d[0] /= w;
                d[1] /= h;
                Ok(d)
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            space,
            moves,
            action: PoseSpace::<D>::centre(),
        })
    }
}

impl<const D: usize> Policy<D> for ScriptedMoves<D> {
    fn reset(&mut self, action: [f64; D]) {
        self.action = action;
    }

    fn act(&mut self, input: PolicyInput<'_, D>) -> Result<Decision<D>> {
        let (d, action) = self.space.delta(self.moves[input.steps % self.moves.len()]);
        Ok(Decision {
            action: Some(action),
            nonfinite: false,
            motion: d,
            record: PolicyRecord::default(),
        })
    }

    fn action_state(&self) -> [f64; D] {
        self.action
    }

    fn clone_box(&self) -> Box<dyn Policy<D>> {
        Box::new(self.clone())
    }
}
