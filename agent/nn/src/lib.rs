//! # aifnav-nn
//!
//! The networks of aifnav and everything below them: the thesis decoder
//! g(mu) (pose -> image, with its exact VJP and Jacobian, the Jacobian on
//! AMX tiles where the CPU has them) and context classifier c(o) (image ->
//! world class), on CPU kernels of their own ([`ops`], candle custom ops);
//! their parameters (seeded PyTorch-default init, the epoch of parameter
//! writes that derived weights are tagged with), the traits the inference
//! uses ([`GenerativeModel`], [`ContextModel`]), validated checkpoints, a
//! bank of trained models, and the error type shared by the agent's crates.

pub mod checkpoint;
pub mod classifier;
pub mod decoder;
pub mod decoder_training;
pub mod error;
pub mod init;
pub mod jacobian_pass;
pub mod layer_cost;
pub mod layers;
pub mod model_bank;
pub mod models;
pub mod ops;
pub mod param_epoch;
pub mod pose_input;
pub mod profile;
pub mod safetensors_io;
pub mod staged_file;

pub use error::{AgentError, Result};
pub use models::{ContextModel, GenerativeModel};
