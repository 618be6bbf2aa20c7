//! Subcommands of the `aifnav` binary, one module each.

mod args;
mod bench;
mod bench_env;
mod bench_models;
mod bench_roofline;
mod bench_timing;
mod bench_vector;
mod context;
mod localize;
mod navigate;
mod render;
mod reproduce;
mod rerun_recording;
mod roofline_probe;
mod roofline_row;
mod roofline_stages;
mod run_digest;
mod soak;
mod train;

use clap::{Parser, Subcommand};

/// Context-aware active inference for robot navigation.
#[derive(Debug, Parser)]
#[command(name = "aifnav", version, about, long_about = None, args_override_self = true)]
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
    /// One localization run (perceptual inference, eqs. 3-4) with trained models.
    Localize(localize::LocalizeArgs),
    /// One navigation run (active inference, eqs. 5-7) with trained models.
    Navigate(navigate::NavigateArgs),
    /// The context-switch run of thesis fig. 14 (eqs. 8-9).
    Context(context::ContextArgs),
    /// The whole thesis reproduction: models, every experiment, figures, report.md.
    Reproduce(reproduce::ReproduceArgs),
    /// Long runs of the env or the agent loop, sampling RSS and steps/s.
    #[command(subcommand)]
    Soak(soak::SoakCommand),
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render(a) => render::run(a),
        Command::Bench(b) => bench::run(b),
        Command::Train(a) => train::run(a),
        Command::Localize(a) => localize::run(a),
        Command::Navigate(a) => navigate::run(a),
        Command::Context(a) => context::run(a),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Soak(c) => soak::run(c),
    }
}
