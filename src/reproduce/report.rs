//! `report.md`: every experiment's numbers next to the thesis'.

use std::time::Instant;

use aifnav_agent::profile::Profile;

use super::context_switch::ContextSwitchResult;
use super::localization::LocalizationResult;
use super::navigation::NavigationResult;
use super::stats::Summary;
use crate::report::markdown::Markdown;
use crate::training::TrainedModel;

/// Wall time of one part of the reproduction.
#[derive(Debug, Clone)]
pub struct Timing {
    /// Part name.
    pub part: String,
    /// Seconds.
    pub seconds: f64,
}

impl Timing {
    /// The time since `start`.
    pub fn new(part: &str, start: Instant) -> Self {
        Self {
            part: part.to_string(),
            seconds: start.elapsed().as_secs_f64(),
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

    md.heading(2, "Models");
    let rows: Vec<Vec<String>> = r
        .trained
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

    md.heading(2, "Wall time");
    let rows: Vec<Vec<String>> = r
        .timings
        .iter()
        .map(|t| vec![t.part.clone(), format!("{:.1}", t.seconds)])
        .collect();
    md.table(&["part", "s"], &rows);
    md.as_str().to_string()
}
