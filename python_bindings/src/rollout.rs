//! `aifnav._core.rollout`: the agent's one env + agent loop
//! ([`aifnav_agent::rollout()`]) run on a core env from Python.

use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::agent::{PyAgent, agent_err, record_dict};
use crate::env::CoreEnv;
use crate::info::{info_dict, truncated_at_limit};

/// Runs `agent` in `env`'s current episode for at most `steps` steps, both
/// locked and the GIL released for the whole run: the agent observes the
/// env's camera frame (and goal frame), its action goes straight to the env
/// (`AgentAction::to_env`, metres), and the rollout ends with the episode
/// (terminated, or truncated at `max_episode_steps`). Returns one dict per
/// step: the step record of `Agent.step` (with `pose_error_m` against the
/// true pose) plus `pose` (the true `[x, y, yaw]` the frame was taken at)
/// and, for steps that acted, `reward`, `terminated`, `truncated` and
/// `info` (after the env step; `None` otherwise).
///
/// Raises `RuntimeError` on an env never reset or whose episode ended,
/// `ValueError` when the agent's frames do not match the env's.
#[pyfunction]
#[pyo3(signature = (agent, env, steps))]
pub fn rollout<'py>(
    py: Python<'py>,
    agent: &Bound<'py, PyAgent>,
    env: &Bound<'py, CoreEnv>,
    steps: usize,
) -> PyResult<Bound<'py, PyList>> {
    let (agent, env) = (agent.get(), env.get());
    let limit = env.limit();
    let run = agent
        .guarded()
        .run_with(env.guarded(), py, |agent, env| agent.rollout(env, steps))?
        .map_err(agent_err)?;
    let list = PyList::empty(py);
    for s in run {
        let d = record_dict(py, &s.record)?;
        d.set_item("pose", [s.pose.x, s.pose.y, s.pose.yaw])?;
        match s.transition {
            Some(t) => {
                let truncated = truncated_at_limit(t.truncated, t.terminated, t.info.step, limit);
                d.set_item("reward", t.reward)?;
                d.set_item("terminated", t.terminated)?;
                d.set_item("truncated", truncated)?;
                d.set_item("info", info_dict(py, &t.info)?)?;
            }
            None => {
                for k in ["reward", "terminated", "truncated", "info"] {
                    d.set_item(k, py.None())?;
                }
            }
        }
        list.append(d)?;
    }
    Ok(list)
}
