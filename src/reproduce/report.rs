//! `report.md`: every experiment's numbers next to the thesis'.

use aifnav_train::profile::Profile;

use super::bias_floor::summarize_floor;
use super::context_switch::ContextSwitchResult;
use super::global::{GlobalResult, share, summarize};
use super::localization::LocalizationResult;
use super::navigation::NavigationResult;
use super::stats::Summary;
use super::stopwatch::Stopwatch;
use crate::report::markdown::Markdown;
use crate::training::TrainedModel;

/// Wall and CPU time of one part of the reproduction.
#[derive(Debug, Clone)]
pub struct Timing {
    /// Part name.
    pub part: String,
    /// Wall seconds.
    pub seconds: f64,
    /// Process CPU seconds (all threads), when known.
    pub cpu_seconds: Option<f64>,
}

impl Timing {
    /// The time since `start`.
    pub fn new(part: &str, start: &Stopwatch) -> Self {
        Self {
            part: part.to_string(),
            seconds: start.seconds(),
            cpu_seconds: start.cpu_seconds(),
        }
    }
}

/// One frame of fig. 5 and its prediction error.
#[derive(Debug, Clone)]
pub struct PredictionResult {
    /// World.
    pub world: String,
    /// Position of the frame, metres.
    pub position: [f64; 2],
    /// MSE between frame and prediction (images in [0, 1]).
    pub mse: f64,
}

/// Experiment 4.
#[derive(Debug, Clone)]
pub struct ClassificationResult {
    /// Held-out frames.
    pub frames: usize,
    /// Overall accuracy.
    pub accuracy: f64,
    /// Cross-entropy.
    pub loss: f64,
    /// Accuracy per world.
    pub per_world: Vec<(String, f64)>,
}

/// Everything the report shows.
#[derive(Debug, Clone)]
pub struct Report {
    /// Training profile.
    pub profile: Profile,
    /// Seed.
    pub seed: u64,
    /// Whether cached models were reused.
    pub reused_models: bool,
    /// Training summaries.
    pub trained: Vec<TrainedModel>,
    /// Fig. 5.
    pub predictions: Vec<PredictionResult>,
    /// Experiment 4.
    pub classification: ClassificationResult,
    /// Experiment 2, every (world, source, lim).
    pub localizations: Vec<LocalizationResult>,
    /// Experiment 3, every (world, lim).
    pub navigations: Vec<NavigationResult>,
    /// Experiment 5.
    pub switch: ContextSwitchResult,
    /// Section 6, beyond the thesis: the global mode (`None` if not run).
    pub global: Option<GlobalResult>,
    /// Wall time per part.
    pub timings: Vec<Timing>,
}

/// Thesis figures read from thesis-facts: mean (SD) after 100 steps.
fn thesis_localization(lim: f64) -> &'static str {
    if lim <= 4.0 { "2.1 (3.4)" } else { "3.7 (4.6)" }
}

fn thesis_navigation(lim: f64) -> &'static str {
    if lim <= 4.0 { "2.9 (3.3)" } else { "3.9 (4.3)" }
}

fn pct(x: f64) -> String {
    format!("{:.0}%", 100.0 * x)
}

fn summary_cells(s: &Summary) -> Vec<String> {
    vec![
        format!("{:.2} ({:.2})", s.mean, s.sd),
        format!("{:.2}", s.median),
        pct(s.within_0_25),
        pct(s.within_1),
    ]
}

fn finals(errors: &[Vec<f64>]) -> Summary {
    Summary::of(
        &errors
            .iter()
            .filter_map(|e| e.last().copied())
            .collect::<Vec<_>>(),
    )
}

/// What `aifnav reproduce --only global` shows: section 6 on a given model
/// bank, next to the thesis mode's lim-8 experiments on the same decoders.
#[derive(Debug, Clone)]
pub struct GlobalReport {
    /// Training profile of the experiment sizes.
    pub profile: Profile,
    /// Seed.
    pub seed: u64,
    /// The model bank directory.
    pub models_dir: String,
    /// The bank's training summaries.
    pub trained: Vec<TrainedModel>,
    /// The thesis mode's lim-8 camera localization, per world.
    pub localizations: Vec<LocalizationResult>,
    /// The thesis mode's lim-8 navigation, per world.
    pub navigations: Vec<NavigationResult>,
    /// Section 6.
    pub global: GlobalResult,
    /// Wall time per part.
    pub timings: Vec<Timing>,
}

/// The markdown of the `--only global` `report.md`.
pub fn render_global(r: &GlobalReport) -> String {
    let mut md = Markdown::new();
    md.heading(
        1,
        &format!(
            "aifnav: global mode on `{}` (experiment sizes of profile `{}`)",
            r.models_dir, r.profile
        ),
    );
    md.paragraph(&format!(
        "Only the global-mode section (issue 7) of `aifnav reproduce`, on the model bank in \
         `{}` (reused, not trained), seed {}. Its calibration is fitted for these decoders \
         (or reused only when the file beside them was fitted on the same decoder, frames and \
         seed). The thesis-mode column is the thesis' lim-8 camera localization and navigation \
         with the same decoders and seeds as in the full reproduction.",
        r.models_dir, r.seed
    ));
    models_table(&mut md, &r.trained);
    global_section(&mut md, &r.localizations, &r.navigations, &r.global);
    timings_table(&mut md, &r.timings);
    md.as_str().to_string()
}

/// The markdown of `report.md`.
pub fn render(r: &Report) -> String {
    let mut md = Markdown::new();
    md.heading(
        1,
        &format!("aifnav: thesis reproduction (profile `{}`)", r.profile),
    );
    md.paragraph(&format!(
        "Every experiment of the thesis' Results section, on frames rendered by the env. \
         Seed {}. Models {}. Errors are Euclidean distances in metres after the last step; \
         the thesis' values are read from its figures (thesis-facts).",
        r.seed,
        if r.reused_models {
            "reused from a previous run (metadata matched)"
        } else {
            "trained in this run"
        }
    ));

    models_table(&mut md, &r.trained);

    md.heading(2, "1. Sensory predictions (fig. 5)");
    md.image(
        "frames (top) and decoder predictions (bottom)",
        "fig5_predictions.png",
    );
    let rows: Vec<Vec<String>> = r
        .predictions
        .iter()
        .map(|p| {
            vec![
                p.world.clone(),
                format!("({:.2}, {:.2})", p.position[0], p.position[1]),
                format!("{:.4}", p.mse),
            ]
        })
        .collect();
    md.table(&["world", "position", "MSE"], &rows);

    md.heading(2, "2. Localization (figs. 6-9)");
    md.paragraph(
        "Belief uniform in [-lim, lim]^2, true position uniform over the area, Sigma_o = 1000 \
         (as the thesis' localization runs). `camera`: the observation is the rendered frame at \
         the true pose; `synthetic`: the decoder's own image of it (what the thesis ran).",
    );
    let rows: Vec<Vec<String>> = r
        .localizations
        .iter()
        .map(|l| {
            let mut row = vec![
                l.world.clone(),
                l.spec.source.name().to_string(),
                format!("{}", l.spec.lim),
                format!("{} x {}", l.spec.runs, l.spec.steps),
            ];
            row.extend(summary_cells(&finals(&l.errors)));
            row.push(thesis_localization(l.spec.lim).to_string());
            row.push(format!("{:.1}", l.seconds));
            row
        })
        .collect();
    md.table(
        &[
            "world",
            "observation",
            "lim",
            "runs x steps",
            "mean (SD) m",
            "median m",
            "<= 0.25 m",
            "<= 1 m",
            "thesis mean (SD)",
            "s",
        ],
        &rows,
    );
    for l in r.localizations.iter().filter(|l| l.spec.lim == 8.0) {
        let stem = format!("localization_{}_{}", l.world.clone(), l.spec.source.name());
        md.image(
            &format!("{stem} error per step"),
            &format!("{stem}_error.png"),
        );
    }

    md.heading(2, "3. Navigation (figs. 10-13)");
    md.paragraph(
        "Start uniform in [-lim, lim]^2, goal = the rendered frame at a position uniform over the \
         area; belief and action start at the true start; thesis parameters (Sigma_o = 5000). \
         Error = distance of the robot to the goal.",
    );
    let rows: Vec<Vec<String>> = r
        .navigations
        .iter()
        .map(|n| {
            let mut row = vec![
                n.world.clone(),
                format!("{}", n.spec.lim),
                format!("{} x {}", n.spec.runs, n.spec.steps),
            ];
            row.extend(summary_cells(&finals(&n.errors)));
            row.push(thesis_navigation(n.spec.lim).to_string());
            row.push(format!("{:.1}", n.seconds));
            row
        })
        .collect();
    md.table(
        &[
            "world",
            "lim",
            "runs x steps",
            "mean (SD) m",
            "median m",
            "<= 0.25 m",
            "<= 1 m",
            "thesis mean (SD)",
            "s",
        ],
        &rows,
    );
    for n in r.navigations.iter().filter(|n| n.spec.lim == 8.0) {
        let stem = format!("navigation_{}", n.world);
        md.image(
            &format!("{stem} error per step"),
            &format!("{stem}_error.png"),
        );
    }

    md.heading(2, "4. Classification");
    let c = &r.classification;
    let mut rows = vec![vec![
        "all".to_string(),
        c.frames.to_string(),
        pct(c.accuracy),
        "100%".to_string(),
    ]];
    for (w, a) in &c.per_world {
        rows.push(vec![
            w.clone(),
            (c.frames / c.per_world.len().max(1)).to_string(),
            pct(*a),
            "-".to_string(),
        ]);
    }
    md.table(&["frames", "held out", "accuracy", "thesis"], &rows);

    md.heading(2, "5. Context switch (fig. 14)");
    let s = &r.switch;
    let after = s.switch_step.map(|k| k as i64 - s.spec.turn_step as i64);
    md.paragraph(&format!(
        "`two_walls`, robot at ({:.1}, {:.1}), turned from the squares wall to the circles wall after \
         step {} of {}, memory n = {}. The active decoder switched: {}; \
         the thesis reports the switch after step 18 (4 steps after the turn). With the rule \
         'mode of the last n labels, ties keep the older label' a switch needs n/2 + 1 = {} new labels.",
        s.spec.position[0],
        s.spec.position[1],
        s.spec.turn_step,
        s.spec.steps,
        s.spec.config.memory,
        match (s.switch_step, after) {
            (Some(k), Some(a)) => format!("at step {k}, {a} steps after the turn"),
            _ => "never".to_string(),
        },
        s.spec.config.memory / 2 + 1
    ));
    md.image("memory ratio per step", "context_switch.png");

    if let Some(g) = &r.global {
        global_section(&mut md, &r.localizations, &r.navigations, g);
    }

    timings_table(&mut md, &r.timings);
    md.as_str().to_string()
}

/// The `Models` section: one row per trained (or reused) model.
fn models_table(md: &mut Markdown, trained: &[TrainedModel]) {
    md.heading(2, "Models");
    let rows: Vec<Vec<String>> = trained
        .iter()
        .map(|t| {
            let s = &t.summary;
            let quality = match s.val_accuracy {
                Some(a) => format!("val accuracy {} (thesis 100%)", pct(a)),
                None => format!("val MSE {:.4} (thesis 0.0069)", s.final_val_loss),
            };
            vec![
                t.name.clone(),
                format!("{} / {}", s.train_samples, s.val_samples),
                s.epochs.to_string(),
                format!("{:.4}", s.final_train_loss),
                quality,
                format!("{:.0}", s.seconds),
            ]
        })
        .collect();
    md.table(
        &[
            "model",
            "train / val samples",
            "epochs",
            "final train loss",
            "validation",
            "s",
        ],
        &rows,
    );
}

/// The `Wall time` section.
fn timings_table(md: &mut Markdown, timings: &[Timing]) {
    md.heading(2, "Wall time");
    md.paragraph(
        "CPU: this process' CPU seconds over all threads (on a shared machine the wall time \
         also counts other jobs; on an idle 2-core machine a part that keeps both cores busy \
         takes about CPU / 2).",
    );
    let rows: Vec<Vec<String>> = timings
        .iter()
        .map(|t| {
            vec![
                t.part.clone(),
                format!("{:.1}", t.seconds),
                opt(t.cpu_seconds, 1),
            ]
        })
        .collect();
    md.table(&["part", "wall s", "CPU s"], &rows);
}

fn yes_no(met: bool) -> String {
    if met { "yes".into() } else { "**no**".into() }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// Section 6: the global mode next to the thesis mode's lim-8 numbers (of
/// `localizations` and `navigations`, when run) and the targets.
fn global_section(
    md: &mut Markdown,
    localizations: &[LocalizationResult],
    navigations: &[NavigationResult],
    g: &GlobalResult,
) {
    md.heading(2, "6. Beyond the thesis: global mode");
    md.paragraph(&format!(
        "Issue 7: K beliefs from a low-discrepancy cover of the whole area (lim = 8), batched \
         Levenberg-Marquardt steps with pruning/resampling, the Laplace covariance with an \
         inflation calibrated on {} held-out rendered frames per world, and navigation via the \
         goal image's own localization. Localization: {} runs x {} steps per K on rendered \
         frames at poses uniform over the area; navigation: {} runs x {} steps, start and goal \
         uniform over the area, K = {}. The thesis-mode column is this run's lim-8 camera \
         localization ({} steps, Sigma_o = 1000) and lim-8 navigation. Steps to converge: \
         the first step after which the error stays <= 0.10 m (median over the runs that \
         converged). Coverage: share of runs whose true position is inside the last step's \
         95% ellipse; the calibration table adds the same check on as many other held-out \
         frames as it was fitted on (their local optimum next to the truth, as a successful \
         search ends), a larger sample than the runs.",
        g.spec.calibration_frames,
        g.spec.localization_runs,
        g.spec.localization_steps,
        g.spec.navigation_runs,
        g.spec.navigation_steps,
        g.spec.navigation_hypotheses,
        localizations.first().map_or(0, |l| l.spec.steps),
    ));

    md.heading(3, "Calibration");
    let rows: Vec<Vec<String>> = g
        .calibrations
        .iter()
        .map(|c| {
            let k = &c.calibration;
            vec![
                c.world.clone(),
                k.samples.to_string(),
                format!("{:.2}", k.inflation),
                format!("{:.0}", k.effective_pixels(3 * 80 * 80)),
                opt(k.naive_coverage.map(|v| 100.0 * v), 0) + "%",
                opt(k.coverage.map(|v| 100.0 * v), 0) + "%",
                format!(
                    "{:.1}% of {}",
                    100.0 * c.validation_coverage,
                    c.validation_frames
                ),
                if c.reused { "reused" } else { "fitted" }.to_string(),
            ]
        })
        .collect();
    md.table(
        &[
            "world",
            "held-out frames",
            "inflation c",
            "effective pixels N/c",
            "naive 95% coverage",
            "calibrated coverage (fit frames)",
            "calibrated coverage (other held-out frames)",
            "file",
        ],
        &rows,
    );

    for (wi, cal) in g.calibrations.iter().enumerate() {
        let world = &cal.world;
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
        let nav_share = |errors: &[Vec<f64>]| {
            share(
                &errors
                    .iter()
                    .map(|e| e.last().is_some_and(|&d| d <= 0.25))
                    .collect::<Vec<_>>(),
            )
        };
        md.heading(3, &format!("{world}: thesis mode vs global mode"));
        let mut header: Vec<String> = vec!["measure".into(), "thesis mode (lim 8)".into()];
        header.extend(
            globals
                .iter()
                .map(|l| format!("global K = {}", l.hypotheses)),
        );
        header.push("target (issue 7)".into());
        header.push(format!("met (K = {})", main.map_or(0, |m| m.hypotheses)));
        let sums: Vec<_> = globals.iter().map(|l| l.summary()).collect();
        let ms = main.map(|m| m.summary());
        let mut rows: Vec<Vec<String>> = Vec::new();
        let mut row =
            |name: &str, thesis: String, vals: Vec<String>, target: &str, met: Option<bool>| {
                let mut v = vec![name.to_string(), thesis];
                v.extend(vals);
                v.push(target.to_string());
                v.push(met.map_or("-".into(), yes_no));
                rows.push(v);
            };
        row(
            "localization within 0.10 m",
            opt(thesis_sum.map(|s| 100.0 * s.within_0_10), 0) + "%",
            sums.iter().map(|s| pct(s.within_0_10)).collect(),
            ">= 99%",
            ms.map(|s| s.within_0_10 >= 0.99),
        );
        row(
            "localization within 0.25 m",
            opt(thesis_sum.map(|s| 100.0 * s.within_0_25), 0) + "%",
            sums.iter().map(|s| pct(s.within_0_25)).collect(),
            "-",
            None,
        );
        row(
            "median final error (m)",
            opt(thesis_sum.map(|s| s.median), 4),
            sums.iter().map(|s| format!("{:.4}", s.median)).collect(),
            "<= 0.02",
            ms.map(|s| s.median <= 0.02),
        );
        row(
            "converged within the run (<= 0.10 m to the end)",
            opt(thesis_sum.map(|s| 100.0 * s.converged), 0) + "%",
            sums.iter().map(|s| pct(s.converged)).collect(),
            ">= 99% in <= 20 steps",
            ms.map(|s| s.converged >= 0.99 && g.spec.localization_steps <= 20),
        );
        row(
            "median steps to converge",
            opt(thesis_sum.and_then(|s| s.median_steps), 0),
            sums.iter().map(|s| opt(s.median_steps, 0)).collect(),
            "(see the row above)",
            None,
        );
        row(
            "calibration coverage (95% ellipse, last step)",
            "- (no covariance)".into(),
            sums.iter().map(|s| pct(s.coverage)).collect(),
            "90% - 97%",
            ms.map(|s| (0.90..=0.97).contains(&s.coverage)),
        );
        row(
            "ms per hypothesis-step, one core (steady state)",
            "-".into(),
            globals
                .iter()
                .map(|l| opt(l.one_core.map(|c| c.ms_per_hypothesis_step), 3))
                .collect(),
            "<= 2",
            main.and_then(|m| m.one_core)
                .map(|c| c.ms_per_hypothesis_step <= 2.0),
        );
        let mut nav_vals = vec!["-".to_string(); globals.len()];
        if let (Some(n), Some(i)) = (
            nav,
            globals
                .iter()
                .position(|l| l.hypotheses == g.spec.navigation_hypotheses),
        ) {
            nav_vals[i] = pct(nav_share(&n.errors));
        }
        row(
            "navigation within 0.25 m",
            thesis_nav.map_or("-".into(), |n| pct(nav_share(&n.errors))),
            nav_vals,
            ">= 95%",
            nav.map(|n| nav_share(&n.errors) >= 0.95),
        );
        let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
        md.table(&header_refs, &rows);
        if let Some(n) = nav {
            let s = finals(&n.errors);
            md.paragraph(&format!(
                "Global navigation, {world}: final distance to the goal mean {:.3} m (SD {:.3}), \
                 median {:.3} m, {} within 0.25 m, {} within 1 m ({} runs x {} steps, {:.0} s wall, \
                 {} s CPU).",
                s.mean,
                s.sd,
                s.median,
                pct(s.within_0_25),
                pct(s.within_1),
                n.spec.runs,
                n.spec.steps,
                n.seconds,
                opt(n.cpu_seconds, 0)
            ));
        }
        if let Some(m) = main {
            let s = m.summary();
            let met: Vec<&str> = [
                ("localization >= 99% within 0.10 m", s.within_0_10 >= 0.99),
                ("median <= 0.02 m", s.median <= 0.02),
                (
                    "converged in <= 20 steps",
                    s.converged >= 0.99 && g.spec.localization_steps <= 20,
                ),
                (
                    "<= 2 ms per hypothesis-step on one core",
                    m.one_core.is_some_and(|c| c.ms_per_hypothesis_step <= 2.0),
                ),
                (
                    "navigation >= 95% within 0.25 m",
                    nav.is_some_and(|n| nav_share(&n.errors) >= 0.95),
                ),
                ("coverage 90-97%", (0.90..=0.97).contains(&s.coverage)),
            ]
            .iter()
            .map(|(name, ok)| if *ok { *name } else { "" })
            .filter(|n| !n.is_empty())
            .collect();
            let total = 6;
            md.paragraph(&format!(
                "Targets met in {world} (K = {}): {} of {total}{}{}.",
                m.hypotheses,
                met.len(),
                if met.is_empty() { "" } else { ": " },
                met.join(", ")
            ));
        }
        md.heading(4, "Inference or decoder");
        md.paragraph(&format!(
            "The floor of a run is the local optimum of the free energy next to the truth (LM \
             from the true pose, {} steps): the answer of an exact minimiser that finds the right \
             basin, so its distance to the truth is the decoder's own bias there. A run is *at \
             the floor* when its answer is within {} m of it; an *inference miss* when the floor \
             fits the frame better but the search ended elsewhere; a *decoder ambiguity* when \
             the answer fits better than the floor although it is elsewhere. Per-run values: \
             `global_localization_{world}_k<K>_floor.csv`.",
            super::bias_floor::FLOOR_STEPS,
            super::bias_floor::SAME_BASIN_M
        ));
        let rows: Vec<Vec<String>> = globals
            .iter()
            .map(|l| {
                let f = summarize_floor(&l.floor);
                let s = l.summary();
                vec![
                    l.hypotheses.to_string(),
                    format!("{:.4}", f.floor_median_m),
                    pct(f.floor_within_0_10),
                    pct(f.floor_within_0_25),
                    format!("{:.4}", s.median),
                    pct(s.within_0_10),
                    pct(f.at_floor),
                    pct(f.inference_miss),
                    pct(f.decoder_ambiguity),
                ]
            })
            .collect();
        md.table(
            &[
                "K",
                "floor median error (m)",
                "floor within 0.10 m",
                "floor within 0.25 m",
                "found median error (m)",
                "found within 0.10 m",
                "at the floor",
                "inference misses",
                "decoder ambiguities",
            ],
            &rows,
        );
        md.heading(4, "Cost per step");
        md.paragraph(&format!(
            "Jacobian of the LM steps: {} (`--jacobian`). The runs go in parallel over the \
             worker threads (the decoder's kernels are rayon-parallel too): `wall x threads` \
             also counts time lost to other load on the machine; the process CPU time and the \
             one-core steady-state step (a 1-thread pool, `step_cost`, on the first run's frame) \
             are the fairer cost on a shared machine.",
            g.spec.jacobian.describe()
        ));
        let rows: Vec<Vec<String>> = globals
            .iter()
            .map(|l| {
                vec![
                    l.hypotheses.to_string(),
                    format!("{} x {}", l.truth.len(), l.steps),
                    format!("{:.1}", l.seconds),
                    l.threads.to_string(),
                    format!("{:.3}", l.wall_ms_per_hypothesis_step),
                    opt(l.cpu_ms_per_hypothesis_step, 3),
                    opt(l.one_core.map(|c| c.ms_per_step), 2),
                    opt(l.one_core.map(|c| c.ms_per_hypothesis_step), 3),
                    opt(l.one_core.and_then(|c| c.cpu_ms_per_hypothesis_step), 3),
                ]
            })
            .collect();
        md.table(
            &[
                "K",
                "runs x steps",
                "wall s",
                "threads",
                "wall x threads ms / hyp-step",
                "process CPU ms / hyp-step",
                "one core ms / step",
                "one core ms / hyp-step",
                "one core CPU ms / hyp-step",
            ],
            &rows,
        );
        if let Some((_, costs)) = g.costs.iter().find(|(w, _)| w == world) {
            md.paragraph(
                "One core per K (steady state: `step_cost` in a 1-thread pool on the first test \
                 frame, after one warm-up step). Rows: decoder rows actually evaluated per step \
                 (converged hypotheses cost none; resampled ones are new rows). Thread CPU is \
                 the fairer number on a shared machine.",
            );
            let rows: Vec<Vec<String>> = costs
                .iter()
                .map(|c| {
                    vec![
                        c.hypotheses.to_string(),
                        c.steps.to_string(),
                        format!("{:.2}", c.ms_per_step),
                        format!("{:.3}", c.ms_per_hypothesis_step),
                        opt(c.cpu_ms_per_hypothesis_step, 3),
                        format!("{:.1}", c.rows_per_step),
                    ]
                })
                .collect();
            md.table(
                &[
                    "K",
                    "steps timed",
                    "ms / step",
                    "ms / hyp-step",
                    "thread CPU ms / hyp-step",
                    "decoder rows / step",
                ],
                &rows,
            );
        }
        md.image(
            &format!("{world}: global vs thesis mode, error per step"),
            &format!("global_localization_{world}_error.png"),
        );
        md.image(
            &format!("{world}: final beliefs and 95% ellipses"),
            &format!("global_localization_{world}_ellipses.png"),
        );
        // Only a run with the navigation experiment drew its figure.
        if nav.is_some() {
            md.image(
                &format!("{world}: global navigation, distance to goal per step"),
                &format!("global_navigation_{world}_error.png"),
            );
        }
    }
}
