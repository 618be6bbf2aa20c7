//! The env's task and tunables: [`Task`] and [`EnvConfig`] (every tunable
//! with the thesis' values as defaults, validated), built into an env by
//! [`crate::EnvBuilder`].

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::action::ActionMode;
use crate::error::EnvError;
use crate::render::RenderQuality;

/// Default navigation heading tolerance: 10 degrees, in radians.
pub const DEFAULT_HEADING_TOLERANCE: f64 = 10.0 * PI / 180.0;

/// What the episode asks of the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// No goal; reward 0; episodes only truncate.
    #[default]
    Localization,
    /// Reach the goal pose shown by the goal image.
    Navigation,
}

/// Every tunable of an [`crate::Env`], with the thesis' values as defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Localization or navigation.
    pub task: Task,
    /// Interpretation of normalised actions.
    pub action_mode: ActionMode,
    /// Largest move per step along each axis in `Delta` mode, metres.
    pub max_step: f64,
    /// Largest turn per step in `Delta` mode, radians.
    pub max_turn: f64,
    /// Whether normalised `Delta` actions carry a third (turn) component.
    pub turn: bool,
    /// Navigation success radius, metres.
    pub success_radius: f64,
    /// Navigation: largest heading error of a success, radians (default 10
    /// degrees); it applies when the actions can turn
    /// ([`crate::Env::heading_counts`]).
    pub heading_tolerance: f64,
    /// Navigation: end the episode (terminated) on reaching the goal. `false`
    /// keeps it running until `max_episode_steps`, as the thesis' fixed-length
    /// navigation runs do.
    pub terminate_at_goal: bool,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: usize,
    /// Renderer quality.
    pub quality: RenderQuality,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            task: Task::Localization,
            action_mode: ActionMode::Delta,
            max_step: 0.5,
            max_turn: std::f64::consts::FRAC_PI_4,
            turn: false,
            success_radius: 0.25,
            heading_tolerance: DEFAULT_HEADING_TOLERANCE,
            terminate_at_goal: true,
            max_episode_steps: 100,
            quality: RenderQuality::Default,
        }
    }
}

impl EnvConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), EnvError> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(EnvError::Config(format!(
                    "{name} = {v} must be finite and > 0"
                )))
            }
        };
        pos("max_step", self.max_step)?;
        pos("max_turn", self.max_turn)?;
        pos("success_radius", self.success_radius)?;
        pos("heading_tolerance", self.heading_tolerance)?;
        if self.heading_tolerance > PI {
            return Err(EnvError::Config(format!(
                "heading_tolerance = {} must be <= pi (radians)",
                self.heading_tolerance
            )));
        }
        if self.max_episode_steps == 0 {
            return Err(EnvError::Config("max_episode_steps must be >= 1".into()));
        }
        if self.turn && self.action_mode == ActionMode::Drive {
            return Err(EnvError::Config(
                "turn = true is for delta and absolute actions: drive actions always turn".into(),
            ));
        }
        Ok(())
    }
}
