//! The cost of global inference per hypothesis-step, for several `K`, so
//! that the batching gain (`K` hypotheses cost far less than `K` single
//! runs) can be read off:
//! - [`step_cost`]: one [`MultiHypothesis::step`] (a batched LM step with its
//!   resampling) in the steady state after a warm-up step;
//! - [`localization_cost`]: whole localizations ([`aifnav_agent::perception::localize`]:
//!   the initial linearisation plus `steps` steps from the cover), the
//!   number the global mode's "ms per hypothesis-step" target is about.
//!
//! Both run in the caller's rayon pool: install a 1-thread pool (and set
//! `CANDLE_NUM_THREADS=1`) to measure one core.

use std::time::Instant;

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use aifnav_agent::GlobalConfig;
use aifnav_agent::perception::{MultiHypothesis, localize};
use aifnav_agent::{AgentError, GenerativeModel, Result};

use crate::machine_limits::thread_cpu_ns;

/// The measured cost of one `K`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepCost {
    /// Number of hypotheses `K`.
    pub hypotheses: usize,
    /// Steps timed (after one warm-up step).
    pub steps: usize,
    /// Median wall time of one step of all `K`, ms.
    pub ms_per_step: f64,
    /// `ms_per_step / K`.
    pub ms_per_hypothesis_step: f64,
    /// Mean time the calling thread spent on a CPU per step, ms (Linux
    /// schedstat; equals the wall time on an idle machine with one thread,
    /// and is the fairer number on a shared one).
    pub cpu_ms_per_step: Option<f64>,
    /// `cpu_ms_per_step / K`.
    pub cpu_ms_per_hypothesis_step: Option<f64>,
    /// Mean decoder rows (beliefs through the Jacobian) per step: at most
    /// `K` plus the resampled ones, fewer once hypotheses have converged
    /// (they cost no row).
    pub rows_per_step: f64,
}

/// Times `steps` steps (median) of [`MultiHypothesis`] for every `K` in
/// `ks` on `obs` (`(1, C, H, W)`), with `config` otherwise.
pub fn step_cost<const D: usize>(
    model: &dyn GenerativeModel,
    obs: &Tensor,
    config: &GlobalConfig,
    ks: &[usize],
    steps: usize,
) -> Result<Vec<StepCost>> {
    if steps == 0 {
        return Err(AgentError::Invalid("step_cost needs steps >= 1".into()));
    }
    ks.iter()
        .map(|&k| {
            let cfg = GlobalConfig {
                hypotheses: k,
                ..*config
            };
            let mut mh = MultiHypothesis::<D>::start(model, obs, &cfg, None)?;
            mh.step(model, obs)?;
            let mut t = Vec::with_capacity(steps);
            let rows0 = mh.state().decoder_rows();
            let cpu0 = thread_cpu_ns();
            for _ in 0..steps {
                let s = Instant::now();
                mh.step(model, obs)?;
                t.push(s.elapsed().as_secs_f64() * 1e3);
            }
            let rows = (mh.state().decoder_rows() - rows0) as f64 / steps as f64;
            let cpu = cpu0
                .zip(thread_cpu_ns())
                .map(|(a, b)| b.saturating_sub(a) as f64 / 1e6 / steps as f64);
            t.sort_by(f64::total_cmp);
            let ms = t[t.len() / 2];
            Ok(StepCost {
                hypotheses: k,
                steps,
                ms_per_step: ms,
                ms_per_hypothesis_step: ms / k as f64,
                cpu_ms_per_step: cpu,
                cpu_ms_per_hypothesis_step: cpu.map(|c| c / k as f64),
                rows_per_step: rows,
            })
        })
        .collect()
}

/// Times `repeats` whole localizations of `steps` steps (median) for every
/// `K` in `ks` on `obs`; `ms_per_step` is the run's time over `steps`.
pub fn localization_cost(
    model: &dyn GenerativeModel,
    obs: &Tensor,
    config: &GlobalConfig,
    ks: &[usize],
    steps: usize,
    repeats: usize,
) -> Result<Vec<StepCost>> {
    if steps == 0 || repeats == 0 {
        return Err(AgentError::Invalid(
            "localization_cost needs steps and repeats >= 1".into(),
        ));
    }
    ks.iter()
        .map(|&k| {
            let cfg = GlobalConfig {
                hypotheses: k,
                ..*config
            };
            let mut t = Vec::with_capacity(repeats);
            let mut rows = 0;
            let cpu0 = thread_cpu_ns();
            for _ in 0..repeats {
                let s = Instant::now();
                rows += localize::<2>(model, obs, &cfg, steps)?
                    .state()
                    .decoder_rows();
                t.push(s.elapsed().as_secs_f64() * 1e3 / steps as f64);
            }
            let cpu = cpu0
                .zip(thread_cpu_ns())
                .map(|(a, b)| b.saturating_sub(a) as f64 / 1e6 / (repeats * steps) as f64);
            t.sort_by(f64::total_cmp);
            let ms = t[t.len() / 2];
            Ok(StepCost {
                hypotheses: k,
                steps,
                ms_per_step: ms,
                ms_per_hypothesis_step: ms / k as f64,
                cpu_ms_per_step: cpu,
                cpu_ms_per_hypothesis_step: cpu.map(|c| c / k as f64),
                rows_per_step: rows as f64 / (repeats * steps) as f64,
            })
        })
        .collect()
}
