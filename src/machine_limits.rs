//! The machine's own limits on the calling thread, measured at run time: the
//! CPU's name and vector extensions, the f32 GEMM rate of the GEMM the
//! networks use (`gemm`, as candle's CPU matmul and [`aifnav_nn::ops::gemm`]
//! call it) and the memory bandwidth of streaming loops over buffers much
//! larger than the last-level cache. Run it pinned to one core (e.g.
//! `taskset -c 1`, in a 1-thread rayon pool) to get one core's limits.

use std::time::Instant;

use aifnav_nn::ops::gemm::{MatRef, matmul};
use serde::Serialize;

/// Nanoseconds the calling thread has spent on a CPU
/// (`CLOCK_THREAD_CPUTIME_ID`: exact, where `/proc`'s schedstat of a running
/// thread moves in scheduler ticks), if known: next to the wall time, the
/// figure a shared machine does not inflate by preempting the thread.
pub fn thread_cpu_ns() -> Option<u64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a plain system call writing the one timespec it is given.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return None;
    }
    Some(u64::try_from(ts.tv_sec).ok()? * 1_000_000_000 + u64::try_from(ts.tv_nsec).ok()?)
}

/// Seconds of one run of `f`: the wall time, or the thread's CPU time where
/// that is known and shorter (the time the thread was preempted is not the
/// kernel's).
fn run_seconds(f: impl FnOnce()) -> f64 {
    let cpu0 = thread_cpu_ns();
    let t = Instant::now();
    f();
    let wall = t.elapsed().as_secs_f64();
    match cpu0.zip(thread_cpu_ns()) {
        Some((a, b)) if b > a => wall.min((b - a) as f64 / 1e9),
        _ => wall,
    }
}

/// The CPU as `/proc/cpuinfo` and CPUID describe it.
#[derive(Debug, Clone, Serialize)]
pub struct CpuDescription {
    /// `model name` of `/proc/cpuinfo` ("unknown" where absent).
    pub model: String,
    /// The vector extensions the kernels choose between, as detected here
    /// (`avx2`, `fma`, `avx512f`, ..., `amx` when the tiles are usable).
    pub isa: Vec<&'static str>,
    /// Last-level cache size in bytes, if the OS says.
    pub llc_bytes: Option<u64>,
}

impl CpuDescription {
    /// The kernel class this CPU falls into: `AMX`, `AVX-512 without AMX`,
    /// `AVX2` or `scalar` (how the README's speed figures are grouped).
    pub fn class(&self) -> &'static str {
        if self.isa.contains(&"amx") {
            "AMX"
        } else if self.isa.contains(&"avx512f") {
            "AVX-512 without AMX"
        } else if self.isa.contains(&"avx2") {
            "AVX2"
        } else {
            "scalar"
        }
    }
}

/// The CPU's model name (`/proc/cpuinfo`), "unknown" where absent.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Size of the largest cache of CPU 0 (sysfs), if known.
fn llc_bytes() -> Option<u64> {
    let dir = std::fs::read_dir("/sys/devices/system/cpu/cpu0/cache").ok()?;
    dir.filter_map(|e| {
        let s = std::fs::read_to_string(e.ok()?.path().join("size")).ok()?;
        let s = s.trim();
        let (num, mult) = match s.strip_suffix('K') {
            Some(n) => (n, 1 << 10),
            None => match s.strip_suffix('M') {
                Some(n) => (n, 1 << 20),
                None => (s, 1),
            },
        };
        num.parse::<u64>().ok().map(|n| n * mult)
    })
    .max()
}

/// Describes the CPU this process runs on.
pub fn describe_cpu() -> CpuDescription {
    let mut isa = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        for (name, on) in [
            ("avx2", is_x86_feature_detected!("avx2")),
            ("fma", is_x86_feature_detected!("fma")),
            ("avx512f", is_x86_feature_detected!("avx512f")),
            ("avx512bw", is_x86_feature_detected!("avx512bw")),
            ("avx512dq", is_x86_feature_detected!("avx512dq")),
            ("avx512vl", is_x86_feature_detected!("avx512vl")),
            ("avx512bf16", is_x86_feature_detected!("avx512bf16")),
            ("f16c", is_x86_feature_detected!("f16c")),
        ] {
            if on {
                isa.push(name);
            }
        }
    }
    if aifnav_nn::ops::amx::available() {
        isa.push("amx");
    }
    CpuDescription {
        model: cpu_model(),
        isa,
        llc_bytes: llc_bytes(),
    }
}

/// The achievable f32 GEMM rate: the best over `shapes` (`m, n, k`) and
/// `repeats` runs each, in FLOP/s (2 per multiply-add), single-threaded,
/// each run timed by its wall time, or the thread's CPU time where that is
/// known and shorter.
pub fn gemm_flops_per_second(shapes: &[[usize; 3]], repeats: usize) -> f64 {
    let mut best: f64 = 0.0;
    for &[m, n, k] in shapes {
        // Deterministic, non-trivial operands (no denormals, no zeros).
        let a: Vec<f32> = (0..m * k).map(|i| 1.0 + (i % 7) as f32 * 0.125).collect();
        let b: Vec<f32> = (0..k * n).map(|i| 1.0 - (i % 5) as f32 * 0.0625).collect();
        let mut c = vec![0.0f32; m * n];
        let run = |c: &mut [f32]| {
            matmul(
                c,
                m,
                n,
                k,
                MatRef::rows(&a, k),
                MatRef::rows(&b, n),
                false,
                1,
            )
        };
        run(&mut c);
        for _ in 0..repeats.max(1) {
            let s = run_seconds(|| run(&mut c));
            best = best.max(2.0 * (m * n * k) as f64 / s);
        }
        std::hint::black_box(&c);
    }
    best
}

/// Memory bandwidth of one thread, bytes/s, best of `repeats` passes (each
/// timed like [`gemm_flops_per_second`]'s runs).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Bandwidth {
    /// A sum over one buffer (reads only).
    pub read: f64,
    /// STREAM's triad `a = b + s c` over three buffers, counted as STREAM
    /// counts it (two reads and one write a element; the write-allocate
    /// read is not counted).
    pub triad: f64,
    /// Bytes of each buffer.
    pub buffer_bytes: usize,
}

impl Bandwidth {
    /// The better of the two: the bound a kernel's bytes are divided by.
    pub fn best(&self) -> f64 {
        self.read.max(self.triad)
    }
}

/// Lanes of the streaming loops (16 f32: the compiler keeps them in vector
/// registers without reassociating a single sum).
const LANES: usize = 16;

/// Sum of `x` in `LANES` partial sums.
fn streaming_sum(x: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    for c in x.chunks_exact(LANES) {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += *v;
        }
    }
    acc.iter().sum()
}

/// Measures the read and triad bandwidth over buffers of `buffer_bytes`
/// each (choose several times the last-level cache).
pub fn memory_bandwidth(buffer_bytes: usize, repeats: usize) -> Bandwidth {
    let n = (buffer_bytes / 4).max(LANES) / LANES * LANES;
    let b: Vec<f32> = (0..n).map(|i| (i % 3) as f32).collect();
    let c: Vec<f32> = (0..n).map(|i| (i % 5) as f32).collect();
    let mut a = vec![0.0f32; n];
    let (mut read, mut triad): (f64, f64) = (0.0, 0.0);
    let bytes = (n * 4) as f64;
    for _ in 0..repeats.max(1) {
        let t = run_seconds(|| {
            std::hint::black_box(streaming_sum(std::hint::black_box(&b)));
        });
        read = read.max(bytes / t);
        let s = std::hint::black_box(0.5f32);
        let t = run_seconds(|| {
            for ((a, b), c) in a.iter_mut().zip(&b).zip(&c) {
                *a = b + s * c;
            }
            std::hint::black_box(&a);
        });
        triad = triad.max(3.0 * bytes / t);
    }
    Bandwidth {
        read,
        triad,
        buffer_bytes: n * 4,
    }
}
