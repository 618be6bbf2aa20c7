//! # aifnav-agent
//!
//! The free-energy agent of aifnav: perceptual and active inference by
//! gradient descent on free energy (thesis eqs. 3-7) and context switching
//! (eqs. 8-9) over learned generative models (a convolutional decoder per
//! world, pose -> image) and a context classifier (image -> world class),
//! the networks of `aifnav-nn`, trained on frames sampled from
//! `aifnav-env`.
//!
//! The agent ([`agent`]) coordinates three parts, each a trait with the
//! thesis' rule and a beyond-the-thesis one: [`context`] (which world),
//! [`perception`] (where am I) and [`policy`] (what to do); [`rollout()`]
//! runs it in the env.

pub mod agent;
pub mod bank_models;
pub mod calibration_file;
pub mod config;
pub mod context;
pub mod driving;
pub mod error;
pub mod free_energy;
pub mod gauss_newton;
pub mod hypotheses;
pub mod hypothesis_weights;
pub mod observation;
pub mod perception;
pub mod policy;
pub mod policy_rule;
pub mod pose;
pub mod record;
pub mod rollout;
pub mod uncertainty;

pub use agent::{Agent, AgentModels, global_localize};
pub use aifnav_nn::jacobian_pass::JacobianPrecision;
pub use aifnav_nn::model_bank::ModelBank;
pub use aifnav_nn::models::{ContextModel, GenerativeModel};
pub use config::{ActionMode, AgentConfig, ContextRule, GlobalConfig, InferenceMode, PolicyRule};
pub use context::{ContextInference, ContextMemory};
pub use error::{AgentError, Result};
pub use free_energy::{FreeEnergy, FreeEnergyParams};
pub use observation::{Goal, ObservedImage, prediction_frame};
pub use perception::Perception;
pub use policy::Policy;
pub use record::{
    AgentAction, CandidateRecord, ContextRecord, EfeRecord, Health, HypothesisRecord, PolicyRecord,
    StepRecord,
};
pub use rollout::{Rollout, RolloutStep, fixed_length_env, rollout};
pub use uncertainty::{Calibration, Ellipse};
