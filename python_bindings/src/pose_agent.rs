//! The agent behind `aifnav.Agent`, of the pose dimension its model bank
//! was trained for: `(x, y)` in the thesis worlds, `(x, y, heading)` in
//! worlds that sample the heading. Python sees one class; poses cross the
//! boundary as lists of 2 or 3 numbers, checked against the dimension here.

use aifnav_agent::{
    Agent, AgentAction, AgentConfig, AgentError, Goal, RolloutStep, StepRecord, rollout,
};
use aifnav_env::{Env, Frame};
use aifnav_nn::model_bank::ModelBank;
use serde::Serialize;

/// An agent over 2- or 3-coordinate poses.
pub enum PoseAgent {
    /// `(x, y)`.
    Planar(Agent<2>),
    /// `(x, y, heading)`.
    Heading(Agent<3>),
}

/// A step record of either dimension.
pub enum PoseRecord {
    /// Of a planar agent.
    Planar(StepRecord<2>),
    /// Of a heading agent.
    Heading(StepRecord<3>),
}

/// One rollout step of either dimension, with what the env said.
pub struct PoseRolloutStep {
    /// The agent's record.
    pub record: PoseRecord,
    /// The true pose of the observed frame.
    pub pose: aifnav_env::Pose,
    /// The env's outcome of the action, if the agent acted.
    pub transition: Option<aifnav_env::Transition>,
}

fn fixed<const D: usize>(v: &[f64], what: &str) -> Result<[f64; D], AgentError> {
    <[f64; D]>::try_from(v).map_err(|_| {
        let names = if D == 3 { "[x, y, heading]" } else { "[x, y]" };
        AgentError::Invalid(format!(
            "{what} must be {names} (metres{}) for this agent's {D}-coordinate poses, got {} numbers",
            if D == 3 { ", radians" } else { "" },
            v.len()
        ))
    })
}

fn reset_agent<const D: usize>(
    agent: &mut Agent<D>,
    beliefs: &[Vec<f64>],
    action: Option<&[f64]>,
    single: bool,
) -> Result<(), AgentError> {
    let points = beliefs
        .iter()
        .map(|b| fixed::<D>(b, "belief"))
        .collect::<Result<Vec<_>, _>>()?;
    let action = action.map(|a| fixed::<D>(a, "action")).transpose()?;
    if single && action.is_none() {
        agent.reset(points[0])
    } else {
        agent.reset_hypotheses(&points, action.unwrap_or(points[0]))
    }
}

fn step_agent<const D: usize>(
    agent: &mut Agent<D>,
    frame: &Frame,
    goal: Option<&Frame>,
    truth: Option<&[f64]>,
) -> Result<StepRecord<D>, AgentError> {
    let goal = goal.map(Goal::new).transpose()?;
    match truth {
        Some(t) => agent.step_with_truth(frame, goal.as_ref(), fixed::<D>(t, "truth")?),
        None => agent.step(frame, goal.as_ref()),
    }
}

fn rollout_agent<const D: usize>(
    agent: &mut Agent<D>,
    env: &mut Env,
    steps: usize,
    wrap: fn(StepRecord<D>) -> PoseRecord,
) -> Result<Vec<PoseRolloutStep>, AgentError> {
    let mut run = rollout(agent, env, steps)?;
    let mut out = Vec::new();
    while let Some(RolloutStep {
        record,
        pose,
        transition,
        ..
    }) = run.step()?
    {
        let ended = transition
            .as_ref()
            .is_some_and(|t| t.terminated || t.truncated);
        out.push(PoseRolloutStep {
            record: wrap(record),
            pose,
            transition,
        });
        if ended {
            break;
        }
    }
    Ok(out)
}

impl PoseAgent {
    /// The agent of `config` on `bank`, of the bank's pose dimension.
    pub fn from_bank(bank: &ModelBank, config: AgentConfig) -> Result<Self, AgentError> {
        Ok(match bank.pose_dim()? {
            3 => PoseAgent::Heading(Agent::<3>::from_bank(bank, config)?),
            _ => PoseAgent::Planar(Agent::<2>::from_bank(bank, config)?),
        })
    }

    /// 2 or 3.
    pub fn pose_dim(&self) -> usize {
        match self {
            PoseAgent::Planar(_) => 2,
            PoseAgent::Heading(_) => 3,
        }
    }

    /// `[C, H, W]` of the decoders' images.
    pub fn image_shape(&self) -> [usize; 3] {
        match self {
            PoseAgent::Planar(a) => a.image_shape(),
            PoseAgent::Heading(a) => a.image_shape(),
        }
    }

    /// The reported belief in metres (and radians).
    pub fn belief_m(&self) -> Vec<f64> {
        match self {
            PoseAgent::Planar(a) => a.belief_m().to_vec(),
            PoseAgent::Heading(a) => a.belief_m().to_vec(),
        }
    }

    /// `Agent::reset` for one point without an action (`single`), else
    /// `Agent::reset_hypotheses`.
    pub fn reset(
        &mut self,
        beliefs: &[Vec<f64>],
        action: Option<&[f64]>,
        single: bool,
    ) -> Result<(), AgentError> {
        match self {
            PoseAgent::Planar(a) => reset_agent(a, beliefs, action, single),
            PoseAgent::Heading(a) => reset_agent(a, beliefs, action, single),
        }
    }

    /// One step.
    pub fn step(
        &mut self,
        frame: &Frame,
        goal: Option<&Frame>,
        truth: Option<&[f64]>,
    ) -> Result<PoseRecord, AgentError> {
        Ok(match self {
            PoseAgent::Planar(a) => PoseRecord::Planar(step_agent(a, frame, goal, truth)?),
            PoseAgent::Heading(a) => PoseRecord::Heading(step_agent(a, frame, goal, truth)?),
        })
    }

    /// The active context (the last step's decoder).
    pub fn context(&self) -> usize {
        match self {
            PoseAgent::Planar(a) => a.context(),
            PoseAgent::Heading(a) => a.context(),
        }
    }

    /// Context `context`'s decoder's image at `pose_m` (`Agent::predict_at`).
    pub fn predict_at(&self, context: usize, pose_m: &[f64]) -> Result<Frame, AgentError> {
        match self {
            PoseAgent::Planar(a) => a.predict_at(context, fixed::<2>(pose_m, "pose")?),
            PoseAgent::Heading(a) => a.predict_at(context, fixed::<3>(pose_m, "pose")?),
        }
    }

    /// The Rust rollout in `env`, ending with the episode.
    pub fn rollout(
        &mut self,
        env: &mut Env,
        steps: usize,
    ) -> Result<Vec<PoseRolloutStep>, AgentError> {
        match self {
            PoseAgent::Planar(a) => rollout_agent(a, env, steps, PoseRecord::Planar),
            PoseAgent::Heading(a) => rollout_agent(a, env, steps, PoseRecord::Heading),
        }
    }
}

/// The normalised `[-1, 1]` env action of an absolute agent action: the
/// position mapped from the agent's `[0, 1]` square, a heading as `h / pi`.
fn absolute_env_action<const D: usize>(normalised: [f64; D]) -> Vec<f64> {
    let mut a: Vec<f64> = normalised[..2]
        .iter()
        .map(|u| (2.0 * u - 1.0).clamp(-1.0, 1.0))
        .collect();
    if D == 3 {
        a.push((normalised[2] / std::f64::consts::PI).clamp(-1.0, 1.0));
    }
    a
}

impl PoseRecord {
    /// The record's JSON.
    pub fn to_json(&self) -> serde_json::Result<serde_json::Value> {
        fn json<T: Serialize>(t: &T) -> serde_json::Result<serde_json::Value> {
            serde_json::to_value(t)
        }
        match self {
            PoseRecord::Planar(r) => json(r),
            PoseRecord::Heading(r) => json(r),
        }
    }

    /// The env's normalised action for an absolute action (`None` for other
    /// actions: relative and driving moves go to the env in metres, as
    /// `aifnav.rollout` does).
    pub fn env_action(&self) -> Option<Vec<f64>> {
        match self {
            PoseRecord::Planar(StepRecord {
                action: Some(AgentAction::Absolute { normalised, .. }),
                ..
            }) => Some(absolute_env_action(*normalised)),
            PoseRecord::Heading(StepRecord {
                action: Some(AgentAction::Absolute { normalised, .. }),
                ..
            }) => Some(absolute_env_action(*normalised)),
            _ => None,
        }
    }
}
