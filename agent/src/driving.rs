//! Driving to a pose (beyond the thesis): how a differential-drive robot
//! reaches a goal `(x, y, heading)` from its belief with
//! [`aifnav_env::Action::Drive`] steps, turning in place and then moving
//! along its heading, instead of teleporting.
//!
//! Each step, from the belief `(x, y, h)` to the goal `(x_g, y_g, h_g)`:
//! - farther than [`DriveParams::reached_m`] from the goal's position: turn
//!   toward the bearing of the goal (at most [`DriveParams::max_turn`]),
//!   then drive the remaining distance (at most the move limit) projected
//!   on the new heading, and only when the bearing lies within
//!   [`DriveParams::cone`] of it (else the step only turns). A goal behind
//!   the robot is reached by turning, never by a long reverse.
//! - within it: turn toward the goal's heading, without moving (the
//!   position stays within the tolerance while the heading is aligned).
//! - within [`DriveParams::arrive_rad`] of the goal's heading too: stop.

use std::f64::consts::{FRAC_PI_4, FRAC_PI_8};

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::pose::wrap_angle;

/// Parameters of driving to a pose (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveParams {
    /// Largest forward motion per step, metres (the env's `max_step` by
    /// default: a longer command would be clipped by the env, and the
    /// motion the perception predicts would not be the one made).
    pub max_forward_m: f64,
    /// Largest turn per step, radians (the env's `max_turn` by default).
    pub max_turn: f64,
    /// Within this distance of the goal's position the robot only turns to
    /// the goal's heading, metres. It must lie above the belief's own error:
    /// below it the belief's jitter keeps the robot turning toward a bearing
    /// that flips from step to step, and it never aligns.
    pub reached_m: f64,
    /// Within this of the goal's heading (and `reached_m` of its position)
    /// the robot stops, radians.
    pub arrive_rad: f64,
    /// The robot drives forward only when the goal's bearing lies within
    /// this angle of its heading after the turn, radians.
    pub cone: f64,
}

impl Default for DriveParams {
    /// Moves of at most 0.5 m and turns of at most pi/4 (the env's
    /// defaults), the position reached within 15 cm, the heading within
    /// 0.01 rad (0.57 degrees), forward motion within pi/8 of the bearing.
    ///
    /// 15 cm is three fifths of the env's 0.25 m success radius and about
    /// twice the rooms' median localization error (0.083 m in sparse_room,
    /// `docs/results/rooms-accurate/`). At 5 cm, 8 of the 20 sparse_room
    /// drives that ended within 0.25 m of the goal's position ended 80-180
    /// degrees off its heading: they circled the goal for the rest of
    /// their 80 steps.
    fn default() -> Self {
        Self {
            max_forward_m: 0.5,
            max_turn: FRAC_PI_4,
            reached_m: 0.15,
            arrive_rad: 0.01,
            cone: FRAC_PI_8,
        }
    }
}

impl DriveParams {
    /// Checks every value is finite, `max_turn` and `cone` within `(0, pi]`,
    /// `max_forward_m > 0`, the others `>= 0`.
    pub fn validate(&self) -> Result<()> {
        let pi = std::f64::consts::PI;
        if !(self.max_forward_m.is_finite() && self.max_forward_m > 0.0) {
            return Err(AgentError::Invalid(format!(
                "global.drive.max_forward_m must be finite and > 0, got {}",
                self.max_forward_m
            )));
        }
        for (name, v, lo_open) in [
            ("max_turn", self.max_turn, true),
            ("cone", self.cone, true),
            ("reached_m", self.reached_m, false),
            ("arrive_rad", self.arrive_rad, false),
        ] {
            let ok = v.is_finite()
                && if lo_open {
                    v > 0.0 && v <= pi
                } else {
                    v >= 0.0
                };
            if !ok {
                let range = if lo_open { "within (0, pi]" } else { ">= 0" };
                return Err(AgentError::Invalid(format!(
                    "global.drive.{name} must be finite and {range}, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// The `(forward metres, turn radians)` of one step from `belief` to
    /// `goal` (metric `(x, y, heading)`).
    pub fn step(&self, belief: [f64; 3], goal: [f64; 3]) -> (f64, f64) {
        let (dx, dy) = (goal[0] - belief[0], goal[1] - belief[1]);
        let len = dx.hypot(dy);
        if len <= self.reached_m {
            let turn = wrap_angle(goal[2] - belief[2]);
            if turn.abs() <= self.arrive_rad {
                return (0.0, 0.0);
            }
            return (0.0, turn.clamp(-self.max_turn, self.max_turn));
        }
        let bearing = dy.atan2(dx);
        let turn = wrap_angle(bearing - belief[2]).clamp(-self.max_turn, self.max_turn);
        let off = wrap_angle(bearing - (belief[2] + turn));
        let forward = if off.abs() <= self.cone {
            (len * off.cos()).min(self.max_forward_m)
        } else {
            0.0
        };
        (forward, turn)
    }
}

/// The metric pose-space offset `(dx, dy, dheading)` a drive step makes
/// from heading `yaw`: the turn, then `forward` along the new heading.
pub fn drive_offset(yaw: f64, forward: f64, turn: f64) -> [f64; 3] {
    let h = yaw + turn;
    [forward * h.cos(), forward * h.sin(), turn]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn turns_toward_the_goal_then_drives_then_aligns() {
        let p = DriveParams::default();
        // Facing +x, the goal straight ahead 3 m: drive 0.5 m (the limit).
        assert_eq!(p.step([0.0, 0.0, 0.0], [3.0, 0.0, 0.0]), (0.5, 0.0));
        // The goal to the left (+y): turn pi/4 first, no forward motion
        // (the bearing is still pi/4 off, outside the cone).
        let (f, t) = p.step([0.0, 0.0, 0.0], [0.0, 3.0, 0.0]);
        assert_eq!((f, t), (0.0, FRAC_PI_4));
        // Facing it after the second turn: forward.
        let (f, t) = p.step([0.0, 0.0, FRAC_PI_4], [0.0, 3.0, 0.0]);
        assert!((t - FRAC_PI_4).abs() < 1e-12 && f == 0.5, "{f} {t}");
        // At the position: turn to the goal's heading, across the seam.
        let (f, t) = p.step([0.0, 0.0, PI - 0.1], [0.01, 0.0, -PI + 0.1]);
        assert!(f == 0.0 && (t - 0.2).abs() < 1e-9, "{f} {t}");
        // Arrived.
        assert_eq!(p.step([0.0, 0.0, 0.5], [0.01, 0.0, 0.505]), (0.0, 0.0));
    }

    #[test]
    fn the_offset_is_turn_then_forward() {
        let o = drive_offset(0.0, 2.0, FRAC_PI_2);
        assert!(o[0].abs() < 1e-12 && (o[1] - 2.0).abs() < 1e-12 && o[2] == FRAC_PI_2);
    }

    #[test]
    fn bad_parameters_are_errors() {
        for bad in [
            DriveParams {
                max_turn: 0.0,
                ..Default::default()
            },
            DriveParams {
                cone: f64::NAN,
                ..Default::default()
            },
            DriveParams {
                reached_m: -1.0,
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
