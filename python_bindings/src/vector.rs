//! [`CoreVectorEnv`]: the Rust rayon [`VectorEnv`] behind a Python class.

use std::convert::Infallible;

use aifnav_env::{EnvError, Info, Task, VectorEnv};
use numpy::ndarray::{Array1, Array4};
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::action::extract_batch;
use crate::config::EnvArgs;
use crate::env::{check_scale, compose, frame_array};
use crate::errors::{Guarded, env_err};
use crate::info::{batch_info_dict, observation, truncated_at_limit};

/// Largest number of sub-envs (a guard against absurd allocations).
pub const MAX_NUM_ENVS: usize = 4096;

/// Largest size of one batch of frames, bytes (1 GiB; an allocation failure
/// would abort the process rather than raise).
pub const MAX_BATCH_BYTES: usize = 1 << 30;

struct Batch {
    obs: Vec<u8>,
    goals: Option<Vec<u8>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    infos: Vec<Info>,
}

fn batch(v: &VectorEnv, limit: Option<usize>) -> Batch {
    let truncated = v
        .truncated()
        .iter()
        .zip(v.terminated())
        .zip(v.infos())
        .map(|((&tr, &te), info)| truncated_at_limit(tr, te, info.step, limit))
        .collect();
    Batch {
        obs: v.observations().to_vec(),
        goals: v.goal_observations().map(<[u8]>::to_vec),
        rewards: v.rewards().to_vec(),
        terminated: v.terminated().to_vec(),
        truncated,
        infos: v.infos().to_vec(),
    }
}

/// `num_envs` Rust environments stepped in parallel (rayon) with Gymnasium's
/// next-step autoreset (the engine of `aifnav.AifnavVectorEnv`).
///
/// Sub-env `i` is reset with seed `seed + i`; every output is one fresh
/// contiguous array over the batch. The GIL is released while stepping.
#[pyclass(module = "aifnav._core", frozen)]
pub struct CoreVectorEnv {
    venv: Guarded<VectorEnv>,
    n: usize,
    limit: Option<usize>,
    nav: bool,
    dim: usize,
    shape: [usize; 3],
}

impl CoreVectorEnv {
    fn outputs<'py>(&self, py: Python<'py>, b: Batch) -> PyResult<Outputs<'py>> {
        let [h, w, c] = self.shape;
        let n = self.n;
        let frames = |bytes: Vec<u8>| {
            Array4::from_shape_vec((n, h, w, c), bytes)
                .expect("batch bytes match the batch shape")
                .into_pyarray(py)
                .into_any()
        };
        let goals = b.goals.filter(|_| self.nav).map(frames);
        Ok((
            observation(py, frames(b.obs), goals)?,
            Array1::from_vec(b.rewards).into_pyarray(py),
            PyArray1::from_vec(py, b.terminated),
            PyArray1::from_vec(py, b.truncated),
            batch_info_dict(py, &b.infos)?,
        ))
    }
}

type Outputs<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
);

#[pymethods]
impl CoreVectorEnv {
    #[new]
    #[pyo3(signature = (
        num_envs,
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
        num_envs: usize,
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
        if !(1..=MAX_NUM_ENVS).contains(&num_envs) {
            return Err(PyValueError::new_err(format!(
                "num_envs = {num_envs} must be within 1..={MAX_NUM_ENVS}"
            )));
        }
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
        let [w, h] = builder.world().camera().output_px;
        let batch_bytes = num_envs * w as usize * h as usize * 3;
        if batch_bytes > MAX_BATCH_BYTES {
            return Err(PyValueError::new_err(format!(
                "num_envs = {num_envs} frames of {w}x{h} need {batch_bytes} bytes per batch, \
                 over the limit of {MAX_BATCH_BYTES}"
            )));
        }
        let venv = py
            .detach(|| VectorEnv::new(&builder, num_envs))
            .map_err(env_err)?;
        Ok(CoreVectorEnv {
            n: num_envs,
            limit: max_episode_steps,
            nav: builder.env_config().task == Task::Navigation,
            dim: venv.action_dim(),
            shape: venv.frame_shape(),
            venv: Guarded::new(venv, "vector environment"),
        })
    }

    /// Number of sub-envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    /// Number of components of one action.
    #[getter]
    fn action_dim(&self) -> usize {
        self.dim
    }

    /// `(height, width, 3)` of one camera frame.
    #[getter]
    fn frame_shape(&self) -> (usize, usize, usize) {
        (self.shape[0], self.shape[1], self.shape[2])
    }

    /// Whether the sub-envs are navigation envs.
    #[getter]
    fn navigation(&self) -> bool {
        self.nav
    }

    /// The sub-envs' own truncation length (`None`: never).
    #[getter]
    fn max_episode_steps(&self) -> Option<usize> {
        self.limit
    }

    /// Resets every sub-env (sub-env `i` with `seed + i`, or continuing its
    /// stream): `(observations, infos)`.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        let limit = self.limit;
        // A reset also repairs a vector env broken by an internal error.
        let b = self
            .venv
            .recover(py, |v| {
                v.reset(seed)?;
                Ok::<_, EnvError>(batch(v, limit))
            })?
            .map_err(env_err)?;
        let (obs, _, _, _, infos) = self.outputs(py, b)?;
        Ok((obs, infos))
    }

    /// Steps every sub-env with its row of `actions` (`(num_envs,
    /// action_dim)` in `[-1, 1]`; the whole batch is validated before any
    /// env moves): `(observations, rewards, terminated, truncated, infos)`.
    fn step<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Outputs<'py>> {
        let a = extract_batch(actions, self.n, self.dim)?;
        let limit = self.limit;
        let b = self
            .venv
            .run(py, |v| {
                v.step(&a)?;
                Ok::<_, EnvError>(batch(v, limit))
            })?
            .map_err(env_err)?;
        self.outputs(py, b)
    }

    /// The frames of every sub-env as `AifnavEnv.render` composes them.
    #[pyo3(signature = (scale = 1))]
    fn render<'py>(&self, py: Python<'py>, scale: usize) -> PyResult<Vec<Bound<'py, PyAny>>> {
        check_scale(scale)?;
        let [h, w, _] = self.shape;
        let Ok(frames) = self.venv.run(py, |v| {
            Ok::<_, Infallible>(
                v.envs()
                    .iter()
                    .map(|e| {
                        let goal = e.goal_frame().map(|f| f.as_bytes());
                        compose(h, w, e.frame().as_bytes(), goal, scale)
                    })
                    .collect::<Vec<_>>(),
            )
        })?;
        Ok(frames
            .into_iter()
            .map(|(shape, bytes)| frame_array(py, shape, bytes).into_any())
            .collect())
    }

    fn __repr__(&self) -> String {
        format!(
            "CoreVectorEnv(num_envs={}, navigation={}, action_dim={}, frame_shape={:?})",
            self.n, self.nav, self.dim, self.shape
        )
    }
}
