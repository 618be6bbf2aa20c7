//! The context classifier's two training recipes side by side: the thesis'
//! (SGD with momentum, stop at the first epoch of 100% validation accuracy)
//! and the calibrated one (Adam for every epoch, the weights of the lowest
//! validation cross-entropy). Both train on the same frames with the same
//! seed as `aifnav train` samples them (seed 0, the profile's split); each is
//! then measured on frames of new poses (seed 1): accuracy, mean negative
//! log-likelihood and expected calibration error, as trained (`T = 1`) and
//! after the temperature fitted on the validation frames.
//!
//! ```text
//! cargo run --release --example classifier_recipe -- [PROFILE (quick)] [TEST_FRAMES_PER_WORLD (500)] [WORLD ...]
//! ```

use std::time::Instant;

use aifnav::agent::context::{
    argmax, expected_calibration_error, fit_temperature, mean_nll, reliability, softmax,
};
use aifnav::env::{RenderQuality, World};
use aifnav::train::dataset::{EnvSource, sample};
use aifnav::train::profile::{ClassifierRecipe, Profile, ProfileSpecs};
use aifnav::train::training::{TrainConfig, classifier_logits, train_classifier};
use anyhow::Context;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let profile = Profile::parse(args.first().map_or("quick", String::as_str))?;
    let test_n: usize = match args.get(1) {
        Some(s) => s
            .parse()
            .with_context(|| format!("TEST_FRAMES_PER_WORLD = `{s}`"))?,
        None => 500,
    };
    let names: Vec<String> = if args.len() > 2 {
        args[2..].to_vec()
    } else {
        vec!["squares".into(), "circles".into()]
    };
    let spec = profile.spec();
    let (mut train, mut val, mut test) = (Vec::new(), Vec::new(), Vec::new());
    for (class, name) in names.iter().enumerate() {
        let src = EnvSource::new(World::builtin(name)?, Some(class), RenderQuality::Default)?;
        let ds = sample(&src, spec.samples_per_world, 0, Some("data-cache".as_ref()))?;
        train.push(ds.slice(0, spec.train_per_world));
        val.push(ds.slice(spec.train_per_world, spec.samples_per_world));
        test.push(sample(&src, test_n, 1, Some("data-cache".as_ref()))?);
    }
    println!(
        "{profile} profile, worlds {}: {} training / {} validation frames per world, {test_n} test frames per world (new poses)",
        names.join(", "),
        spec.train_per_world,
        spec.samples_per_world - spec.train_per_world
    );
    println!(
        "| recipe | epochs | train s | test accuracy | NLL (T = 1) | ECE (T = 1) | top probability (T = 1), min-max | T | NLL (T) | ECE (T) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for recipe in [ClassifierRecipe::Thesis, ClassifierRecipe::Calibrated] {
        let mut spec = spec;
        spec.classifier_recipe = recipe;
        let cfg = TrainConfig {
            profile,
            spec,
            seed: 0,
            progress: false,
            csv: None,
            label: format!("{recipe:?}"),
            resume_stem: None,
            resume: false,
            init: None,
        };
        let start = Instant::now();
        let (classifier, summary) = train_classifier(&train, &val, &cfg)?;
        let secs = start.elapsed().as_secs_f64();
        let (val_logits, val_labels) = classifier_logits(&classifier, &val)?;
        let t = fit_temperature(&val_logits, &val_labels)?.temperature;
        let (logits, labels) = classifier_logits(&classifier, &test)?;
        let correct = logits
            .iter()
            .zip(&labels)
            .filter(|(row, c)| argmax(row) == **c)
            .count();
        let top: Vec<f64> = logits.iter().map(|row| softmax(row)[argmax(row)]).collect();
        let (lo, hi) = top
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        let ece = |t: f64| expected_calibration_error(&reliability(&logits, &labels, t));
        println!(
            "| {recipe:?} | {} | {secs:.0} | {:.4} | {:.4} | {:.4} | {lo:.3}-{hi:.3} | {t:.3} | {:.4} | {:.4} |",
            summary.epochs,
            correct as f64 / labels.len() as f64,
            mean_nll(&logits, &labels, 1.0),
            ece(1.0),
            mean_nll(&logits, &labels, t),
            ece(t),
        );
    }
    Ok(())
}
