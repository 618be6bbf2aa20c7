//! The active-localization report (`templates/active_report.md`, `aifnav
//! reproduce --only active`): the targets table, the strategies side by
//! side, the figure of one run, navigation from an ambiguous start and the
//! decision's cost.

use anyhow::Result;
use serde::Serialize;

use super::formatting::pct;
use super::{TimingRow, template, timing_rows};
use crate::reproduce::active_localization::{
    ActiveReport, ActiveResult, DIFFERING_SHARE, NAVIGATION_GOAL_SD_M, RESOLVED_WEIGHT, Strategy,
    StrategySummary, resolved_before_bound, summarize, summarize_reach,
};
use crate::reproduce::stats::{TOL_TIGHT_M, median, share};

/// Steps with one decimal, `> max` when not resolved within the runs.
fn steps(v: f64, max: usize) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        format!("> {max}")
    }
}

fn verdict(ok: bool) -> &'static str {
    if ok { "met" } else { "**missed**" }
}

#[derive(Serialize)]
struct StrategyRow {
    name: &'static str,
    runs: usize,
    resolved_10: String,
    resolved: String,
    median_steps: String,
    ambiguous_start: String,
    median_steps_ambiguous: String,
    before_bound: String,
}

impl StrategyRow {
    fn new(x: &StrategySummary, max: usize, res: &ActiveResult) -> Self {
        Self {
            name: x.strategy.name(),
            runs: x.runs,
            resolved_10: pct(x.resolved_10),
            resolved: pct(x.resolved),
            median_steps: steps(x.median_steps, max),
            ambiguous_start: pct(x.ambiguous_start),
            median_steps_ambiguous: steps(x.median_steps_ambiguous, max),
            before_bound: pct(resolved_before_bound(res, x.strategy)),
        }
    }
}

#[derive(Serialize)]
struct ReachRow {
    within_10: String,
    within_steps: String,
    median_frames: String,
    unique_share: String,
}

#[derive(Serialize)]
struct NavigationRow {
    name: &'static str,
    runs: usize,
    success: String,
    median_steps: String,
    median_distance_m: String,
}

#[derive(Serialize)]
struct CostRow {
    steps: usize,
    decision_ms: String,
    anchor_step_ms: String,
    ratio: String,
    candidates: usize,
    modes: String,
    verdict: &'static str,
}

#[derive(Serialize)]
struct ActiveReportContext {
    world: String,
    profile: String,
    seed: u64,
    models_dir: String,
    hypotheses: usize,
    lm_steps_per_frame: usize,
    filter: Option<aifnav_agent::hypothesis_weights::HypothesisFilter>,
    inflation: String,
    fit_mse: String,
    temperature: String,
    temperature_frames: usize,
    nll: String,
    nll_untempered: String,
    candidates: usize,
    step_m: f64,
    short_step_m: f64,
    horizon: usize,
    beam: String,
    tol_m: f64,
    resolved_weight: String,
    efe: StrategyRow,
    random_median_steps: String,
    median_ratio: String,
    resolved_verdict: &'static str,
    median_verdict: &'static str,
    start_min_y: f64,
    cost_x: f64,
    cost_y: f64,
    goal_max_y: f64,
    goal_sd_m: f64,
    efe_navigation: String,
    navigation_verdict: &'static str,
    localization_runs: usize,
    localization_steps: usize,
    navigation_runs: usize,
    navigation_steps: usize,
    strategies: Vec<StrategyRow>,
    bound: ReachRow,
    bound_cell_m: f64,
    efe_reach: usize,
    differing_share: String,
    figure: Option<String>,
    figure_run: Option<usize>,
    navigation: Vec<NavigationRow>,
    cost: Option<CostRow>,
    timings: Vec<TimingRow>,
}

/// The report's markdown (an error only when the template does not fit its
/// context: a bug).
pub fn render_active(r: &ActiveReport) -> Result<String> {
    let spec = &r.spec;
    let res = &r.result;
    let max = spec.localization_steps;
    let sums: Vec<StrategySummary> = Strategy::ALL
        .iter()
        .map(|&s| summarize(&res.localization, s))
        .collect();
    let by = |s: Strategy| {
        sums.iter()
            .find(|x| x.strategy == s)
            .expect("every strategy")
    };
    let (efe, random) = (by(Strategy::ExpectedFreeEnergy), by(Strategy::Random));
    let reach = summarize_reach(res, max);
    // When random moves leave over half their runs unresolved, their median
    // is beyond the runs' steps: at least `max + 1` frames, which bounds
    // the ratio from above.
    let (ratio, median_ratio) = if random.median_steps.is_infinite() && efe.median_steps.is_finite()
    {
        let bound = efe.median_steps / (max + 1) as f64;
        (bound, format!("<= {bound:.2}"))
    } else {
        let ratio = efe.median_steps / random.median_steps;
        let text = if ratio.is_finite() {
            format!("{ratio:.2}")
        } else {
            "n/a".into()
        };
        (ratio, text)
    };
    let navigation: Vec<NavigationRow> = ["efe", "global"]
        .into_iter()
        .map(|name| {
            let runs: Vec<_> = res.navigation.iter().filter(|n| n.policy == name).collect();
            let ok: Vec<bool> = runs.iter().map(|n| n.success).collect();
            let ok_steps: Vec<f64> = runs
                .iter()
                .filter(|n| n.success)
                .map(|n| n.steps as f64)
                .collect();
            let dist: Vec<f64> = runs.iter().map(|n| n.distance_m).collect();
            NavigationRow {
                name,
                runs: runs.len(),
                success: pct(share(&ok)),
                median_steps: steps(median(&ok_steps), spec.navigation_steps),
                median_distance_m: format!("{:.2}", median(&dist)),
            }
        })
        .collect();
    let efe_nav_share = share(
        &res.navigation
            .iter()
            .filter(|n| n.policy == "efe")
            .map(|n| n.success)
            .collect::<Vec<_>>(),
    );
    let cost = res.cost.as_ref().map(|c| CostRow {
        steps: c.steps,
        decision_ms: format!("{:.1}", c.decision_ms),
        anchor_step_ms: format!("{:.1}", c.anchor_step_ms),
        ratio: format!("{:.2}", c.ratio),
        candidates: c.candidates,
        modes: format!("{:.1}", c.modes),
        verdict: verdict(c.decision_ms <= 50.0),
    });
    template::render(
        "active_report.md",
        &ActiveReportContext {
            world: res.world.clone(),
            profile: r.profile.name().to_string(),
            seed: r.seed,
            models_dir: r.models_dir.clone(),
            hypotheses: spec.hypotheses,
            lm_steps_per_frame: spec.lm_steps_per_frame,
            filter: spec.hypothesis_filter,
            inflation: format!("{:.2}", res.calibration.inflation),
            fit_mse: res
                .calibration
                .fit_mse
                .map_or("n/a".to_string(), |f| format!("{:.2e}", f.mean)),
            temperature: format!("{:.1}", res.temperature.temperature),
            temperature_frames: res.temperature.frames,
            nll: format!("{:.3}", res.temperature.nll),
            nll_untempered: format!("{:.3}", res.temperature.nll_untempered),
            candidates: spec.efe.moves::<2>().map_or(0, |m| m.len()),
            step_m: spec.efe.step_m,
            short_step_m: spec.efe.step_m / 4.0,
            horizon: spec.efe.horizon,
            beam: if spec.efe.horizon > 1 {
                format!(" (beam {})", spec.efe.beam)
            } else {
                String::new()
            },
            tol_m: TOL_TIGHT_M,
            resolved_weight: pct(RESOLVED_WEIGHT),
            efe: StrategyRow::new(efe, max, res),
            random_median_steps: steps(random.median_steps, max),
            median_ratio,
            resolved_verdict: verdict(efe.resolved_10 >= 0.95),
            median_verdict: verdict(ratio <= 1.0 / 3.0),
            start_min_y: spec.start_min_y,
            cost_x: spec.cost_pose[0],
            cost_y: spec.cost_pose[1],
            goal_max_y: spec.goal_max_y,
            goal_sd_m: NAVIGATION_GOAL_SD_M,
            efe_navigation: pct(efe_nav_share),
            navigation_verdict: verdict(efe_nav_share >= 0.95),
            localization_runs: spec.localization_runs,
            localization_steps: max,
            navigation_runs: spec.navigation_runs,
            navigation_steps: spec.navigation_steps,
            strategies: sums.iter().map(|x| StrategyRow::new(x, max, res)).collect(),
            bound: ReachRow {
                within_10: pct(reach.within_10),
                within_steps: pct(reach.within_steps),
                median_frames: steps(reach.median_frames, max),
                unique_share: pct(reach.unique_share),
            },
            bound_cell_m: spec.reach_cell_m,
            efe_reach: spec.efe.reach,
            differing_share: pct(DIFFERING_SHARE),
            figure: r.figure.as_ref().map(|f| f.file.clone()),
            figure_run: r.figure.as_ref().map(|f| f.run),
            navigation,
            cost,
            timings: timing_rows(&r.timings),
        },
    )
}
