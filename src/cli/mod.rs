//! Subcommands of the `aifnav` binary, one module each.

mod args;
mod bench;
mod bench_env;
mod bench_models;
mod render;
mod train;

use clap::{Parser, Subcommand};

/// Context-aware active inference for robot navigation.
#[derive(Debug, Parser)]
#[command(name = "aifnav", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Render the 80x80 frame the env observes at a pose and save it as PNG.
    Render(render::RenderArgs),
    /// Benchmarks that print a table (see `aifnav bench --help`).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Train the decoders (one per world) and the context classifier.
    Train(train::TrainArgs),
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render(a) => render::run(a),
        Command::Bench(b) => bench::run(b),
        Command::Train(a) => train::run(a),
    }
}
