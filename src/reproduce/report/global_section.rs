//! Section 6 of the report (`templates/global_section.md`): the global mode
//! next to the thesis mode's lim-8 numbers and its targets.

use serde::Serialize;

use super::formatting::{cell, opt, pct};
use crate::reproduce::bias_floor::{FLOOR_STEPS, SAME_BASIN_M, summarize_floor};
use crate::reproduce::global::{GlobalResult, summarize};
use crate::reproduce::localization::LocalizationResult;
use crate::reproduce::navigation::NavigationResult;
use crate::reproduce::stats::{Summary, share};

/// What section 6 is rendered from.
#[derive(Serialize)]
pub(super) struct GlobalSection {
    calibration_frames: usize,
    localization_runs: usize,
    localization_steps: usize,
    navigation_runs: usize,
    navigation_steps: usize,
    navigation_hypotheses: usize,
    /// Steps of the thesis mode's localization (0 when it did not run).
    thesis_localization_steps: usize,
    jacobian: &'static str,
    floor_steps: usize,
    same_basin_m: String,
    calibrations: Vec<CalibrationRow>,
    worlds: Vec<WorldComparison>,
}

/// A row of the calibration table.
#[derive(Serialize)]
struct CalibrationRow {
    world: String,
    samples: usize,
    inflation: String,
    effective_pixels: String,
    /// Percent without the `%` (`-` when unknown).
    naive_coverage: String,
    /// Percent without the `%` (`-` when unknown).
    coverage: String,
    validation_coverage: String,
    validation_frames: usize,
    reused: bool,
}

/// One world's thesis mode vs global mode.
#[derive(Serialize)]
struct WorldComparison {
    world: String,
    /// The `K` of each global column.
    hypotheses: Vec<usize>,
    /// The `K` whose numbers are checked against the targets (0: none).
    main_hypotheses: usize,
    within_0_10: Measure,
    within_0_25: Measure,
    median: Measure,
    converged: Measure,
    median_steps: Measure,
    coverage: Measure,
    cost: Measure,
    navigation: Measure,
    navigation_final: Option<NavigationFinal>,
    targets: Option<Targets>,
    floors: Vec<FloorRow>,
    costs: Vec<CostRow>,
    /// The one-core cost table, when it was measured.
    one_core: Option<Vec<OneCoreRow>>,
}

/// A row of the comparison table; its label and target are the template's.
#[derive(Serialize)]
struct Measure {
    /// The thesis mode's value; `None` where it has none (the template says
    /// why).
    thesis: Option<String>,
    /// One value per global `K`.
    values: Vec<String>,
    /// Whether the main `K` meets the target (`None`: no target).
    met: Option<bool>,
}

/// The global navigation's final distances.
#[derive(Serialize)]
struct NavigationFinal {
    mean: String,
    sd: String,
    median: String,
    within_0_25: String,
    within_1: String,
    runs: usize,
    steps: usize,
    seconds: String,
    cpu_seconds: String,
}

/// Which of the six targets the main `K` meets (the template names them).
#[derive(Serialize)]
struct Targets {
    hypotheses: usize,
    localization: bool,
    median: bool,
    converged: bool,
    cost: bool,
    navigation: bool,
    coverage: bool,
}

/// A row of the inference-or-decoder table.
#[derive(Serialize)]
struct FloorRow {
    hypotheses: usize,
    floor_median: String,
    floor_within_0_10: String,
    floor_within_0_25: String,
    found_median: String,
    found_within_0_10: String,
    at_floor: String,
    inference_miss: String,
    decoder_ambiguity: String,
}

/// A row of the cost-per-step table.
#[derive(Serialize)]
struct CostRow {
    hypotheses: usize,
    runs: usize,
    steps: usize,
    seconds: String,
    threads: usize,
    wall_ms_per_hypothesis_step: String,
    cpu_ms_per_hypothesis_step: String,
    one_core_ms_per_step: String,
    one_core_ms_per_hypothesis_step: String,
    one_core_cpu_ms_per_hypothesis_step: String,
}

/// A row of the one-core cost table.
#[derive(Serialize)]
struct OneCoreRow {
    hypotheses: usize,
    steps: usize,
    ms_per_step: String,
    ms_per_hypothesis_step: String,
    cpu_ms_per_hypothesis_step: String,
    rows_per_step: String,
}

/// Share of runs whose last error is within the 0.25 m navigation target.
fn navigation_share(errors: &[Vec<f64>]) -> f64 {
    share(
        &errors
            .iter()
            .map(|e| e.last().is_some_and(|&d| d <= 0.25))
            .collect::<Vec<_>>(),
    )
}

impl GlobalSection {
    /// Section 6 of `g`, next to the thesis mode's lim-8 runs among
    /// `localizations` and `navigations` (when run).
    pub(super) fn new(
        localizations: &[LocalizationResult],
        navigations: &[NavigationResult],
        g: &GlobalResult,
    ) -> Self {
        Self {
            calibration_frames: g.spec.calibration_frames,
            localization_runs: g.spec.localization_runs,
            localization_steps: g.spec.localization_steps,
            navigation_runs: g.spec.navigation_runs,
            navigation_steps: g.spec.navigation_steps,
            navigation_hypotheses: g.spec.navigation_hypotheses,
            thesis_localization_steps: localizations.first().map_or(0, |l| l.spec.steps),
            jacobian: g.spec.jacobian.describe(),
            floor_steps: FLOOR_STEPS,
            same_basin_m: format!("{SAME_BASIN_M}"),
            calibrations: g
                .calibrations
                .iter()
                .map(|c| {
                    let k = &c.calibration;
                    CalibrationRow {
                        world: cell(&c.world),
                        samples: k.samples,
                        inflation: format!("{:.2}", k.inflation),
                        effective_pixels: format!("{:.0}", k.effective_pixels(3 * 80 * 80)),
                        naive_coverage: opt(k.naive_coverage.map(|v| 100.0 * v), 0),
                        coverage: opt(k.coverage.map(|v| 100.0 * v), 0),
                        validation_coverage: format!("{:.1}", 100.0 * c.validation_coverage),
                        validation_frames: c.validation_frames,
                        reused: c.reused,
                    }
                })
                .collect(),
            worlds: (0..g.calibrations.len())
                .map(|wi| WorldComparison::new(localizations, navigations, g, wi))
                .collect(),
        }
    }
}

impl WorldComparison {
    /// The comparison in the world of `g`'s calibration `wi`.
    fn new(
        localizations: &[LocalizationResult],
        navigations: &[NavigationResult],
        g: &GlobalResult,
        wi: usize,
    ) -> Self {
        let world = &g.calibrations[wi].world;
        let thesis_loc = localizations
            .iter()
            .find(|l| &l.world == world && l.spec.lim == 8.0 && l.spec.source.name() == "camera");
        let thesis_nav = navigations
            .iter()
            .find(|n| &n.world == world && n.spec.lim == 8.0);
        let thesis_sum = thesis_loc.map(|l| {
            let errs: Vec<Vec<f64>> = l.errors.iter().map(|e| e[1..].to_vec()).collect();
            // No covariance in the thesis mode: coverage is not defined.
            summarize(&errs, &[])
        });
        let globals: Vec<_> = g
            .localizations
            .iter()
            .filter(|l| &l.world == world)
            .collect();
        let main = globals
            .iter()
            .find(|l| l.hypotheses == g.spec.navigation_hypotheses)
            .or(globals.first());
        let nav = g.navigations.get(wi);
        let sums: Vec<_> = globals.iter().map(|l| l.summary()).collect();
        let ms = main.map(|m| m.summary());
        // The checks of the targets the template states next to them.
        let localization_met = ms.map(|s| s.within_0_10 >= 0.99);
        let median_met = ms.map(|s| s.median <= 0.02);
        let converged_met = ms.map(|s| s.converged >= 0.99 && g.spec.localization_steps <= 20);
        let coverage_met = ms.map(|s| (0.90..=0.97).contains(&s.coverage));
        let cost_met = main
            .and_then(|m| m.one_core)
            .map(|c| c.ms_per_hypothesis_step <= 2.0);
        let navigation_met = nav.map(|n| navigation_share(&n.errors) >= 0.95);
        let mut nav_values = vec!["-".to_string(); globals.len()];
        if let (Some(n), Some(i)) = (
            nav,
            globals
                .iter()
                .position(|l| l.hypotheses == g.spec.navigation_hypotheses),
        ) {
            nav_values[i] = pct(navigation_share(&n.errors));
        }
        Self {
            world: world.clone(),
            hypotheses: globals.iter().map(|l| l.hypotheses).collect(),
            main_hypotheses: main.map_or(0, |m| m.hypotheses),
            within_0_10: Measure {
                thesis: Some(opt(thesis_sum.map(|s| 100.0 * s.within_0_10), 0) + "%"),
                values: sums.iter().map(|s| pct(s.within_0_10)).collect(),
                met: localization_met,
            },
            within_0_25: Measure {
                thesis: Some(opt(thesis_sum.map(|s| 100.0 * s.within_0_25), 0) + "%"),
                values: sums.iter().map(|s| pct(s.within_0_25)).collect(),
                met: None,
            },
            median: Measure {
                thesis: Some(opt(thesis_sum.map(|s| s.median), 4)),
                values: sums.iter().map(|s| format!("{:.4}", s.median)).collect(),
                met: median_met,
            },
            converged: Measure {
                thesis: Some(opt(thesis_sum.map(|s| 100.0 * s.converged), 0) + "%"),
                values: sums.iter().map(|s| pct(s.converged)).collect(),
                met: converged_met,
            },
            median_steps: Measure {
                thesis: Some(opt(thesis_sum.and_then(|s| s.median_steps), 0)),
                values: sums.iter().map(|s| opt(s.median_steps, 0)).collect(),
                met: None,
            },
            coverage: Measure {
                thesis: None,
                values: sums.iter().map(|s| pct(s.coverage)).collect(),
                met: coverage_met,
            },
            cost: Measure {
                thesis: None,
                values: globals
                    .iter()
                    .map(|l| opt(l.one_core.map(|c| c.ms_per_hypothesis_step), 3))
                    .collect(),
                met: cost_met,
            },
            navigation: Measure {
                thesis: Some(thesis_nav.map_or("-".into(), |n| pct(navigation_share(&n.errors)))),
                values: nav_values,
                met: navigation_met,
            },
            navigation_final: nav.map(|n| {
                let s = Summary::of_last(&n.errors);
                NavigationFinal {
                    mean: format!("{:.3}", s.mean),
                    sd: format!("{:.3}", s.sd),
                    median: format!("{:.3}", s.median),
                    within_0_25: pct(s.within_0_25),
                    within_1: pct(s.within_1),
                    runs: n.spec.runs,
                    steps: n.spec.steps,
                    seconds: format!("{:.0}", n.seconds),
                    cpu_seconds: opt(n.cpu_seconds, 0),
                }
            }),
            targets: main.map(|m| Targets {
                hypotheses: m.hypotheses,
                localization: localization_met == Some(true),
                median: median_met == Some(true),
                converged: converged_met == Some(true),
                cost: cost_met == Some(true),
                navigation: navigation_met == Some(true),
                coverage: coverage_met == Some(true),
            }),
            floors: globals
                .iter()
                .map(|l| {
                    let f = summarize_floor(&l.floor);
                    let s = l.summary();
                    FloorRow {
                        hypotheses: l.hypotheses,
                        floor_median: format!("{:.4}", f.floor_median_m),
                        floor_within_0_10: pct(f.floor_within_0_10),
                        floor_within_0_25: pct(f.floor_within_0_25),
                        found_median: format!("{:.4}", s.median),
                        found_within_0_10: pct(s.within_0_10),
                        at_floor: pct(f.at_floor),
                        inference_miss: pct(f.inference_miss),
                        decoder_ambiguity: pct(f.decoder_ambiguity),
                    }
                })
                .collect(),
            costs: globals
                .iter()
                .map(|l| CostRow {
                    hypotheses: l.hypotheses,
                    runs: l.truth.len(),
                    steps: l.steps,
                    seconds: format!("{:.1}", l.seconds),
                    threads: l.threads,
                    wall_ms_per_hypothesis_step: format!("{:.3}", l.wall_ms_per_hypothesis_step),
                    cpu_ms_per_hypothesis_step: opt(l.cpu_ms_per_hypothesis_step, 3),
                    one_core_ms_per_step: opt(l.one_core.map(|c| c.ms_per_step), 2),
                    one_core_ms_per_hypothesis_step: opt(
                        l.one_core.map(|c| c.ms_per_hypothesis_step),
                        3,
                    ),
                    one_core_cpu_ms_per_hypothesis_step: opt(
                        l.one_core.and_then(|c| c.cpu_ms_per_hypothesis_step),
                        3,
                    ),
                })
                .collect(),
            one_core: g.costs.iter().find(|(w, _)| w == world).map(|(_, costs)| {
                costs
                    .iter()
                    .map(|c| OneCoreRow {
                        hypotheses: c.hypotheses,
                        steps: c.steps,
                        ms_per_step: format!("{:.2}", c.ms_per_step),
                        ms_per_hypothesis_step: format!("{:.3}", c.ms_per_hypothesis_step),
                        cpu_ms_per_hypothesis_step: opt(c.cpu_ms_per_hypothesis_step, 3),
                        rows_per_step: format!("{:.1}", c.rows_per_step),
                    })
                    .collect()
            }),
        }
    }
}
