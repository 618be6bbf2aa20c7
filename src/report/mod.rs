//! Figures and animations of the thesis reproduction (the report's text is
//! rendered from templates: [`crate::reproduce::report`]).

pub mod animation;
pub mod plots;
