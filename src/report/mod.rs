//! Figures and the markdown report of the thesis reproduction.

pub mod animation;
pub mod markdown;
pub mod plots;
