//! [`CoreEnv`]: one Rust [`Env`] behind a Python class.

use std::convert::Infallible;

use aifnav_env::{Env, EnvError, Info, Pose, ResetOptions, Task};
use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::action::{extract_action, extract_numbers};
use crate::config::EnvArgs;
use crate::errors::{Guarded, env_err};
use crate::info::{info_dict, observation, truncated_at_limit};

/// Largest integer upscaling factor of `render`.
pub const MAX_RENDER_SCALE: usize = 16;

/// An `(h, w, 3)` uint8 array that owns `bytes`.
pub fn frame_array(py: Python<'_>, shape: [usize; 3], bytes: Vec<u8>) -> Bound<'_, PyArray3<u8>> {
    Array3::from_shape_vec((shape[0], shape[1], shape[2]), bytes)
        .expect("frame bytes match the frame shape")
        .into_pyarray(py)
}

/// Side-by-side composition of the camera frame and (navigation) the goal
/// frame to its right, each upscaled `scale` times (nearest neighbour).
/// Returns `(shape, bytes)`.
pub fn compose(
    h: usize,
    w: usize,
    image: &[u8],
    goal: Option<&[u8]>,
    scale: usize,
) -> ([usize; 3], Vec<u8>) {
    let panels: Vec<&[u8]> = std::iter::once(image).chain(goal).collect();
    let (ph, pw) = (h * scale, w * scale);
    let width = pw * panels.len();
    let mut out = Vec::with_capacity(ph * width * 3);
    for y in 0..ph {
        for panel in &panels {
            let row = &panel[(y / scale) * w * 3..(y / scale + 1) * w * 3];
            for px in row.chunks_exact(3) {
                for _ in 0..scale {
                    out.extend_from_slice(px);
                }
            }
        }
    }
    ([ph, width, 3], out)
}

/// Checks a render scale.
pub fn check_scale(scale: usize) -> PyResult<()> {
    if (1..=MAX_RENDER_SCALE).contains(&scale) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "render scale = {scale} must be within 1..={MAX_RENDER_SCALE}"
        )))
    }
}

/// A pose from 2 (`x, y`; yaw = the world's start yaw) or 3 (`x, y, yaw`)
/// numbers.
pub fn pose_from_py(obj: &Bound<'_, PyAny>, what: &str, start_yaw: f64) -> PyResult<Pose> {
    let v = extract_numbers(obj, what)?;
    match v[..] {
        [x, y] => Ok(Pose::new(x, y, start_yaw)),
        [x, y, yaw] => Ok(Pose::new(x, y, yaw)),
        _ => Err(PyValueError::new_err(format!(
            "{what} must have 2 (x, y) or 3 (x, y, yaw) components, got {}",
            v.len()
        ))),
    }
}

/// `(observation, reward, terminated, truncated, info)`.
type StepOutput<'py> = (Bound<'py, PyAny>, f64, bool, bool, Bound<'py, PyDict>);

/// What a reset or step copies out of the Rust env while the GIL is released.
struct Snapshot {
    image: Vec<u8>,
    goal: Option<Vec<u8>>,
    info: Info,
}

fn snapshot(env: &Env, info: Info) -> Snapshot {
    Snapshot {
        image: env.frame().as_bytes().to_vec(),
        goal: env.goal_frame().map(|f| f.as_bytes().to_vec()),
        info,
    }
}

/// One Rust environment (the engine of `aifnav.AifnavEnv`; use that class,
/// or `gymnasium.make("aifnav/Squares-v0")`, rather than this one).
///
/// Arguments as in `AifnavEnv`. `max_episode_steps=None` never truncates
/// (Gymnasium's `TimeLimit` does it); an int truncates after that many steps,
/// and like `TimeLimit` also flags `truncated` when the last step terminates.
#[pyclass(module = "aifnav._core", frozen)]
pub struct CoreEnv {
    env: Guarded<Env>,
    limit: Option<usize>,
    nav: bool,
    dim: usize,
    shape: [usize; 3],
    radius: f64,
    start_yaw: f64,
    area: [f64; 4],
    world_name: String,
    world_class: Option<usize>,
}

impl CoreEnv {
    /// The guarded Rust env.
    pub(crate) fn guarded(&self) -> &Guarded<Env> {
        &self.env
    }

    /// Steps after which `step` reports `truncated` (`None`: never).
    pub(crate) fn limit(&self) -> Option<usize> {
        self.limit
    }

    fn observation<'py>(&self, py: Python<'py>, s: Snapshot) -> PyResult<Bound<'py, PyAny>> {
        let goal = s
            .goal
            .filter(|_| self.nav)
            .map(|g| frame_array(py, self.shape, g).into_any());
        observation(py, frame_array(py, self.shape, s.image).into_any(), goal)
    }
}

#[pymethods]
impl CoreEnv {
    #[new]
    #[pyo3(signature = (
        world = "squares",
        task = "localization",
        action_mode = "delta",
        max_step = 0.5,
        max_turn = std::f64::consts::FRAC_PI_4,
        turn = false,
        success_radius = 0.25,
        heading_tolerance = aifnav_env::DEFAULT_HEADING_TOLERANCE,
        max_episode_steps = None,
        quality = "default",
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        world: &str,
        task: &str,
        action_mode: &str,
        max_step: f64,
        max_turn: f64,
        turn: bool,
        success_radius: f64,
        heading_tolerance: f64,
        max_episode_steps: Option<usize>,
        quality: &str,
    ) -> PyResult<Self> {
        let args = EnvArgs {
            world,
            task,
            action_mode,
            max_step,
            max_turn,
            turn,
            success_radius,
            heading_tolerance,
            max_episode_steps,
            quality,
        };
        let builder = args.builder()?;
        let env = py.detach(|| builder.build()).map_err(env_err)?;
        let w = env.world();
        Ok(CoreEnv {
            limit: max_episode_steps,
            nav: env.config().task == Task::Navigation,
            dim: env.action_dim(),
            shape: env.frame_shape(),
            radius: env.config().success_radius,
            start_yaw: w.spec().start_yaw,
            area: w.area().as_array(),
            world_name: w.name().to_string(),
            world_class: w.class_index(),
            env: Guarded::new(env, "environment"),
        })
    }

    /// Number of components of an action.
    #[getter]
    fn action_dim(&self) -> usize {
        self.dim
    }

    /// `(height, width, 3)` of the camera frames.
    #[getter]
    fn frame_shape(&self) -> (usize, usize, usize) {
        (self.shape[0], self.shape[1], self.shape[2])
    }

    /// Whether this is a navigation env (dict observation with a goal image).
    #[getter]
    fn navigation(&self) -> bool {
        self.nav
    }

    /// The world's name.
    #[getter]
    fn world_name(&self) -> &str {
        &self.world_name
    }

    /// The world's context class, or `None`.
    #[getter]
    fn world_class(&self) -> Option<usize> {
        self.world_class
    }

    /// The robot area `(x_min, x_max, y_min, y_max)` in metres.
    #[getter]
    fn area(&self) -> (f64, f64, f64, f64) {
        (self.area[0], self.area[1], self.area[2], self.area[3])
    }

    /// Heading of every reset (radians), used when a pose gives no yaw.
    #[getter]
    fn start_yaw(&self) -> f64 {
        self.start_yaw
    }

    /// The navigation success radius in metres.
    #[getter]
    fn success_radius(&self) -> f64 {
        self.radius
    }

    /// The env's own truncation length (`None`: never).
    #[getter]
    fn max_episode_steps(&self) -> Option<usize> {
        self.limit
    }

    /// Starts an episode: `(observation, info)`.
    ///
    /// `seed` reseeds the Rust generator (ChaCha8); `None` continues its
    /// stream (seeded from the OS on first use). `pose` / `goal` fix the
    /// start / goal pose (`[x, y]` or `[x, y, yaw]`).
    #[pyo3(signature = (seed = None, pose = None, goal = None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
        pose: Option<&Bound<'py, PyAny>>,
        goal: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        let pose = pose
            .map(|p| pose_from_py(p, "pose", self.start_yaw))
            .transpose()?;
        let goal = goal
            .map(|g| pose_from_py(g, "goal", self.start_yaw))
            .transpose()?;
        if goal.is_some() && !self.nav {
            return Err(PyValueError::new_err(
                "goal: a localization env has no goal (use a navigation env)",
            ));
        }
        let opts = ResetOptions {
            pose,
            goal,
            world: None,
        };
        // A reset also repairs an env broken by an internal error.
        let s = self
            .env
            .recover(py, |env| {
                env.reset_in_place(seed, opts)?;
                let info = env.info();
                Ok::<_, EnvError>(snapshot(env, info))
            })?
            .map_err(env_err)?;
        let info = info_dict(py, &s.info)?;
        Ok((self.observation(py, s)?, info))
    }

    /// Applies an action (`action_dim` numbers in `[-1, 1]`):
    /// `(observation, reward, terminated, truncated, info)`.
    fn step<'py>(&self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<StepOutput<'py>> {
        let a = extract_action(action, self.dim)?;
        let limit = self.limit;
        let (s, reward, terminated, truncated) = self
            .env
            .run(py, |env| {
                let action = env.action_from_normalized(&a)?;
                let t = env.step_in_place(action)?;
                let truncated = truncated_at_limit(t.truncated, t.terminated, t.info.step, limit);
                Ok::<_, EnvError>((snapshot(env, t.info), t.reward, t.terminated, truncated))
            })?
            .map_err(env_err)?;
        let info = info_dict(py, &s.info)?;
        Ok((
            self.observation(py, s)?,
            reward,
            terminated,
            truncated,
            info,
        ))
    }

    /// The current camera frame (and, in navigation, the goal frame to its
    /// right), upscaled `scale` times: a fresh `(h*s, W, 3)` uint8 array.
    #[pyo3(signature = (scale = 1))]
    fn render<'py>(&self, py: Python<'py>, scale: usize) -> PyResult<Bound<'py, PyArray3<u8>>> {
        check_scale(scale)?;
        let [h, w, _] = self.shape;
        let Ok((shape, bytes)) = self.env.run(py, |env| {
            let goal = env.goal_frame().map(|f| f.as_bytes());
            Ok::<_, Infallible>(compose(h, w, env.frame().as_bytes(), goal, scale))
        })?;
        Ok(frame_array(py, shape, bytes))
    }

    /// What the camera would see at `pose` (`[x, y]` or `[x, y, yaw]`),
    /// without moving the robot: a fresh `(h, w, 3)` uint8 array.
    fn render_at<'py>(
        &self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let p = pose_from_py(pose, "pose", self.start_yaw)?;
        if !p.is_finite() {
            return Err(PyValueError::new_err(format!(
                "pose {p:?} has a non-finite component"
            )));
        }
        let shape = self.shape;
        let Ok(bytes) = self.env.run(py, |env| {
            let mut frame = aifnav_env::Frame::new(shape[1], shape[0]);
            env.render_at(&p, &mut frame);
            Ok::<_, Infallible>(frame.into_vec())
        })?;
        Ok(frame_array(py, self.shape, bytes))
    }

    /// Test hook (not API): panics inside the guarded env, so that it
    /// raises `InternalError` now and on every call until a `reset`.
    fn _debug_panic(&self, py: Python<'_>) -> PyResult<()> {
        let Ok(()) = self.env.run(py, |_env| -> Result<(), Infallible> {
            panic!("deliberate panic inside the environment (test hook)")
        })?;
        Ok(())
    }

    fn __repr__(&self) -> String {
        format!(
            "CoreEnv(world={:?}, navigation={}, action_dim={}, frame_shape={:?})",
            self.world_name, self.nav, self.dim, self.shape
        )
    }
}
