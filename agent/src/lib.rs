//! # aifnav-agent
//!
//! The free-energy agent of aifnav: learned generative models (a
//! convolutional decoder per world, pose -> image) and a context classifier
//! (image -> world class), trained on frames sampled from `aifnav-env`;
//! perceptual and active inference by gradient descent on free energy
//! (thesis eqs. 3-7) and context switching (eqs. 8-9).
//!
//! The agent ([`agent`]) coordinates three parts, each a trait with the
//! thesis' rule and a beyond-the-thesis one: [`context`] (which world),
//! [`perception`] (where am I) and [`policy`] (what to do).

pub mod agent;
pub mod analytic;
pub mod checkpoint;
pub mod classifier;
pub mod config;
pub mod context;
pub mod dataset;
pub mod decoder;
pub mod error;
pub mod free_energy;
pub mod gauss_newton;
pub mod hypotheses;
pub mod init;
pub mod jacobian_pass;
pub mod layers;
pub mod model_bank;
pub mod models;
pub mod observation;
pub mod ops;
pub mod optim;
pub mod perception;
pub mod policy;
pub mod profile;
pub mod record;
pub mod resume;
pub mod rollout;
pub mod safetensors_io;
pub mod step_cost;
pub mod training;
pub mod uncertainty;

pub use agent::{Agent, AgentModels, global_localize};
pub use config::{ActionMode, AgentConfig, GlobalConfig, InferenceMode};
pub use context::{ContextInference, ContextMemory};
pub use error::{AgentError, Result};
pub use free_energy::{FreeEnergy, FreeEnergyParams};
pub use models::{ContextModel, GenerativeModel};
pub use observation::{Goal, Observation};
pub use perception::Perception;
pub use policy::Policy;
pub use record::{AgentAction, ContextRecord, Health, HypothesisRecord, PolicyRecord, StepRecord};
pub use rollout::{Rollout, RolloutStep, fixed_length_env, rollout};
pub use uncertainty::{Calibration, Ellipse};
