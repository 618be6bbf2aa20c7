//! # aifnav-agent
//!
//! The free-energy agent of aifnav: perceptual and active inference by
//! gradient descent on free energy (thesis eqs. 3-7) and context switching
//! (eqs. 8-9) over learned generative models (a convolutional decoder per
//! world, pose -> image) and a context classifier (image -> world class),
//! the networks of `aifnav-nn`, trained on frames sampled from
//! `aifnav-env`.

pub mod agent;
pub mod bank_models;
pub mod context;
pub mod error;
pub mod free_energy;
pub mod gauss_newton;
pub mod global;
pub mod hypotheses;
pub mod uncertainty;

pub use agent::{
    ActionMode, Agent, AgentAction, AgentConfig, AgentModels, ContextRecord, Goal, Health,
    HypothesisRecord, Observation, StepRecord,
};
pub use aifnav_nn::jacobian_pass::JacobianPrecision;
pub use aifnav_nn::model_bank::ModelBank;
pub use aifnav_nn::models::{ContextModel, GenerativeModel};
pub use context::ContextMemory;
pub use error::{AgentError, Result};
pub use free_energy::{FreeEnergy, FreeEnergyParams};
pub use global::{GlobalConfig, InferenceMode};
pub use uncertainty::{Calibration, Ellipse};
