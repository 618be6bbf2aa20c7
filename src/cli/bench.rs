//! `aifnav bench ...`: benchmarks that print a table and end with
//! machine-readable `key: value` lines.

use clap::Subcommand;

use super::bench_env;
use super::bench_models;

/// Which benchmark to run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Decoder forward / VJP / Jacobian and both training steps (one thread by default).
    Models(bench_models::ModelsArgs),
    /// Camera renderer: frames/s per quality on one thread, Default vs Reference.
    Env(bench_env::EnvBenchArgs),
}

/// Runs a benchmark.
pub fn run(b: BenchCommand) -> anyhow::Result<()> {
    match b {
        BenchCommand::Models(a) => bench_models::run(a),
        BenchCommand::Env(a) => bench_env::run(a),
    }
}
