//! What the active section's localization runs add up to: per strategy
//! (resolved shares, medians, the ambiguous starts), the bound's, and the
//! runs resolved before their bound.

use serde::Serialize;

use super::{ActiveResult, LocalizationRun, Strategy};
use crate::reproduce::stats::{median, share};

/// One strategy's summary.
#[derive(Debug, Clone, Serialize)]
pub struct StrategySummary {
    /// The strategy.
    pub strategy: Strategy,
    /// Runs.
    pub runs: usize,
    /// Share resolved within 10 steps.
    pub resolved_10: f64,
    /// Share resolved within the run's steps.
    pub resolved: f64,
    /// Median steps to resolve (unresolved runs count as infinite:
    /// `inf` when more than half are).
    pub median_steps: f64,
    /// Share of runs whose start standing still does not resolve.
    pub ambiguous_start: f64,
    /// Median steps to resolve over the ambiguous starts.
    pub median_steps_ambiguous: f64,
}

/// The summary of one strategy's runs. A start is ambiguous when standing
/// still does not resolve it (the same run index under [`Strategy::Still`]).
pub fn summarize(runs: &[LocalizationRun], strategy: Strategy) -> StrategySummary {
    let r: Vec<&LocalizationRun> = runs.iter().filter(|r| r.strategy == strategy).collect();
    let steps = |r: &LocalizationRun| r.steps_to_resolve.map_or(f64::INFINITY, |s| s as f64);
    let ambiguous_run = |i: usize| {
        runs.iter()
            .any(|o| o.strategy == Strategy::Still && o.run == i && o.steps_to_resolve.is_none())
    };
    let ambiguous: Vec<f64> = r
        .iter()
        .filter(|r| ambiguous_run(r.run))
        .map(|r| steps(r))
        .collect();
    StrategySummary {
        strategy,
        runs: r.len(),
        resolved_10: share(
            &r.iter()
                .map(|r| r.steps_to_resolve.is_some_and(|s| s <= 10))
                .collect::<Vec<_>>(),
        ),
        resolved: share(
            &r.iter()
                .map(|r| r.steps_to_resolve.is_some())
                .collect::<Vec<_>>(),
        ),
        median_steps: median(&r.iter().map(|r| steps(r)).collect::<Vec<_>>()),
        ambiguous_start: share(&r.iter().map(|r| ambiguous_run(r.run)).collect::<Vec<_>>()),
        median_steps_ambiguous: median(&ambiguous),
    }
}

/// The bound [`super::ViewReach`] puts on every strategy, over the runs' starts.
#[derive(Debug, Clone, Serialize)]
pub struct ReachSummary {
    /// Share of starts from which a frame can name the pose within 10
    /// frames.
    pub within_10: f64,
    /// Share within the runs' steps.
    pub within_steps: f64,
    /// Median of the fewest frames (`inf` when over half cannot).
    pub median_frames: f64,
    /// Share of the area's poses whose frame names the pose.
    pub unique_share: f64,
}

/// The bound's summary over `r`'s starts, runs of `steps` steps.
pub fn summarize_reach(r: &ActiveResult, steps: usize) -> ReachSummary {
    let within = |n: usize| {
        share(
            &r.reach_frames
                .iter()
                .map(|f| f.is_some_and(|f| f <= n))
                .collect::<Vec<_>>(),
        )
    };
    ReachSummary {
        within_10: within(10),
        within_steps: within(steps),
        median_frames: median(
            &r.reach_frames
                .iter()
                .map(|f| f.map_or(f64::INFINITY, |f| f as f64))
                .collect::<Vec<_>>(),
        ),
        unique_share: r.unique_share,
    }
}

/// The share of `strategy`'s runs resolved before their bound
/// ([`ActiveResult::reach_frames`]) allows: the weights fell on the true copy
/// before any frame could tell the copies apart (luck, not information).
pub fn resolved_before_bound(r: &ActiveResult, strategy: Strategy) -> f64 {
    share(
        &r.localization
            .iter()
            .filter(|l| l.strategy == strategy)
            .map(|l| {
                matches!(
                    (l.steps_to_resolve, r.reach_frames.get(l.run).copied().flatten()),
                    (Some(s), Some(b)) if s < b
                )
            })
            .collect::<Vec<_>>(),
    )
}
