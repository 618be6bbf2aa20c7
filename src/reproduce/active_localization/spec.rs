//! The section's sizes and settings.

use super::*;

/// Sizes and settings of the experiments.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActiveSpec {
    /// Hypotheses `K`.
    pub hypotheses: usize,
    /// The expected-free-energy policy's settings.
    pub efe: EfeConfig,
    /// Held-out frames the noise model is calibrated on.
    pub calibration_frames: usize,
    /// Localization runs per strategy.
    pub localization_runs: usize,
    /// Steps of a localization run (it ends when resolved).
    pub localization_steps: usize,
    /// Navigation runs per policy.
    pub navigation_runs: usize,
    /// Steps of a navigation run (it ends at the goal).
    pub navigation_steps: usize,
    /// Starts of the navigation runs: `y` at least this, metres (near the
    /// wall, where views repeat).
    pub start_min_y: f64,
    /// Goals of the navigation runs: `y` at most this, metres (far from the
    /// wall, where a view names one pose).
    pub goal_max_y: f64,
    /// The pose of the aliased frame the decision cost is timed on, metres.
    pub cost_pose: [f64; 2],
    /// Steps timed by the one-core decision cost (0: not measured).
    pub cost_steps: usize,
    /// LM steps of the hypotheses on each frame
    /// ([`GlobalConfig::lm_steps_per_frame`]).
    pub lm_steps_per_frame: usize,
    /// The weights as a filter over steps, or of each frame alone (`None`).
    pub hypothesis_filter: Option<HypothesisFilter>,
    /// Held-out frames the weights' temperature is fitted on.
    pub temperature_frames: usize,
    /// Steps of the global search on each of them before the fit.
    pub temperature_steps: usize,
    /// The grid spacing of the bound on the frames to resolve
    /// ([`ViewReach`]), metres.
    pub reach_cell_m: f64,
}

impl ActiveSpec {
    /// The sizes of a profile: 100 localization runs of up to 12 steps per
    /// strategy, 30 navigation runs of up to 50 steps per policy, the
    /// calibration on 300 frames and the weights' temperature on 30, `K` =
    /// 32 (tiny: a handful of each), 4 LM steps per frame and the weights
    /// filtered over steps ([`HypothesisFilter::default`]). Navigation under the
    /// expected-free-energy policy prefers the goal image's pose (`sd` 0.25
    /// m): the divergence from the goal image alone led nowhere from 10 m
    /// away.
    ///
    /// The bands are fractions of the depth of `world`'s area (a wall world
    /// facing `+y`, the wall beyond `y`'s upper end): navigation starts in
    /// the 3/8 nearest the wall, goals in the 1/8 farthest from it, the
    /// decision cost on the frame at 3/4 of the depth, 0.7 m right of the
    /// centre (in `aliased_wall`, 16 m deep: `y >= 2`, `y <= -6`, `(0.7,
    /// 4)`).
    pub fn new(profile: Profile, world: &World) -> Self {
        let tiny = profile == Profile::Tiny;
        let a = world.area();
        let depth = |f: f64| a.y[0] + f * (a.y[1] - a.y[0]);
        Self {
            hypotheses: if tiny { 8 } else { 32 },
            efe: EfeConfig::default(),
            calibration_frames: if tiny { 6 } else { 300 },
            localization_runs: if tiny { 2 } else { 100 },
            localization_steps: if tiny { 3 } else { 12 },
            navigation_runs: if tiny { 1 } else { 30 },
            navigation_steps: if tiny { 3 } else { 50 },
            start_min_y: depth(0.625),
            goal_max_y: depth(0.125),
            cost_pose: [0.5 * (a.x[0] + a.x[1]) + 0.7, depth(0.75)],
            cost_steps: if tiny { 2 } else { 20 },
            // Converged fits on every frame, and the weights filtered over
            // steps (docs/results/active-localization/filtered/).
            lm_steps_per_frame: 4,
            hypothesis_filter: Some(HypothesisFilter::default()),
            temperature_frames: if tiny { 2 } else { 30 },
            temperature_steps: if tiny { 2 } else { 6 },
            // Coarser where the area is large: at most `MAX_REACH_POSES` poses.
            reach_cell_m: (if tiny { 1.0_f64 } else { 0.1 })
                .max(((a.x[1] - a.x[0]) * (a.y[1] - a.y[0]) / MAX_REACH_POSES).sqrt()),
        }
    }

    /// The global mode's settings of the strategies' agents.
    pub fn global_config(&self) -> GlobalConfig {
        GlobalConfig {
            hypotheses: self.hypotheses,
            lm_steps_per_frame: self.lm_steps_per_frame,
            ..GlobalConfig::default()
        }
    }

    /// Checks the policy's and the agents' settings (before anything is
    /// trained).
    pub fn validate(&self) -> Result<()> {
        self.efe.validate()?;
        self.global_config().validate()?;
        if let Some(f) = &self.hypothesis_filter {
            f.validate()?;
        }
        Ok(())
    }
}
