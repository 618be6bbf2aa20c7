//! # aifnav-train
//!
//! Training of aifnav's networks (`aifnav-nn`) on frames sampled from
//! `aifnav-env`: seeded datasets with a safetensors cache ([`dataset`]),
//! optimizers with PyTorch's update rules and learning-rate schedules
//! ([`optim`]), the training profiles' numbers ([`profile`]), the training
//! loops with progress bars and CSV logs ([`training`]), a decoder run's
//! resumable state ([`resume`]), the check of a world's views before its
//! decoder trains ([`view_check`]) and a world's split data as every trainer
//! takes it ([`world_data`]).

pub mod dataset;
pub mod error;
pub mod optim;
pub mod profile;
pub mod resume;
pub mod training;
pub mod view_check;
pub mod world_data;

pub use error::{AgentError, Result};
