//! `aifnav bench vector`: env steps/s of the rayon `VectorEnv` for several
//! batch sizes on 1 and 2 threads, side by side in one run.

use std::time::{Duration, Instant};

use aifnav_env::{EnvBuilder, VectorEnv, World};
use anyhow::Context;
use clap::Args;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::bench_env::cpu_model;

/// Vector-env throughput and its scaling over threads.
#[derive(Debug, Args)]
pub struct VectorBenchArgs {
    /// Batch sizes (number of sub-envs).
    #[arg(long, value_delimiter = ',', default_value = "1,2,8,16")]
    envs: Vec<usize>,
    /// Thread counts to compare.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Seconds of stepping per measurement.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// World.
    #[arg(long, default_value = "squares")]
    world: String,
}

fn steps_per_second(
    builder: &EnvBuilder,
    n: usize,
    threads: usize,
    seconds: f64,
) -> anyhow::Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("thread pool")?;
    pool.install(|| {
        let mut venv = VectorEnv::new(builder, n)?;
        venv.reset(Some(0))?;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut actions = vec![0.0; n * venv.action_dim()];
        // Warm up, then measure whole batches until the time is up.
        for _ in 0..20 {
            actions
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-1.0..=1.0));
            venv.step(&actions)?;
        }
        let (t0, budget) = (Instant::now(), Duration::from_secs_f64(seconds));
        let mut batches = 0usize;
        while t0.elapsed() < budget {
            actions
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-1.0..=1.0));
            venv.step(&actions)?;
            batches += 1;
        }
        Ok((batches * n) as f64 / t0.elapsed().as_secs_f64())
    })
}

/// Runs `aifnav bench vector`.
pub fn run(a: VectorBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.envs.iter().all(|&n| n >= 1), "--envs must be >= 1");
    anyhow::ensure!(a.threads.iter().all(|&t| t >= 1), "--threads must be >= 1");
    anyhow::ensure!(
        a.seconds > 0.0 && a.seconds.is_finite(),
        "--seconds must be > 0"
    );
    let builder = EnvBuilder::new(World::builtin_or_file(&a.world)?);
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!("machine: {cores} cores (nproc), {}", cpu_model());
    println!(
        "VectorEnv env-steps/s (localization, delta actions, default quality, {} s each)",
        a.seconds
    );
    let mut header = format!("{:>6}", "envs");
    for t in &a.threads {
        header += &format!(" {:>14}", format!("{t} thread(s)"));
    }
    if a.threads.len() >= 2 {
        header += &format!(" {:>9}", "scaling");
    }
    println!("{header}");
    let mut last_scaling = f64::NAN;
    for &n in &a.envs {
        let rates = a
            .threads
            .iter()
            .map(|&t| steps_per_second(&builder, n, t, a.seconds))
            .collect::<anyhow::Result<Vec<f64>>>()?;
        let mut line = format!("{n:>6}");
        for r in &rates {
            line += &format!(" {r:>14.0}");
        }
        if rates.len() >= 2 {
            last_scaling = rates[rates.len() - 1] / rates[0];
            line += &format!(" {last_scaling:>8.2}x");
        }
        println!("{line}");
    }
    println!("vector_scaling_largest_batch: {last_scaling:.2}");
    Ok(())
}
