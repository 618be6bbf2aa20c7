//! `aifnav bench vector`: env steps/s of the rayon `VectorEnv` for several
//! batch sizes on 1 and 2 threads, side by side in one run, next to the
//! machine's own ceiling: the same number of independent envs, each on its
//! own OS thread with no synchronisation at all.

use std::time::{Duration, Instant};

use aifnav_env::{EnvBuilder, Pose, Renderer, Scene, VectorEnv, World};
use anyhow::Context;
use clap::Args;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::bench_env::{load_average, thread_cpu_seconds};
use aifnav::machine_limits::cpu_model;

/// Vector-env throughput and its scaling over threads.
#[derive(Debug, Args)]
pub struct VectorBenchArgs {
    /// Batch sizes (number of sub-envs).
    #[arg(long, value_delimiter = ',', default_value = "1,2,8,16")]
    envs: Vec<usize>,
    /// Thread counts to compare.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Seconds of stepping per measurement (in 0.25 s slices, the thread
    /// counts compared taking turns).
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// World.
    #[arg(long, default_value = "squares")]
    world: String,
    /// How long pool threads stay awake between steps, microseconds
    /// (`VectorEnv::set_linger`; 0 turns it off; default: the env's).
    #[arg(long)]
    linger_us: Option<u64>,
}

/// Poses kept per measurement for the render-only comparison.
const KEPT_POSES: usize = 4096;

/// Length of one measuring slice: the configurations compared run in turn,
/// slice by slice, so that a drift of the machine's speed (this VM's
/// single-core rate moves by +-30% from one second to the next) falls on
/// all of them alike instead of on whichever ran in a slow second.
const SLICE: Duration = Duration::from_millis(250);

/// Slices per configuration for `seconds` of measuring.
fn slices(seconds: f64) -> usize {
    ((seconds / SLICE.as_secs_f64()).round() as usize).max(1)
}

/// One measurement: env-steps/s by wall clock, env-steps per CPU-second of
/// the stepping thread (the only thread with 1 thread; the machine is
/// shared), and (a sample of) the poses the envs visited.
struct Rate {
    wall: f64,
    cpu: Option<f64>,
    poses: Vec<Pose>,
}

/// `n` envs of a `VectorEnv` in their own `threads`-thread pool, stepped
/// with random actions slice by slice.
struct VectorRunner {
    pool: rayon::ThreadPool,
    venv: VectorEnv,
    rng: ChaCha8Rng,
    actions: Vec<f64>,
    steps: usize,
    seconds: f64,
    cpu_seconds: Option<f64>,
    poses: Vec<Pose>,
}

impl VectorRunner {
    fn new(
        builder: &EnvBuilder,
        n: usize,
        threads: usize,
        linger: Option<Duration>,
    ) -> anyhow::Result<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .context("thread pool")?;
        let mut venv = pool.install(|| VectorEnv::new(builder, n))?;
        if let Some(l) = linger {
            venv.set_linger(l);
        }
        let mut r = VectorRunner {
            actions: vec![0.0; n * venv.action_dim()],
            pool,
            venv,
            rng: ChaCha8Rng::seed_from_u64(1),
            steps: 0,
            seconds: 0.0,
            cpu_seconds: Some(0.0),
            poses: Vec::with_capacity(KEPT_POSES),
        };
        let (pool, venv) = (&r.pool, &mut r.venv);
        pool.install(|| venv.reset(Some(0)))?;
        // Warm up (not counted).
        r.run(Duration::ZERO, 20)?;
        r.poses.clear();
        Ok(r)
    }

    /// Steps whole batches until `budget` has passed and at least
    /// `min_batches` ran, inside the pool (so the stepping thread is one of
    /// its threads, as in a program that runs in it), keeping a sample of the
    /// poses: `(env-steps, seconds, CPU-seconds of the stepping thread)`.
    fn run(
        &mut self,
        budget: Duration,
        min_batches: usize,
    ) -> anyhow::Result<(usize, f64, Option<f64>)> {
        let VectorRunner {
            pool,
            venv,
            rng,
            actions,
            poses,
            ..
        } = self;
        pool.install(|| {
            let cpu0 = thread_cpu_seconds();
            let t0 = Instant::now();
            let mut batches = 0usize;
            while batches < min_batches || t0.elapsed() < budget {
                actions
                    .iter_mut()
                    .for_each(|a| *a = rng.random_range(-1.0..=1.0));
                venv.step(actions)?;
                batches += 1;
                if poses.len() < KEPT_POSES {
                    poses.extend(venv.infos().iter().map(|i| i.pose));
                }
            }
            let cpu = match (cpu0, thread_cpu_seconds()) {
                (Some(a), Some(b)) if b >= a => Some(b - a),
                _ => None,
            };
            Ok((batches * venv.num_envs(), t0.elapsed().as_secs_f64(), cpu))
        })
    }

    /// Steps whole batches for one slice and adds them to the totals.
    fn slice(&mut self) -> anyhow::Result<()> {
        let (steps, seconds, cpu) = self.run(SLICE, 1)?;
        self.steps += steps;
        self.seconds += seconds;
        self.cpu_seconds = self.cpu_seconds.zip(cpu).map(|(c, d)| c + d);
        Ok(())
    }

    fn rate(self) -> Rate {
        let steps = self.steps as f64;
        Rate {
            wall: steps / self.seconds,
            cpu: self.cpu_seconds.filter(|&c| c > 0.0).map(|c| steps / c),
            poses: self.poses,
        }
    }
}

/// Env-steps/s of `n` envs for every thread count, measured in interleaved
/// slices for `seconds` each.
fn vector_rates(
    builder: &EnvBuilder,
    n: usize,
    threads: &[usize],
    seconds: f64,
    linger: Option<Duration>,
) -> anyhow::Result<Vec<Rate>> {
    let mut runners = threads
        .iter()
        .map(|&t| VectorRunner::new(builder, n, t, linger))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for _ in 0..slices(seconds) {
        for r in &mut runners {
            r.slice()?;
        }
    }
    Ok(runners.into_iter().map(VectorRunner::rate).collect())
}

/// `threads` independent single envs, one per OS thread, stepping random
/// actions with no synchronisation at all: what perfectly parallel stepping
/// reaches on this machine (two vCPUs of a VM may share a physical core or
/// memory bandwidth, so it can be below `threads` times the one-thread
/// rate). The envs persist across slices; each slice runs on fresh threads.
struct IndependentRunner {
    envs: Vec<(aifnav_env::Env, ChaCha8Rng)>,
    steps: usize,
    seconds: f64,
}

impl IndependentRunner {
    fn new(builder: &EnvBuilder, threads: usize) -> anyhow::Result<Self> {
        let mut envs = (0..threads)
            .map(|t| -> anyhow::Result<_> {
                let mut env = builder.build()?;
                env.reset_in_place(Some(t as u64), Default::default())?;
                Ok((env, ChaCha8Rng::seed_from_u64(100 + t as u64)))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        for (env, rng) in &mut envs {
            let mut a = vec![0.0f64; env.action_dim()];
            for _ in 0..20 {
                Self::step(env, rng, &mut a)?;
            }
        }
        Ok(IndependentRunner {
            envs,
            steps: 0,
            seconds: 0.0,
        })
    }

    fn step(env: &mut aifnav_env::Env, rng: &mut ChaCha8Rng, a: &mut [f64]) -> anyhow::Result<()> {
        a.iter_mut().for_each(|v| *v = rng.random_range(-1.0..=1.0));
        let tr = env.step_in_place(env.action_from_normalized(a)?)?;
        if tr.terminated || tr.truncated {
            env.reset_in_place(None, Default::default())?;
        }
        Ok(())
    }

    fn slice(&mut self) -> anyhow::Result<()> {
        let t0 = Instant::now();
        let counts = std::thread::scope(|scope| {
            let handles: Vec<_> = self
                .envs
                .iter_mut()
                .map(|(env, rng)| {
                    scope.spawn(move || -> anyhow::Result<usize> {
                        let mut a = vec![0.0f64; env.action_dim()];
                        let mut steps = 0usize;
                        while t0.elapsed() < SLICE {
                            Self::step(env, rng, &mut a)?;
                            steps += 1;
                        }
                        Ok(steps)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .map_err(|_| anyhow::anyhow!("an independent-env thread panicked"))?
                })
                .collect::<anyhow::Result<Vec<usize>>>()
        })?;
        self.seconds += t0.elapsed().as_secs_f64();
        self.steps += counts.iter().sum::<usize>();
        Ok(())
    }
}

/// Env-steps/s of independent envs on `t0` and on `t1` threads, measured
/// in interleaved slices for `seconds` each.
fn independent_rates(
    builder: &EnvBuilder,
    t0: usize,
    t1: usize,
    seconds: f64,
) -> anyhow::Result<(f64, f64)> {
    let mut a = IndependentRunner::new(builder, t0)?;
    let mut b = IndependentRunner::new(builder, t1)?;
    for _ in 0..slices(seconds) {
        a.slice()?;
        b.slice()?;
    }
    Ok((a.steps as f64 / a.seconds, b.steps as f64 / b.seconds))
}

/// Frames/s of rendering `poses` alone (one thread, the env's renderer):
/// the ceiling of the env-step rate on the same trajectory.
fn render_only_rate(builder: &EnvBuilder, poses: &[Pose]) -> f64 {
    let scene = Scene::new(builder.world());
    let mut renderer = Renderer::new(&scene, builder.env_config().quality);
    let mut frame = renderer.new_frame();
    let t0 = Instant::now();
    for p in poses {
        renderer.render(&scene, p, &mut frame);
    }
    poses.len() as f64 / t0.elapsed().as_secs_f64()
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
    println!("load average at the start: {}", load_average());
    let linger = a.linger_us.map(Duration::from_micros);
    println!(
        "VectorEnv env-steps/s (localization, delta actions, default quality, {} s each in 0.25 s slices, the thread counts taking turns; linger {} us)",
        a.seconds,
        linger
            .unwrap_or(aifnav_env::vector::DEFAULT_LINGER)
            .as_micros()
    );
    let mut header = format!("{:>6}", "envs");
    for t in &a.threads {
        header += &format!(" {:>14}", format!("{t} thread(s)"));
    }
    if a.threads.len() >= 2 {
        header += &format!(" {:>9}", "scaling");
    }
    header += &format!(
        " {:>13} {:>11} {:>13}",
        "render-only/s", "step/render", "steps/CPU-s"
    );
    println!("{header}");
    let mut last_scaling = f64::NAN;
    for &n in &a.envs {
        let runs = vector_rates(&builder, n, &a.threads, a.seconds, linger)?;
        let rates: Vec<f64> = runs.iter().map(|r| r.wall).collect();
        // The first thread count's trajectory, rendered alone.
        let render = render_only_rate(&builder, &runs[0].poses);
        let mut line = format!("{n:>6}");
        for r in &rates {
            line += &format!(" {r:>14.0}");
        }
        if rates.len() >= 2 {
            last_scaling = rates[rates.len() - 1] / rates[0];
            line += &format!(" {last_scaling:>8.2}x");
        }
        let cpu = runs[0]
            .cpu
            .map_or_else(|| "-".to_owned(), |c| format!("{c:.0}"));
        line += &format!(" {render:>13.0} {:>11.2} {cpu:>13}", rates[0] / render);
        println!("{line}");
    }
    println!(
        "render-only/s: the same trajectory's poses (first thread count) rendered alone on one thread; step/render: the first column over it; steps/CPU-s: the first column per CPU-second of the stepping thread (all the work with 1 thread)"
    );
    // The ceiling: independent envs on independent OS threads, measured
    // right after the VectorEnv rows so both see the same machine.
    let ceiling = if a.threads.len() >= 2 {
        let (t0, t1) = (a.threads[0], a.threads[a.threads.len() - 1]);
        let (r0, r1) = independent_rates(&builder, t0, t1, a.seconds)?;
        let c = r1 / r0;
        println!(
            "independent envs, one per OS thread (no VectorEnv, no synchronisation): {t0} thread(s) {r0:.0}/s, {t1} thread(s) {r1:.0}/s, scaling {c:.2}x (the machine's ceiling)"
        );
        Some(c)
    } else {
        None
    };
    println!("load average at the end: {}", load_average());
    println!("vector_scaling_largest_batch: {last_scaling:.2}");
    if let Some(c) = ceiling {
        println!("independent_scaling: {c:.2}");
        println!("vector_scaling_over_ceiling: {:.2}", last_scaling / c);
    }
    Ok(())
}
