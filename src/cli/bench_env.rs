//! `aifnav bench env`: camera renderer speed (one thread) per quality, and
//! how far `Default` is from the brute-force `Reference`.

use super::args::parse_count;
use std::time::Instant;

use aifnav::machine_limits::cpu_model;
use aifnav_env::{Frame, Pose, RenderQuality, Renderer, Scene, World};
use clap::Args;

/// Renderer benchmark over a fixed, seeded set of poses in the three
/// built-in worlds.
#[derive(Debug, Args)]
pub struct EnvBenchArgs {
    /// Number of poses in the set (spread over squares, circles, two_walls).
    #[arg(long, default_value_t = 60, value_parser = parse_count)]
    poses: usize,
    /// Frames timed per quality for Fast and Default (cycling the poses).
    #[arg(long, default_value_t = 60_000, value_parser = parse_count)]
    frames: usize,
    /// Poses rendered with Reference (timed, and compared with Default).
    #[arg(long, default_value_t = 12, value_parser = parse_count)]
    reference_poses: usize,
    /// Seed of the pose set.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Skip the Fast timing and the Reference comparison (time Default only,
    /// e.g. under a profiler).
    #[arg(long)]
    default_only: bool,
}

/// SplitMix64: a tiny seeded generator, enough for a reproducible pose set.
struct SplitMix(u64);

impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The pose set: world index and a valid pose; squares and circles face the
/// wall (the thesis heading) half the time, two_walls any heading.
fn pose_set(scenes: &[Scene], n: usize, seed: u64) -> Vec<(usize, Pose)> {
    let mut rng = SplitMix(seed);
    let mut out = Vec::with_capacity(n);
    let mut attempts = 0;
    while out.len() < n && attempts < 100 * n.max(1) {
        attempts += 1;
        let w = out.len() % scenes.len();
        let area = scenes[w].area();
        let x = area.x[0] + rng.next_f64() * (area.x[1] - area.x[0]);
        let y = area.y[0] + rng.next_f64() * (area.y[1] - area.y[0]);
        let any = rng.next_f64();
        let yaw = if w < 2 && any < 0.5 {
            scenes[w].world().spec().start_yaw
        } else {
            (rng.next_f64() * 2.0 - 1.0) * std::f64::consts::PI
        };
        let pose = Pose::new(x, y, yaw);
        if scenes[w].check_pose(pose).is_ok() {
            out.push((w, pose));
        }
    }
    out
}

/// The 1-, 5- and 15-minute load averages (`/proc/loadavg`; empty where
/// unavailable).
pub(super) fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .unwrap_or_default()
        .split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// CPU time this thread has used, seconds (utime + stime of
/// /proc/thread-self/stat, 10 ms resolution); `None` where unavailable.
pub(super) fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name; utime, stime are 14, 15.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Frames per second of one quality over the pose set, single thread:
/// by wall clock and by the thread's CPU time (the machine is shared).
fn time_quality(
    scenes: &[Scene],
    poses: &[(usize, Pose)],
    q: RenderQuality,
    frames: usize,
) -> (f64, Option<f64>) {
    let mut renderers: Vec<Renderer> = scenes.iter().map(|s| Renderer::new(s, q)).collect();
    let mut frame = renderers[0].new_frame();
    // Warm-up: every pose once.
    for &(w, p) in poses {
        renderers[w].render(&scenes[w], &p, &mut frame);
    }
    let cpu0 = thread_cpu_seconds();
    let start = Instant::now();
    for i in 0..frames {
        let (w, p) = poses[i % poses.len()];
        renderers[w].render(&scenes[w], &p, &mut frame);
    }
    let secs = start.elapsed().as_secs_f64();
    let cpu = match (cpu0, thread_cpu_seconds()) {
        (Some(a), Some(b)) if b > a => Some(frames as f64 / (b - a)),
        _ => None,
    };
    (frames as f64 / secs, cpu)
}

fn diff(a: &Frame, b: &Frame) -> (usize, usize, u8) {
    let mut s = (0, 0, 0u8);
    for (p, q) in a
        .as_bytes()
        .chunks_exact(3)
        .zip(b.as_bytes().chunks_exact(3))
    {
        let d = (0..3).map(|i| p[i].abs_diff(q[i])).max().unwrap_or(0);
        s.0 += (d > 1) as usize;
        s.1 += (d > 8) as usize;
        s.2 = s.2.max(d);
    }
    s
}

/// Runs `aifnav bench env`.
pub fn run(a: EnvBenchArgs) -> anyhow::Result<()> {
    let scenes: Vec<Scene> = ["squares", "circles", "two_walls"]
        .iter()
        .map(|n| World::builtin(n).map(|w| Scene::new(&w)))
        .collect::<Result<_, _>>()?;
    let poses = pose_set(&scenes, a.poses.max(1), a.seed);
    anyhow::ensure!(!poses.is_empty(), "no valid pose found");
    let threads = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!(
        "machine: {threads} cores (nproc), {}; one render thread",
        cpu_model()
    );
    let px = scenes[0].world().camera().output_px;
    println!(
        "pose set: {} poses (seed {}), {}x{} output, worlds squares/circles/two_walls",
        poses.len(),
        a.seed,
        px[0],
        px[1]
    );
    let (fast, fast_cpu) = if a.default_only {
        (f64::NAN, None)
    } else {
        time_quality(&scenes, &poses, RenderQuality::Fast, a.frames)
    };
    let (default, default_cpu) = time_quality(&scenes, &poses, RenderQuality::Default, a.frames);
    if a.default_only {
        let cpu = default_cpu.map_or_else(|| "-".to_owned(), |c| format!("{c:.0}"));
        println!("default: {default:.0} frames/s, {cpu} frames per thread CPU-second");
        println!("frames_per_second: {default:.0}");
        return Ok(());
    }
    // Reference: one frame per pose of a subset, spread over the set.
    let nref = a.reference_poses.clamp(1, poses.len());
    let subset: Vec<(usize, Pose)> = (0..nref).map(|i| poses[i * poses.len() / nref]).collect();
    let mut refr: Vec<Renderer> = scenes
        .iter()
        .map(|s| Renderer::new(s, RenderQuality::Reference))
        .collect();
    let mut defr: Vec<Renderer> = scenes
        .iter()
        .map(|s| Renderer::new(s, RenderQuality::Default))
        .collect();
    let (mut rf, mut df) = (refr[0].new_frame(), refr[0].new_frame());
    let (mut over1, mut over8, mut maxd) = (0usize, 0usize, 0u8);
    let mut ref_secs = 0.0;
    for &(w, p) in &subset {
        let t = Instant::now();
        refr[w].render(&scenes[w], &p, &mut rf);
        ref_secs += t.elapsed().as_secs_f64();
        defr[w].render(&scenes[w], &p, &mut df);
        let (a1, a8, m) = diff(&df, &rf);
        over1 += a1;
        over8 += a8;
        maxd = maxd.max(m);
    }
    let reference = nref as f64 / ref_secs;
    println!("load average at the end: {}", load_average());
    println!();
    println!("| quality   | frames/s  | us/frame  | frames/s per thread CPU-second |");
    println!("|-----------|-----------|-----------|--------------------------------|");
    for (name, fps, cpu) in [
        ("fast", fast, fast_cpu),
        ("default", default, default_cpu),
        ("reference", reference, None),
    ] {
        let cpu = cpu.map_or("-".to_string(), |c| format!("{c:.0}"));
        println!(
            "| {name:<9} | {fps:>9.0} | {:>9.2} | {cpu:>30} |",
            1e6 / fps
        );
    }
    let total = nref * px[0] as usize * px[1] as usize;
    println!();
    println!(
        "default vs reference over {nref} poses ({total} pixels): {over1} pixels differ by >1 level ({:.2}%), {over8} by >8 levels ({:.2}%), max abs diff {maxd}",
        100.0 * over1 as f64 / total as f64,
        100.0 * over8 as f64 / total as f64
    );
    println!("frames_per_second: {default:.0}");
    Ok(())
}
