//! `aifnav soak env|agent`: long unattended runs through the Rust API that
//! sample the resident memory and the throughput every interval, print a
//! table, optionally write it as CSV, and end with machine-readable
//! `key: value` lines (`rss_start_mib`, `rss_end_mib`, `steps_per_s_first`,
//! `steps_per_s_last`, ...). With `--digest` they also print a hash of every
//! frame, pose, reward and belief of the run (the determinism tests compare
//! it across processes and thread counts).

use std::path::PathBuf;
use std::time::Instant;

use aifnav_agent::{Agent, AgentModels, rollout};
use aifnav_env::{EnvBuilder, ResetOptions, Task, VectorEnv};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::args::{AgentArgs, DEFAULT_MODELS, load_models, load_world, set_world_context};
use super::run_digest::RunDigest;
use aifnav::machine_limits::cpu_model;

/// What to soak.
#[derive(Debug, Subcommand)]
pub enum SoakCommand {
    /// The env alone: seeded random actions, navigation task, reset at every
    /// episode end (`--envs N` steps a `VectorEnv` of N sub-envs instead).
    Env(EnvSoakArgs),
    /// The agent loop: thesis perception + action (eqs. 3-7) against the
    /// env, one navigation episode after another.
    Agent(AgentSoakArgs),
}

/// Options every soak takes.
#[derive(Debug, Args)]
pub struct SoakOptions {
    /// Env steps to run (in total over all sub-envs).
    #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u64).range(1..))]
    steps: u64,
    /// Steps between two samples of RSS and throughput (default: 1/20 of
    /// `--steps`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    interval: Option<u64>,
    /// Built-in world or world file.
    #[arg(long, default_value = "squares")]
    world: String,
    /// Seed of the env and of the random actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write the samples to this CSV file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Print `digest: <hex>`, a hash of every frame, pose, reward (and
    /// belief) of the run.
    #[arg(long)]
    digest: bool,
}

/// `aifnav soak env`.
#[derive(Debug, Args)]
pub struct EnvSoakArgs {
    #[command(flatten)]
    opts: SoakOptions,
    /// 0 steps one `Env`; N >= 1 steps a rayon `VectorEnv` of N sub-envs
    /// (next-step autoreset).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=1024))]
    envs: u32,
}

/// `aifnav soak agent`.
#[derive(Debug, Args)]
pub struct AgentSoakArgs {
    #[command(flatten)]
    opts: SoakOptions,
    /// Model bank directory (from `aifnav train` or `aifnav reproduce`).
    #[arg(long, default_value = DEFAULT_MODELS)]
    models: PathBuf,
    #[command(flatten)]
    agent: AgentArgs,
}

/// Runs a soak.
pub fn run(c: SoakCommand) -> Result<()> {
    match c {
        SoakCommand::Env(a) if a.envs == 0 => soak_env(&a.opts),
        SoakCommand::Env(a) => soak_vector(&a.opts, a.envs as usize),
        SoakCommand::Agent(a) => soak_agent(&a),
    }
}

/// Resident set size of this process in MiB (`VmRSS` of
/// `/proc/self/status`); NaN where that file does not exist.
pub fn rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
            let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kib / 1024.0)
        })
        .unwrap_or(f64::NAN)
}

/// CPU time this process has used (all threads), seconds: utime + stime of
/// `/proc/self/stat` (10 ms resolution); NaN where unavailable. On a shared
/// machine steps per CPU-second tracks the code's cost better than wall time.
pub fn process_cpu_seconds() -> f64 {
    let parse = || -> Option<f64> {
        let s = std::fs::read_to_string("/proc/self/stat").ok()?;
        // Fields after the parenthesised command name; utime, stime are 14, 15.
        let f: Vec<&str> = s[s.rfind(')')? + 2..].split_whitespace().collect();
        Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
    };
    parse().unwrap_or(f64::NAN)
}

/// One sample of the run.
#[derive(Debug, Clone, Copy, serde::Serialize)]
struct Sample {
    step: u64,
    elapsed_s: f64,
    steps_per_s: f64,
    cpu_s: f64,
    steps_per_cpu_s: f64,
    rss_mib: f64,
}

/// Takes a sample every `interval` steps, prints it and appends it to the CSV.
struct Sampler {
    total: u64,
    interval: u64,
    t0: Instant,
    last: (u64, Instant, f64),
    samples: Vec<Sample>,
    csv: Option<csv::Writer<std::fs::File>>,
}

impl Sampler {
    fn new(what: &str, opts: &SoakOptions) -> Result<Self> {
        let interval = opts.interval.unwrap_or((opts.steps / 20).max(1));
        let csv = match &opts.csv {
            Some(p) => {
                if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("creating {}", dir.display()))?;
                }
                Some(
                    csv::Writer::from_path(p)
                        .with_context(|| format!("creating {}", p.display()))?,
                )
            }
            None => None,
        };
        let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
        println!("machine: {cores} cores (nproc), {}", cpu_model());
        println!(
            "soak {what}: {} steps, world {}, seed {}, rayon threads {}",
            opts.steps,
            opts.world,
            opts.seed,
            rayon::current_num_threads()
        );
        println!(
            "{:>10} {:>10} {:>12} {:>9} {:>16} {:>9}",
            "step", "elapsed_s", "steps_per_s", "cpu_s", "steps_per_cpu_s", "rss_mib"
        );
        let now = Instant::now();
        let mut s = Sampler {
            total: opts.steps,
            interval,
            t0: now,
            last: (0, now, process_cpu_seconds()),
            samples: Vec::new(),
            csv,
        };
        s.record(0, now)?;
        Ok(s)
    }

    fn record(&mut self, step: u64, now: Instant) -> Result<()> {
        let (last_step, last_t, last_cpu) = self.last;
        let cpu = process_cpu_seconds();
        let rate = |dt: f64| {
            if step > last_step && dt > 0.0 {
                (step - last_step) as f64 / dt
            } else {
                f64::NAN
            }
        };
        let s = Sample {
            step,
            elapsed_s: now.duration_since(self.t0).as_secs_f64(),
            steps_per_s: rate(now.duration_since(last_t).as_secs_f64()),
            cpu_s: cpu,
            steps_per_cpu_s: rate(cpu - last_cpu),
            rss_mib: rss_mib(),
        };
        println!(
            "{:>10} {:>10.1} {:>12.1} {:>9.1} {:>16.1} {:>9.1}",
            s.step, s.elapsed_s, s.steps_per_s, s.cpu_s, s.steps_per_cpu_s, s.rss_mib
        );
        if let Some(w) = &mut self.csv {
            w.serialize(s)?;
            w.flush()?;
        }
        self.samples.push(s);
        self.last = (step, now, cpu);
        Ok(())
    }

    /// Call after every step (`step` counts from 1).
    fn tick(&mut self, step: u64) -> Result<()> {
        if step.is_multiple_of(self.interval) || step == self.total {
            self.record(step, Instant::now())?;
        }
        Ok(())
    }

    fn finish(self, digest: Option<RunDigest>) {
        let first = self.samples.first().copied();
        let last = self.samples.last().copied();
        let rates: Vec<(f64, f64)> = self.samples[1..]
            .iter()
            .map(|s| (s.steps_per_s, s.steps_per_cpu_s))
            .collect();
        let max_rss = self
            .samples
            .iter()
            .map(|s| s.rss_mib)
            .fold(f64::NAN, f64::max);
        if let (Some(first), Some(last)) = (first, last) {
            println!("steps: {}", last.step);
            println!("seconds: {:.1}", last.elapsed_s);
            println!("cpu_seconds: {:.1}", last.cpu_s - first.cpu_s);
            println!("steps_per_s_mean: {:.1}", last.step as f64 / last.elapsed_s);
            println!("rss_start_mib: {:.1}", first.rss_mib);
            println!("rss_end_mib: {:.1}", last.rss_mib);
            println!("rss_max_mib: {max_rss:.1}");
        }
        if let (Some(f), Some(l)) = (rates.first(), rates.last()) {
            println!("steps_per_s_first: {:.1}", f.0);
            println!("steps_per_s_last: {:.1}", l.0);
            println!("steps_per_cpu_s_first: {:.1}", f.1);
            println!("steps_per_cpu_s_last: {:.1}", l.1);
        }
        if let Some(d) = digest {
            println!("digest: {}", d.hex());
        }
    }
}

fn soak_env(opts: &SoakOptions) -> Result<()> {
    let world = load_world(&opts.world)?;
    let mut env = EnvBuilder::new(world).task(Task::Navigation).build()?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut digest = opts.digest.then(RunDigest::default);
    env.reset_in_place(Some(opts.seed), ResetOptions::default())?;
    let mut sampler = Sampler::new("env (Env)", opts)?;
    for step in 1..=opts.steps {
        let a = [rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)];
        let t = env.step_in_place(env.action_from_normalized(&a)?)?;
        if let Some(d) = &mut digest {
            let p = t.info.pose;
            d.bytes(env.frame().as_bytes());
            d.f64s(&[p.x, p.y, p.yaw, t.reward]);
            d.u64(u64::from(t.terminated) | u64::from(t.truncated) << 1);
        }
        if t.terminated || t.truncated {
            env.reset_in_place(None, ResetOptions::default())?;
            if let Some(d) = &mut digest {
                d.bytes(env.frame().as_bytes());
                if let Some(g) = env.goal_frame() {
                    d.bytes(g.as_bytes());
                }
            }
        }
        sampler.tick(step)?;
    }
    sampler.finish(digest);
    Ok(())
}

fn soak_vector(opts: &SoakOptions, n: usize) -> Result<()> {
    let world = load_world(&opts.world)?;
    let builder = EnvBuilder::new(world).task(Task::Navigation);
    let mut venv = VectorEnv::new(&builder, n)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut digest = opts.digest.then(RunDigest::default);
    venv.reset(Some(opts.seed))?;
    let mut actions = vec![0.0; n * venv.action_dim()];
    let mut sampler = Sampler::new(&format!("env (VectorEnv of {n})"), opts)?;
    // Whole batches; the step count advances by `n` per batch.
    let batches = opts.steps.div_ceil(n as u64);
    let mut done = 0u64;
    for _ in 0..batches {
        actions
            .iter_mut()
            .for_each(|a| *a = rng.random_range(-1.0..=1.0));
        venv.step(&actions)?;
        if let Some(d) = &mut digest {
            d.bytes(venv.observations());
            if let Some(g) = venv.goal_observations() {
                d.bytes(g);
            }
            d.f64s(venv.rewards());
            for (info, (&term, &trunc)) in venv
                .infos()
                .iter()
                .zip(venv.terminated().iter().zip(venv.truncated()))
            {
                d.f64s(&[info.pose.x, info.pose.y, info.pose.yaw]);
                d.u64(u64::from(term) | u64::from(trunc) << 1);
            }
        }
        let next = (done + n as u64).min(opts.steps);
        // Sample when the batch crossed an interval boundary or ended the run.
        if next / sampler.interval > done / sampler.interval || next == opts.steps {
            sampler.record(next, Instant::now())?;
        }
        done = next;
    }
    sampler.finish(digest);
    Ok(())
}

fn soak_agent(a: &AgentSoakArgs) -> Result<()> {
    let opts = &a.opts;
    let world = load_world(&opts.world)?;
    let bank = load_models(&a.models)?;
    let mut config = a.agent.resolve()?;
    set_world_context(&mut config, &world, &bank, &a.models)?;
    let mut agent = Agent::new(AgentModels::from_bank(&bank)?, config)?;
    let mut env = EnvBuilder::new(world).task(Task::Navigation).build()?;
    let mut digest = opts.digest.then(RunDigest::default);
    let mut nonfinite_steps = 0u64;
    let mut episodes = 0u64;
    start_episode(&mut env, &mut agent, Some(opts.seed))?;
    let mut sampler = Sampler::new(&format!("agent ({:?} mode)", agent.config().mode), opts)?;
    let mut step = 0;
    // One rollout per episode; the env ends it.
    while step < opts.steps {
        let mut ended = false;
        let mut run = rollout(&mut agent, &mut env, (opts.steps - step) as usize)?;
        while let Some(s) = run.step()? {
            step += 1;
            let rec = &s.record;
            if !rec.health.is_ok() {
                nonfinite_steps += 1;
            }
            let t = s
                .transition
                .as_ref()
                .context("the agent returned no action for a navigation step")?;
            if let Some(d) = &mut digest {
                let p = t.info.pose;
                d.f64s(&rec.belief_m);
                d.f64s(&[rec.free_energy.energy(), rec.mse]);
                d.f64s(&rec.action.map_or([f64::NAN; 2], |x| x.target_m([p.x, p.y])));
                d.f64s(&[p.x, p.y, p.yaw, t.reward]);
                d.u64(rec.context.active as u64);
                // Global mode: every hypothesis and the Laplace covariance too.
                for h in &rec.hypotheses {
                    d.f64s(&h.belief_m);
                    d.f64s(&[h.free_energy.energy(), h.mse]);
                }
                if let Some(c) = rec.covariance_m {
                    d.f64s(&[c[0][0], c[0][1], c[1][0], c[1][1]]);
                }
                d.bytes(run.env().frame().as_bytes());
            }
            ended = t.terminated || t.truncated;
            sampler.tick(step)?;
        }
        if ended {
            episodes += 1;
            start_episode(&mut env, &mut agent, None)?;
        }
    }
    println!("episodes: {episodes}");
    println!("nonfinite_steps: {nonfinite_steps}");
    sampler.finish(digest);
    Ok(())
}

/// Resets the env (seeded the first time) and the agent's belief to the
/// start pose, as in the thesis' navigation runs (the rollout takes the
/// env's goal frame as the goal image).
fn start_episode(env: &mut aifnav_env::Env, agent: &mut Agent, seed: Option<u64>) -> Result<()> {
    env.reset_in_place(seed, ResetOptions::default())?;
    let start = env.info().pose;
    agent.reset([start.x, start.y])?;
    Ok(())
}
