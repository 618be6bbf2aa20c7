//! How the model benchmarks time a kernel: the median wall time of repeated
//! runs after a warm-up, next to the calling thread's on-CPU time (the
//! fairer figure on a shared machine).

use std::time::Instant;

use aifnav::machine_limits::thread_cpu_ns;

/// A timing: median wall ms and mean on-CPU ms of the calling thread.
#[derive(Debug, Clone, Copy)]
pub(super) struct Timing {
    pub(super) wall: f64,
    pub(super) cpu: Option<f64>,
}

/// Times `iters` runs of `f` after one warm-up run.
pub(super) fn time_ms(
    iters: usize,
    mut f: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<Timing> {
    f()?;
    let mut t = Vec::with_capacity(iters);
    let cpu0 = thread_cpu_ns();
    for _ in 0..iters.max(1) {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    let cpu = cpu0
        .zip(thread_cpu_ns())
        .map(|(a, b)| (b - a) as f64 / 1e6 / iters.max(1) as f64);
    t.sort_by(f64::total_cmp);
    Ok(Timing {
        wall: t[t.len() / 2],
        cpu,
    })
}
