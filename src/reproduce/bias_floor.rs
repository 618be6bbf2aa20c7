//! Inference or decoder: where a global localization's answer stands
//! against the decoder's own optimum next to the truth (docs/thesis.md,
//! 'Method').
//!
//! The free energy the agent minimises is the prediction error of its
//! decoder, and a trained decoder is biased: its image of the true pose is
//! not the best fit of the true frame. LM from the true pose ends at the
//! local optimum next to it, the *floor*: the answer an exact minimiser of
//! the free energy gives when it finds the right basin. Each run's answer is
//! then one of
//! - **at the floor** (within [`SAME_BASIN_M`] of it): the inference did
//!   its job; the remaining error is the decoder's bias;
//! - **inference miss**: the floor fits the frame better than the answer
//!   (lower squared error), yet the search ended elsewhere: the inference's
//!   fault (a basin not found, or a refinement stopped early);
//! - **decoder ambiguity**: the answer fits the frame better than the floor
//!   although it is elsewhere: a wrong place looks more like the frame to
//!   this decoder; no minimiser of this free energy can do better.

use aifnav_agent::GenerativeModel;
use aifnav_agent::gauss_newton::{LmParams, refine};
use aifnav_env::Area;
use anyhow::{Result, bail};
use candle_core::Tensor;
use serde::Serialize;

use super::stats::{TOL_M, TOL_TIGHT_M, median};

/// An answer closer than this to the floor is in its basin, metres.
pub const SAME_BASIN_M: f64 = 0.02;

/// LM steps from the truth to the floor (converged rows cost nothing).
pub const FLOOR_STEPS: usize = 30;

/// Frames per decoder batch.
const BATCH: usize = 32;

/// Which of the three cases of the module docs a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Within [`SAME_BASIN_M`] of the floor.
    AtFloor,
    /// Elsewhere, and the floor fits better.
    InferenceMiss,
    /// Elsewhere, and fits better than the floor.
    DecoderAmbiguity,
}

impl Verdict {
    /// The verdict of an answer `found_to_floor_m` from the floor with
    /// squared errors `found_sq` (answer) and `floor_sq` (floor).
    pub fn of(found_to_floor_m: f64, found_sq: f64, floor_sq: f64) -> Self {
        if found_to_floor_m <= SAME_BASIN_M {
            Verdict::AtFloor
        } else if found_sq < floor_sq {
            Verdict::DecoderAmbiguity
        } else {
            Verdict::InferenceMiss
        }
    }

    /// Lower-case name (CSV).
    pub fn name(self) -> &'static str {
        match self {
            Verdict::AtFloor => "at_floor",
            Verdict::InferenceMiss => "inference_miss",
            Verdict::DecoderAmbiguity => "decoder_ambiguity",
        }
    }
}

/// One run against its floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FloorRun {
    /// The floor (LM optimum from the truth), metres.
    pub floor_m: [f64; 2],
    /// Its distance to the truth: the decoder's bias here, metres.
    pub floor_error_m: f64,
    /// `|o - g|^2` at the floor.
    pub floor_sq_error: f64,
    /// `|o - g|^2` at the truth.
    pub truth_sq_error: f64,
    /// `|o - g|^2` at the run's answer.
    pub found_sq_error: f64,
    /// Distance answer-floor, metres.
    pub found_to_floor_m: f64,
    /// The case.
    pub verdict: Verdict,
}

/// The floors of the observations `obs` (`(n, C, H, W)`, true positions
/// `truth`, metres) and the verdicts of the answers `found_m` with squared
/// errors `found_sq` (one per observation).
pub fn floor_runs(
    decoder: &dyn GenerativeModel,
    area: &Area,
    obs: &Tensor,
    truth: &[[f64; 2]],
    found_m: &[[f64; 2]],
    found_sq: &[f64],
    lm: &LmParams,
) -> Result<Vec<FloorRun>> {
    let n = obs.dim(0)?;
    if truth.len() != n || found_m.len() != n || found_sq.len() != n {
        bail!(
            "floor_runs: {n} observations, {} truths, {} answers, {} errors",
            truth.len(),
            found_m.len(),
            found_sq.len()
        );
    }
    let mut out = Vec::with_capacity(n);
    for start in (0..n).step_by(BATCH) {
        let len = BATCH.min(n - start);
        let obs = obs.narrow(0, start, len)?;
        let t = &truth[start..start + len];
        let mu: Vec<[f64; 2]> = t.iter().map(|p| area.normalize(p[0], p[1])).collect();
        let (at_truth, state) = refine(decoder, &mu, &obs, lm, FLOOR_STEPS)?;
        for (j, (lin0, lin)) in at_truth.iter().zip(state.linearisations()).enumerate() {
            let i = start + j;
            let b = state.beliefs()[j];
            let (x, y) = area.denormalize(b[0], b[1]);
            let d = (found_m[i][0] - x).hypot(found_m[i][1] - y);
            out.push(FloorRun {
                floor_m: [x, y],
                floor_error_m: (x - truth[i][0]).hypot(y - truth[i][1]),
                floor_sq_error: lin.sq_error,
                truth_sq_error: lin0.sq_error,
                found_sq_error: found_sq[i],
                found_to_floor_m: d,
                verdict: Verdict::of(d, found_sq[i], lin.sq_error),
            });
        }
    }
    Ok(out)
}

/// The headline numbers of a set of [`FloorRun`]s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FloorSummary {
    /// Runs.
    pub n: usize,
    /// Median distance floor-truth (the decoder's bias), metres.
    pub floor_median_m: f64,
    /// Share of floors within 0.10 m of the truth: the best any exact
    /// minimiser of this free energy can score on the 0.10 m target.
    pub floor_within_0_10: f64,
    /// Share of floors within 0.25 m.
    pub floor_within_0_25: f64,
    /// Share at the floor.
    pub at_floor: f64,
    /// Share of inference misses.
    pub inference_miss: f64,
    /// Share of decoder ambiguities.
    pub decoder_ambiguity: f64,
}

/// Summarises `runs` (NaN shares when empty).
pub fn summarize_floor(runs: &[FloorRun]) -> FloorSummary {
    let n = runs.len();
    let share =
        |f: &dyn Fn(&FloorRun) -> bool| runs.iter().filter(|r| f(r)).count() as f64 / n as f64;
    FloorSummary {
        n,
        floor_median_m: median(&runs.iter().map(|r| r.floor_error_m).collect::<Vec<_>>()),
        floor_within_0_10: share(&|r| r.floor_error_m <= TOL_TIGHT_M),
        floor_within_0_25: share(&|r| r.floor_error_m <= TOL_M),
        at_floor: share(&|r| r.verdict == Verdict::AtFloor),
        inference_miss: share(&|r| r.verdict == Verdict::InferenceMiss),
        decoder_ambiguity: share(&|r| r.verdict == Verdict::DecoderAmbiguity),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use std::sync::Arc;

    use aifnav_testkit::analytic::PeriodicBlobModel;
    use candle_core::Device;

    const AREA: Area = Area {
        x: [-8.0, 8.0],
        y: [-8.0, 8.0],
    };

    #[test]
    fn an_unbiased_model_has_its_floor_at_the_truth() {
        // The analytic model renders its own observations: no bias, so the
        // floor is the truth, an answer there is at the floor and one in
        // another (worse-fitting) place is an inference miss.
        let shape = [3, 16, 16];
        let m = Arc::new(PeriodicBlobModel::new(shape, 3.0, 0.3, 0.08, 0.6).unwrap());
        let truth = [[3.9, -5.1], [-2.0, 1.5], [0.5, 6.0]];
        let mut v = Vec::new();
        for t in &truth {
            v.extend(
                m.image(AREA.normalize(t[0], t[1]))
                    .iter()
                    .map(|&x| x as f32),
            );
        }
        let obs = Tensor::from_vec(v, (3, 3, 16, 16), &Device::Cpu).unwrap();
        let found = [[3.9, -5.1], [5.0, -5.0], [0.5, 6.005]];
        let sq = [0.0, 10.0, 1e-6];
        let runs = floor_runs(
            m.as_ref(),
            &AREA,
            &obs,
            &truth,
            &found,
            &sq,
            &LmParams::default(),
        )
        .unwrap();
        for (r, t) in runs.iter().zip(&truth) {
            assert!(r.floor_error_m < 1e-4, "{r:?} truth {t:?}");
            assert!(r.floor_sq_error <= r.truth_sq_error + 1e-9);
        }
        let verdicts: Vec<Verdict> = runs.iter().map(|r| r.verdict).collect();
        assert_eq!(
            verdicts,
            [Verdict::AtFloor, Verdict::InferenceMiss, Verdict::AtFloor]
        );
        let s = summarize_floor(&runs);
        assert_eq!(s.n, 3);
        assert!((s.at_floor - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.inference_miss - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.decoder_ambiguity, 0.0);
        assert_eq!(s.floor_within_0_10, 1.0);
    }

    #[test]
    fn verdicts_follow_basin_then_fit() {
        assert_eq!(Verdict::of(0.01, 5.0, 1.0), Verdict::AtFloor);
        assert_eq!(Verdict::of(0.02, 5.0, 1.0), Verdict::AtFloor);
        assert_eq!(Verdict::of(0.5, 5.0, 1.0), Verdict::InferenceMiss);
        assert_eq!(Verdict::of(0.5, 1.0, 1.0), Verdict::InferenceMiss);
        assert_eq!(Verdict::of(0.5, 0.9, 1.0), Verdict::DecoderAmbiguity);
    }
}
