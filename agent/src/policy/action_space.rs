//! How a policy's normalised action is handed to the world.

use aifnav_env::Area;

use crate::config::{ActionMode, AgentConfig};
use crate::record::AgentAction;

/// The agent's action space: absolute targets within `bounds`, or relative
/// moves of at most `max_delta` per axis (see [`AgentConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionSpace {
    /// Absolute or relative actions.
    pub mode: ActionMode,
    /// `[lo, hi]` clip range of absolute normalised actions.
    pub bounds: [f64; 2],
    /// Largest normalised increment per axis of relative moves.
    pub max_delta: f64,
    /// The area normalised coordinates span.
    pub area: Area,
}

impl ActionSpace {
    /// The action space of `config` over `area`.
    pub fn new(config: &AgentConfig, area: Area) -> Self {
        Self {
            mode: config.action_mode,
            bounds: config.action_bounds,
            max_delta: config.max_delta,
            area,
        }
    }

    /// `a` clipped to the bounds.
    pub fn clip(&self, a: [f64; 2]) -> [f64; 2] {
        let [lo, hi] = self.bounds;
        [a[0].clamp(lo, hi), a[1].clamp(lo, hi)]
    }

    /// The absolute action to `a` (clipped to the bounds) and the clipped `a`.
    pub fn absolute(&self, a: [f64; 2]) -> ([f64; 2], AgentAction) {
        let a = self.clip(a);
        let (x, y) = self.area.denormalize(a[0], a[1]);
        (
            a,
            AgentAction::Absolute {
                normalised: a,
                target_m: [x, y],
            },
        )
    }

    /// The relative move by `d` (normalised, clipped to `max_delta`) and the
    /// clipped `d`.
    pub fn delta(&self, d: [f64; 2]) -> ([f64; 2], AgentAction) {
        let m = self.max_delta;
        let d = [d[0].clamp(-m, m), d[1].clamp(-m, m)];
        let (w, h) = self.area.extent();
        (
            d,
            AgentAction::Delta {
                normalised: d,
                offset_m: [d[0] * w, d[1] * h],
            },
        )
    }
}
