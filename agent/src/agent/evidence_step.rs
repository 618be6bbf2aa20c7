//! The agent's context step under the evidence filter
//! ([`crate::context::EvidenceFilter`]): which filter the config asks for,
//! and one step of it with the per-context perception states it needs.

use candle_core::Tensor;

use super::Agent;
use crate::config::{AgentConfig, ContextRule, InferenceMode};
use crate::context::{
    ContextNoise, ContextStep, EvidenceConfig, EvidenceFilter, EvidenceStep, argmax,
    class_probabilities,
};
use crate::error::Result;
use crate::free_energy::image_mse;
use crate::perception::Perception;

/// The evidence filter the rule asks for, or `None` for the vote: `Auto`
/// is the filter in the global mode when every decoder's calibration has
/// its fit statistics.
pub(super) fn evidence_filter(
    config: &AgentConfig,
    decoders: usize,
    pixels: usize,
) -> Result<Option<EvidenceFilter>> {
    let has_fits = (0..decoders).all(|c| config.calibration_for(c).fit_mse.is_some());
    let settings = match config.context {
        ContextRule::Vote => return Ok(None),
        ContextRule::Auto if config.mode == InferenceMode::Global && has_fits => {
            EvidenceConfig::default()
        }
        ContextRule::Auto => return Ok(None),
        ContextRule::Evidence(e) => e,
    };
    let noise = (0..decoders)
        .map(|c| {
            ContextNoise::from_calibration(
                &config.calibration_for(c),
                pixels,
                settings.unknown_z,
                c,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    EvidenceFilter::new(settings, noise, config.initial_context).map(Some)
}

impl<const D: usize> Agent<D> {
    /// The evidence filter's step on `o`: each context's fit at its own
    /// parked belief and at the running perception's (one decoder call per
    /// context), the classifier's probabilities, the filter's update, and
    /// the perception of the context it chose: its own parked state when
    /// that fits better, else the running one (on a switch, the running
    /// state hands over its beliefs and is parked with the old context; on
    /// entering `unknown` a copy is parked with the context it explained).
    pub(super) fn infer_by_evidence(
        &self,
        filter: &EvidenceFilter,
        o: &Tensor,
        parked: &mut [Option<Box<dyn Perception<D>>>],
    ) -> Result<(ContextStep, Box<dyn Perception<D>>, EvidenceFilter)> {
        let mut filter = filter.clone();
        let probabilities = match &self.models.classifier {
            Some(cl) if filter.config().classifier => {
                class_probabilities(cl.as_ref(), o, self.config.classifier_temperature)?
            }
            _ => None,
        };
        let running = self.perception.beliefs()[self.perception.best()];
        let mut mse = Vec::with_capacity(self.models.decoders.len());
        let mut own_fits_better = Vec::with_capacity(self.models.decoders.len());
        for (c, model) in self.models.decoders.iter().enumerate() {
            let mut mu = vec![running];
            if let Some(p) = &parked[c] {
                mu.push(p.beliefs()[p.best()]);
            }
            let m = image_mse(model.as_ref(), &mu, o)?;
            let (i, best) = m
                .iter()
                .copied()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((0, f64::NAN));
            own_fits_better.push(i == 1);
            mse.push(best);
        }
        let was_unknown = filter.is_unknown();
        let step: EvidenceStep = filter.update(&mse, probabilities.as_deref())?;
        let previous = self.context();
        let active = step.best_known;
        let mut perception = self.perception.clone_box();
        if step.unknown && !was_unknown {
            // The last state that explained a frame waits, parked, for the
            // known world's return; the running one goes on searching.
            parked[previous] = Some(perception.clone_box());
        }
        if active != previous && !step.unknown {
            // The running state leaves with the old context (and hands its
            // beliefs to the new one unless the new one's own fit better).
            parked[previous] = Some(perception.clone_box());
        }
        if !step.unknown {
            if own_fits_better[active]
                && let Some(own) = parked[active].take()
            {
                perception = own;
            }
            parked[active] = None;
        }
        let decision = ContextStep {
            active,
            label: probabilities.as_deref().map(argmax),
            probabilities,
            ratios: Vec::new(),
            nonfinite: false,
            evidence: Some(step),
        };
        Ok((decision, perception, filter))
    }
}
