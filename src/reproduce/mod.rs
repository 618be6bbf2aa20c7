//! The thesis reproduction (`aifnav reproduce`): every experiment of the
//! thesis' Results section on the env's rendered frames, with CSVs, figures
//! and a report.

pub mod active_localization;
pub mod bias_floor;
pub mod calibration;
pub mod context_evidence;
pub mod context_switch;
pub mod global;
pub mod global_only;
pub mod localization;
pub mod navigation;
pub mod output;
pub mod pipeline;
pub mod report;
pub mod rooms;
pub mod sampling;
pub mod section_training;
pub mod stats;
pub mod stopwatch;

use serde::Serialize;

/// Sizes of the experiments (runs and steps) of one profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExperimentSizes {
    /// Localization runs per lim (thesis: 100).
    pub localization_runs: usize,
    /// Localization steps (thesis: 100).
    pub localization_steps: usize,
    /// Navigation runs per lim (thesis: 50).
    pub navigation_runs: usize,
    /// Navigation steps (thesis: 100).
    pub navigation_steps: usize,
    /// Held-out frames per world for the classifier (thesis: 3,000).
    pub classification_frames: usize,
    /// Context-switch steps (thesis: 30) and the step of the turn (14).
    pub switch_steps: (usize, usize),
}

impl ExperimentSizes {
    /// The thesis' counts (used by both the `quick` and `thesis` profiles:
    /// they differ in training, not in the experiments).
    pub const THESIS: ExperimentSizes = ExperimentSizes {
        localization_runs: 100,
        localization_steps: 100,
        navigation_runs: 50,
        navigation_steps: 100,
        classification_frames: 3000,
        switch_steps: (30, 14),
    };

    /// Small counts for tests.
    pub const TINY: ExperimentSizes = ExperimentSizes {
        localization_runs: 4,
        localization_steps: 5,
        navigation_runs: 2,
        navigation_steps: 4,
        classification_frames: 20,
        switch_steps: (8, 3),
    };
}
