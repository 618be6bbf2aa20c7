//! `report.md`: every experiment's numbers next to the thesis'.
//!
//! The prose is in the templates `templates/*.md` (compiled into the
//! binary); this module turns the results into the numbers and table rows
//! they show, formatted in Rust so that every figure keeps its exact digits.

mod active_section;
mod context_section;
mod formatting;
mod global_section;
mod rooms_section;
mod template;

use aifnav_train::profile::Profile;
use anyhow::Result;
use serde::Serialize;

use super::context_switch::ContextSwitchResult;
use super::global::GlobalResult;
use super::localization::LocalizationResult;
use super::navigation::NavigationResult;
use super::stats::Summary;
use super::stopwatch::Stopwatch;
use crate::bank_training::TrainedModel;
pub use active_section::render_active;
pub use context_section::render_context;
use formatting::{cell, opt, pct};
use global_section::GlobalSection;
pub use rooms_section::render_rooms;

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

/// The thesis' figures (docs/thesis.md, 'Thesis figures'): mean (SD) after 100 steps.
fn thesis_localization(lim: f64) -> &'static str {
    if lim <= 4.0 { "2.1 (3.4)" } else { "3.7 (4.6)" }
}

/// The same for navigation.
fn thesis_navigation(lim: f64) -> &'static str {
    if lim <= 4.0 { "2.9 (3.3)" } else { "3.9 (4.3)" }
}

/// The final-error columns of the localization and navigation tables.
#[derive(Serialize)]
struct FinalErrors {
    mean: String,
    sd: String,
    median: String,
    within_0_25: String,
    within_1: String,
}

impl FinalErrors {
    /// The columns of the runs' last errors.
    fn of(errors: &[Vec<f64>]) -> Self {
        let s = Summary::of_last(errors);
        Self {
            mean: format!("{:.2}", s.mean),
            sd: format!("{:.2}", s.sd),
            median: format!("{:.2}", s.median),
            within_0_25: pct(s.within_0_25),
            within_1: pct(s.within_1),
        }
    }
}

/// A row of the `Models` table (`models.md`).
#[derive(Serialize)]
struct ModelRow {
    name: String,
    train_samples: usize,
    val_samples: usize,
    epochs: usize,
    train_loss: String,
    /// The classifier's validation accuracy; `None` for a decoder.
    val_accuracy: Option<String>,
    val_mse: String,
    seconds: String,
}

/// One row per trained (or reused) model.
fn model_rows(trained: &[TrainedModel]) -> Vec<ModelRow> {
    trained
        .iter()
        .map(|t| {
            let s = &t.summary;
            ModelRow {
                name: cell(&t.name),
                train_samples: s.train_samples,
                val_samples: s.val_samples,
                epochs: s.epochs,
                train_loss: format!("{:.4}", s.final_train_loss),
                val_accuracy: s.val_accuracy.map(pct),
                val_mse: format!("{:.4}", s.final_val_loss),
                seconds: format!("{:.0}", s.seconds),
            }
        })
        .collect()
}

/// A row of the `Wall time` table (`timings.md`).
#[derive(Serialize)]
struct TimingRow {
    part: String,
    seconds: String,
    cpu_seconds: String,
}

/// One row per timed part.
fn timing_rows(timings: &[Timing]) -> Vec<TimingRow> {
    timings
        .iter()
        .map(|t| TimingRow {
            part: cell(&t.part),
            seconds: format!("{:.1}", t.seconds),
            cpu_seconds: opt(t.cpu_seconds, 1),
        })
        .collect()
}

/// A row of section 1.
#[derive(Serialize)]
struct PredictionRow {
    world: String,
    position: String,
    mse: String,
}

/// A row of section 2.
#[derive(Serialize)]
struct LocalizationRow {
    world: String,
    observation: &'static str,
    lim: String,
    runs: usize,
    steps: usize,
    #[serde(rename = "final")]
    final_errors: FinalErrors,
    thesis: &'static str,
    seconds: String,
}

/// A row of section 3.
#[derive(Serialize)]
struct NavigationRow {
    world: String,
    lim: String,
    runs: usize,
    steps: usize,
    #[serde(rename = "final")]
    final_errors: FinalErrors,
    thesis: &'static str,
    seconds: String,
}

/// Section 4.
#[derive(Serialize)]
struct ClassificationSection {
    frames: usize,
    accuracy: String,
    frames_per_world: usize,
    per_world: Vec<WorldAccuracy>,
}

/// A world's row of section 4.
#[derive(Serialize)]
struct WorldAccuracy {
    world: String,
    accuracy: String,
}

/// Section 5.
#[derive(Serialize)]
struct SwitchSection {
    x: String,
    y: String,
    turn_step: usize,
    steps: usize,
    memory: usize,
    /// The step after which the active decoder switched, if it did.
    switch_step: Option<usize>,
    /// `switch_step` counted from the turn (negative: before it).
    steps_after_turn: Option<i64>,
    /// `n/2 + 1`: the new labels a switch needs.
    labels_to_switch: usize,
}

/// What `report.md` (`templates/report.md`) is rendered from.
#[derive(Serialize)]
struct ReportContext {
    profile: String,
    seed: u64,
    reused_models: bool,
    models: Vec<ModelRow>,
    predictions: Vec<PredictionRow>,
    localizations: Vec<LocalizationRow>,
    /// Stems of the lim-8 localization figures.
    localization_figures: Vec<String>,
    navigations: Vec<NavigationRow>,
    /// Stems of the lim-8 navigation figures.
    navigation_figures: Vec<String>,
    classification: ClassificationSection,
    switch: SwitchSection,
    global_mode: Option<GlobalSection>,
    timings: Vec<TimingRow>,
}

/// What the `--only global` `report.md` (`templates/global_report.md`) is
/// rendered from.
#[derive(Serialize)]
struct GlobalReportContext {
    profile: String,
    seed: u64,
    models_dir: String,
    models: Vec<ModelRow>,
    global_mode: GlobalSection,
    timings: Vec<TimingRow>,
}

/// The markdown of the `--only global` `report.md` (an error only when a
/// template does not fit its context: a bug).
pub fn render_global(r: &GlobalReport) -> Result<String> {
    template::render(
        "global_report.md",
        &GlobalReportContext {
            profile: r.profile.to_string(),
            seed: r.seed,
            models_dir: r.models_dir.clone(),
            models: model_rows(&r.trained),
            global_mode: GlobalSection::new(&r.localizations, &r.navigations, &r.global),
            timings: timing_rows(&r.timings),
        },
    )
}

/// The markdown of `report.md` (an error only when a template does not fit
/// its context: a bug).
pub fn render(r: &Report) -> Result<String> {
    let c = &r.classification;
    let s = &r.switch;
    let context = ReportContext {
        profile: r.profile.to_string(),
        seed: r.seed,
        reused_models: r.reused_models,
        models: model_rows(&r.trained),
        predictions: r
            .predictions
            .iter()
            .map(|p| PredictionRow {
                world: cell(&p.world),
                position: format!("({:.2}, {:.2})", p.position[0], p.position[1]),
                mse: format!("{:.4}", p.mse),
            })
            .collect(),
        localizations: r
            .localizations
            .iter()
            .map(|l| LocalizationRow {
                world: cell(&l.world),
                observation: l.spec.source.name(),
                lim: format!("{}", l.spec.lim),
                runs: l.spec.runs,
                steps: l.spec.steps,
                final_errors: FinalErrors::of(&l.errors),
                thesis: thesis_localization(l.spec.lim),
                seconds: format!("{:.1}", l.seconds),
            })
            .collect(),
        localization_figures: r
            .localizations
            .iter()
            .filter(|l| l.spec.lim == 8.0)
            .map(|l| format!("localization_{}_{}", l.world, l.spec.source.name()))
            .collect(),
        navigations: r
            .navigations
            .iter()
            .map(|n| NavigationRow {
                world: cell(&n.world),
                lim: format!("{}", n.spec.lim),
                runs: n.spec.runs,
                steps: n.spec.steps,
                final_errors: FinalErrors::of(&n.errors),
                thesis: thesis_navigation(n.spec.lim),
                seconds: format!("{:.1}", n.seconds),
            })
            .collect(),
        navigation_figures: r
            .navigations
            .iter()
            .filter(|n| n.spec.lim == 8.0)
            .map(|n| format!("navigation_{}", n.world))
            .collect(),
        classification: ClassificationSection {
            frames: c.frames,
            accuracy: pct(c.accuracy),
            frames_per_world: c.frames / c.per_world.len().max(1),
            per_world: c
                .per_world
                .iter()
                .map(|(w, a)| WorldAccuracy {
                    world: cell(w),
                    accuracy: pct(*a),
                })
                .collect(),
        },
        switch: SwitchSection {
            x: format!("{:.1}", s.spec.position[0]),
            y: format!("{:.1}", s.spec.position[1]),
            turn_step: s.spec.turn_step,
            steps: s.spec.steps,
            memory: s.spec.config.memory,
            switch_step: s.switch_step,
            steps_after_turn: s.switch_step.map(|k| k as i64 - s.spec.turn_step as i64),
            labels_to_switch: s.spec.config.memory / 2 + 1,
        },
        global_mode: r
            .global
            .as_ref()
            .map(|g| GlobalSection::new(&r.localizations, &r.navigations, g)),
        timings: timing_rows(&r.timings),
    };
    template::render("report.md", &context)
}
