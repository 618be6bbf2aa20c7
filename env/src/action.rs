//! Actions and how the normalised `[-1, 1]` action vectors of the Gymnasium
//! interface map onto them.

use serde::{Deserialize, Serialize};

use crate::error::EnvError;
use crate::pose::{Area, Pose};

/// How a normalised action vector is interpreted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// A relative move: `(dx, dy[, dyaw])` in `[-1, 1]`, scaled by the
    /// env's `max_step` (metres, world axes) and `max_turn` (radians).
    #[default]
    Delta,
    /// The thesis' action: an absolute target position, `(x, y)` in `[-1, 1]`
    /// mapped linearly onto the area (`-1` = minimum, `1` = maximum); the
    /// robot is teleported there (stopped at the first contact). Also read
    /// as `"pose"`, its former name.
    #[serde(alias = "pose")]
    Absolute,
}

/// A physical action.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Action {
    /// Move by `(dx, dy)` metres in world axes and turn by `dyaw` radians;
    /// each component is clipped to the env's `max_step` / `max_turn`.
    Delta {
        /// Metres along world x.
        dx: f64,
        /// Metres along world y.
        dy: f64,
        /// Radians.
        dyaw: f64,
    },
    /// Go to the absolute position `(x, y)` in metres (heading kept).
    Goto {
        /// Metres.
        x: f64,
        /// Metres.
        y: f64,
    },
}

impl Action {
    /// Checks that every component is finite.
    pub fn validate(&self) -> Result<(), EnvError> {
        let v = match *self {
            Action::Delta { dx, dy, dyaw } => vec![dx, dy, dyaw],
            Action::Goto { x, y } => vec![x, y],
        };
        match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(EnvError::Action(format!(
                "component {i} of {self:?} is not finite"
            ))),
            None => Ok(()),
        }
    }

    /// The pose this action aims for from `from`, before collision handling.
    pub fn target(&self, from: Pose, max_step: f64, max_turn: f64) -> Pose {
        match *self {
            Action::Delta { dx, dy, dyaw } => Pose::new(
                from.x + dx.clamp(-max_step, max_step),
                from.y + dy.clamp(-max_step, max_step),
                from.yaw + dyaw.clamp(-max_turn, max_turn),
            ),
            Action::Goto { x, y } => Pose::new(x, y, from.yaw),
        }
    }
}

/// Tolerance on the `[-1, 1]` bounds of a normalised action (float32 noise).
pub const ACTION_BOUND_TOLERANCE: f64 = 1e-6;

/// Maps a normalised action vector onto an [`Action`].
///
/// `Delta` takes 2 components `(dx, dy)` or, when `turn` is set, 3
/// `(dx, dy, dyaw)`; `Absolute` takes 2 `(x, y)`. Components must be finite and
/// within `[-1, 1]`; anything else is an [`EnvError::Action`].
pub fn action_from_normalized(
    a: &[f64],
    mode: ActionMode,
    turn: bool,
    area: &Area,
    max_step: f64,
    max_turn: f64,
) -> Result<Action, EnvError> {
    let want = action_dim(mode, turn);
    if a.len() != want {
        return Err(EnvError::Action(format!(
            "expected {want} components for {mode:?} actions, got {}",
            a.len()
        )));
    }
    for (i, &x) in a.iter().enumerate() {
        if !x.is_finite() {
            return Err(EnvError::Action(format!("action[{i}] = {x} is not finite")));
        }
        if x.abs() > 1.0 + ACTION_BOUND_TOLERANCE {
            return Err(EnvError::Action(format!(
                "action[{i}] = {x} is outside [-1, 1]"
            )));
        }
    }
    let c = |x: f64| x.clamp(-1.0, 1.0);
    Ok(match mode {
        ActionMode::Delta => Action::Delta {
            dx: c(a[0]) * max_step,
            dy: c(a[1]) * max_step,
            dyaw: a.get(2).map_or(0.0, |&t| c(t) * max_turn),
        },
        ActionMode::Absolute => {
            let (x, y) = area.denormalize((c(a[0]) + 1.0) / 2.0, (c(a[1]) + 1.0) / 2.0);
            Action::Goto { x, y }
        }
    })
}

/// Number of components of a normalised action.
pub fn action_dim(mode: ActionMode, turn: bool) -> usize {
    match (mode, turn) {
        (ActionMode::Delta, true) => 3,
        _ => 2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AREA: Area = Area {
        x: [-8.0, 8.0],
        y: [-8.0, 8.0],
    };

    #[test]
    fn normalized_actions_map_and_validate() {
        let a = action_from_normalized(&[0.5, -1.0], ActionMode::Delta, false, &AREA, 0.5, 0.3)
            .unwrap();
        assert_eq!(
            a,
            Action::Delta {
                dx: 0.25,
                dy: -0.5,
                dyaw: 0.0
            }
        );
        let a = action_from_normalized(&[1.0, -1.0], ActionMode::Absolute, false, &AREA, 0.5, 0.3)
            .unwrap();
        assert_eq!(a, Action::Goto { x: 8.0, y: -8.0 });
        for bad in [
            vec![f64::NAN, 0.0],
            vec![1.5, 0.0],
            vec![0.0],
            vec![0.0, 0.0, 0.0],
        ] {
            let e = action_from_normalized(&bad, ActionMode::Absolute, false, &AREA, 0.5, 0.3);
            assert!(matches!(e, Err(EnvError::Action(_))), "{bad:?}");
        }
        assert_eq!(action_dim(ActionMode::Delta, true), 3);
    }

    #[test]
    fn delta_targets_are_clipped() {
        let t = Action::Delta {
            dx: 3.0,
            dy: -0.1,
            dyaw: 2.0,
        }
        .target(Pose::new(1.0, 1.0, 0.0), 0.5, 0.25);
        assert_eq!(t, Pose::new(1.5, 0.9, 0.25));
    }
}
