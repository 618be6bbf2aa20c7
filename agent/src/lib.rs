//! # aifnav-agent
//!
//! The free-energy agent of aifnav: learned generative models (a
//! convolutional decoder per world, pose -> image) and a context classifier
//! (image -> world class), trained on frames sampled from `aifnav-env`;
//! perceptual and active inference by gradient descent on free energy
//! (thesis eqs. 3-7) and context switching (eqs. 8-9).

pub mod error;
pub mod models;
pub mod ops;

pub use error::{AgentError, Result};
pub use models::{ContextModel, GenerativeModel};
