//! The machine's limits of `aifnav bench roofline`, measured around every
//! row: a shared VM's host changes speed within seconds (its GEMM rate moved
//! by 45% between two rounds a minute apart on one of the project's
//! machines), so a row is read against the limits of its own moment, the
//! higher of those measured just before and just after it (once before the
//! first row, then once after each).

use aifnav::machine_limits::{self, Bandwidth};
use serde::Serialize;

use super::roofline_row::Limits;

/// The f32 GEMM shapes (`m, n, k`) whose best rate is the compute limit.
pub(super) const GEMM_SHAPES: [[usize; 3]; 3] =
    [[1024, 1024, 1024], [512, 2048, 1024], [2048, 512, 512]];

/// One measurement of the limits.
#[derive(Debug, Clone, Copy, Serialize)]
pub(super) struct LimitSample {
    /// f32 GEMM rate, GFLOP/s.
    pub(super) gemm_gflops: f64,
    /// Read and triad bandwidth.
    pub(super) bandwidth: Bandwidth,
}

impl LimitSample {
    fn limits(&self) -> Limits {
        Limits {
            flops_per_s: self.gemm_gflops * 1e9,
            bytes_per_s: self.bandwidth.best(),
        }
    }
}

/// Measures the limits on demand and keeps every sample.
pub(super) struct LimitProbe {
    stream_bytes: usize,
    repeats: usize,
    /// Every measurement, in order.
    pub(super) samples: Vec<LimitSample>,
    best: Limits,
}

impl LimitProbe {
    /// A probe streaming buffers of `stream_bytes`, each limit the best of
    /// `repeats` runs; it measures the limits once at once.
    pub(super) fn new(stream_bytes: usize, repeats: usize) -> Self {
        let mut probe = Self {
            stream_bytes,
            repeats,
            samples: Vec::new(),
            best: Limits {
                flops_per_s: 0.0,
                bytes_per_s: 0.0,
            },
        };
        probe.measure();
        probe
    }

    /// The limits now.
    pub(super) fn measure(&mut self) -> Limits {
        let sample = LimitSample {
            gemm_gflops: machine_limits::gemm_flops_per_second(&GEMM_SHAPES, self.repeats) / 1e9,
            bandwidth: machine_limits::memory_bandwidth(self.stream_bytes, self.repeats),
        };
        self.samples.push(sample);
        self.best = self.best.max(sample.limits());
        sample.limits()
    }

    /// Runs `timed` between the last measurement of the limits (the one
    /// after the previous row, or the first) and a new one; returns its
    /// result and the higher limits of the two (the stricter bound).
    pub(super) fn around<T>(
        &mut self,
        timed: impl FnOnce() -> anyhow::Result<T>,
    ) -> anyhow::Result<(Limits, T)> {
        let before = self.samples[self.samples.len() - 1].limits();
        let out = timed()?;
        Ok((before.max(self.measure()), out))
    }

    /// The highest limits of every sample so far (what rows not measured
    /// around their own timing, the `--stages` rows, are read against).
    pub(super) fn best(&self) -> Limits {
        self.best
    }

    /// The best bandwidth sample so far (the table's header).
    pub(super) fn best_bandwidth(&self) -> Bandwidth {
        self.samples
            .iter()
            .map(|s| s.bandwidth)
            .fold(self.samples[0].bandwidth, |a, b| {
                if b.best() > a.best() { b } else { a }
            })
    }
}
