//! The Gymnasium-style environment: `reset` / `step` over a rapier scene and
//! its camera.
//!
//! ## Description
//! A TurtleBot3-sized robot whose only sensor is an 80x80 RGB camera. In
//! the thesis worlds (`squares`, `circles`, `two_walls`) it stands in a
//! flat 16 x 16 m arena facing a painted wall, with a fixed heading, and is
//! moved by teleporting it (as in the thesis). In the rooms (`busy_room`,
//! `sparse_room`: 8 x 8 m of area inside walls at +-5 m, each wall painted
//! differently) every view is informative, a pose is `(x, y, heading)`,
//! reset samples the heading, and the robot can drive. The aliased worlds
//! (`aliased_wall`, `marked_wall`) are walls of the thesis' kind painted
//! with one tile repeated every 4 m, where one view fits several poses
//! (`marked_wall`: but from the back of its 8 x 4 m area, where a mark of
//! its own above each tile comes into view). Every motion is
//! stopped at the area boundary and at the first contact with an object.
//! Two tasks: **localization** (no goal: the observer has to infer the pose
//! from the images) and **navigation** (reach the pose whose camera image is
//! given as the goal).
//!
//! ## Action Space
//! [`Action::Delta`] moves by `(dx, dy)` metres (world axes) and turns by
//! `dyaw`, each clipped to `max_step` / `max_turn`; [`Action::Goto`] moves to
//! an absolute position (and heading, when given); [`Action::Drive`] turns
//! in place by up to `max_turn`, then moves up to `max_step` along the new
//! heading, each motion stopped at the first contact (a differential-drive
//! base). The normalised `[-1, 1]` vectors of the Python interface are
//! mapped by [`crate::action::action_from_normalized`]: `delta` mode scales
//! by `max_step` (default 0.5 m), `absolute` mode (the thesis' action) maps
//! `[-1, 1]^2` linearly onto the area, `drive` mode takes `(forward, turn)`.
//! `delta` and `absolute` vectors carry a third, heading component with
//! `turn` and always in worlds that sample the heading ([`Env::turns`]).
//!
//! ## Observation Space
//! The camera frame, `(80, 80, 3)` uint8 HWC, plus in navigation the goal
//! frame rendered at the goal pose, heading included (same shape, fixed for
//! the episode).
//!
//! ## Rewards
//! Navigation: the decrease this step of the distance to the goal,
//! `d_{t-1} - d_t`, where `d` is the metres to the goal plus, when the
//! actions can turn ([`Env::heading_counts`]: a heading component, or
//! driving), the heading error counted in `success_radius` per
//! `heading_tolerance` (both tolerances weigh the same; without turning
//! actions `d` is metres, the v0 reward). Localization: always 0 (the task is the observer's,
//! not the policy's).
//!
//! ## Starting State
//! Position uniform in the area among poses where the robot overlaps no
//! object; heading the world's `start_yaw`, or uniform on `[-pi, pi)` in
//! worlds with `reset_heading = "uniform"` (the rooms). The navigation goal
//! is drawn the same way, at least `success_radius` from the start. Both
//! can be given explicitly in [`ResetOptions`] (a heading outside `[-pi,
//! pi]` is an error).
//!
//! ## Episode End
//! Terminated: navigation only, when the robot is within `success_radius`
//! (default 0.25 m) of the goal and, when the actions can turn, within
//! `heading_tolerance` (default 10 degrees) of its heading (unless `terminate_at_goal` is off, as for the
//! thesis' fixed-length runs). Truncated: after `max_episode_steps`
//! (default 100, the thesis' run length).
//!
//! ## Arguments
//! See [`EnvBuilder`]: world, task, action mode, `max_step`, `max_turn`,
//! `turn`, `success_radius`, `heading_tolerance`, `terminate_at_goal`,
//! `max_episode_steps`, render quality.
//!
//! ## Randomness
//! `reset(Some(seed))` reseeds a ChaCha8 generator (`rand_chacha`) with
//! `seed`; `reset(None)` continues the current stream (seeded from the OS on
//! first use). The same seed gives bit-identical frames and trajectories.
//!
//! ## Version History
//! - v0: initial version (`terminate_at_goal` added later, default on: v0
//!   episodes are unchanged). Added to v0 without changing the thesis
//!   worlds' episodes: the rooms, drive actions, headings in absolute
//!   actions, `heading_tolerance` (with turning actions a success also
//!   needs the heading) and [`Info::heading_error`]; the aliased worlds
//!   `aliased_wall` and `marked_wall`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::action::{Action, ActionMode, action_dim, action_from_normalized};
pub use crate::config::{DEFAULT_HEADING_TOLERANCE, EnvConfig, Task};
use crate::error::EnvError;
use crate::frame::Frame;
use crate::pose::Pose;
use crate::render::{RenderQuality, Renderer};
use crate::scene::Scene;
use crate::world::{HeadingSampling, World};
use std::f64::consts::PI;

/// How many rejected samples [`Env::reset`] tolerates before giving up.
pub const MAX_SAMPLE_TRIES: usize = 10_000;

/// Builder of an [`Env`] (and of a [`crate::VectorEnv`]'s sub-envs).
#[derive(Debug, Clone)]
pub struct EnvBuilder {
    world: World,
    config: EnvConfig,
}

impl EnvBuilder {
    /// A builder for `world` with the default configuration.
    pub fn new(world: World) -> Self {
        Self {
            world,
            config: EnvConfig::default(),
        }
    }

    /// Replaces the whole configuration.
    pub fn config(mut self, config: EnvConfig) -> Self {
        self.config = config;
        self
    }

    /// Sets the task.
    pub fn task(mut self, task: Task) -> Self {
        self.config.task = task;
        self
    }

    /// Sets the action mode.
    pub fn action_mode(mut self, mode: ActionMode) -> Self {
        self.config.action_mode = mode;
        self
    }

    /// Sets the largest move per step (metres).
    pub fn max_step(mut self, metres: f64) -> Self {
        self.config.max_step = metres;
        self
    }

    /// Sets the largest turn per step (radians).
    pub fn max_turn(mut self, radians: f64) -> Self {
        self.config.max_turn = radians;
        self
    }

    /// Adds a turn component to normalised `Delta` actions.
    pub fn turn(mut self, turn: bool) -> Self {
        self.config.turn = turn;
        self
    }

    /// Sets the navigation success radius (metres).
    pub fn success_radius(mut self, metres: f64) -> Self {
        self.config.success_radius = metres;
        self
    }

    /// Sets the navigation heading tolerance (radians).
    pub fn heading_tolerance(mut self, radians: f64) -> Self {
        self.config.heading_tolerance = radians;
        self
    }

    /// Sets whether reaching the goal ends the episode (default `true`).
    pub fn terminate_at_goal(mut self, on: bool) -> Self {
        self.config.terminate_at_goal = on;
        self
    }

    /// Sets the truncation length.
    pub fn max_episode_steps(mut self, steps: usize) -> Self {
        self.config.max_episode_steps = steps;
        self
    }

    /// Sets the render quality.
    pub fn quality(mut self, quality: RenderQuality) -> Self {
        self.config.quality = quality;
        self
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The configuration so far.
    pub fn env_config(&self) -> &EnvConfig {
        &self.config
    }

    /// Validates and builds the env.
    pub fn build(&self) -> Result<Env, EnvError> {
        self.config.validate()?;
        Ok(Env::from_parts(self.world.clone(), self.config.clone()))
    }
}

/// Options of [`Env::reset`].
#[derive(Debug, Clone, Default)]
pub struct ResetOptions {
    /// Start pose (else sampled).
    pub pose: Option<Pose>,
    /// Goal pose for navigation (else sampled; ignored for localization).
    pub goal: Option<Pose>,
    /// Switch to another world before resetting.
    pub world: Option<World>,
}

/// What the env tells besides the observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Info {
    /// True robot pose.
    pub pose: Pose,
    /// Goal pose (navigation).
    pub goal: Option<Pose>,
    /// Distance to the goal in metres (navigation).
    pub distance: Option<f64>,
    /// Absolute heading error to the goal in radians, wrapped to `[0, pi]`
    /// (navigation).
    pub heading_error: Option<f64>,
    /// Navigation: within `success_radius` of the goal and, when the
    /// heading counts, within `heading_tolerance` of its heading.
    pub success: Option<bool>,
    /// Context class of the world, if it has one.
    pub world_class: Option<usize>,
    /// World name.
    pub world: String,
    /// Steps taken this episode.
    pub step: usize,
    /// Whether the last move was shortened by the boundary or an object.
    pub blocked: bool,
}

/// An observation: the camera frame and, in navigation, the goal frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// What the camera sees.
    pub image: Frame,
    /// The camera frame at the goal pose (navigation).
    pub goal: Option<Frame>,
}

/// The scalar outcome of a step; the frames stay in the env
/// ([`Env::frame`], [`Env::goal_frame`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// Reward of this step.
    pub reward: f64,
    /// The episode reached a terminal state (navigation success).
    pub terminated: bool,
    /// The episode was cut at `max_episode_steps`.
    pub truncated: bool,
    /// Side information.
    pub info: Info,
}

/// The full result of [`Env::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The new observation.
    pub obs: Observation,
    /// Reward of this step.
    pub reward: f64,
    /// The episode reached a terminal state.
    pub terminated: bool,
    /// The episode was cut at `max_episode_steps`.
    pub truncated: bool,
    /// Side information.
    pub info: Info,
}

/// The environment (see the module docs for the Gymnasium-style description).
pub struct Env {
    world: World,
    config: EnvConfig,
    scene: Scene,
    renderer: Renderer,
    frame: Frame,
    goal_frame: Option<Frame>,
    goal: Option<Pose>,
    rng: Option<ChaCha8Rng>,
    steps: usize,
    /// `None` before the first reset; `Some(true)` once the episode ended.
    done: Option<bool>,
    blocked: bool,
}

impl std::fmt::Debug for Env {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Env")
            .field("world", &self.world.name())
            .field("config", &self.config)
            .field("pose", &self.scene.pose())
            .field("steps", &self.steps)
            .finish()
    }
}

impl Env {
    fn from_parts(world: World, config: EnvConfig) -> Env {
        let scene = Scene::new(&world);
        let renderer = Renderer::new(&scene, config.quality);
        let frame = renderer.new_frame();
        Env {
            world,
            config,
            scene,
            renderer,
            frame,
            goal_frame: None,
            goal: None,
            rng: None,
            steps: 0,
            done: None,
            blocked: false,
        }
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The rapier scene (true robot pose, colliders).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Number of components of a normalised action.
    pub fn action_dim(&self) -> usize {
        action_dim(self.config.action_mode, self.turns())
    }

    /// Whether normalised `Delta` / `Absolute` actions carry a heading
    /// component: when `turn` is set, and always in worlds that sample the
    /// heading (there a pose is `(x, y, heading)`).
    pub fn turns(&self) -> bool {
        self.config.turn || self.world.reset_heading() == HeadingSampling::Uniform
    }

    /// `(height, width, 3)` of the observation frames.
    pub fn frame_shape(&self) -> [usize; 3] {
        self.frame.shape()
    }

    /// The latest camera frame.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// The goal frame of this episode (navigation).
    pub fn goal_frame(&self) -> Option<&Frame> {
        self.goal_frame.as_ref()
    }

    /// The goal pose of this episode (navigation).
    pub fn goal(&self) -> Option<Pose> {
        self.goal
    }

    /// Renders the camera view at any pose without moving the robot (e.g. to
    /// show what the agent's belief would see).
    pub fn render_at(&mut self, pose: &Pose, out: &mut Frame) {
        self.renderer.render(&self.scene, pose, out);
    }

    fn sample_free_pose(&mut self, avoid: Option<(Pose, f64)>) -> Result<Pose, EnvError> {
        let area = *self.world.area();
        let heading = self.world.reset_heading();
        let start_yaw = self.world.spec().start_yaw;
        let rng = self.rng.get_or_insert_with(ChaCha8Rng::from_os_rng);
        for _ in 0..MAX_SAMPLE_TRIES {
            let x = rng.random_range(area.x[0]..=area.x[1]);
            let y = rng.random_range(area.y[0]..=area.y[1]);
            // Drawn after the position, so fixed-heading worlds keep their
            // v0 random stream.
            let yaw = match heading {
                HeadingSampling::Fixed => start_yaw,
                HeadingSampling::Uniform => rng.random_range(-PI..PI),
            };
            let p = Pose::new(x, y, yaw);
            if avoid.is_some_and(|(q, r)| p.distance(&q) <= r) {
                continue;
            }
            if self.scene.check_pose(p).is_ok() {
                return Ok(p);
            }
        }
        Err(EnvError::NoFreePose {
            tries: MAX_SAMPLE_TRIES,
        })
    }

    /// Starts an episode. `seed` reseeds the generator; options may fix the
    /// start and goal poses or switch the world. On error the env keeps its
    /// previous world but needs a successful reset before `step`.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        options: ResetOptions,
    ) -> Result<(Observation, Info), EnvError> {
        self.reset_in_place(seed, options)?;
        Ok((self.observation(), self.info()))
    }

    /// [`Env::reset`] without copying the frames out (read them with
    /// [`Env::frame`] / [`Env::goal_frame`]).
    pub fn reset_in_place(
        &mut self,
        seed: Option<u64>,
        options: ResetOptions,
    ) -> Result<(), EnvError> {
        self.done = None;
        if let Some(world) = options.world {
            let rng = self.rng.take();
            *self = Env::from_parts(world, self.config.clone());
            self.rng = rng;
        }
        if let Some(seed) = seed {
            self.rng = Some(ChaCha8Rng::seed_from_u64(seed));
        }
        let start = match options.pose {
            Some(p) => {
                self.scene.check_pose(p)?;
                p
            }
            None => self.sample_free_pose(None)?,
        };
        self.goal = match self.config.task {
            Task::Localization => None,
            Task::Navigation => Some(match options.goal {
                Some(g) => {
                    self.scene.check_pose(g)?;
                    g
                }
                None => self.sample_free_pose(Some((start, self.config.success_radius)))?,
            }),
        };
        self.scene.teleport(start)?;
        self.goal_frame = match self.goal {
            Some(g) => {
                let mut f = self.renderer.new_frame();
                self.renderer.render(&self.scene, &g, &mut f);
                Some(f)
            }
            None => None,
        };
        self.renderer
            .render(&self.scene, &self.scene.pose(), &mut self.frame);
        self.steps = 0;
        self.blocked = false;
        self.done = Some(self.config.terminate_at_goal && self.goal_reached());
        Ok(())
    }

    /// Whether the heading is part of the task: when the actions can turn
    /// (a heading component, or driving). A robot that cannot turn keeps
    /// its reset heading, so a goal's other heading could never be met.
    pub fn heading_counts(&self) -> bool {
        self.turns() || self.config.action_mode == ActionMode::Drive
    }

    fn goal_reached(&self) -> bool {
        self.goal.is_some_and(|g| {
            let pose = self.scene.pose();
            pose.distance(&g) <= self.config.success_radius
                && (!self.heading_counts()
                    || heading_error(&pose, &g) <= self.config.heading_tolerance)
        })
    }

    /// The navigation reward's distance: metres to the goal plus, when the
    /// heading counts ([`Env::heading_counts`]), the heading error counted
    /// in `success_radius` per `heading_tolerance`, so both tolerances weigh
    /// the same. Without turning actions this is the metric distance (the
    /// v0 reward).
    fn goal_cost(&self, pose: &Pose) -> Option<f64> {
        let scale = self.config.success_radius / self.config.heading_tolerance;
        let turns = self.heading_counts();
        self.goal.map(|g| {
            let d = pose.distance(&g);
            if turns {
                d + scale * heading_error(pose, &g)
            } else {
                d
            }
        })
    }

    fn observation(&self) -> Observation {
        Observation {
            image: self.frame.clone(),
            goal: self.goal_frame.clone(),
        }
    }

    /// The current side information.
    pub fn info(&self) -> Info {
        let pose = self.scene.pose();
        Info {
            pose,
            goal: self.goal,
            distance: self.goal.map(|g| pose.distance(&g)),
            heading_error: self.goal.map(|g| heading_error(&pose, &g)),
            success: self.goal.map(|_| self.goal_reached()),
            world_class: self.world.class_index(),
            world: self.world.name().to_string(),
            step: self.steps,
            blocked: self.blocked,
        }
    }

    /// Maps a normalised `[-1, 1]` action vector of the configured mode.
    pub fn action_from_normalized(&self, a: &[f64]) -> Result<Action, EnvError> {
        action_from_normalized(
            a,
            self.config.action_mode,
            self.turns(),
            self.world.area(),
            self.config.max_step,
            self.config.max_turn,
        )
    }

    /// Applies an action and returns the new observation.
    pub fn step(&mut self, action: Action) -> Result<Step, EnvError> {
        let t = self.step_in_place(action)?;
        Ok(Step {
            obs: self.observation(),
            reward: t.reward,
            terminated: t.terminated,
            truncated: t.truncated,
            info: t.info,
        })
    }

    /// `Ok` when [`Env::step`] may be called: after a reset and before the
    /// episode ended; otherwise the error `step` would return.
    pub fn check_can_step(&self) -> Result<(), EnvError> {
        match self.done {
            None => Err(EnvError::State("call reset before step".into())),
            Some(true) => Err(EnvError::State(
                "the episode has ended (terminated or truncated): call reset".into(),
            )),
            Some(false) => Ok(()),
        }
    }

    /// [`Env::step`] without copying the frames out.
    ///
    /// Errors (and leaves the env unchanged) on a non-finite action, before
    /// the first reset, and after the episode ended (call `reset`).
    pub fn step_in_place(&mut self, action: Action) -> Result<Transition, EnvError> {
        self.check_can_step()?;
        action.validate()?;
        let before = self.goal_cost(&self.scene.pose());
        let (max_step, max_turn) = (self.config.max_step, self.config.max_turn);
        self.blocked = match action {
            // A base turns in place, then drives: two motions, each stopped
            // at the first contact.
            Action::Drive { forward, turn } => {
                let from = self.scene.pose();
                let turned = self
                    .scene
                    .move_towards(Action::turn_target(from, turn, max_turn))?;
                let target = Action::forward_target(turned.pose, forward, max_step);
                let moved = self.scene.move_towards(target)?;
                turned.blocked || moved.blocked
            }
            _ => {
                let target = action.target(self.scene.pose(), max_step, max_turn);
                self.scene.move_towards(target)?.blocked
            }
        };
        self.steps += 1;
        self.renderer
            .render(&self.scene, &self.scene.pose(), &mut self.frame);
        let info = self.info();
        let reward = match (before, self.goal_cost(&info.pose)) {
            (Some(b), Some(a)) => b - a,
            _ => 0.0,
        };
        let terminated = self.config.terminate_at_goal && self.goal_reached();
        let truncated = !terminated && self.steps >= self.config.max_episode_steps;
        self.done = Some(terminated || truncated);
        Ok(Transition {
            reward,
            terminated,
            truncated,
            info,
        })
    }
}

/// `|a.yaw - b.yaw|` wrapped to `[0, pi]`.
pub fn heading_error(a: &Pose, b: &Pose) -> f64 {
    Pose::new(0.0, 0.0, a.yaw - b.yaw).wrapped().yaw.abs()
}
