//! `aifnav reproduce`: models (trained, or reused when their metadata
//! matches), then every experiment of the thesis' Results section, the
//! CSVs, figures and `report.md`.

use std::path::{Path, PathBuf};

use aifnav_agent::{AgentConfig, AgentModels, FreeEnergyParams, GenerativeModel};
use aifnav_env::{EnvBuilder, Frame, Pose, RenderQuality, ResetOptions, World};
use aifnav_nn::model_bank::ModelBank;
use aifnav_train::dataset::{EnvSource, sample};
use aifnav_train::profile::{Profile, ProfileSpecs};
use aifnav_train::training::classifier_eval;
use anyhow::{Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::context_switch::{self, ContextSwitchSpec};
use super::localization::{self, LocalizationSpec, ObservationSource};
use super::navigation::{self, NavigationSpec};
use super::report::{self, ClassificationResult, PredictionResult, Report, Timing};
use super::sampling::free_position;
use super::stopwatch::Stopwatch;
use super::{ExperimentSizes, output};
use crate::bank_training::{TrainRequest, TrainedModel, train_or_reuse};
use crate::report::plots;

/// Everything `aifnav reproduce` needs to know.
#[derive(Debug, Clone)]
pub struct ReproduceConfig {
    /// Training profile.
    pub profile: Profile,
    /// Experiment sizes (the thesis' counts, or tiny ones for tests).
    pub sizes: ExperimentSizes,
    /// Output directory (models, CSVs, figures, report).
    pub out: PathBuf,
    /// Seed of training and of every experiment.
    pub seed: u64,
    /// Worlds the localization and navigation experiments run in.
    pub experiment_worlds: Vec<String>,
    /// Dataset cache directory.
    pub cache: Option<PathBuf>,
    /// Show progress bars.
    pub progress: bool,
    /// Decoder epochs override (e.g. for tests).
    pub decoder_epochs: Option<usize>,
    /// How the decoders compute the global mode's Jacobian.
    pub jacobian: aifnav_nn::jacobian_pass::JacobianPrecision,
}

/// The thesis' lims (half-widths of the start area, metres).
pub(super) const LIMS: [f64; 2] = [4.0, 8.0];

/// Runs the whole reproduction and returns the report it wrote.
pub fn run(cfg: &ReproduceConfig) -> Result<Report> {
    let t_all = Stopwatch::start();
    std::fs::create_dir_all(&cfg.out).with_context(|| cfg.out.display().to_string())?;
    let worlds = vec![World::builtin("squares")?, World::builtin("circles")?];
    let mut timings = Vec::new();

    // Models.
    let t = Stopwatch::start();
    let mut spec = cfg.profile.spec();
    if let Some(e) = cfg.decoder_epochs {
        spec = spec.with_decoder_epochs(e);
    }
    let models_dir = cfg.out.join("models");
    let req = TrainRequest {
        worlds: worlds.clone(),
        profile: cfg.profile,
        spec,
        seed: cfg.seed,
        out: models_dir.clone(),
        cache: cfg.cache.clone(),
        quality: RenderQuality::Default,
        decoders: true,
        classifier: true,
        progress: cfg.progress,
        resume: false,
        init_from: None,
    };
    let (bank, trained) = train_or_reuse(&req)?;
    let reused = trained.is_empty();
    timings.push(Timing::new(
        if reused {
            "models (reused)"
        } else {
            "training"
        },
        &t,
    ));
    let models = AgentModels::from_bank(&bank)?;

    // 1. Sensory predictions (fig. 5).
    let t = Stopwatch::start();
    let predictions = sensory_predictions(&cfg.out, &worlds, &models, cfg.seed)?;
    timings.push(Timing::new("sensory predictions", &t));

    // 4. Classification on fresh held-out frames.
    let t = Stopwatch::start();
    let classification = classification(&bank, &worlds, cfg)?;
    timings.push(Timing::new("classification", &t));

    // 2. Localization.
    let t = Stopwatch::start();
    let mut localizations = Vec::new();
    for name in &cfg.experiment_worlds {
        let (world, decoder) = world_and_decoder(&worlds, &models, name)?;
        for source in [ObservationSource::Camera, ObservationSource::Synthetic] {
            let mut pair = Vec::new();
            for (i, lim) in LIMS.into_iter().enumerate() {
                pair.push(thesis_localization(
                    &cfg.out,
                    world,
                    decoder.as_ref(),
                    &cfg.sizes,
                    source,
                    (i, lim),
                    cfg.seed,
                )?);
            }
            let stem = format!("localization_{}_{}", world.name(), source.name());
            output::error_per_step(
                &cfg.out,
                &stem,
                &format!("localization, {} ({})", world.name(), source.name()),
                &[("lim = 4", &pair[0].errors), ("lim = 8", &pair[1].errors)],
            )?;
            localizations.extend(pair);
        }
    }
    timings.push(Timing::new("localization", &t));

    // 3. Navigation.
    let t = Stopwatch::start();
    let mut navigations = Vec::new();
    for name in &cfg.experiment_worlds {
        let (world, decoder) = world_and_decoder(&worlds, &models, name)?;
        let single = AgentModels::single(decoder.clone(), models.area);
        let mut pair = Vec::new();
        for (i, lim) in LIMS.into_iter().enumerate() {
            pair.push(thesis_navigation(
                &cfg.out,
                world,
                &single,
                &cfg.sizes,
                (i, lim),
                cfg.seed,
            )?);
        }
        output::error_per_step(
            &cfg.out,
            &format!("navigation_{}", world.name()),
            &format!("navigation, {}", world.name()),
            &[("lim = 4", &pair[0].errors), ("lim = 8", &pair[1].errors)],
        )?;
        navigations.extend(pair);
    }
    timings.push(Timing::new("navigation", &t));

    // 5. Context switch (fig. 14).
    let t = Stopwatch::start();
    let two_walls = World::builtin("two_walls")?;
    let switch = context_switch::run(
        &two_walls,
        &models,
        &ContextSwitchSpec {
            steps: cfg.sizes.switch_steps.0,
            turn_step: cfg.sizes.switch_steps.1,
            position: [0.0, 0.0],
            config: AgentConfig::thesis(),
        },
    )?;
    output::context_switch(&cfg.out, &switch, &["env 0 (squares)", "env 1 (circles)"])?;
    timings.push(Timing::new("context switch", &t));

    // 6. Beyond the thesis: the global mode at lim = 8.
    let t = Stopwatch::start();
    let global = run_global(cfg, &bank, &models_dir, &worlds, &models, &localizations)?;
    timings.push(Timing::new("global mode", &t));

    timings.push(Timing::new("total", &t_all));
    let report = Report {
        profile: cfg.profile,
        seed: cfg.seed,
        reused_models: reused,
        trained: trained_lines(&bank, &trained),
        predictions,
        classification,
        localizations,
        navigations,
        switch,
        global: Some(global),
        timings,
    };
    let path = cfg.out.join("report.md");
    std::fs::write(&path, report::render(&report)?).with_context(|| path.display().to_string())?;
    eprintln!("wrote {}", path.display());
    Ok(report)
}

/// Section 6: the global-mode experiments ([`super::global`]) in the
/// experiment worlds, next to the thesis mode's lim-8 camera localization.
fn run_global(
    cfg: &ReproduceConfig,
    bank: &ModelBank,
    models_dir: &Path,
    worlds: &[World],
    models: &AgentModels,
    localizations: &[localization::LocalizationResult],
) -> Result<super::global::GlobalResult> {
    let mut spec = super::global::GlobalSpec::new(cfg.profile, &cfg.sizes);
    spec.jacobian = cfg.jacobian;
    let mut chosen = Vec::new();
    for name in &cfg.experiment_worlds {
        let class = worlds
            .iter()
            .position(|w| w.name() == name)
            .with_context(|| format!("experiments run in squares or circles, not `{name}`"))?;
        chosen.push((&worlds[class], class));
    }
    let thesis: Vec<(&str, &[Vec<f64>])> = localizations
        .iter()
        .filter(|l| l.spec.lim == 8.0 && l.spec.source == ObservationSource::Camera)
        .map(|l| (l.world.as_str(), l.errors.as_slice()))
        .collect();
    super::global::run(
        &cfg.out,
        models_dir,
        bank,
        &chosen,
        models.area,
        &spec,
        cfg.seed,
        &thesis,
    )
}

/// One thesis-mode localization experiment (lim number `i` of [`LIMS`],
/// its seed offset) with its CSV and figures in `out`.
pub(super) fn thesis_localization(
    out: &Path,
    world: &World,
    decoder: &dyn GenerativeModel,
    sizes: &ExperimentSizes,
    source: ObservationSource,
    (i, lim): (usize, f64),
    seed: u64,
) -> Result<localization::LocalizationResult> {
    let spec = LocalizationSpec {
        lim,
        runs: sizes.localization_runs,
        steps: sizes.localization_steps,
        source,
        // The thesis' localization runs used Sigma_o = 1000.
        params: FreeEnergyParams {
            sigma_o: 1000.0,
            ..FreeEnergyParams::default()
        },
        seed: seed.wrapping_add(100 + i as u64),
    };
    let r = localization::run(world, decoder, &spec)?;
    let stem = format!("localization_{}_{}_lim{lim}", world.name(), source.name());
    let title = format!(
        "localization, {} ({}), lim = {lim}",
        world.name(),
        source.name()
    );
    output::localization(out, &stem, &title, world.area(), &r)?;
    eprintln!("{title}: {:.1} s", r.seconds);
    Ok(r)
}

/// One thesis-mode navigation experiment (lim number `i` of [`LIMS`]) with
/// its CSV and figures in `out`.
pub(super) fn thesis_navigation(
    out: &Path,
    world: &World,
    models: &AgentModels,
    sizes: &ExperimentSizes,
    (i, lim): (usize, f64),
    seed: u64,
) -> Result<navigation::NavigationResult> {
    let spec = NavigationSpec {
        lim,
        runs: sizes.navigation_runs,
        steps: sizes.navigation_steps,
        config: AgentConfig::thesis(),
        seed: seed.wrapping_add(200 + i as u64),
    };
    let r = navigation::run(world, models, &spec)?;
    let stem = format!("navigation_{}_lim{lim}", world.name());
    let title = format!("navigation, {}, lim = {lim}", world.name());
    output::navigation(out, &stem, &title, world.area(), &r)?;
    eprintln!("{title}: {:.1} s", r.seconds);
    Ok(r)
}

fn world_and_decoder<'a>(
    worlds: &'a [World],
    models: &AgentModels,
    name: &str,
) -> Result<(&'a World, std::sync::Arc<dyn GenerativeModel>)> {
    let class = worlds
        .iter()
        .position(|w| w.name() == name)
        .with_context(|| format!("experiments run in squares or circles, not `{name}`"))?;
    Ok((&worlds[class], models.decoders[class].clone()))
}

pub(super) fn trained_lines(bank: &ModelBank, trained: &[TrainedModel]) -> Vec<TrainedModel> {
    if !trained.is_empty() {
        return trained.to_vec();
    }
    // Reused: read the summaries from the checkpoints.
    let mut out: Vec<TrainedModel> = bank
        .decoders()
        .map(|ds| {
            ds.iter()
                .map(|d| TrainedModel {
                    name: format!("decoder {}", d.meta.worlds[0].name),
                    decoder: Some((d.meta.worlds[0].name.clone(), d.meta.worlds[0].class)),
                    summary: d.meta.training.clone(),
                })
                .collect()
        })
        .unwrap_or_default();
    if let Some(c) = bank.classifier() {
        out.push(TrainedModel {
            name: "classifier".into(),
            decoder: None,
            summary: c.meta.training.clone(),
        });
    }
    out
}

/// Fig. 5: for each world two frames (top row) and the decoder's
/// predictions of their poses (bottom row).
fn sensory_predictions(
    dir: &Path,
    worlds: &[World],
    models: &AgentModels,
    seed: u64,
) -> Result<Vec<PredictionResult>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(300));
    let (mut top, mut bottom, mut out) = (Vec::new(), Vec::new(), Vec::new());
    for (class, world) in worlds.iter().enumerate() {
        let mut env = EnvBuilder::new(world.clone()).build()?;
        for _ in 0..2 {
            let p = free_position(env.scene(), f64::INFINITY, &mut rng)?;
            let options = ResetOptions {
                pose: Some(Pose::new(p[0], p[1], world.spec().start_yaw)),
                ..ResetOptions::default()
            };
            env.reset_in_place(None, options)?;
            let frame = env.frame().clone();
            let mu = world.area().normalize(p[0], p[1]);
            let pred = models.decoders[class]
                .predict(&aifnav_agent::free_energy::belief_tensor(&[mu])?)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            let pred = Frame::from_chw_f32(frame.width(), frame.height(), &pred)
                .context("prediction shape")?;
            let obs = frame.to_chw_f32();
            let mse = obs
                .iter()
                .zip(pred.to_chw_f32())
                .map(|(a, b)| ((a - b) as f64).powi(2))
                .sum::<f64>()
                / obs.len() as f64;
            out.push(PredictionResult {
                world: world.name().to_string(),
                position: p,
                mse,
            });
            top.push((frame.width(), frame.height(), frame.as_bytes().to_vec()));
            bottom.push((pred.width(), pred.height(), pred.into_vec()));
        }
    }
    plots::image_grid(&dir.join("fig5_predictions.png"), &[top, bottom], 3)?;
    Ok(out)
}

/// Classifier accuracy on frames never used in training (a different seed).
fn classification(
    bank: &ModelBank,
    worlds: &[World],
    cfg: &ReproduceConfig,
) -> Result<ClassificationResult> {
    let classifier = bank
        .classifier()
        .context("the model bank has no classifier")?;
    let mut sets = Vec::new();
    for (class, w) in worlds.iter().enumerate() {
        let src = EnvSource::new(w.clone(), Some(class), RenderQuality::Default)?;
        // A seed no training run uses: these frames are held out.
        let seed = cfg.seed ^ 0x005e_ed0f_7e57;
        sets.push(sample(&src, cfg.sizes.classification_frames, seed, None)?);
    }
    let (loss, accuracy) = classifier_eval(&classifier.model, &sets)?;
    let mut per_world = Vec::new();
    for s in &sets {
        let (_, acc) = classifier_eval(&classifier.model, std::slice::from_ref(s))?;
        per_world.push((s.world.clone(), acc));
    }
    Ok(ClassificationResult {
        frames: sets.iter().map(|s| s.len()).sum(),
        accuracy,
        loss,
        per_world,
    })
}
