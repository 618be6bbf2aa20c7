//! `aifnav reproduce --only global --models DIR`: the global-mode section
//! ([`super::global`]) alone, on a given model bank (e.g. a longer-trained
//! decoder), next to the thesis mode's lim-8 localization and navigation on
//! the same decoders and seeds as the full reproduction. The bank may hold
//! any subset of the built-in worlds' decoders, with or without a
//! classifier: the experiments use one world's decoder at a time. With
//! [`GlobalOnlyConfig::localization_only`] only the calibration and the
//! global localization run.

use std::path::PathBuf;

use aifnav_agent::AgentModels;
use aifnav_env::World;
use aifnav_nn::model_bank::ModelBank;
use aifnav_train::profile::Profile;
use anyhow::{Context, Result, bail};

use aifnav_nn::jacobian_pass::JacobianPrecision;

use super::ExperimentSizes;
use super::global::{self, GlobalSpec};
use super::localization::ObservationSource;
use super::pipeline::{LIMS, thesis_localization, thesis_navigation, trained_lines};
use super::report::{self, GlobalReport, Timing};
use super::stopwatch::Stopwatch;

/// What `--only global` needs.
#[derive(Debug, Clone)]
pub struct GlobalOnlyConfig {
    /// Profile of the experiment sizes ([`GlobalSpec::new`]).
    pub profile: Profile,
    /// Run counts of the thesis-mode comparison and the global experiments.
    pub sizes: ExperimentSizes,
    /// The model bank directory (read; the calibration is written beside
    /// the decoders).
    pub models: PathBuf,
    /// Output directory (CSVs, figures, report.md).
    pub out: PathBuf,
    /// Seed of every experiment.
    pub seed: u64,
    /// Worlds of the experiments (each needs a decoder in the bank).
    pub experiment_worlds: Vec<String>,
    /// The `K`s of the localization experiment instead of the profile's.
    pub hypotheses: Option<Vec<usize>>,
    /// The `K`s of the one-core cost table instead of the localization's.
    pub cost_hypotheses: Option<Vec<usize>>,
    /// Only the calibration and the global localization: no thesis-mode
    /// comparison, no navigation (the cheap way to evaluate a new decoder).
    pub localization_only: bool,
    /// How the decoders compute the global mode's Jacobian.
    pub jacobian: JacobianPrecision,
    /// Global localization runs per `K` instead of the profile's (100): a
    /// tighter estimate of success and coverage (the thesis-mode comparison
    /// keeps its count).
    pub global_runs: Option<usize>,
}

/// The worlds of the bank's decoders (index = class) and the experiment
/// worlds' classes; an error naming what the bank holds when a requested
/// world has no decoder.
pub fn bank_worlds(
    bank: &ModelBank,
    models: &std::path::Path,
    requested: &[String],
) -> Result<(Vec<World>, Vec<usize>)> {
    let decoders = bank.decoders()?;
    if decoders.is_empty() {
        bail!("the model bank in {} has no decoders", models.display());
    }
    let names: Vec<String> = decoders
        .iter()
        .map(|d| d.meta.worlds[0].name.clone())
        .collect();
    let worlds = names
        .iter()
        .map(|n| {
            World::builtin(n).with_context(|| {
                format!(
                    "decoder of `{n}` in {}: only built-in worlds are supported",
                    models.display()
                )
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let classes = requested
        .iter()
        .map(|w| {
            names.iter().position(|n| n == w).with_context(|| {
                format!(
                    "the model bank in {} has no decoder for `{w}` (it has: {})",
                    models.display(),
                    names.join(", ")
                )
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((worlds, classes))
}

/// Runs the global section on `cfg.models` and writes its report.
pub fn run(cfg: &GlobalOnlyConfig) -> Result<GlobalReport> {
    let t_all = Stopwatch::start();
    std::fs::create_dir_all(&cfg.out).with_context(|| cfg.out.display().to_string())?;
    let t = Stopwatch::start();
    let bank = ModelBank::load(&cfg.models)
        .with_context(|| format!("loading the model bank in {}", cfg.models.display()))?;
    let (worlds, classes) = bank_worlds(&bank, &cfg.models, &cfg.experiment_worlds)?;
    let area = bank.area()?;
    let decoders = bank.generative_models()?;
    let mut timings = vec![Timing::new("models (loaded)", &t)];

    // The thesis mode at lim 8 on the same decoders, for the comparison.
    let t = Stopwatch::start();
    let lim8 = (LIMS.len() - 1, LIMS[LIMS.len() - 1]);
    let mut localizations = Vec::new();
    let mut navigations = Vec::new();
    for &c in classes.iter().filter(|_| !cfg.localization_only) {
        localizations.push(thesis_localization(
            &cfg.out,
            &worlds[c],
            decoders[c].as_ref(),
            &cfg.sizes,
            ObservationSource::Camera,
            lim8,
            cfg.seed,
        )?);
        navigations.push(thesis_navigation(
            &cfg.out,
            &worlds[c],
            &AgentModels::single(decoders[c].clone(), area),
            &cfg.sizes,
            lim8,
            cfg.seed,
        )?);
    }
    timings.push(Timing::new("thesis mode, lim 8", &t));

    let t = Stopwatch::start();
    let mut spec = GlobalSpec::new(cfg.profile, &cfg.sizes);
    if let Some(ks) = &cfg.hypotheses {
        if ks.is_empty() || ks.contains(&0) {
            bail!("--hypotheses needs K >= 1, got {ks:?}");
        }
        spec.hypotheses = ks.clone();
        spec.cost_hypotheses = ks.clone();
    }
    if let Some(ks) = &cfg.cost_hypotheses {
        if ks.contains(&0) {
            bail!("--cost-hypotheses needs K >= 1, got {ks:?}");
        }
        spec.cost_hypotheses = ks.clone();
    }
    if cfg.localization_only {
        spec.navigation_runs = 0;
    }
    spec.jacobian = cfg.jacobian;
    if let Some(r) = cfg.global_runs {
        if r == 0 {
            bail!("--global-runs needs at least 1 run");
        }
        spec.localization_runs = r;
    }
    let chosen: Vec<(&World, usize)> = classes.iter().map(|&c| (&worlds[c], c)).collect();
    let thesis: Vec<(&str, &[Vec<f64>])> = localizations
        .iter()
        .map(|l| (l.world.as_str(), l.errors.as_slice()))
        .collect();
    let g = global::run(
        &cfg.out,
        &cfg.models,
        &bank,
        &chosen,
        area,
        &spec,
        cfg.seed,
        &thesis,
    )?;
    timings.push(Timing::new("global mode", &t));
    timings.push(Timing::new("total", &t_all));
    let report = GlobalReport {
        profile: cfg.profile,
        seed: cfg.seed,
        models_dir: cfg.models.display().to_string(),
        trained: trained_lines(&bank, &[]),
        localizations,
        navigations,
        global: g,
        timings,
    };
    let path = cfg.out.join("report.md");
    std::fs::write(&path, report::render_global(&report)?)
        .with_context(|| path.display().to_string())?;
    eprintln!("wrote {}", path.display());
    Ok(report)
}
