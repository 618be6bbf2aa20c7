//! aifnav: context-aware active inference for robot navigation.
pub use aifnav_agent as agent;
pub use aifnav_env as env;

pub mod report;
