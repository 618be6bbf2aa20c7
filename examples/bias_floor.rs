//! A decoder's localization bias: its *floor* (the free-energy optimum next
//! to the true pose, Levenberg-Marquardt from the truth) at `n` of its
//! training poses and `n` held-out ones, re-rendered exactly as `aifnav
//! train` samples them (seed 0, the profile's 7,000 / 3,000 split). Equal
//! floors on both say the bias is not overfitting; the held-out median is
//! the best median error any exact global search can reach with this
//! decoder (the global mode's 0.02 m median target).
//!
//! ```text
//! cargo run --release --example bias_floor -- models/decoder-squares squares 1000
//! ```

use std::path::PathBuf;

use aifnav::agent::gauss_newton::LmParams;
use aifnav::env::{RenderQuality, World};
use aifnav::nn::checkpoint::load_decoder;
use aifnav::reproduce::bias_floor::{floor_runs, summarize_floor};
use aifnav::train::dataset::{EnvSource, sample};
use aifnav::train::profile::{Profile, ProfileSpecs};
use anyhow::{Context, bail};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [stem, world, rest @ ..] = args.as_slice() else {
        bail!("usage: bias_floor DECODER_STEM WORLD [N (default 1000)]");
    };
    let n: usize = match rest.first() {
        Some(s) => s.parse().with_context(|| format!("N = `{s}`"))?,
        None => 1000,
    };
    let (decoder, meta) = load_decoder(&PathBuf::from(stem))?;
    let world = World::builtin(world)?;
    let area = *world.area();
    let spec = Profile::Thesis.spec();
    let (total, train) = (spec.samples_per_world, spec.train_per_world);
    if n == 0 || n > total - train {
        bail!("N must be in 1..={}", total - train);
    }
    let src = EnvSource::new(world, None, RenderQuality::Default)?;
    let ds = sample(&src, total, 0, Some("data-cache".as_ref()))?;
    println!(
        "{stem}: {} profile, {} epochs, validation MSE {:.6}",
        meta.training.profile, meta.training.epochs, meta.training.final_val_loss
    );
    println!("| poses | n | floor median (m) | q25 | q75 | q90 | max | within 0.10 m |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, start) in [("training", 0), ("held-out", train)] {
        let idx: Vec<usize> = (start..start + n).collect();
        let truth: Vec<[f64; 2]> = idx.iter().map(|&i| ds.poses_m[i]).collect();
        // The truth as the "answer": only the floors are of interest here.
        let runs = floor_runs(
            &decoder,
            &area,
            &ds.image_batch(&idx)?,
            &truth,
            &truth,
            &vec![0.0; n],
            &LmParams::default(),
        )?;
        let mut e: Vec<f64> = runs.iter().map(|r| r.floor_error_m).collect();
        e.sort_by(f64::total_cmp);
        let q = |f: f64| e[((n - 1) as f64 * f).round() as usize];
        let s = summarize_floor(&runs);
        println!(
            "| {name} | {n} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.1}% |",
            s.floor_median_m,
            q(0.25),
            q(0.75),
            q(0.9),
            q(1.0),
            100.0 * s.floor_within_0_10
        );
    }
    Ok(())
}
