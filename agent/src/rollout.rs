//! The one loop of every run: the agent observes the env's camera frame,
//! steps, and its action goes back to the env through [`Env::step`] (driving
//! and collisions are the env's, as for any other policy).
//!
//! Start the episode first ([`Env::reset`], which fixes the start pose and,
//! in navigation, the goal whose rendered frame becomes the agent's goal
//! image) and the agent ([`Agent::reset`]); then iterate [`rollout()`]. A step
//! without an action (perception only) leaves the robot where it is. The
//! rollout ends after `steps` steps or with the env's episode.

use aifnav_env::{Action, Env, EnvBuilder, Frame, Pose, Task, Transition, World};

use crate::agent::Agent;
use crate::error::{AgentError, Result};
use crate::observation::Goal;
use crate::pose::PoseSpace;
use crate::record::StepRecord;

/// The env of a fixed-length run of an agent in `world`: the agent's moves
/// are executed as commanded (no per-step clip below the area's extent,
/// which bounds them anyway), and reaching the goal does not end the episode
/// (the thesis' runs have a fixed length of `steps`).
pub fn fixed_length_env(world: World, task: Task, steps: usize) -> EnvBuilder {
    let (w, h) = world.area().extent();
    EnvBuilder::new(world)
        .task(task)
        .max_step(w.max(h))
        .terminate_at_goal(false)
        .max_episode_steps(steps.max(1))
}

/// One step of a rollout.
#[derive(Debug, Clone)]
pub struct RolloutStep<const D: usize = 2> {
    /// What the agent did and believed.
    pub record: StepRecord<D>,
    /// The true pose the observation was taken at.
    pub pose: Pose,
    /// The camera frame the agent observed.
    pub observation: Frame,
    /// The env's answer to the action; `None` when the agent did not act.
    pub transition: Option<Transition>,
    /// The true pose after the step.
    pub pose_after: Pose,
}

/// A running rollout: an iterator of [`RolloutStep`]s (see the module docs).
pub struct Rollout<'a, const D: usize = 2> {
    agent: &'a mut Agent<D>,
    env: &'a mut Env,
    goal: Option<Goal>,
    remaining: usize,
}

/// Runs `agent` in `env`'s current episode for at most `steps` steps.
///
/// Errors when the env cannot step (before its first reset, or after the
/// episode ended: [`Env::check_can_step`]) and when its goal frame cannot
/// serve as a goal image; the agent is not stepped.
pub fn rollout<'a, const D: usize>(
    agent: &'a mut Agent<D>,
    env: &'a mut Env,
    steps: usize,
) -> Result<Rollout<'a, D>> {
    env.check_can_step()?;
    // A heading agent needs a world whose views tell headings apart, and
    // a planar one a world whose heading is fixed.
    let world_dim = env.world().pose_dim();
    if world_dim != D {
        return Err(AgentError::Invalid(format!(
            "pose dimension mismatch: the world {} has {world_dim}-coordinate poses \
             (reset_heading = {:?}), the agent infers {D}",
            env.world().name(),
            env.world().reset_heading()
        )));
    }
    let goal = env.goal_frame().map(Goal::new).transpose()?;
    Ok(Rollout {
        agent,
        env,
        goal,
        remaining: steps,
    })
}

impl<const D: usize> Rollout<'_, D> {
    /// The next step, or `None` when the rollout is over.
    pub fn step(&mut self) -> Result<Option<RolloutStep<D>>> {
        if self.remaining == 0 {
            return Ok(None);
        }
        let pose = self.env.scene().pose();
        let observation = self.env.frame().clone();
        let truth = PoseSpace::<D>::coordinates(&pose);
        let record = self
            .agent
            .step_with_truth(&observation, self.goal.as_ref(), truth)?;
        let transition = match &record.action {
            Some(a) => Some(self.env.step_in_place(a.to_env())?),
            None => None,
        };
        self.remaining -= 1;
        if transition
            .as_ref()
            .is_some_and(|t| t.terminated || t.truncated)
        {
            self.remaining = 0;
        }
        Ok(Some(RolloutStep {
            record,
            pose,
            observation,
            transition,
            pose_after: self.env.scene().pose(),
        }))
    }

    /// Moves the robot by an action of the experiment's own between agent
    /// steps (a scripted motion, e.g. the turn of thesis fig. 14); the agent
    /// sees its result in the next step. Ends the rollout with the episode.
    pub fn drive(&mut self, action: Action) -> Result<Transition> {
        let t = self.env.step_in_place(action)?;
        if t.terminated || t.truncated {
            self.remaining = 0;
        }
        Ok(t)
    }

    /// The agent.
    pub fn agent(&self) -> &Agent<D> {
        self.agent
    }

    /// The env.
    pub fn env(&self) -> &Env {
        self.env
    }
}

impl<const D: usize> Iterator for Rollout<'_, D> {
    type Item = Result<RolloutStep<D>>;

    fn next(&mut self) -> Option<Self::Item> {
        self.step().transpose()
    }
}
