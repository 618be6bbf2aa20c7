//! What a reset or step hands to Python besides the frame arrays, shared by
//! [`crate::CoreEnv`] and [`crate::CoreVectorEnv`]: the observation (the
//! frame, or in navigation the `{"image", "goal"}` dict), the `truncated`
//! flag of the env's own limit, and the `info` dictionaries: one per step
//! for a single env, and the batched Gymnasium 1.x form (`key` -> array
//! over envs, plus a `_key` mask) for the vector env, with the same dtypes
//! `SyncVectorEnv` would produce from the single-env infos.

use aifnav_env::{Info, Pose};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The observation: `image` alone, or `{"image": image, "goal": goal}`
/// when there is a goal (navigation).
pub fn observation<'py>(
    py: Python<'py>,
    image: Bound<'py, PyAny>,
    goal: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    match goal {
        Some(goal) => {
            let d = PyDict::new(py);
            d.set_item("image", image)?;
            d.set_item("goal", goal)?;
            Ok(d.into_any())
        }
        None => Ok(image),
    }
}

/// `truncated` as Python sees it: the env's own truncation, and like
/// Gymnasium's `TimeLimit` also a terminating step that reaches the limit
/// `limit` (`None`: no limit of the env's own).
pub fn truncated_at_limit(
    truncated: bool,
    terminated: bool,
    step: usize,
    limit: Option<usize>,
) -> bool {
    truncated || (terminated && limit.is_some_and(|l| step >= l))
}

fn pose_array<'py>(py: Python<'py>, p: &Pose) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &[p.x, p.y, p.yaw])
}

/// The class index, `-1` when the world has none.
fn class(info: &Info) -> i64 {
    info.world_class.map_or(-1, |c| c as i64)
}

/// The info dict of one env: `pose` (`[x, y, yaw]` float64 array), `world`,
/// `world_class` (`-1` for none), `step`, `blocked`, and in navigation
/// `goal`, `distance`, `heading_error` (radians) and `is_success` (within
/// the success radius and the heading tolerance).
pub fn info_dict<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("pose", pose_array(py, &info.pose))?;
    d.set_item("world", &info.world)?;
    d.set_item("world_class", class(info))?;
    d.set_item("step", info.step)?;
    d.set_item("blocked", info.blocked)?;
    if let (Some(goal), Some(distance), Some(heading), Some(success)) =
        (info.goal, info.distance, info.heading_error, info.success)
    {
        d.set_item("goal", pose_array(py, &goal))?;
        d.set_item("distance", distance)?;
        d.set_item("heading_error", heading)?;
        d.set_item("is_success", success)?;
    }
    Ok(d)
}

fn set<'py>(d: &Bound<'py, PyDict>, key: &str, value: Bound<'py, PyAny>, n: usize) -> PyResult<()> {
    let py = d.py();
    d.set_item(key, value)?;
    d.set_item(format!("_{key}"), PyArray1::from_vec(py, vec![true; n]))
}

fn poses<'py>(py: Python<'py>, poses: impl Iterator<Item = Pose>, n: usize) -> Bound<'py, PyAny> {
    let flat: Vec<f64> = poses.flat_map(|p| [p.x, p.y, p.yaw]).collect();
    Array2::from_shape_vec((n, 3), flat)
        .expect("n poses of 3 components")
        .into_pyarray(py)
        .into_any()
}

/// The batched info dict of a vector env (keys as in [`info_dict`], each
/// with its `_key` mask; `world` is an object array of names).
pub fn batch_info_dict<'py>(py: Python<'py>, infos: &[Info]) -> PyResult<Bound<'py, PyDict>> {
    let n = infos.len();
    let d = PyDict::new(py);
    set(&d, "pose", poses(py, infos.iter().map(|i| i.pose), n), n)?;
    let names: Vec<Py<PyAny>> = infos
        .iter()
        .map(|i| pyo3::types::PyString::new(py, &i.world).into_any().unbind())
        .collect();
    set(&d, "world", PyArray1::from_vec(py, names).into_any(), n)?;
    let classes: Vec<i64> = infos.iter().map(class).collect();
    set(
        &d,
        "world_class",
        PyArray1::from_vec(py, classes).into_any(),
        n,
    )?;
    let steps: Vec<i64> = infos.iter().map(|i| i.step as i64).collect();
    set(&d, "step", PyArray1::from_vec(py, steps).into_any(), n)?;
    let blocked: Vec<bool> = infos.iter().map(|i| i.blocked).collect();
    set(&d, "blocked", PyArray1::from_vec(py, blocked).into_any(), n)?;
    if infos
        .iter()
        .all(|i| i.goal.is_some() && i.distance.is_some())
        && n > 0
    {
        let goals = infos.iter().map(|i| i.goal.unwrap_or_default());
        set(&d, "goal", poses(py, goals, n), n)?;
        let dist: Vec<f64> = infos
            .iter()
            .map(|i| i.distance.unwrap_or(f64::NAN))
            .collect();
        let heading: Vec<f64> = infos
            .iter()
            .map(|i| i.heading_error.unwrap_or(f64::NAN))
            .collect();
        let success: Vec<bool> = infos.iter().map(|i| i.success == Some(true)).collect();
        set(&d, "distance", PyArray1::from_vec(py, dist).into_any(), n)?;
        set(
            &d,
            "heading_error",
            PyArray1::from_vec(py, heading).into_any(),
            n,
        )?;
        set(
            &d,
            "is_success",
            PyArray1::from_vec(py, success).into_any(),
            n,
        )?;
    }
    Ok(d)
}
