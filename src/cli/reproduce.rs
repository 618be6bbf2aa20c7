//! `aifnav reproduce`: the thesis reproduction in one command.

use std::path::PathBuf;

use aifnav::reproduce::ExperimentSizes;
use aifnav::reproduce::pipeline::{self, ReproduceConfig};
use aifnav_agent::profile::Profile;
use anyhow::Context;
use clap::Args;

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
    /// separated; default: squares for quick/tiny, squares,circles for thesis).
    #[arg(long, value_delimiter = ',')]
    worlds: Option<Vec<String>>,
    /// Dataset cache directory (safetensors).
    #[arg(long, default_value = "data-cache")]
    cache: PathBuf,
    /// Do not read or write the dataset cache.
    #[arg(long)]
    no_cache: bool,
    /// Override the profile's decoder epochs.
    #[arg(long)]
    epochs: Option<usize>,
    /// Worker threads; default: all cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Hide the progress bars.
    #[arg(long)]
    quiet: bool,
}

fn parse_profile(s: &str) -> Result<Profile, String> {
    Profile::parse(s).map_err(|e| e.to_string())
}

/// Runs `aifnav reproduce`.
pub fn run(a: ReproduceArgs) -> anyhow::Result<()> {
    let sizes = match a.profile {
        Profile::Tiny => ExperimentSizes::TINY,
        _ => ExperimentSizes::THESIS,
    };
    let worlds = a.worlds.clone().unwrap_or_else(|| match a.profile {
        Profile::Thesis => vec!["squares".into(), "circles".into()],
        _ => vec!["squares".into()],
    });
    let cfg = ReproduceConfig {
        profile: a.profile,
        sizes,
        out: a.out.clone(),
        seed: a.seed,
        experiment_worlds: worlds,
        cache: (!a.no_cache).then(|| a.cache.clone()),
        progress: !a.quiet,
        decoder_epochs: a.epochs,
    };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = a.threads {
        pool = pool.num_threads(t.max(1));
    }
    let pool = pool.build().context("building the thread pool")?;
    pool.install(|| pipeline::run(&cfg))?;
    println!("report: {}", a.out.join("report.md").display());
    Ok(())
}
