//! The error type of the agent: `aifnav-nn`'s, re-exported (one type for
//! the networks, the training and the inference).

pub use aifnav_nn::error::{AgentError, Result};
