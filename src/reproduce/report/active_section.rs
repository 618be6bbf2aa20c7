//! The active-localization report (`aifnav reproduce --only active`): the
//! targets table, the strategies side by side, navigation from an
//! ambiguous start and the decision's cost.

use std::fmt::Write;

use super::formatting::pct;
use crate::reproduce::active_localization::{
    ActiveReport, NAVIGATION_GOAL_SD_M, RESOLVED_WEIGHT, Strategy, StrategySummary, summarize,
};
use crate::reproduce::stats::{TOL_TIGHT_M, median, share};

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

/// The report's markdown.
pub fn render_active(r: &ActiveReport) -> String {
    let spec = &r.spec;
    let res = &r.result;
    let sums: Vec<StrategySummary> = Strategy::ALL
        .iter()
        .map(|&s| summarize(&res.localization, s))
        .collect();
    let by = |s: Strategy| {
        sums.iter()
            .find(|x| x.strategy == s)
            .expect("every strategy")
    };
    let efe = by(Strategy::ExpectedFreeEnergy);
    let random = by(Strategy::Random);
    let nav = |p: &str| -> Vec<&crate::reproduce::active_localization::NavigationRun> {
        res.navigation.iter().filter(|n| n.policy == p).collect()
    };
    let nav_share = |p: &str| {
        let runs: Vec<bool> = nav(p).iter().map(|n| n.success).collect();
        (share(&runs), runs.len())
    };
    let (efe_nav, efe_nav_n) = nav_share("efe");
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Active localization in an aliased world (`aifnav reproduce --only active`)\n"
    );
    let _ = writeln!(
        s,
        "World `{}` (one tile repeated every 4 m; near the wall a frame fits several poses). \
         Profile `{}`, seed {}, bank `{}`. The global mode with K = {} hypotheses; their \
         weights are their likelihoods under the calibrated noise model (inflation {:.2}, \
         fit MSE mean {}), tempered by tau = {:.1} (fitted by held-out NLL on {} frames: \
         {:.3} nats, untempered {:.3}). Expected-free-energy policy: {} candidate moves (standing still, \
         8 compass moves of {} m and of {} m), horizon {}{}.\n",
        res.world,
        r.profile.name(),
        r.seed,
        r.models_dir,
        spec.hypotheses,
        res.calibration.inflation,
        res.calibration
            .fit_mse
            .map_or("n/a".to_string(), |f| format!("{:.2e}", f.mean)),
        res.temperature.temperature,
        res.temperature.frames,
        res.temperature.nll,
        res.temperature.nll_untempered,
        spec.efe.moves::<2>().map_or(0, |m| m.len()),
        spec.efe.step_m,
        spec.efe.step_m / 4.0,
        spec.efe.horizon,
        if spec.efe.horizon > 1 {
            format!(" (beam {})", spec.efe.beam)
        } else {
            String::new()
        },
    );
    let _ = writeln!(s, "## Targets\n");
    let _ = writeln!(s, "| measure | target | measured | |\n|---|---|---|---|");
    let _ = writeln!(
        s,
        "| runs resolved (one mode within {TOL_TIGHT_M} m holding >= {:.0}% of the weight) \
         within 10 steps, EFE | >= 95% | {} of {} | {} |",
        RESOLVED_WEIGHT * 100.0,
        pct(efe.resolved_10),
        efe.runs,
        verdict(efe.resolved_10 >= 0.95)
    );
    let ratio = efe.median_steps / random.median_steps;
    let _ = writeln!(
        s,
        "| steps to resolve, median, EFE vs random moves | <= 1/3 | {} vs {} (ratio {}) | {} |",
        steps(efe.median_steps, spec.localization_steps),
        steps(random.median_steps, spec.localization_steps),
        if ratio.is_finite() {
            format!("{ratio:.2}")
        } else {
            "n/a".into()
        },
        verdict(ratio <= 1.0 / 3.0)
    );
    let _ = writeln!(
        s,
        "| navigation from an ambiguous start (y >= {} m), within 0.25 m, EFE | >= 95% | {} of {} | {} |",
        spec.start_min_y,
        pct(efe_nav),
        efe_nav_n,
        verdict(efe_nav >= 0.95)
    );
    match &res.cost {
        Some(c) => {
            let _ = writeln!(
                s,
                "| cost of one decision (K = {}, one-step), one core | <= 50 ms | {:.1} ms \
                 ({:.2}x the perception step of {:.1} ms, the anchor) | {} |",
                c.hypotheses,
                c.decision_ms,
                c.ratio,
                c.anchor_step_ms,
                verdict(c.decision_ms <= 50.0)
            );
        }
        None => {
            let _ = writeln!(s, "| cost of one decision | <= 50 ms | not measured | |");
        }
    }
    let _ = writeln!(
        s,
        "\n## Localization: {} runs per strategy from uniform poses, up to {} steps\n",
        spec.localization_runs, spec.localization_steps
    );
    let _ = writeln!(
        s,
        "Steps count the frames seen (1: resolved by the first frame). A run that is not \
         resolved within its steps counts as infinitely long in the medians.\n"
    );
    let _ = writeln!(
        s,
        "| strategy | resolved within 10 | resolved within {} | median steps | starts standing still does not resolve | median steps from those |\n|---|---|---|---|---|---|",
        spec.localization_steps
    );
    for x in &sums {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            x.strategy.name(),
            pct(x.resolved_10),
            pct(x.resolved),
            steps(x.median_steps, spec.localization_steps),
            pct(x.ambiguous_start),
            steps(x.median_steps_ambiguous, spec.localization_steps)
        );
    }
    let _ = writeln!(
        s,
        "\n## Navigation from an ambiguous start: {} runs per policy, up to {} steps\n",
        spec.navigation_runs, spec.navigation_steps
    );
    let _ = writeln!(
        s,
        "Starts uniform with y >= {} m (near the wall), goals uniform with y <= {} m (an end \
         in view). `efe`: the expected-free-energy policy with its preference over poses \
         around the goal image's own localization (sd {} m); `global`: the global mode's \
         localize-then-move (goal seeking from the best hypothesis).\n",
        spec.start_min_y, spec.goal_max_y, NAVIGATION_GOAL_SD_M
    );
    let _ = writeln!(
        s,
        "| policy | success | median steps of the successes | median final distance |\n|---|---|---|---|"
    );
    for p in ["efe", "global"] {
        let (all, n) = nav_share(p);
        let runs = nav(p);
        let ok_steps: Vec<f64> = runs
            .iter()
            .filter(|n| n.success)
            .map(|n| n.steps as f64)
            .collect();
        let dist: Vec<f64> = runs.iter().map(|n| n.distance_m).collect();
        let _ = writeln!(
            s,
            "| {p} | {} of {n} | {} | {:.2} m |",
            pct(all),
            steps(median(&ok_steps), spec.navigation_steps),
            median(&dist)
        );
    }
    if let Some(c) = &res.cost {
        let _ = writeln!(
            s,
            "\n## Cost of one decision, one core\n\n{} steps of the global search on one \
             aliased frame (x 0.7 m, y 4 m) from the cover, each followed by one decision of \
             the EFE policy on that step's hypotheses; both timed alone, medians. Decision \
             {:.1} ms, the perception step (the anchor) {:.1} ms: ratio {:.2}; {} candidates, \
             {:.1} modes on average.",
            c.steps, c.decision_ms, c.anchor_step_ms, c.ratio, c.candidates, c.modes
        );
    }
    let _ = writeln!(s, "\n## Time\n\n| part | wall s | CPU s |\n|---|---|---|");
    for t in &r.timings {
        let _ = writeln!(
            s,
            "| {} | {:.0} | {} |",
            t.part,
            t.seconds,
            t.cpu_seconds.map_or("n/a".into(), |c| format!("{c:.0}"))
        );
    }
    s
}
