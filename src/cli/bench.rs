//! `aifnav bench ...`: benchmarks that print a table and end with
//! machine-readable `key: value` lines.

use clap::Subcommand;

/// Which benchmark to run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {}

/// Runs a benchmark.
pub fn run(b: BenchCommand) -> anyhow::Result<()> {
    match b {}
}
