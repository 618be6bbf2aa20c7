//! One row of `aifnav bench roofline` and the machine limits it is
//! measured against (shared by the whole-model rows and `--stages`).

use aifnav_nn::layer_cost::Cost;
use serde::Serialize;

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Row {
    pub(super) name: String,
    /// FLOPs of one timed unit (`None`: not a FLOP-bound kernel).
    pub(super) flops: Option<u64>,
    pub(super) bytes: u64,
    /// Median wall ms of one unit.
    pub(super) ms: f64,
    /// Mean on-CPU ms of the thread per unit.
    pub(super) cpu_ms: Option<f64>,
    /// `max(flops / peak, bytes / bandwidth)`, ms.
    pub(super) bound_ms: f64,
    /// Which limit the bound is: "compute" or "memory".
    pub(super) bound_by: &'static str,
    /// `bound_ms / ms`.
    pub(super) fraction_of_bound: f64,
    /// `bound_ms / cpu_ms`: the same on the thread's CPU time (fairer on a
    /// shared machine, where the wall time includes time preempted).
    pub(super) fraction_of_bound_cpu: Option<f64>,
    /// What the row's FLOP count runs at, GFLOP/s.
    pub(super) gflops: Option<f64>,
    /// What the row's byte count moves at, GB/s.
    pub(super) gbytes_per_s: f64,
    /// The GEMM rate the bound used, GFLOP/s.
    pub(super) limit_gflops: f64,
    /// The bandwidth the bound used, GB/s.
    pub(super) limit_gbytes_per_s: f64,
}

/// The machine's limits the rows are measured against.
#[derive(Debug, Clone, Copy)]
pub(super) struct Limits {
    pub(super) flops_per_s: f64,
    pub(super) bytes_per_s: f64,
}

impl Limits {
    /// The higher of each limit of `self` and `other` (the stricter bound).
    pub(super) fn max(self, other: Limits) -> Limits {
        Limits {
            flops_per_s: self.flops_per_s.max(other.flops_per_s),
            bytes_per_s: self.bytes_per_s.max(other.bytes_per_s),
        }
    }

    /// The row of a unit of `cost` that took `ms` (wall) and `cpu` (ms on
    /// the thread's CPU); FLOPs enter the bound only if `flops_counted`.
    pub(super) fn row(
        &self,
        name: &str,
        cost: Cost,
        flops_counted: bool,
        ms: f64,
        cpu: Option<f64>,
    ) -> Row {
        let compute = if flops_counted {
            cost.flops as f64 / self.flops_per_s * 1e3
        } else {
            0.0
        };
        let memory = cost.bytes as f64 / self.bytes_per_s * 1e3;
        Row {
            name: name.to_string(),
            flops: flops_counted.then_some(cost.flops),
            bytes: cost.bytes,
            ms,
            cpu_ms: cpu,
            bound_ms: compute.max(memory),
            bound_by: if compute >= memory {
                "compute"
            } else {
                "memory"
            },
            fraction_of_bound: compute.max(memory) / ms,
            fraction_of_bound_cpu: cpu.map(|c| compute.max(memory) / c),
            gflops: flops_counted.then(|| cost.flops as f64 / ms / 1e6),
            gbytes_per_s: cost.bytes as f64 / ms / 1e6,
            limit_gflops: self.flops_per_s / 1e9,
            limit_gbytes_per_s: self.bytes_per_s / 1e9,
        }
    }
}
