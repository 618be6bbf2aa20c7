//! aifnav: context-aware active inference for robot navigation.
//!
//! A facade over the workspace crates ([`env`](mod@env), [`nn`](mod@nn), [`train`](mod@train),
//! [`agent`](mod@agent)) plus the thesis reproduction ([`reproduce`]) and its figures and report
//! ([`report`]).

pub use aifnav_agent as agent;
pub use aifnav_env as env;
pub use aifnav_nn as nn;
pub use aifnav_train as train;

pub mod bank_check;
pub mod bank_training;
pub mod fuzz_entry;
pub mod machine_limits;
pub mod report;
pub mod reproduce;
pub mod step_cost;
