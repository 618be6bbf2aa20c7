//! The figure of one expected-free-energy run, re-executed from its seed
//! and checked to repeat the measured one.

use super::*;

/// The figure of one expected-free-energy run (`one_run.png`).
#[derive(Debug, Clone)]
pub struct RunFigure {
    /// Its file name under the output directory.
    pub file: String,
    /// The run it shows.
    pub run: usize,
}

/// The run the figure shows: the first whose start standing still does not
/// resolve and the expected-free-energy policy does, else the first that
/// standing still does not resolve, else run 0.
pub fn figure_run(runs: &[LocalizationRun]) -> usize {
    let of = |s: Strategy, i: usize| runs.iter().find(|r| r.strategy == s && r.run == i);
    let ambiguous: Vec<usize> = runs
        .iter()
        .filter(|r| r.strategy == Strategy::Still && r.steps_to_resolve.is_none())
        .map(|r| r.run)
        .collect();
    ambiguous
        .iter()
        .copied()
        .find(|&i| {
            of(Strategy::ExpectedFreeEnergy, i).is_some_and(|r| r.steps_to_resolve.is_some())
        })
        .or(ambiguous.first().copied())
        .unwrap_or(0)
}

/// Runs the expected-free-energy localization run [`figure_run`] again,
/// recording its steps, checks that it is the run the experiments measured
/// (the same seed gives the same run) and draws it into `<out>/one_run.png`.
pub(super) fn draw_run_figure(
    world: &World,
    models: &AgentModels,
    spec: &ActiveSpec,
    result: &ActiveResult,
    seed: u64,
    out: &Path,
) -> Result<RunFigure> {
    let run = figure_run(&result.localization);
    let mut steps = Vec::new();
    let again = localize_run(
        world,
        models,
        spec,
        &result.calibration,
        result.temperature.temperature,
        Strategy::ExpectedFreeEnergy,
        run,
        localization_seed(held_out_seed(seed), run),
        Some(&mut steps),
    )?;
    let measured = result
        .localization
        .iter()
        .find(|r| r.strategy == Strategy::ExpectedFreeEnergy && r.run == run)
        .context("the figure's run is not among the measured runs")?;
    if again.steps_to_resolve != measured.steps_to_resolve
        || again.final_error_m.to_bits() != measured.final_error_m.to_bits()
    {
        bail!(
            "the expected-free-energy run {run} did not repeat: resolved at {:?} then {:?}",
            measured.steps_to_resolve,
            again.steps_to_resolve
        );
    }
    let columns: Vec<plots::EpisodeStep> = steps
        .iter()
        .map(|s| {
            let efe = s.record.policy.efe.as_ref();
            plots::EpisodeStep {
                frame: (
                    s.observation.width(),
                    s.observation.height(),
                    s.observation.as_bytes().to_vec(),
                ),
                truth: [s.pose.x, s.pose.y],
                hypotheses: s
                    .record
                    .hypotheses
                    .iter()
                    .map(|h| (h.belief_m, h.weight.unwrap_or(0.0)))
                    .collect(),
                g: efe.map_or_else(Vec::new, |e| e.candidates.iter().map(|c| c.g).collect()),
                chosen: efe.map(|e| e.chosen),
                truth_weight: weight_near_truth(&s.record, [s.pose.x, s.pose.y]),
            }
        })
        .collect();
    let a = world.area();
    let file = "one_run.png".to_string();
    plots::active_episode(
        &out.join(&file),
        &format!(
            "{}: expected-free-energy run {run}, start ({:.2}, {:.2})",
            world.name(),
            measured.start[0],
            measured.start[1]
        ),
        (a.x, a.y),
        &columns,
    )?;
    Ok(RunFigure { file, run })
}
