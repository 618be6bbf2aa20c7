//! The hypotheses' weights' temperature, fitted by held-out NLL.

use super::*;

/// The weights' temperature fitted on held-out frames.
#[derive(Debug, Clone, Serialize)]
pub struct TemperatureFit {
    /// The fitted `tau`.
    pub temperature: f64,
    /// Mean held-out NLL of the truth's mode at `tau`, nats.
    pub nll: f64,
    /// The same at `tau = 1` (the calibrated noise model untempered).
    pub nll_untempered: f64,
    /// Frames with a hypothesis in the truth's mode (those fitted on).
    pub frames: usize,
}

/// Hypotheses within this of the truth are of its mode in the temperature
/// fit (the aliased copies are 4 m away).
pub const TRUTH_MODE_M: f64 = 1.0;

/// Fits the weights' temperature: on each held-out frame the global search
/// runs `temperature_steps` steps from the cover (standing still), then
/// `tau` minimises the mean NLL `-ln sum_{k near} softmax(l / tau)_k` of the
/// hypotheses within [`TRUTH_MODE_M`] of the truth, `l_k` each hypothesis'
/// log-likelihood under the calibrated noise model; `tau` on a log grid
/// from 1 to 1e6 (ties to the smaller).
pub fn fit_temperature(
    models: &AgentModels,
    spec: &ActiveSpec,
    calibration: &Calibration,
    frames: &[Frame],
    truth: &[[f64; 2]],
) -> Result<TemperatureFit> {
    let cfg = strategy_config(
        spec,
        calibration,
        1.0,
        strategy_policy(spec, Strategy::Still, 0)?,
    );
    let [c, h, w] = models
        .decoders
        .first()
        .map(|d| d.image_shape())
        .ok_or_else(|| anyhow::anyhow!("the bank has no decoder"))?;
    let n = c * h * w;
    let per_frame = frames
        .par_iter()
        .zip(truth)
        .map(|(f, t)| -> Result<Option<(Vec<f64>, Vec<bool>)>> {
            let mut agent = cover_agent(models, cfg.clone())?;
            let mut last = None;
            for _ in 0..spec.temperature_steps.max(1) {
                last = Some(agent.step_with_truth(f, None, *t)?);
            }
            let r = last.expect("at least one step");
            let mse: Vec<f64> = r.hypotheses.iter().map(|h| h.mse).collect();
            let discarded: Vec<bool> = r.hypotheses.iter().map(|h| !h.finite).collect();
            let noise = ContextNoise::for_fits(calibration, n, &mse, &discarded)?;
            let l: Vec<f64> = r
                .hypotheses
                .iter()
                .map(|h| {
                    if h.finite {
                        noise.log_likelihood(h.mse)
                    } else {
                        f64::NEG_INFINITY
                    }
                })
                .collect();
            let near: Vec<bool> = r
                .hypotheses
                .iter()
                .map(|h| h.pose_error_m.is_some_and(|e| e <= TRUTH_MODE_M))
                .collect();
            Ok(near.iter().any(|&b| b).then_some((l, near)))
        })
        .collect::<Result<Vec<_>>>()?;
    let fits: Vec<(Vec<f64>, Vec<bool>)> = per_frame.into_iter().flatten().collect();
    let nll = |tau: f64| -> f64 {
        let total: f64 = fits
            .iter()
            .map(|(l, near)| {
                let s: Vec<f64> = l.iter().map(|v| v / tau).collect();
                let m = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let z: f64 = s.iter().map(|v| (v - m).exp()).sum();
                let p: f64 = s
                    .iter()
                    .zip(near)
                    .filter(|(_, n)| **n)
                    .map(|(v, _)| (v - m).exp())
                    .sum::<f64>()
                    / z;
                -p.max(1e-300).ln()
            })
            .sum();
        total / fits.len().max(1) as f64
    };
    let mut best = (1.0, nll(1.0));
    for i in 1..=48 {
        let tau = 10f64.powf(i as f64 / 8.0);
        let v = nll(tau);
        if v < best.1 - 1e-12 {
            best = (tau, v);
        }
    }
    Ok(TemperatureFit {
        temperature: best.0,
        nll: best.1,
        nll_untempered: nll(1.0),
        frames: fits.len(),
    })
}
