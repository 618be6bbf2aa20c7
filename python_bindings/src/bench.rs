//! A Rust-native step loop, to measure the bindings' overhead against.

use aifnav_env::ResetOptions;
use pyo3::prelude::*;

use crate::config::EnvArgs;
use crate::errors::env_err;

/// Runs `steps` steps of a Rust env in a tight Rust loop (GIL released),
/// resetting whenever an episode ends, and returns the elapsed seconds.
///
/// Actions are the fixed sequence `(sin 0.37 t, cos 0.23 t)` with
/// `t = step % 1000` (the table of `bench.py`); the loop copies each frame
/// out once, as the bindings do, so the comparison is fair.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (
    steps,
    world = "squares",
    task = "localization",
    action_mode = "delta",
    quality = "default",
    max_episode_steps = 100,
    seed = 0,
))]
pub fn bench_rust_steps(
    py: Python<'_>,
    steps: usize,
    world: &str,
    task: &str,
    action_mode: &str,
    quality: &str,
    max_episode_steps: usize,
    seed: u64,
) -> PyResult<f64> {
    let args = EnvArgs {
        world,
        task,
        action_mode,
        max_step: 0.5,
        max_turn: std::f64::consts::FRAC_PI_4,
        turn: false,
        success_radius: 0.25,
        heading_tolerance: aifnav_env::DEFAULT_HEADING_TOLERANCE,
        max_episode_steps: Some(max_episode_steps),
        quality,
    };
    let builder = args.builder()?;
    py.detach(|| {
        let mut env = builder.build()?;
        let start = std::time::Instant::now();
        env.reset_in_place(Some(seed), ResetOptions::default())?;
        let mut sink = 0u64;
        for i in 0..steps {
            let t = (i % 1000) as f64;
            let a = env.action_from_normalized(&[(t * 0.37).sin(), (t * 0.23).cos()])?;
            let tr = env.step_in_place(a)?;
            let copy = env.frame().as_bytes().to_vec();
            sink = sink.wrapping_add(u64::from(copy[0]));
            if tr.terminated || tr.truncated {
                env.reset_in_place(None, ResetOptions::default())?;
            }
        }
        std::hint::black_box(sink);
        Ok(start.elapsed().as_secs_f64())
    })
    .map_err(env_err)
}
