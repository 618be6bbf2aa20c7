//! Construction arguments shared by [`crate::CoreEnv`] and
//! [`crate::CoreVectorEnv`]: strings and numbers from Python into an
//! [`EnvBuilder`].

use aifnav_env::world::BUILTIN_WORLDS;
use aifnav_env::{ActionMode, EnvBuilder, RenderQuality, Task, World};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::errors::world_err;

/// The names of the built-in worlds (`squares`, `circles`, `two_walls`,
/// `busy_room`, `sparse_room`).
#[pyfunction]
pub fn builtin_worlds() -> Vec<&'static str> {
    BUILTIN_WORLDS.to_vec()
}

/// Parses `localization` / `navigation`.
pub fn parse_task(s: &str) -> PyResult<Task> {
    match s {
        "localization" => Ok(Task::Localization),
        "navigation" => Ok(Task::Navigation),
        _ => Err(PyValueError::new_err(format!(
            "task = {s:?}: expected \"localization\" or \"navigation\""
        ))),
    }
}

/// Parses `delta` / `absolute` (the agent's name for the thesis' action;
/// `pose`, the env's former name, is an alias) / `drive`.
pub fn parse_action_mode(s: &str) -> PyResult<ActionMode> {
    match s {
        "delta" => Ok(ActionMode::Delta),
        "absolute" | "pose" => Ok(ActionMode::Absolute),
        "drive" => Ok(ActionMode::Drive),
        _ => Err(PyValueError::new_err(format!(
            "action_mode = {s:?}: expected \"delta\", \"absolute\" (alias \"pose\") or \"drive\""
        ))),
    }
}

/// Parses `fast` / `default` / `reference`.
pub fn parse_quality(s: &str) -> PyResult<RenderQuality> {
    match s {
        "fast" => Ok(RenderQuality::Fast),
        "default" => Ok(RenderQuality::Default),
        "reference" => Ok(RenderQuality::Reference),
        _ => Err(PyValueError::new_err(format!(
            "quality = {s:?}: expected \"fast\", \"default\" or \"reference\""
        ))),
    }
}

/// Loads a built-in world by name, or else a world file (TOML, or JSON by
/// extension).
pub fn load_world(name_or_path: &str) -> PyResult<World> {
    World::builtin_or_file(name_or_path).map_err(world_err)
}

/// Every construction argument of an env, as Python passes them.
#[derive(Debug, Clone)]
pub struct EnvArgs<'a> {
    /// Built-in world name or world file path.
    pub world: &'a str,
    /// `localization` or `navigation`.
    pub task: &'a str,
    /// `delta`, `absolute` (alias `pose`) or `drive`.
    pub action_mode: &'a str,
    /// Largest move per step in delta mode, metres.
    pub max_step: f64,
    /// Largest turn per step in delta mode, radians.
    pub max_turn: f64,
    /// Whether delta and absolute actions carry a heading component.
    pub turn: bool,
    /// Navigation success radius, metres.
    pub success_radius: f64,
    /// Navigation heading tolerance, radians.
    pub heading_tolerance: f64,
    /// The env's own truncation length (`None`: never, leave it to
    /// Gymnasium's `TimeLimit`).
    pub max_episode_steps: Option<usize>,
    /// `fast`, `default` or `reference`.
    pub quality: &'a str,
}

impl EnvArgs<'_> {
    /// Validates everything and returns the builder (the env itself is built
    /// by the caller, so a vector env validates once).
    pub fn builder(&self) -> PyResult<EnvBuilder> {
        if self.max_episode_steps == Some(0) {
            return Err(PyValueError::new_err("max_episode_steps must be >= 1"));
        }
        let builder = EnvBuilder::new(load_world(self.world)?)
            .task(parse_task(self.task)?)
            .action_mode(parse_action_mode(self.action_mode)?)
            .max_step(self.max_step)
            .max_turn(self.max_turn)
            .turn(self.turn)
            .success_radius(self.success_radius)
            .heading_tolerance(self.heading_tolerance)
            .max_episode_steps(self.max_episode_steps.unwrap_or(usize::MAX))
            .quality(parse_quality(self.quality)?);
        builder
            .env_config()
            .validate()
            .map_err(crate::errors::env_err)?;
        Ok(builder)
    }
}
