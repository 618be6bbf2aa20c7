//! Wall and process CPU time of a part of the reproduction. On a shared
//! machine the wall time counts other jobs' load; the CPU time of this
//! process (every thread, Linux schedstat) is the fairer cost: on an idle
//! 2-core machine a part takes about `cpu / 2` seconds when it keeps both
//! cores busy.

use std::time::Instant;

/// CPU time of every thread of this process so far, nanoseconds (Linux
/// schedstat; `None` elsewhere).
pub fn process_cpu_ns() -> Option<u64> {
    let mut total = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let s = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        total += s.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total)
}

/// A started clock: wall and process CPU.
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch {
    wall: Instant,
    cpu_ns: Option<u64>,
}

impl Stopwatch {
    /// Starts now.
    pub fn start() -> Self {
        Self {
            wall: Instant::now(),
            cpu_ns: process_cpu_ns(),
        }
    }

    /// Wall seconds since the start.
    pub fn seconds(&self) -> f64 {
        self.wall.elapsed().as_secs_f64()
    }

    /// Process CPU seconds since the start (threads that ended in between
    /// are not counted; rayon's pool threads live on).
    pub fn cpu_seconds(&self) -> Option<f64> {
        self.cpu_ns
            .zip(process_cpu_ns())
            .map(|(a, b)| b.saturating_sub(a) as f64 / 1e9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn busy_work_shows_up_as_cpu_time() {
        let w = Stopwatch::start();
        let mut x = 0u64;
        while w.seconds() < 0.05 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(x);
        if let Some(c) = w.cpu_seconds() {
            assert!(c > 0.0 && c <= w.seconds() * 4.0 + 0.01, "cpu {c}");
        }
    }
}
