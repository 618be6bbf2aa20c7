//! `aifnav bench models`: speed of the decoder and classifier kernels.
//!
//! Everything runs inside a rayon pool of `--threads` threads (default 1).
//! The custom kernels and `gemm` only use the current rayon pool; the few
//! stock candle ops left (element-wise, loss) use candle's own pool, which
//! is sized from `CANDLE_NUM_THREADS`: unless that is already set, it is set
//! to `--threads` before the first candle call. So `--threads 1` measures one
//! core.

use super::args::parse_count;
use super::bench_timing::{Timing, time_ms};

use aifnav_agent::GenerativeModel;
use aifnav_nn::checkpoint;
use aifnav_nn::classifier::Classifier;
use aifnav_nn::decoder::Decoder;
use aifnav_nn::jacobian_pass::{JacobianPrecision, relative_distance};
use aifnav_train::optim::{Adam, Sgd};
use aifnav_train::training::{classifier_step, decoder_step};
use anyhow::Context;
use candle_core::{Device, Tensor};
use clap::Args;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Time the decoder and classifier (forward, VJP, Jacobian, training steps).
#[derive(Debug, Args)]
pub struct ModelsArgs {
    /// Threads of the rayon pool the benchmark runs in (1 = one core, the
    /// setting the targets and PyTorch's reference numbers refer to).
    #[arg(long, default_value_t = 1, value_parser = parse_count)]
    threads: usize,
    /// Timed repetitions of the batch-1 measurements (the median is reported).
    #[arg(long, default_value_t = 50, value_parser = parse_count)]
    iters: usize,
    /// Timed repetitions of the batch-200 training steps (median reported).
    #[arg(long, default_value_t = 5, value_parser = parse_count)]
    train_iters: usize,
    /// Time only the rows whose name contains this text (e.g. "batch 1",
    /// "Jacobian", "Adam"), for profiling one kernel; the summary lines
    /// then print only the figures that were timed.
    #[arg(long)]
    only: Option<String>,
    /// Hypotheses (batch size K) of the batched forward/VJP/Jacobian rows,
    /// reported per hypothesis (the global mode runs K = 16..64).
    #[arg(long, default_value_t = 64, value_parser = parse_count)]
    hypotheses: usize,
    /// Time the inference rows on this trained decoder (a checkpoint stem,
    /// e.g. `runs/quick/models/decoder-squares`) instead of a freshly
    /// initialised one: the ReLU patterns of trained weights are what the
    /// global mode meets.
    #[arg(long)]
    decoder: Option<std::path::PathBuf>,
}

pub(super) fn uniform(rng: &mut ChaCha8Rng, dims: &[usize]) -> anyhow::Result<Tensor> {
    let n: usize = dims.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random::<f32>()).collect();
    Ok(Tensor::from_vec(v, dims, &Device::Cpu)?)
}

/// Runs `aifnav bench models`.
pub fn run(a: ModelsArgs) -> anyhow::Result<()> {
    // candle's element-wise ops run on its own thread pool, sized once from
    // CANDLE_NUM_THREADS (else RAYON_NUM_THREADS, else the core count).
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: runs on the main thread before any candle op or other
        // thread exists, so nothing reads the environment concurrently.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", a.threads.max(1).to_string()) };
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.max(1))
        .build()
        .context("building the rayon pool")?;
    pool.install(|| bench(&a))
}

const FWD1: &str = "decoder forward, batch 1";
const VJP1: &str = "decoder VJP J^T e, batch 1";
const JAC1: &str = "decoder Jacobian (forward mode), batch 1";
const TRAIN: &str = "decoder Adam training step, batch 200";
const CTRAIN: &str = "classifier SGD training step, batch 200";

fn bench(a: &ModelsArgs) -> anyhow::Result<()> {
    // As training does before its first step (here before any row, so
    // that every row runs on the same allocator settings).
    aifnav_nn::ops::heap_retention::retain_freed_memory();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let fresh = Decoder::new(&mut rng)?;
    let trained = match &a.decoder {
        Some(stem) => Some(
            checkpoint::load_decoder(stem)
                .with_context(|| format!("loading the decoder {}", stem.display()))?
                .0,
        ),
        None => None,
    };
    let decoder = trained.as_ref().unwrap_or(&fresh);
    // The same weights with the Jacobian's tangents on the f32 kernels,
    // timed next to the default when that is the AMX pass.
    let mut decoder_f32 = decoder.clone();
    decoder_f32.set_jacobian_precision(JacobianPrecision::F32);
    let mu1 = uniform(&mut rng, &[1, 2])?;
    let e1 = uniform(&mut rng, &[1, 3, 80, 80])?;
    let kb = a.hypotheses.max(1);
    let mu64 = uniform(&mut rng, &[kb, 2])?;
    let e64 = uniform(&mut rng, &[kb, 3, 80, 80])?;

    let mu200 = uniform(&mut rng, &[200, 2])?;
    let img200 = uniform(&mut rng, &[200, 3, 80, 80])?;
    let classifier = Classifier::new(2, &mut rng)?;
    let labels: Vec<u32> = (0..200).map(|i| (i % 2) as u32).collect();
    let labels = Tensor::from_vec(labels, 200, &Device::Cpu)?;
    let mut adam = Adam::new(decoder.params().vars(), 1e-3);
    let mut drop_rng = ChaCha8Rng::seed_from_u64(1);
    let mut sgd = Sgd::new(classifier.params().vars(), 1e-3, 0.9);

    let it64 = a.iters.div_ceil(10);
    let wanted = |name: &str| a.only.as_deref().is_none_or(|o| name.contains(o));
    // (name, target, timing per call or per hypothesis), in print order.
    let mut rows: Vec<(String, Option<f64>, Timing)> = Vec::new();
    let mut row = |name: &str,
                   target: Option<f64>,
                   per: f64,
                   iters: usize,
                   f: &mut dyn FnMut() -> anyhow::Result<()>|
     -> anyhow::Result<()> {
        if wanted(name) {
            let t = time_ms(iters, f)?;
            let t = Timing {
                wall: t.wall / per,
                cpu: t.cpu.map(|c| c / per),
            };
            rows.push((name.to_string(), target, t));
        }
        Ok(())
    };
    row(FWD1, Some(1.0), 1.0, a.iters, &mut || {
        Ok(decoder.predict(&mu1).map(drop)?)
    })?;
    row(VJP1, Some(4.0), 1.0, a.iters, &mut || {
        Ok(decoder.vjp(&mu1, &e1).map(drop)?)
    })?;
    row(JAC1, Some(4.0), 1.0, a.iters, &mut || {
        Ok(decoder.jacobian(&mu1).map(drop)?)
    })?;
    row(
        &format!("decoder forward, batch {kb}, per hypothesis"),
        None,
        kb as f64,
        it64,
        &mut || Ok(decoder.predict(&mu64).map(drop)?),
    )?;
    row(
        &format!("decoder VJP, batch {kb}, per hypothesis"),
        None,
        kb as f64,
        it64,
        &mut || Ok(decoder.vjp(&mu64, &e64).map(drop)?),
    )?;
    row(
        &format!("decoder Jacobian, batch {kb}, per hypothesis"),
        None,
        kb as f64,
        it64,
        &mut || Ok(decoder.jacobian(&mu64).map(drop)?),
    )?;
    if decoder.jacobian_precision().uses_amx() {
        row(
            &format!("decoder Jacobian f32, batch {kb}, per hypothesis"),
            None,
            kb as f64,
            it64,
            &mut || Ok(decoder_f32.jacobian(&mu64).map(drop)?),
        )?;
    }
    row(TRAIN, Some(486.0), 1.0, a.train_iters, &mut || {
        decoder_step(decoder, &mut adam, &mu200, &img200, &mut drop_rng)?;
        Ok(())
    })?;
    row(CTRAIN, Some(336.0), 1.0, a.train_iters, &mut || {
        classifier_step(&classifier, &mut sgd, &img200, &labels)?;
        Ok(())
    })?;

    println!(
        "aifnav bench models ({} thread(s)); wall: median wall time; cpu: mean time the \
         thread spent on a CPU (= wall on an idle machine; 1 thread only)",
        a.threads
    );
    println!(
        "decoder: {}; Jacobian tangents: {}",
        a.decoder
            .as_ref()
            .map_or("freshly initialised".to_string(), |p| p
                .display()
                .to_string()),
        decoder.jacobian_precision().describe()
    );
    println!(
        "{:<44} {:>10} {:>10} {:>10}",
        "measurement", "wall ms", "cpu ms", "target"
    );
    for (name, target, t) in &rows {
        let target = target.map_or("-".to_string(), |t| format!("{t:.1}"));
        let cpu = match t.cpu {
            Some(c) if a.threads == 1 => format!("{c:.3}"),
            _ => "-".to_string(),
        };
        println!("{name:<44} {:>10.3} {cpu:>10} {target:>10}", t.wall);
    }
    if decoder.jacobian_precision().uses_amx() && wanted("Jacobian") {
        // What the AMX pass changes, on the batch timed above.
        let (img_a, j_a) = decoder.jacobian(&mu64)?;
        let (img_f, j_f) = decoder_f32.jacobian(&mu64)?;
        println!(
            "AMX vs f32 on batch {kb}: image relative distance {:.2e}, Jacobian relative distance {:.2e} (Frobenius)",
            relative_distance(&img_a, &img_f)?,
            relative_distance(&j_a, &j_f)?
        );
    }
    let figure = |name: &str| rows.iter().find(|r| r.0 == name).map(|r| r.2.wall);
    for (label, name, digits) in [
        ("forward_b1_ms", FWD1, 3),
        ("vjp_b1_ms", VJP1, 3),
        ("train_step_b200_ms", TRAIN, 1),
        ("classifier_train_step_b200_ms", CTRAIN, 1),
    ] {
        if let Some(v) = figure(name) {
            println!("{label}: {v:.digits$}");
        }
    }
    Ok(())
}
