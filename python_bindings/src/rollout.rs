//! `aifnav._core.rollout`: the agent's one env + agent loop
//! ([`aifnav_agent::rollout()`]) run on a core env from Python.

use aifnav_agent::{AgentError, StepRecord};
use aifnav_env::{Info, Pose};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::agent::{PyAgent, agent_err, record_dict};
use crate::env::CoreEnv;
use crate::info::{info_dict, truncated_at_limit};

/// What one rollout step gives back to Python.
struct Step {
    record: StepRecord,
    pose: Pose,
    /// `(reward, terminated, truncated, info)` after the env step.
    transition: Option<(f64, bool, bool, Info)>,
}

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
        .run_with(env.guarded(), py, |agent, env| {
            let mut run = aifnav_agent::rollout(agent, env, steps)?;
            let mut out = Vec::new();
            while let Some(s) = run.step()? {
                let transition = s.transition.map(|t| {
                    let truncated =
                        truncated_at_limit(t.truncated, t.terminated, t.info.step, limit);
                    (t.reward, t.terminated, truncated, t.info)
                });
                let ended = transition.as_ref().is_some_and(|t| t.1 || t.2);
                out.push(Step {
                    record: s.record,
                    pose: s.pose,
                    transition,
                });
                if ended {
                    break;
                }
            }
            Ok::<_, AgentError>(out)
        })?
        .map_err(agent_err)?;
    let list = PyList::empty(py);
    for s in run {
        let d = record_dict(py, &s.record)?;
        d.set_item("pose", [s.pose.x, s.pose.y, s.pose.yaw])?;
        match s.transition {
            Some((reward, terminated, truncated, info)) => {
                d.set_item("reward", reward)?;
                d.set_item("terminated", terminated)?;
                d.set_item("truncated", truncated)?;
                d.set_item("info", info_dict(py, &info)?)?;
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
