//! Determinism by seed, across processes and thread counts
//! (`docs/determinism.md`).
//!
//! The env (`Env`, `VectorEnv`) and the agent's inference are bit-identical
//! across two processes and across `RAYON_NUM_THREADS=1` vs `2`: the built
//! binary runs `aifnav soak ... --digest`, which hashes every frame, pose,
//! reward, belief, free energy and action of a short run, and the digests
//! must be equal. Training is the documented exception (the per-thread
//! partial sums of the weight gradients are added in a different grouping):
//! its difference between 1 and 2 threads is bounded here; see
//! `docs/determinism.md` for the measured figures.

use std::path::{Path, PathBuf};
use std::process::Command;

use aifnav::bank_training::{TrainRequest, train_bank};
use aifnav_env::World;
use aifnav_nn::safetensors_io::read_file;
use aifnav_train::profile::Profile;

/// Runs the binary with `threads` rayon threads and returns its `digest:`.
fn digest(threads: usize, args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(args)
        .arg("--digest")
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .expect("run the aifnav binary");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "aifnav {args:?} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
        .lines()
        .find_map(|l| l.strip_prefix("digest: "))
        .unwrap_or_else(|| panic!("no digest line in:\n{stdout}"))
        .to_string()
}

/// Same digest in two processes with 2 threads and in one with 1 thread;
/// another seed gives another digest (the digest is not a constant).
fn assert_deterministic(args: &[&str]) {
    let two = digest(2, args);
    assert_eq!(two, digest(2, args), "two processes differ: {args:?}");
    assert_eq!(two, digest(1, args), "1 vs 2 threads differ: {args:?}");
    let mut other: Vec<&str> = args.to_vec();
    other.extend(["--seed", "1"]);
    assert_ne!(two, digest(2, &other), "seed 1 gives seed 0's digest");
}

#[test]
fn env_frames_and_trajectories_are_bit_identical() {
    assert_deterministic(&["soak", "env", "--steps", "250", "--interval", "250"]);
}

#[test]
fn vector_env_is_bit_identical_across_threads() {
    assert_deterministic(&[
        "soak",
        "env",
        "--envs",
        "4",
        "--steps",
        "400",
        "--interval",
        "400",
    ]);
}

/// Trains the tiny profile on squares + circles in a pool of `threads`.
fn train_tiny(threads: usize, out: &Path) {
    let req = TrainRequest {
        classifier: true,
        ..TrainRequest::new(
            vec![
                World::builtin("squares").unwrap(),
                World::builtin("circles").unwrap(),
            ],
            Profile::Tiny,
            out,
        )
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| train_bank(&req))
        .unwrap();
}

/// Largest absolute difference over every tensor of two checkpoints.
fn max_weight_diff(a: &Path, b: &Path) -> f32 {
    let ((ta, _), (tb, _)) = (read_file(a).unwrap(), read_file(b).unwrap());
    assert_eq!(ta.len(), tb.len());
    let mut worst = 0.0f32;
    for (name, x) in &ta {
        let (x, y) = (x.to_f32().unwrap(), tb[name].to_f32().unwrap());
        assert_eq!(x.len(), y.len(), "{name}");
        for (p, q) in x.iter().zip(&y) {
            assert!(p.is_finite() && q.is_finite(), "{name}");
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

fn final_losses(dir: &Path, stem: &str) -> (f64, f64) {
    let text = std::fs::read_to_string(dir.join(format!("{stem}.json"))).unwrap();
    let meta: aifnav_nn::checkpoint::CheckpointMeta = serde_json::from_str(&text).unwrap();
    (meta.training.final_train_loss, meta.training.final_val_loss)
}

/// Training (tiny profile) on 1 vs 2 threads stays within the documented
/// bound; the agent's beliefs on the trained bank are bit-identical across
/// processes and thread counts.
#[test]
fn training_difference_is_bounded_and_agent_beliefs_are_bit_identical() {
    let root: PathBuf =
        std::env::temp_dir().join(format!("aifnav-determinism-{}", std::process::id()));
    let (one, two) = (root.join("threads-1"), root.join("threads-2"));
    train_tiny(1, &one);
    train_tiny(2, &two);
    // Measured on the tiny profile (docs/determinism.md): max |dw| 1.0e-3
    // (decoder circles), 8.3e-5 (decoder squares), 3.7e-9 (classifier);
    // final losses within 9e-5 relative. The bounds leave 5x headroom.
    for (stem, bound) in [
        ("decoder-squares", 5e-3f32),
        ("decoder-circles", 5e-3),
        ("classifier", 1e-6),
    ] {
        let file = format!("{stem}.safetensors");
        let d = max_weight_diff(&one.join(&file), &two.join(&file));
        assert!(d <= bound, "{stem}: max |w1 - w2| = {d:e} > {bound:e}");
        let (a, b) = (final_losses(&one, stem), final_losses(&two, stem));
        for (x, y) in [(a.0, b.0), (a.1, b.1)] {
            let rel = (x - y).abs() / x.abs().max(1e-12);
            assert!(
                rel <= 5e-4,
                "{stem}: final losses {x} vs {y} ({rel:e} relative)"
            );
        }
    }
    let models = one.to_str().unwrap();
    assert_deterministic(&[
        "soak",
        "agent",
        "--models",
        models,
        "--steps",
        "30",
        "--interval",
        "30",
    ]);
    // Global mode: K hypotheses as one batch through the decoder,
    // Levenberg-Marquardt steps, resampling and the Laplace covariance.
    assert_deterministic(&[
        "soak",
        "agent",
        "--models",
        models,
        "--mode",
        "global",
        "--hypotheses",
        "8",
        "--steps",
        "30",
        "--interval",
        "30",
    ]);
    std::fs::remove_dir_all(&root).unwrap();
}
