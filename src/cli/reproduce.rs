//! `aifnav reproduce`: the thesis reproduction in one command.

use std::path::PathBuf;

use aifnav::agent::hypothesis_weights::HypothesisFilter;
use aifnav::env::World;
use aifnav::reproduce::ExperimentSizes;
use aifnav::reproduce::active_localization::{self, ActiveConfig};
use aifnav::reproduce::context_evidence::{self, ContextEvidenceConfig};
use aifnav::reproduce::global_only::{self, GlobalOnlyConfig};
use aifnav::reproduce::pipeline::{self, ReproduceConfig};
use aifnav::reproduce::rooms::{self, RoomsConfig};
use aifnav::reproduce::section_training::SectionTraining;
use aifnav_nn::jacobian_pass::JacobianPrecision;
use aifnav_train::profile::Profile;
use anyhow::Context;
use clap::Args;

use super::args::Toggle;

/// Train (or reuse) the models, run every experiment of the thesis'
/// Results section on rendered frames, and write CSVs, figures and
/// `report.md`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// `quick` (~24 min on a loaded 2-core machine: fewer training samples/epochs, the
    /// thesis' experiment counts), `thesis` (the thesis' training too;
    /// hours) or `tiny` (seconds; a smoke test, numbers meaningless).
    #[arg(long, default_value = "quick", value_parser = parse_profile)]
    profile: Profile,
    /// Output directory: models/, CSVs, PNG figures, report.md.
    #[arg(long, default_value = "runs/quick")]
    out: PathBuf,
    /// Seed of training and of every experiment.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worlds of the localization and navigation experiments (comma
    /// separated; default: squares for quick/tiny, squares,circles for
    /// thesis); with `--only active`: its one aliased world (default
    /// `aliased_wall`; `marked_wall`, or a world file of the kind).
    #[arg(long, value_delimiter = ',')]
    worlds: Option<Vec<String>>,
    /// Dataset cache directory (safetensors).
    #[arg(long, default_value = "data-cache")]
    cache: PathBuf,
    /// Do not read or write the dataset cache.
    #[arg(long)]
    no_cache: bool,
    /// Override the profile's decoder epochs.
    #[arg(long, value_parser = super::args::parse_count)]
    epochs: Option<usize>,
    /// Worker threads; default: all cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Hide the progress bars.
    #[arg(long)]
    quiet: bool,
    /// Run only one section: `global` (the global-mode section and the
    /// thesis mode's lim-8 comparison, on the models of `--models`, no
    /// training), `global-localization` (only its calibration and
    /// localization experiments), `rooms` (poses with a heading in the
    /// rooms: trains or reuses their own bank in `<out>/models`, its
    /// decoders by the `accurate` profile beyond `tiny`), or
    /// `context` (context by model evidence on the bank of `--models`, of
    /// two or more built-in worlds with a classifier: the switching
    /// benchmark, unknown worlds, the fig. 14 replica under both rules), or
    /// `active` (active localization and navigation in an aliased world,
    /// `aliased_wall` unless `--worlds` names another:
    /// expected free energy against random moves, a sweep and standing
    /// still; trains or reuses the world's bank in `<out>/models`, its
    /// decoder by the `accurate` profile beyond `tiny`, or uses `--models`).
    #[arg(long, value_parser = ["global", "global-localization", "rooms", "context", "active"])]
    only: Option<String>,
    /// With `--only context`: sequences of the switching benchmark (default
    /// 200; tiny profile 4) and visits per unknown world (default 30; tiny 2).
    #[arg(long, value_parser = super::args::parse_count)]
    sequences: Option<usize>,
    /// With `--only context`: worlds no decoder of the bank was trained on
    /// (built-in names or world files, comma separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "busy_room,sparse_room,examples/worlds/pastel.toml"
    )]
    unknown_worlds: Vec<String>,
    /// With `--only global`: the model bank directory (default
    /// `<out>/models`). Any subset of the built-in worlds' decoders, with or
    /// without a classifier.
    #[arg(long)]
    models: Option<PathBuf>,
    /// With `--only global`: the K's of the global localization experiment
    /// (comma separated) instead of the profile's (quick: 32; thesis:
    /// 16,32,64); with `--only rooms`: the K of its experiments (the first
    /// given; default 64).
    #[arg(long, value_delimiter = ',')]
    hypotheses: Option<Vec<usize>>,
    /// With `--only global*`: the K's of the one-core cost table (comma
    /// separated; default: those of the localization experiment).
    #[arg(long, value_delimiter = ',')]
    cost_hypotheses: Option<Vec<usize>>,
    /// The global mode's Jacobian: `auto` (on AMX tiles where the CPU has
    /// them: bf16 tangents, a bf16x3 image; else f32) or `f32`.
    #[arg(long, default_value = "auto", value_parser = super::args::parse_jacobian)]
    jacobian: JacobianPrecision,
    /// With `--only global*`: global localization runs per K instead of 100
    /// (a tighter estimate of success and ellipse coverage; the thesis-mode
    /// comparison keeps 100); with `--only rooms`: the localization and the
    /// navigation runs per room (default 100 and 50); with `--only active`:
    /// localization runs per strategy (default 100; navigation runs: half as
    /// many).
    #[arg(long)]
    global_runs: Option<usize>,
    /// With `--only active`: the expected-free-energy policy's search
    /// depth, 1 (one step, the default) to 3.
    #[arg(long, default_value_t = 1)]
    efe_horizon: usize,
    /// With `--only active`: the longest straight line, in repeats of a
    /// candidate move, the expected-free-energy policy looks along when
    /// every candidate ties (default 8, i.e. 4 m; at most 64).
    #[arg(long)]
    efe_reach: Option<usize>,
    /// With `--only active`: LM steps of the hypotheses on each frame
    /// (1 to 100; default the section's own).
    #[arg(long)]
    lm_steps_per_frame: Option<usize>,
    /// With `--only active`: the hypotheses' weights as a filter over
    /// steps (`yes`: the last weights and a motion model as the prior), of
    /// each frame alone (`no`), or the section's default (`auto`: yes).
    #[arg(long, value_enum, default_value_t = Toggle::Auto)]
    hypothesis_filter: Toggle,
}

fn parse_profile(s: &str) -> Result<Profile, String> {
    Profile::parse(s).map_err(|e| e.to_string())
}

/// Runs `aifnav reproduce`.
/// The settings a section beyond the thesis trains its bank with.
fn section_training(a: &ReproduceArgs) -> SectionTraining {
    SectionTraining {
        profile: a.profile,
        out: a.out.clone(),
        seed: a.seed,
        cache: (!a.no_cache).then(|| a.cache.clone()),
        progress: !a.quiet,
        decoder_epochs: a.epochs,
    }
}

pub fn run(a: ReproduceArgs) -> anyhow::Result<()> {
    let sizes = match a.profile {
        Profile::Tiny => ExperimentSizes::TINY,
        _ => ExperimentSizes::THESIS,
    };
    let worlds = a.worlds.clone().unwrap_or_else(|| match a.profile {
        Profile::Thesis => vec!["squares".into(), "circles".into()],
        _ => vec!["squares".into()],
    });
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = a.threads {
        pool = pool.num_threads(t.max(1));
    }
    let pool = pool.build().context("building the thread pool")?;
    if a.only.as_deref() == Some("rooms") {
        let cfg = RoomsConfig {
            training: section_training(&a),
            sizes,
            jacobian: a.jacobian,
            hypotheses: a.hypotheses.as_ref().and_then(|k| k.first().copied()),
            runs: a.global_runs,
            models: a.models.clone(),
        };
        pool.install(|| rooms::run(&cfg))?;
        println!("report: {}", a.out.join("report.md").display());
        return Ok(());
    }
    if a.only.as_deref() == Some("active") {
        let world = match a.worlds.as_deref() {
            None => World::builtin("aliased_wall")?,
            Some([one]) => World::builtin_or_file(one)?,
            Some(more) => anyhow::bail!(
                "--only active runs in one aliased world at a time; --worlds names {}",
                more.len()
            ),
        };
        let cfg = ActiveConfig {
            training: section_training(&a),
            world,
            models: a.models.clone(),
            runs: a.global_runs,
            horizon: a.efe_horizon,
            reach: a.efe_reach,
            lm_steps_per_frame: a.lm_steps_per_frame,
            hypothesis_filter: match a.hypothesis_filter {
                Toggle::Auto => None,
                Toggle::Yes => Some(Some(HypothesisFilter::default())),
                Toggle::No => Some(None),
            },
        };
        pool.install(|| active_localization::run(&cfg))?;
        println!("report: {}", a.out.join("report.md").display());
        return Ok(());
    }
    if a.only.as_deref() == Some("context") {
        let tiny = a.profile == Profile::Tiny;
        let cfg = ContextEvidenceConfig {
            models: a.models.clone().unwrap_or_else(|| a.out.join("models")),
            seed: a.seed,
            calibration_frames: if tiny { 10 } else { 100 },
            sequences: a.sequences.unwrap_or(if tiny { 4 } else { 200 }),
            steps: if tiny { 8 } else { 24 },
            unknown_worlds: a.unknown_worlds.clone(),
            unknown_visits: a.sequences.map_or(if tiny { 2 } else { 30 }, |s| s.min(30)),
            lim: 8.0,
            fig14_steps: sizes.switch_steps,
        };
        let report = pool.install(|| context_evidence::run(&cfg))?;
        context_evidence::write(&a.out, &report)?;
        println!("report: {}", a.out.join("report.md").display());
        return Ok(());
    }
    if a.only.is_some() {
        let cfg = GlobalOnlyConfig {
            profile: a.profile,
            sizes,
            models: a.models.clone().unwrap_or_else(|| a.out.join("models")),
            out: a.out.clone(),
            seed: a.seed,
            experiment_worlds: worlds,
            hypotheses: a.hypotheses.clone(),
            cost_hypotheses: a.cost_hypotheses.clone(),
            localization_only: a.only.as_deref() == Some("global-localization"),
            jacobian: a.jacobian,
            global_runs: a.global_runs,
        };
        pool.install(|| global_only::run(&cfg))?;
        println!("report: {}", a.out.join("report.md").display());
        return Ok(());
    }
    if a.models.is_some()
        || a.hypotheses.is_some()
        || a.cost_hypotheses.is_some()
        || a.global_runs.is_some()
    {
        anyhow::bail!(
            "--models, --hypotheses, --cost-hypotheses and --global-runs go with --only global (the full \
             reproduction trains or reuses <out>/models)"
        );
    }
    let cfg = ReproduceConfig {
        profile: a.profile,
        sizes,
        out: a.out.clone(),
        seed: a.seed,
        experiment_worlds: worlds,
        cache: (!a.no_cache).then(|| a.cache.clone()),
        progress: !a.quiet,
        decoder_epochs: a.epochs,
        jacobian: a.jacobian,
    };
    pool.install(|| pipeline::run(&cfg))?;
    println!("report: {}", a.out.join("report.md").display());
    Ok(())
}
