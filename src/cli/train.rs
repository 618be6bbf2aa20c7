//! `aifnav train`: sample datasets from the env, train one decoder per world
//! and the context classifier over all of them, and save a model bank.

use std::path::PathBuf;

use aifnav::bank_check::{BankCheckSpec, WorldCheck, check_bank, check_path};
use aifnav::bank_training::{TrainRequest, train_bank};
use aifnav_train::profile::{ClassifierRecipe, Profile, ProfileSpecs};
use anyhow::Context;
use clap::Args;

use super::args::{Toggle, load_world};
use super::render::Quality;

/// Train the decoders (one per world) and the context classifier.
///
/// A world's class is its file's `class_index` (squares = 0, circles = 1, as
/// in the thesis) when every given world declares a distinct one, else the
/// order given. Models, per-epoch CSV logs and `bank.json` go to `--out`; an
/// existing bank there is extended (the decoder of a class is replaced), so
/// `--world circles` alone adds circles next to a bank's squares. A run whose
/// result could not form a complete bank is refused before training.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// World to train on: a built-in name (squares, circles, two_walls) or a
    /// world file (.toml/.json). Repeat for several worlds.
    #[arg(long = "world", required = true)]
    worlds: Vec<String>,
    /// Training profile: `accurate` (10,000 samples per world, 40 decoder
    /// epochs of which the last 15 anneal, classifier up to 15 epochs; a
    /// new world's bank to about a centimetre in 7-14 minutes per world on
    /// 2 cores), `thesis` (10,000 samples, 200 decoder epochs, classifier
    /// up to 50 epochs; hours), `quick` (3,000 samples, 35 epochs,
    /// classifier up to 15; minutes, the main job's) or `tiny` (for smoke
    /// tests).
    #[arg(long, default_value = "accurate", value_parser = parse_profile)]
    profile: Profile,
    /// Output directory of the model bank.
    #[arg(long, default_value = "models")]
    out: PathBuf,
    /// Whether to train the classifier: `auto` (when two or more worlds are
    /// given), `yes` or `no`.
    #[arg(long, value_enum, default_value = "auto")]
    classifier: Toggle,
    /// Skip the decoders (e.g. to train only the classifier).
    #[arg(long)]
    no_decoders: bool,
    /// Seed of pose sampling, weight initialisation, shuffling and dropout.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override the profile's number of decoder epochs.
    #[arg(long, value_parser = super::args::parse_count)]
    epochs: Option<usize>,
    /// Override the profile's maximum number of classifier epochs.
    #[arg(long, value_parser = super::args::parse_count)]
    classifier_epochs: Option<usize>,
    /// Train the classifier for all its epochs instead of stopping at the
    /// first epoch with 100% validation accuracy (the thesis' rule). With
    /// SGD at lr 1e-3 that first epoch can come while the logits are still
    /// nearly tied (loss ~0.68); more epochs give a safer margin.
    #[arg(long)]
    no_early_stop: bool,
    /// How the classifier is trained: `thesis` (SGD, the stopping rule
    /// above) or `calibrated` (Adam for every epoch, keeping the epoch of
    /// lowest validation cross-entropy); default: the profile's.
    #[arg(long, value_enum)]
    classifier_recipe: Option<Recipe>,
    /// Directory of the rendered-dataset cache (safetensors); a second run
    /// with the same world, size, seed and renderer quality loads instead of
    /// rendering. Delete it after changing the renderer.
    #[arg(long, default_value = "data-cache")]
    cache: PathBuf,
    /// Do not read or write the dataset cache.
    #[arg(long)]
    no_cache: bool,
    /// Render quality of the training frames.
    #[arg(long, value_enum, default_value = "default")]
    quality: Quality,
    /// Worker threads (rendering and training); default: all cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Hide the progress bars.
    #[arg(long)]
    quiet: bool,
    /// Continue each decoder from its resume file in --out
    /// (`decoder-<world>.resume.safetensors`, written after every epoch):
    /// an interrupted run picks up at its last finished epoch, and a
    /// finished one can be extended with a larger --epochs. The seed,
    /// sample counts and learning-rate settings must be the run's.
    #[arg(long)]
    resume: bool,
    /// Start each decoder from the decoder of its world in this model bank
    /// directory (fine-tuning) instead of a fresh initialisation; it must
    /// have been trained on the same world and renderer.
    #[arg(long, value_name = "DIR")]
    init_from: Option<PathBuf>,
    /// Anneal the decoder's learning rate to 0 along a half cosine over the
    /// last N epochs (per mini-batch, from the StepLR rate where it starts);
    /// 0: StepLR throughout. Default: the profile's (thesis 0, the thesis'
    /// schedule; quick 15, shortened to --epochs when that is fewer).
    /// Cut the decoders' localization bias 2-10x (docs/results/annealed/).
    #[arg(long, value_name = "N")]
    anneal_epochs: Option<usize>,
    /// Override the profile's decoder learning rate (Adam; thesis 1e-3).
    #[arg(long, value_parser = parse_lr)]
    lr: Option<f64>,
    /// The bank's own check after training: global-localization runs per
    /// trained decoder (K = 32, 20 steps, new poses), with its calibration
    /// and bias floor, printed and written as `check-<world>.json`; 0 skips
    /// it. Worlds with a heading are not checked here (`aifnav reproduce
    /// --only rooms` measures them).
    #[arg(long, default_value_t = BankCheckSpec::default().runs)]
    check_runs: usize,
}

fn parse_lr(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v < 1.0 => Ok(v),
        Ok(v) => Err(format!("{v} is not a learning rate in (0, 1)")),
        Err(e) => Err(format!("`{s}`: {e}")),
    }
}

fn parse_profile(s: &str) -> Result<Profile, String> {
    Profile::parse(s).map_err(|e| e.to_string())
}

/// A classifier recipe as a CLI value.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Recipe {
    /// The thesis' SGD and stopping rule.
    Thesis,
    /// Adam, the epoch of lowest validation cross-entropy.
    Calibrated,
}

impl From<Recipe> for ClassifierRecipe {
    fn from(r: Recipe) -> Self {
        match r {
            Recipe::Thesis => ClassifierRecipe::Thesis,
            Recipe::Calibrated => ClassifierRecipe::Calibrated,
        }
    }
}

/// Runs `aifnav train`.
pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = a.threads {
        pool = pool.num_threads(t.max(1));
    }
    let pool = pool.build().context("building the thread pool")?;
    pool.install(|| train(&a))
}

fn train(a: &TrainArgs) -> anyhow::Result<()> {
    let mut spec = a.profile.spec();
    if let Some(e) = a.epochs {
        spec = spec.with_decoder_epochs(e);
    }
    if let Some(e) = a.classifier_epochs {
        spec.classifier_max_epochs = e;
    }
    spec.classifier_early_stop = !a.no_early_stop;
    if let Some(r) = a.classifier_recipe {
        spec.classifier_recipe = r.into();
    }
    if let Some(lr) = a.lr {
        spec.decoder_lr = lr;
    }
    if let Some(n) = a.anneal_epochs {
        if n > spec.decoder_epochs {
            anyhow::bail!(
                "--anneal-epochs {n} is more than the {} decoder epochs",
                spec.decoder_epochs
            );
        }
        spec.decoder_anneal_epochs = n;
    }
    let worlds = a
        .worlds
        .iter()
        .map(|w| load_world(w).with_context(|| format!("loading world `{w}`")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let classifier = match a.classifier {
        Toggle::Auto => worlds.len() >= 2,
        Toggle::Yes => true,
        Toggle::No => false,
    };
    let req = TrainRequest {
        worlds: worlds.clone(),
        profile: a.profile,
        spec,
        seed: a.seed,
        out: a.out.clone(),
        cache: (!a.no_cache).then(|| a.cache.clone()),
        quality: a.quality.into(),
        decoders: !a.no_decoders,
        classifier,
        progress: !a.quiet,
        resume: a.resume,
        init_from: a.init_from.clone(),
    };
    let (bank, trained) = train_bank(&req)?;
    println!("saved the model bank to {}", a.out.display());
    if a.check_runs == 0 || a.no_decoders {
        return Ok(());
    }
    // The decoders this run trained, at their bank slots.
    let checked: Vec<_> = worlds
        .iter()
        .filter_map(|w| {
            trained.iter().find_map(|t| match &t.decoder {
                Some((name, class)) if name == w.name() => Some((w.clone(), *class)),
                _ => None,
            })
        })
        .collect();
    let spec = BankCheckSpec {
        runs: a.check_runs,
        seed: a.seed,
        ..BankCheckSpec::default()
    };
    let checks = check_bank(&a.out, &bank, &checked, &spec)?;
    print_checks(&a.out, &spec, &checks);
    for (w, _) in checked.iter().filter(|(w, _)| w.pose_dim() != 2) {
        eprintln!(
            "note: world `{}` has a heading; the bank check covers position-only worlds \
             (the rooms' own measurement is `aifnav reproduce --only rooms`)",
            w.name()
        );
    }
    Ok(())
}

/// The bank check as a table on stdout.
fn print_checks(dir: &std::path::Path, spec: &BankCheckSpec, checks: &[WorldCheck]) {
    if checks.is_empty() {
        return;
    }
    println!(
        "bank check: global mode from the cover, K = {}, {} steps, {} new poses per world",
        spec.hypotheses, spec.steps, spec.runs
    );
    println!(
        "| world | val MSE | within 0.10 m | within 0.25 m | median m | in 95% ellipse | bias floor median m | s | file |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for c in checks {
        println!(
            "| {} | {:.5} | {:.1}% | {:.1}% | {:.4} | {:.1}% | {:.4} | {:.0} | {} |",
            c.world,
            c.validation_mse,
            100.0 * c.global.within_0_10,
            100.0 * c.global.within_0_25,
            c.global.median,
            100.0 * c.global.coverage,
            c.floor.floor_median_m,
            c.seconds,
            check_path(dir, &c.world).display()
        );
    }
}
