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
    /// The thesis' action: an absolute target position, `(x, y[, heading])`
    /// in `[-1, 1]` mapped linearly onto the area (`-1` = minimum, `1` =
    /// maximum) and the heading onto `[-pi, pi)`; the robot is teleported
    /// there (stopped at the first contact). Also read as `"pose"`, its
    /// former name.
    #[serde(alias = "pose")]
    Absolute,
    /// Driving, as a differential-drive base does: `(forward, turn)` in
    /// `[-1, 1]`, scaled by `max_step` and `max_turn`; the robot turns in
    /// place, then moves along its new heading (in its own frame), each
    /// motion stopped by rapier at the first contact.
    Drive,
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
    /// Go to the absolute position `(x, y)` in metres and, when given, turn
    /// to `yaw` (else the heading is kept).
    Goto {
        /// Metres.
        x: f64,
        /// Metres.
        y: f64,
        /// Radians; `None` keeps the heading.
        #[serde(default)]
        yaw: Option<f64>,
    },
    /// Turn in place by `turn` radians, then move `forward` metres along
    /// the new heading (negative backs up); clipped to `max_turn` and
    /// `max_step`.
    Drive {
        /// Metres along the heading after the turn.
        forward: f64,
        /// Radians, counter-clockwise.
        turn: f64,
    },
}

impl Action {
    /// Checks that every component is finite.
    pub fn validate(&self) -> Result<(), EnvError> {
        let v = match *self {
            Action::Delta { dx, dy, dyaw } => vec![dx, dy, dyaw],
            Action::Goto { x, y, yaw } => vec![x, y, yaw.unwrap_or(0.0)],
            Action::Drive { forward, turn } => vec![forward, turn],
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
            Action::Goto { x, y, yaw } => Pose::new(x, y, yaw.unwrap_or(from.yaw)),
            Action::Drive { forward, turn } => {
                let turned = Action::turn_target(from, turn, max_turn);
                Action::forward_target(turned, forward, max_step)
            }
        }
    }

    /// A [`Action::Drive`]'s first motion: `from` turned in place.
    pub fn turn_target(from: Pose, turn: f64, max_turn: f64) -> Pose {
        Pose::new(from.x, from.y, from.yaw + turn.clamp(-max_turn, max_turn)).wrapped()
    }

    /// A [`Action::Drive`]'s second motion: `from` moved along its heading.
    pub fn forward_target(from: Pose, forward: f64, max_step: f64) -> Pose {
        let f = forward.clamp(-max_step, max_step);
        Pose::new(
            from.x + f * from.yaw.cos(),
            from.y + f * from.yaw.sin(),
            from.yaw,
        )
    }
}

/// Tolerance on the `[-1, 1]` bounds of a normalised action (float32 noise).
pub const ACTION_BOUND_TOLERANCE: f64 = 1e-6;

/// Maps a normalised action vector onto an [`Action`].
///
/// `Delta` takes 2 components `(dx, dy)` or, when `turn` is set, 3
/// `(dx, dy, dyaw)`; `Absolute` takes 2 `(x, y)` or, when `turn` is set, 3
/// `(x, y, heading)` with the heading `pi * a[2]` (wrapped to `[-pi, pi)`);
/// `Drive` takes 2 `(forward, turn)`. Components must be finite and within
/// `[-1, 1]`; anything else is an [`EnvError::Action`].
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
            let yaw = a.get(2).map(|&h| heading_from_normalized(c(h)));
            Action::Goto { x, y, yaw }
        }
        ActionMode::Drive => Action::Drive {
            forward: c(a[0]) * max_step,
            turn: c(a[1]) * max_turn,
        },
    })
}

/// `[-1, 1]` -> `[-pi, pi)`: `pi * h`, with `1` read as `-1` (the same heading).
pub fn heading_from_normalized(h: f64) -> f64 {
    let yaw = std::f64::consts::PI * h;
    if yaw >= std::f64::consts::PI {
        -std::f64::consts::PI
    } else {
        yaw
    }
}

/// Number of components of a normalised action: a heading component in
/// `Delta` and `Absolute` modes when `turn` is set; `Drive` always has 2.
pub fn action_dim(mode: ActionMode, turn: bool) -> usize {
    match (mode, turn) {
        (ActionMode::Delta | ActionMode::Absolute, true) => 3,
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
        assert_eq!(
            a,
            Action::Goto {
                x: 8.0,
                y: -8.0,
                yaw: None
            }
        );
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
        assert_eq!(action_dim(ActionMode::Drive, false), 2);
    }

    #[test]
    fn pose_actions_with_heading_and_drive_actions_map() {
        let a = action_from_normalized(
            &[0.0, 0.0, 0.5],
            ActionMode::Absolute,
            true,
            &AREA,
            0.5,
            0.3,
        )
        .unwrap();
        let half_pi = std::f64::consts::FRAC_PI_2;
        assert_eq!(
            a,
            Action::Goto {
                x: 0.0,
                y: 0.0,
                yaw: Some(half_pi)
            }
        );
        // +1 and -1 are the same heading; the env's range is [-pi, pi).
        assert_eq!(heading_from_normalized(1.0), -std::f64::consts::PI);
        let a = action_from_normalized(&[1.0, -0.5], ActionMode::Drive, false, &AREA, 0.5, 0.3)
            .unwrap();
        assert_eq!(
            a,
            Action::Drive {
                forward: 0.5,
                turn: -0.15
            }
        );
        for bad in [vec![0.0, 0.0, f64::INFINITY], vec![0.0, 0.0, -1.5]] {
            let e = action_from_normalized(&bad, ActionMode::Absolute, true, &AREA, 0.5, 0.3);
            assert!(matches!(e, Err(EnvError::Action(_))), "{bad:?}");
        }
    }

    #[test]
    fn drive_turns_then_moves_along_the_new_heading() {
        let from = Pose::new(1.0, 1.0, 0.0);
        let half_pi = std::f64::consts::FRAC_PI_2;
        // Turn a quarter (clipped to max_turn = pi/2), then 2 m clipped to 0.5.
        let t = Action::Drive {
            forward: 2.0,
            turn: 3.0,
        }
        .target(from, 0.5, half_pi);
        assert!(
            (t.x - 1.0).abs() < 1e-12 && (t.y - 1.5).abs() < 1e-12,
            "{t:?}"
        );
        assert_eq!(t.yaw, half_pi);
        // Turning across the +-pi seam wraps.
        let t = Action::turn_target(Pose::new(0.0, 0.0, 3.0), 0.5, 1.0);
        assert!(
            (t.yaw - (3.5 - std::f64::consts::TAU)).abs() < 1e-12,
            "{t:?}"
        );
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
