//! The `aifnav` command line: render frames, train models, run the thesis
//! reproduction and benchmarks.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    // A kernel copy asked for that this CPU cannot run: said before any
    // kernel runs (the kernels would keep to the CPU's own).
    if let Err(e) = aifnav::nn::ops::kernel_isa::requested() {
        eprintln!("error: {e}");
        return std::process::ExitCode::FAILURE;
    }
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
