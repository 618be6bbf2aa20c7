//! `aifnav bench roofline`: every model row as a fraction of what this
//! machine's own limits allow for its FLOPs and bytes.
//!
//! The limits are measured in the same run and on the same thread, just
//! before and just after every row ([`LimitProbe::around`]): the f32 GEMM
//! rate of the `gemm` crate the networks use (best over large square-ish
//! shapes) and the streaming memory bandwidth over buffers many times the
//! last-level cache; a row is read against the higher of the two. Each
//! row's FLOPs and bytes come from the
//! layer shapes ([`aifnav_nn::layer_cost`]); its bound is
//! `max(flops / gemm rate, bytes / bandwidth)`, a lower bound on its time,
//! and the fraction printed is `bound / measured time` (1 = at the limit).

use std::path::PathBuf;

use aifnav::machine_limits::{self, Bandwidth, CpuDescription};
use aifnav::step_cost::step_cost;
use aifnav_agent::{GenerativeModel, GlobalConfig, ObservedImage};
use aifnav_env::{RenderQuality, Renderer, Scene, World};
use aifnav_nn::checkpoint;
use aifnav_nn::classifier::Classifier;
use aifnav_nn::decoder::Decoder;
use aifnav_nn::jacobian_pass::JacobianPrecision;
use aifnav_nn::layer_cost::{self, Cost};
use aifnav_train::optim::{Adam, Sgd};
use aifnav_train::training::{classifier_step, decoder_step};
use anyhow::Context;
use candle_core::{Device, Tensor};
use clap::Args;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::args::parse_count;
use super::bench_models::uniform;
use super::bench_timing::time_ms;
use super::roofline_probe::{GEMM_SHAPES, LimitProbe, LimitSample};
use super::roofline_row::Row;
use super::roofline_stages::stage_rows;

/// Time the model rows against this machine's measured GEMM rate and memory
/// bandwidth (one thread).
#[derive(Debug, Args)]
pub struct RooflineArgs {
    /// Timed repetitions of the batch-1 rows (median reported).
    #[arg(long, default_value_t = 50, value_parser = parse_count)]
    iters: usize,
    /// Timed repetitions of the batch-200 training steps (median reported).
    #[arg(long, default_value_t = 5, value_parser = parse_count)]
    train_iters: usize,
    /// Hypotheses K of the global-mode step row.
    #[arg(long, default_value_t = 32, value_parser = parse_count)]
    hypotheses: usize,
    /// Timed global-mode steps (median reported).
    #[arg(long, default_value_t = 8, value_parser = parse_count)]
    global_steps: usize,
    /// Frames timed for the renderer row.
    #[arg(long, default_value_t = 4000, value_parser = parse_count)]
    frames: usize,
    /// Repetitions of each limit measurement (the best is kept).
    #[arg(long, default_value_t = 5, value_parser = parse_count)]
    limit_repeats: usize,
    /// Time the inference rows on this trained decoder (a checkpoint stem)
    /// instead of a freshly initialised one.
    #[arg(long)]
    decoder: Option<PathBuf>,
    /// Also time the training step's layers one by one (decoder and
    /// classifier, batch 200), each against the same limits.
    #[arg(long)]
    stages: bool,
    /// Also write the table to `<DIR>/roofline.json` and `<DIR>/roofline.csv`.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// The smallest bandwidth buffer, bytes (larger than any LLC a 2-core VM has
/// shown; made 8x the LLC where that is larger).
const MIN_STREAM_BYTES: usize = 256 << 20;

/// The whole result, as written by `--out`.
#[derive(Debug, Serialize)]
struct Roofline {
    command: String,
    cpu: CpuDescription,
    cpu_class: &'static str,
    /// The best GEMM rate and bandwidth of every measurement.
    gemm_gflops: f64,
    gemm_shapes: Vec<[usize; 3]>,
    bandwidth: Bandwidth,
    /// Every measurement of the limits, in order (one before the rows,
    /// then one after each row).
    limit_samples: Vec<LimitSample>,
    load_average: String,
    rows: Vec<Row>,
    /// The `--stages` rows (empty without it).
    stages: Vec<Row>,
}

/// Runs `aifnav bench roofline`.
pub fn run(a: RooflineArgs) -> anyhow::Result<()> {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: runs on the main thread before any candle op or other
        // thread exists, so nothing reads the environment concurrently.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("building the rayon pool")?;
    pool.install(|| bench(&a))
}

fn bench(a: &RooflineArgs) -> anyhow::Result<()> {
    aifnav_nn::ops::heap_retention::retain_freed_memory();
    let cpu = machine_limits::describe_cpu();
    let stream_bytes = cpu
        .llc_bytes
        .map_or(MIN_STREAM_BYTES, |l| (8 * l as usize).max(MIN_STREAM_BYTES));
    let mut probe = LimitProbe::new(stream_bytes, a.limit_repeats);

    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let decoder = match &a.decoder {
        Some(stem) => {
            checkpoint::load_decoder(stem)
                .with_context(|| format!("loading the decoder {}", stem.display()))?
                .0
        }
        None => Decoder::new(&mut rng)?,
    };
    let mut decoder_f32 = decoder.clone();
    decoder_f32.set_jacobian_precision(JacobianPrecision::F32);
    let layers = decoder.layers();
    let width = decoder.input_width();
    let tangents = decoder.pose_dim() as u64;
    let mut rows = Vec::new();

    let mu1 = uniform(&mut rng, &[1, width])?;
    let e1 = uniform(&mut rng, &[1, 3, 80, 80])?;
    let (limits, t) =
        probe.around(|| time_ms(a.iters, || Ok(decoder.predict(&mu1).map(drop)?)))?;
    rows.push(limits.row(
        "decoder forward, batch 1",
        layer_cost::forward(layers, 1),
        true,
        t.wall,
        t.cpu,
    ));
    let (limits, t) =
        probe.around(|| time_ms(a.iters, || Ok(decoder.vjp(&mu1, &e1).map(drop)?)))?;
    rows.push(limits.row(
        "decoder VJP J^T e, batch 1",
        layer_cost::vjp(layers, 1),
        true,
        t.wall,
        t.cpu,
    ));
    let k = a.hypotheses.max(1);
    let mu_k = uniform(&mut rng, &[k, width])?;
    let (limits, t) = probe.around(|| {
        time_ms(a.iters.div_ceil(10), || {
            Ok(decoder_f32.jacobian(&mu_k).map(drop)?)
        })
    })?;
    rows.push(limits.row(
        &format!("decoder Jacobian f32, batch {k}"),
        layer_cost::jacobian(layers, k as u64, tangents),
        true,
        t.wall,
        t.cpu,
    ));

    // The global mode: one batched LM step of K hypotheses (f32 Jacobian)
    // on a rendered frame; its cost is the Jacobian of the rows it ran.
    let world = World::builtin("squares")?;
    let scene = Scene::new(&world);
    let mut renderer = Renderer::new(&scene, RenderQuality::Default);
    let mut frame = renderer.new_frame();
    let start = scene.area();
    let pose = aifnav_env::Pose::new(
        0.5 * (start.x[0] + start.x[1]),
        0.5 * (start.y[0] + start.y[1]),
        world.spec().start_yaw,
    );
    renderer.render(&scene, &pose, &mut frame);
    let obs = ObservedImage::from(&frame).to_tensor()?;
    let config = GlobalConfig {
        jacobian: JacobianPrecision::F32,
        ..GlobalConfig::default()
    };
    let (limits, c) = probe.around(|| {
        Ok(step_cost::<2>(
            &decoder_f32,
            &obs,
            &config,
            &[k],
            a.global_steps,
        )?)
    })?;
    let c = c.first().context("no global step timed")?;
    let rows_per_step = c.rows_per_step.round().max(1.0) as u64;
    rows.push(limits.row(
        &format!("global LM step, K = {k} (f32 Jacobian), per step"),
        layer_cost::jacobian(layers, rows_per_step, tangents),
        true,
        c.ms_per_step,
        c.cpu_ms_per_step,
    ));

    let mut adam = Adam::new(decoder.params().vars(), 1e-3);
    let mut drop_rng = ChaCha8Rng::seed_from_u64(1);
    let mu200 = uniform(&mut rng, &[200, width])?;
    let img200 = uniform(&mut rng, &[200, 3, 80, 80])?;
    let (limits, t) = probe.around(|| {
        time_ms(a.train_iters, || {
            decoder_step(&decoder, &mut adam, &mu200, &img200, &mut drop_rng)?;
            Ok(())
        })
    })?;
    rows.push(limits.row(
        "decoder Adam step, batch 200",
        layer_cost::training_step(layers, 200, 2),
        true,
        t.wall,
        t.cpu,
    ));
    let classifier = Classifier::new(2, &mut rng)?;
    let mut sgd = Sgd::new(classifier.params().vars(), 1e-3, 0.9);
    let labels: Vec<u32> = (0..200).map(|i| (i % 2) as u32).collect();
    let labels = Tensor::from_vec(labels, 200, &Device::Cpu)?;
    let (limits, t) = probe.around(|| {
        time_ms(a.train_iters, || {
            classifier_step(&classifier, &mut sgd, &img200, &labels)?;
            Ok(())
        })
    })?;
    rows.push(limits.row(
        "classifier SGD step, batch 200",
        layer_cost::training_step(classifier.layers(), 200, 1),
        true,
        t.wall,
        t.cpu,
    ));

    // The renderer: no FLOP model (its work is the scene's geometry); its
    // compulsory traffic is the frame it writes.
    let frames = a.frames.max(1);
    let (limits, t) = probe.around(|| {
        time_ms(1, || {
            for _ in 0..frames {
                renderer.render(&scene, &pose, &mut frame);
            }
            Ok(())
        })
    })?;
    rows.push(limits.row(
        "renderer frame (Default quality)",
        Cost {
            flops: 0,
            bytes: frame.as_bytes().len() as u64,
        },
        false,
        t.wall / frames as f64,
        t.cpu.map(|c| c / frames as f64),
    ));

    let stages = if a.stages {
        let limits = probe.best();
        let mut s = stage_rows(
            "decoder",
            layers,
            &decoder.params().detached(),
            200,
            a.train_iters,
            &limits,
        )?;
        s.extend(stage_rows(
            "classifier",
            classifier.layers(),
            &classifier.params().detached(),
            200,
            a.train_iters,
            &limits,
        )?);
        s
    } else {
        Vec::new()
    };
    let result = Roofline {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        cpu_class: cpu.class(),
        cpu,
        gemm_gflops: probe.best().flops_per_s / 1e9,
        gemm_shapes: GEMM_SHAPES.to_vec(),
        bandwidth: probe.best_bandwidth(),
        limit_samples: probe.samples.clone(),
        load_average: super::bench_env::load_average(),
        rows,
        stages,
    };
    print_table(&result);
    if let Some(dir) = &a.out {
        write_out(dir, &result)?;
    }
    Ok(())
}

fn print_table(r: &Roofline) {
    println!("aifnav bench roofline (1 thread): {}", r.cpu.model);
    println!(
        "ISA: {} (class: {}); last-level cache: {}",
        r.cpu.isa.join(" "),
        r.cpu_class,
        r.cpu
            .llc_bytes
            .map_or("unknown".to_string(), |b| format!("{} MiB", b >> 20))
    );
    let range = |f: fn(&LimitSample) -> f64| {
        let v = r.limit_samples.iter().map(f);
        let lo = v.clone().fold(f64::INFINITY, f64::min);
        (lo, v.fold(0.0, f64::max))
    };
    let (g0, g1) = range(|s| s.gemm_gflops);
    let (b0, b1) = range(|s| s.bandwidth.best() / 1e9);
    println!(
        "limits, measured before the first row and after each ({} times; each row is read against the higher of the two around it): \
         f32 GEMM {g0:.1}-{g1:.1} GFLOP/s (gemm crate, best of {:?}); memory {b0:.1}-{b1:.1} GB/s (the better of read and triad, {} MiB buffers)",
        r.limit_samples.len(),
        r.gemm_shapes,
        r.bandwidth.buffer_bytes >> 20
    );
    println!("load average at the end: {}", r.load_average);
    print_rows(&r.rows);
    if !r.stages.is_empty() {
        println!();
        println!("the training step's layers one by one:");
        print_rows(&r.stages);
    }
    println!();
    println!(
        "bound = max(FLOPs / GEMM rate, bytes / best bandwidth), a lower bound on the time \
         (FLOPs and bytes from the layer shapes: aifnav_nn::layer_cost); of bound = bound / wall, (cpu) = bound / the thread's CPU time"
    );
}

fn print_rows(rows: &[Row]) {
    println!();
    println!(
        "| {:<48} | {:>9} | {:>9} | {:>10} | {:>10} | {:>10} | {:>7} | {:>8} | {:>8} | {:>8} | {:>8} |",
        "row",
        "GFLOP",
        "MB",
        "wall ms",
        "cpu ms",
        "bound ms",
        "bound",
        "GFLOP/s",
        "GB/s",
        "of bound",
        "(cpu)"
    );
    println!(
        "|{}|{}|{}|{}|{}|{}|{}|{}|{}|{}|{}|",
        "-".repeat(50),
        "-".repeat(11),
        "-".repeat(11),
        "-".repeat(12),
        "-".repeat(12),
        "-".repeat(12),
        "-".repeat(9),
        "-".repeat(10),
        "-".repeat(10),
        "-".repeat(10),
        "-".repeat(10)
    );
    let opt = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    for row in rows {
        println!(
            "| {:<48} | {:>9} | {:>9.3} | {:>10.3} | {:>10} | {:>10.3} | {:>7} | {:>8} | {:>8.2} | {:>8.3} | {:>8} |",
            row.name,
            opt(row.flops.map(|f| f as f64 / 1e9), 4),
            row.bytes as f64 / 1e6,
            row.ms,
            opt(row.cpu_ms, 3),
            row.bound_ms,
            row.bound_by,
            opt(row.gflops, 1),
            row.gbytes_per_s,
            row.fraction_of_bound,
            opt(row.fraction_of_bound_cpu, 3)
        );
    }
}

fn write_out(dir: &std::path::Path, r: &Roofline) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json = dir.join("roofline.json");
    std::fs::write(&json, serde_json::to_string_pretty(r)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let csv_path = dir.join("roofline.csv");
    let mut w = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("writing {}", csv_path.display()))?;
    for row in r.rows.iter().chain(&r.stages) {
        w.serialize(row)?;
    }
    w.flush()?;
    println!("wrote {} and {}", json.display(), csv_path.display());
    Ok(())
}
