//! What chooses the agent's actions ([`PolicyRule`], a field of
//! `AgentConfig`) and the settings of the policies beyond the thesis: the
//! expected-free-energy policy's ([`EfeConfig`]) and the scripted moves'
//! ([`MovesConfig`]). The policies live in `policy/`; their settings here,
//! so that the config depends on no policy.

use std::f64::consts::FRAC_PI_4;

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::pose::{HEADING, POSITION};

/// How the agent chooses its actions.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "rule", deny_unknown_fields)]
pub enum PolicyRule {
    /// The mode's own: the thesis' active inference (eqs. 6-7) in thesis
    /// mode, goal seeking in the global mode.
    #[default]
    Auto,
    /// The move of least expected free energy over the global mode's
    /// hypotheses (the policy `ExpectedFreeEnergy`; global mode,
    /// `action_mode = delta`).
    ExpectedFreeEnergy(EfeConfig),
    /// A fixed sequence of relative moves, cycled
    /// (the policy `ScriptedMoves`; `action_mode = delta`): the
    /// baselines of active localization.
    ScriptedMoves(MovesConfig),
}

impl PolicyRule {
    /// The rule's name as configs spell it (`auto`, `expected_free_energy`,
    /// `scripted_moves`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::ExpectedFreeEnergy(_) => "expected_free_energy",
            Self::ScriptedMoves(_) => "scripted_moves",
        }
    }
}

/// The longest straight line [`EfeConfig::reach`] looks along.
pub const MAX_REACH: usize = 64;

/// The deepest tree search supported.
pub const MAX_HORIZON: usize = 3;

/// Settings of the expected-free-energy policy (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EfeConfig {
    /// The candidate moves, metres (and radians), each of the pose's
    /// dimension: `[dx, dy]` or `[dx, dy, dyaw]` in the world's axes;
    /// `None`: standing still, the 8 compass moves of `step_m` and of
    /// `step_m / 4` per axis and, with a heading, turns of `+-turn_rad`
    /// and `+-turn_rad / 4`. Keep them within the env's `max_step`.
    pub candidates: Option<Vec<Vec<f64>>>,
    /// The default set's longer moves, metres per axis (> 0).
    pub step_m: f64,
    /// The default set's larger turns, radians (> 0).
    pub turn_rad: f64,
    /// Search depth, `1..=MAX_HORIZON`.
    pub horizon: usize,
    /// Nodes expanded per depth of the tree search (>= 1).
    pub beam: usize,
    /// When every candidate ties within the horizon while the modes
    /// disagree (no move within reach tells them apart), the candidates are
    /// scored again at the end of straight lines of `2..=reach` repeats
    /// (nearest first), and the first that separates them chooses; 1: no
    /// such look (ties stand still). At most [`MAX_REACH`].
    pub reach: usize,
    /// Modes lighter than this are left out of the prediction, `[0, 1)`.
    pub min_weight: f64,
    /// Hypotheses closer than this (metres, and as many radians of heading)
    /// to a heavier one join its mode (>= 0).
    pub merge_m: f64,
    /// `lambda`, the precision of the preference for the goal image
    /// (>= 0; the risk's weight against the information gain).
    pub preference_precision: f64,
    /// What the risk measures in navigation: `None`, the predicted frames'
    /// divergence from the goal image; `Some(sd)`, a preference over poses,
    /// `N(mu_g, sd^2)` around the goal image's own localization `mu_g` (the
    /// global search, as goal seeking does), metres (> 0).
    pub goal_pose_sd_m: Option<f64>,
}

impl Default for EfeConfig {
    /// The default candidates of 0.5 m and pi/4, one step ahead, beam 3,
    /// straight lines of up to 8 repeats (4 m) when the step ties,
    /// modes from 1% of the weight, merged within 0.2 m (one basin of the
    /// fit: its hypotheses predict nearly the same frames), `lambda = 1`, the
    /// risk on the goal image.
    fn default() -> Self {
        Self {
            candidates: None,
            step_m: 0.5,
            turn_rad: FRAC_PI_4,
            horizon: 1,
            beam: 3,
            reach: 8,
            min_weight: 0.01,
            merge_m: 0.2,
            preference_precision: 1.0,
            goal_pose_sd_m: None,
        }
    }
}

impl EfeConfig {
    /// Checks every value: at least one candidate, all finite, `horizon`
    /// within `1..=MAX_HORIZON`, `beam >= 1`, `step_m` and `turn_rad`
    /// finite and `> 0`, `min_weight` in `[0, 1)`, `merge_m` and
    /// `preference_precision` finite and `>= 0`.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| {
            Err(AgentError::Invalid(format!(
                "policy (expected free energy): {m}"
            )))
        };
        if let Some(c) = &self.candidates {
            if c.is_empty() {
                return bad("the candidate set is empty: give at least one move".into());
            }
            if let Some((i, m)) = c
                .iter()
                .enumerate()
                .find(|(_, m)| m.iter().any(|v| !v.is_finite()))
            {
                return bad(format!("candidate {i} {m:?} is not finite"));
            }
        }
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return bad(format!(
                "horizon = {} is outside the supported depths 1..={MAX_HORIZON}",
                self.horizon
            ));
        }
        if self.beam == 0 {
            return bad("beam must be >= 1".into());
        }
        if !(1..=MAX_REACH).contains(&self.reach) {
            return bad(format!(
                "reach must be in 1..={MAX_REACH}, got {}",
                self.reach
            ));
        }
        for (name, v) in [("step_m", self.step_m), ("turn_rad", self.turn_rad)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be finite and > 0, got {v}"));
            }
        }
        if !(0.0..1.0).contains(&self.min_weight) {
            return bad(format!(
                "min_weight must be in [0, 1), got {}",
                self.min_weight
            ));
        }
        for (name, v) in [
            ("merge_m", self.merge_m),
            ("preference_precision", self.preference_precision),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} must be finite and >= 0, got {v}"));
            }
        }
        if let Some(sd) = self.goal_pose_sd_m
            && !(sd.is_finite() && sd > 0.0)
        {
            return bad(format!("goal_pose_sd_m must be finite and > 0, got {sd}"));
        }
        Ok(())
    }

    /// The candidate moves of a `D`-coordinate pose, metres (and radians).
    /// Errors when a given candidate has another length than `D`.
    pub fn moves<const D: usize>(&self) -> Result<Vec<[f64; D]>> {
        self.validate()?;
        if let Some(c) = &self.candidates {
            return c
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    <[f64; D]>::try_from(m.as_slice()).map_err(|_| {
                        AgentError::Invalid(format!(
                            "policy (expected free energy): candidate {i} {m:?} has {} values, \
                             a move of a {D}-coordinate pose has {D}",
                            m.len()
                        ))
                    })
                })
                .collect();
        }
        let mut moves = vec![[0.0; D]];
        for s in [self.step_m, self.step_m / 4.0] {
            for (x, y) in [
                (1.0, 0.0),
                (-1.0, 0.0),
                (0.0, 1.0),
                (0.0, -1.0),
                (1.0, 1.0),
                (-1.0, 1.0),
                (1.0, -1.0),
                (-1.0, -1.0),
            ] {
                let mut m = [0.0; D];
                (m[0], m[1]) = (x * s, y * s);
                moves.push(m);
            }
        }
        if D > POSITION {
            for t in [
                self.turn_rad,
                -self.turn_rad,
                self.turn_rad / 4.0,
                -self.turn_rad / 4.0,
            ] {
                let mut m = [0.0; D];
                m[HEADING] = t;
                moves.push(m);
            }
        }
        Ok(moves)
    }
}

/// The moves of a `ScriptedMoves` policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MovesConfig {
    /// The moves, metres (and radians), each of the pose's dimension,
    /// cycled: `[[0, 0]]` stands still.
    pub moves: Vec<Vec<f64>>,
}

impl MovesConfig {
    /// Checks that there is at least one move and that every value is
    /// finite.
    pub fn validate(&self) -> Result<()> {
        if self.moves.is_empty() {
            return Err(AgentError::Invalid(
                "policy (scripted moves): the move list is empty: give at least one move".into(),
            ));
        }
        if let Some((i, m)) = self
            .moves
            .iter()
            .enumerate()
            .find(|(_, m)| m.iter().any(|v| !v.is_finite()))
        {
            return Err(AgentError::Invalid(format!(
                "policy (scripted moves): move {i} {m:?} is not finite"
            )));
        }
        Ok(())
    }
}
