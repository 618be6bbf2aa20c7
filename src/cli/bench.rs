//! `aifnav bench ...`: benchmarks that print a table and end with
//! machine-readable `key: value` lines.

use clap::Subcommand;

use super::bench_env;
use super::bench_models;
use super::bench_roofline;
use super::bench_vector;

/// Which benchmark to run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Decoder forward / VJP / Jacobian and both training steps (one thread by default).
    Models(bench_models::ModelsArgs),
    /// Every model row as a fraction of this machine's measured GEMM rate and memory bandwidth (one thread).
    Roofline(bench_roofline::RooflineArgs),
    /// Camera renderer: frames/s per quality on one thread, Default vs Reference.
    Env(bench_env::EnvBenchArgs),
    /// Vector env: env-steps/s for several batch sizes on 1 and 2 threads.
    Vector(bench_vector::VectorBenchArgs),
}

/// Runs a benchmark.
pub fn run(b: BenchCommand) -> anyhow::Result<()> {
    match b {
        BenchCommand::Models(a) => bench_models::run(a),
        BenchCommand::Roofline(a) => bench_roofline::run(a),
        BenchCommand::Env(a) => bench_env::run(a),
        BenchCommand::Vector(a) => bench_vector::run(a),
    }
}
