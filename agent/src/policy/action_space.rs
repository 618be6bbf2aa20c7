//! How a policy's normalised action is handed to the world.

use aifnav_env::Area;

use crate::config::{ActionMode, AgentConfig};
use crate::pose::PoseSpace;
use crate::record::AgentAction;

/// The agent's action space over `D`-coordinate poses: absolute targets
/// within `bounds`, or relative moves of at most `max_delta` per position
/// axis (see [`AgentConfig`]). A heading (`D = 3`) is wrapped, not clipped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionSpace<const D: usize = 2> {
    /// Absolute or relative actions.
    pub mode: ActionMode,
    /// `[lo, hi]` clip range of each normalised position coordinate of an
    /// absolute action.
    pub bounds: [f64; 2],
    /// Largest normalised increment per axis of relative moves.
    pub max_delta: f64,
    /// The area normalised coordinates span.
    pub area: Area,
}

impl<const D: usize> ActionSpace<D> {
    /// The action space of `config` over `area`.
    pub fn new(config: &AgentConfig, area: Area) -> Self {
        Self {
            mode: config.action_mode,
            bounds: config.action_bounds,
            max_delta: config.max_delta,
            area,
        }
    }

    /// `a` with its position clipped to the bounds (a heading wrapped).
    pub fn clip(&self, a: [f64; D]) -> [f64; D] {
        let [lo, hi] = self.bounds;
        Self::clamp_position(a, lo, hi)
    }

    /// `a` with each position coordinate clamped into `[lo, hi]`, a heading
    /// wrapped.
    fn clamp_position(a: [f64; D], lo: f64, hi: f64) -> [f64; D] {
        PoseSpace::<D>::clamp_position(PoseSpace::<D>::wrap(a), [lo, hi])
    }

    /// The absolute action to `a` (clipped to the bounds) and the clipped `a`.
    pub fn absolute(&self, a: [f64; D]) -> ([f64; D], AgentAction<D>) {
        let a = self.clip(a);
        (
            a,
            AgentAction::Absolute {
                normalised: a,
                target_m: PoseSpace::<D>::new(self.area).denormalize(a),
            },
        )
    }

    /// The relative move by `d` (normalised, the position clipped to
    /// `max_delta`) and the clipped `d`; a heading change is in radians.
    pub fn delta(&self, d: [f64; D]) -> ([f64; D], AgentAction<D>) {
        let m = self.max_delta;
        let d = Self::clamp_position(d, -m, m);
        let (w, h) = self.area.extent();
        let mut offset_m = d;
        offset_m[0] = d[0] * w;
        offset_m[1] = d[1] * h;
        (
            d,
            AgentAction::Delta {
                normalised: d,
                offset_m,
            },
        )
    }
}
