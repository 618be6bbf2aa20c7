//! ms per hypothesis-step of the global mode on one core, for K = 1, 16,
//! 32, 64: on an analytic model of the thesis image size (3x80x80), on the
//! thesis decoder with random weights (the timing does not depend on the
//! weights' values), and on the 3-DoF decoder of the rooms (input `(x, y,
//! cos h, sin h)`, three Jacobian columns), side by side in one run.
//!
//! `CANDLE_NUM_THREADS=1 cargo run --release --example global_step_cost`

use aifnav::agent::GenerativeModel;
use aifnav::agent::GlobalConfig;
use aifnav::nn::decoder::Decoder;
use aifnav::step_cost::{StepCost, localization_cost, step_cost};
use aifnav_testkit::analytic::PeriodicBlobModel;
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn print(title: &str, costs: &[StepCost]) {
    println!(
        "\n{title}\n\n| K | wall ms per step | wall ms per hypothesis-step | \
         cpu ms per step | cpu ms per hypothesis-step |\n|---|---|---|---|---|"
    );
    let f = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.3}"));
    for c in costs {
        println!(
            "| {} | {:.3} | {:.3} | {} | {} |",
            c.hypotheses,
            c.ms_per_step,
            c.ms_per_hypothesis_step,
            f(c.cpu_ms_per_step),
            f(c.cpu_ms_per_hypothesis_step)
        );
    }
}

fn table(name: &str, model: &dyn GenerativeModel, steps: usize) -> aifnav::agent::Result<()> {
    let obs = model.predict(&Tensor::from_vec(vec![0.3f32, 0.7], (1, 2), &Device::Cpu)?)?;
    let cfg = GlobalConfig::default();
    let ks = [1, 16, 32, 64];
    print(
        &format!("{name}: whole {steps}-step localizations from the cover"),
        &localization_cost(model, &obs, &cfg, &ks, steps, 3)?,
    );
    print(
        &format!("{name}: one steady-state step"),
        &step_cost::<2>(model, &obs, &cfg, &ks, steps)?,
    );
    Ok(())
}

fn main() -> aifnav::agent::Result<()> {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: set before any other thread exists.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| aifnav::agent::AgentError::Invalid(e.to_string()))?;
    pool.install(|| {
        let analytic =
            PeriodicBlobModel::new([3, 80, 80], 3.0, 0.3, 0.08, 0.6).expect("valid analytic model");
        table(
            "Analytic PeriodicBlobModel, 3x80x80 (1 thread)",
            &analytic,
            20,
        )?;
        let decoder = Decoder::new(&mut ChaCha8Rng::seed_from_u64(1))?;
        table("Thesis decoder, random weights (1 thread)", &decoder, 20)?;
        let heading = Decoder::with_pose_dim(3, &mut ChaCha8Rng::seed_from_u64(10))?;
        let input = [0.3f32, 0.7, 0.5f32.cos(), 0.5f32.sin()];
        let obs = heading.predict(&Tensor::from_vec(input.to_vec(), (1, 4), &Device::Cpu)?)?;
        print(
            "3-DoF room decoder, random weights (1 thread): one steady-state step",
            &step_cost::<3>(
                &heading,
                &obs,
                &GlobalConfig::default(),
                &[1, 16, 32, 64],
                20,
            )?,
        );
        Ok(())
    })
}
