//! The one-core cost of one expected-free-energy decision, beside the
//! perception step it follows (the anchor).

use super::*;

/// The one-core cost of one decision.
#[derive(Debug, Clone, Serialize)]
pub struct DecisionCost {
    /// Hypotheses `K`.
    pub hypotheses: usize,
    /// Steps timed.
    pub steps: usize,
    /// `anchor_step_ms + decision_ms`: a step under the policy, ms.
    pub efe_step_ms: f64,
    /// Median of the global search's step (the perception: the anchor), ms.
    pub anchor_step_ms: f64,
    /// Median of one decision of the expected-free-energy policy, ms.
    pub decision_ms: f64,
    /// `decision_ms / anchor_step_ms`.
    pub ratio: f64,
    /// Mean modes the prediction used per timed step.
    pub modes: f64,
    /// Candidate moves.
    pub candidates: usize,
}

/// The value of `f` and its wall seconds.
fn timed<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let t = std::time::Instant::now();
    let v = f()?;
    Ok((v, t.elapsed().as_secs_f64()))
}

/// The decision cost on one aliased frame: the global search steps
/// standing still (the anchor: one perception step, timed), and after each
/// step the expected-free-energy policy decides on its hypotheses (timed
/// alone, on the step's weights, one step ahead); medians over
/// `spec.cost_steps` steps after one warm-up. Run it on one thread.
pub fn decision_cost(
    models: &AgentModels,
    spec: &ActiveSpec,
    calibration: &Calibration,
    temperature: f64,
    frame: &Frame,
    truth: [f64; 2],
) -> Result<DecisionCost> {
    let cfg = strategy_config(
        spec,
        calibration,
        temperature,
        strategy_policy(spec, Strategy::Still, 0)?,
    );
    let mut agent = cover_agent(models, cfg.clone())?;
    let model = models
        .decoders
        .first()
        .ok_or_else(|| anyhow::anyhow!("the bank has no decoder"))?;
    let [c, h, w] = model.image_shape();
    let space = ActionSpace::new(&cfg, models.area);
    // The cost target is of the one-step decision, whatever the runs' depth.
    let one_step = EfeConfig {
        horizon: 1,
        ..spec.efe.clone()
    };
    let mut policy = ExpectedFreeEnergy::<2>::new(space, one_step, cfg.global)?;
    let (mut tp, mut td, mut modes) = (Vec::new(), Vec::new(), 0.0);
    for i in 0..=spec.cost_steps {
        let (r, p) = timed(|| Ok(agent.step_with_truth(frame, None, truth)?))?;
        // The step's hypotheses as the policy is given them.
        let percept = Percept {
            hypotheses: r
                .hypotheses
                .iter()
                .map(|h| HypothesisPercept {
                    prior: h.prior,
                    belief: h.belief,
                    free_energy: h.free_energy,
                    mse: h.mse,
                    discarded: !h.finite,
                    resampled: h.resampled,
                })
                .collect(),
            best: r.best,
            prediction: agent
                .last_prediction()
                .cloned()
                .ok_or_else(|| anyhow::anyhow!("no prediction after a step"))?,
            goal_mse: None,
            sensory_gradient: None,
            linearisation: None,
            nonfinite: Vec::new(),
            diverged: Vec::new(),
        };
        let mse: Vec<f64> = r.hypotheses.iter().map(|h| h.mse).collect();
        let discarded: Vec<bool> = r.hypotheses.iter().map(|h| !h.finite).collect();
        let mut noise = ContextNoise::for_fits(calibration, c * h * w, &mse, &discarded)?;
        noise.pixel_variance *= temperature;
        let weights = HypothesisWeights::new(noise, &mse, &discarded)?;
        let (d, t) = timed(|| {
            Ok(policy.act(PolicyInput {
                model: model.as_ref(),
                context: 0,
                goal: None,
                percept: &percept,
                steps: i,
                weights: Some(&weights),
            })?)
        })?;
        if i > 0 {
            tp.push(p * 1e3);
            td.push(t * 1e3);
            modes += d.record.efe.map_or(0.0, |e| e.modes as f64);
        }
    }
    let (p, d) = (median(&tp), median(&td));
    Ok(DecisionCost {
        hypotheses: spec.hypotheses,
        steps: spec.cost_steps,
        efe_step_ms: p + d,
        anchor_step_ms: p,
        decision_ms: d,
        ratio: d / p,
        modes: modes / spec.cost_steps.max(1) as f64,
        candidates: spec.efe.moves::<2>()?.len(),
    })
}
