//! The experiment plumbing of `aifnav reproduce` on analytic models whose
//! optimum is known (no trained networks needed).

use std::sync::Arc;

use aifnav::agent::{AgentConfig, AgentModels, FreeEnergyParams, GenerativeModel};
use aifnav::env::World;
use aifnav::reproduce::context_switch::{self, ContextSwitchSpec};
use aifnav::reproduce::localization::{self, LocalizationSpec, ObservationSource};
use aifnav::reproduce::stats::Summary;
use aifnav_testkit::analytic::{ChannelClassifier, GaussianBlobModel};

fn blob() -> GaussianBlobModel {
    GaussianBlobModel::coloured([3, 16, 16], 0.8, 0).unwrap()
}

#[test]
fn synthetic_localization_converges_on_a_smooth_model() {
    let world = World::builtin("squares").unwrap();
    let model = blob();
    let spec = LocalizationSpec {
        lim: 1.0,
        runs: 6,
        steps: 200,
        source: ObservationSource::Synthetic,
        // A 16x16 blob has far fewer pixels than a camera frame: a smaller
        // variance than the thesis' gives a comparable step. The blob is wide
        // (0.8 of the area) so that every start lies in the true basin.
        params: FreeEnergyParams {
            sigma_o: 1.0,
            dt: 0.02,
            ..FreeEnergyParams::default()
        },
        seed: 3,
    };
    let r = localization::run(&world, &model, &spec).unwrap();
    assert_eq!(r.errors.len(), 6);
    assert!(r.errors.iter().all(|e| e.len() == 201));
    let start = Summary::of(&r.errors.iter().map(|e| e[0]).collect::<Vec<_>>());
    let end = Summary::of(&r.errors.iter().map(|e| e[200]).collect::<Vec<_>>());
    assert!(end.mean < 0.05 * start.mean, "start {start:?} end {end:?}");
    assert_eq!(r.nonfinite_runs, 0);
    // Same seed, same experiment.
    let again = localization::run(&world, &model, &spec).unwrap();
    assert_eq!(again.errors, r.errors);
}

#[test]
fn context_switch_follows_the_memory_rule() {
    // ChannelClassifier labels by the brightest channel: the squares wall is
    // green (label 1), the circles wall maroon (label 0).
    let world = World::builtin("two_walls").unwrap();
    let d: Arc<dyn GenerativeModel> =
        Arc::new(GaussianBlobModel::coloured([3, 80, 80], 0.2, 0).unwrap());
    let models = AgentModels {
        decoders: vec![d.clone(), d],
        classifier: Some(Arc::new(ChannelClassifier::new(2, 50.0).unwrap())),
        area: *world.area(),
    };
    let spec = ContextSwitchSpec {
        steps: 12,
        turn_step: 3,
        position: [0.0, 0.0],
        config: AgentConfig::thesis(),
    };
    let r = context_switch::run(&world, &models, &spec).unwrap();
    assert_eq!(r.labels, [1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    // 3 old labels: the new label must outnumber them (a tie keeps the old).
    assert_eq!(r.switch_step, Some(7));
    assert_eq!(r.active[5], 1);
    assert_eq!(r.active[6], 0);
    assert_eq!(r.ratios[2], vec![0.0, 1.0]);
}
