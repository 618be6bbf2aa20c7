//! # aifnav-agent
//!
//! The free-energy agent of aifnav: learned generative models (a
//! convolutional decoder per world, pose -> image) and a context classifier
//! (image -> world class), trained on frames sampled from `aifnav-env`;
//! perceptual and active inference by gradient descent on free energy
//! (thesis eqs. 3-7) and context switching (eqs. 8-9).

pub mod agent;
pub mod analytic;
pub mod checkpoint;
pub mod classifier;
pub mod context;
pub mod dataset;
pub mod decoder;
pub mod error;
pub mod free_energy;
pub mod gauss_newton;
pub mod global;
pub mod hypotheses;
pub mod init;
pub mod jacobian_pass;
pub mod layers;
pub mod model_bank;
pub mod models;
pub mod ops;
pub mod optim;
pub mod profile;
pub mod resume;
pub mod safetensors_io;
pub mod training;
pub mod uncertainty;

pub use agent::{
    ActionMode, Agent, AgentAction, AgentConfig, AgentModels, ContextRecord, Goal, Health,
    HypothesisRecord, Observation, StepRecord,
};
pub use context::ContextMemory;
pub use error::{AgentError, Result};
pub use free_energy::{FreeEnergy, FreeEnergyParams};
pub use global::{GlobalConfig, InferenceMode};
pub use models::{ContextModel, GenerativeModel};
pub use uncertainty::{Calibration, Ellipse};
