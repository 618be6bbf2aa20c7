//! Context by model evidence through the Agent API, on analytic worlds that
//! differ by the colour of their blob (each a decoder of the bank) and share
//! one frame of coordinates: a switch of world switches the context in the
//! step whose frame shows it (one-step visits included), a world no decoder
//! knows is called `unknown` and moves nothing, and the context comes back
//! with the known world; the vote of the thesis is unchanged.

use std::sync::Arc;

use aifnav_agent::context::EvidenceConfig;
use aifnav_agent::uncertainty::{CalibrationConfig, calibrate};
use aifnav_agent::{
    Agent, AgentConfig, AgentModels, Calibration, ContextRule, GenerativeModel, GlobalConfig,
    ObservedImage, StepRecord,
};
use aifnav_env::Area;
use aifnav_testkit::analytic::{ChannelClassifier, GaussianBlobModel};
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const AREA: Area = Area {
    x: [-8.0, 8.0],
    y: [-8.0, 8.0],
};
/// Four colours: worlds 0-2 are the bank's, world 3 is unknown to it.
const SHAPE: [usize; 3] = [4, 16, 16];
const NOISE_SD: f32 = 0.02;

fn world(colour: usize) -> GaussianBlobModel {
    GaussianBlobModel::coloured(SHAPE, 0.15, colour).unwrap()
}

/// A noisy frame of world `colour` at the metric position `p`.
fn frame(colour: usize, p: [f64; 2], rng: &mut ChaCha8Rng) -> Tensor {
    let u = AREA.normalize(p[0], p[1]);
    let noise = Normal::new(0.0f32, NOISE_SD).unwrap();
    let v: Vec<f32> = world(colour)
        .image(u)
        .iter()
        .map(|&x| x as f32 + noise.sample(rng))
        .collect();
    Tensor::from_vec(v, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap()
}

/// Each decoder's calibration on 40 held-out noisy frames of its own world.
fn calibrations() -> Vec<Calibration> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..3)
        .map(|c| {
            let truth: Vec<[f64; 2]> = (0..40)
                .map(|i| [-6.0 + 0.3 * i as f64, 5.0 - 0.25 * i as f64])
                .collect();
            let frames: Vec<Tensor> = truth.iter().map(|t| frame(c, *t, &mut rng)).collect();
            let obs: Vec<ObservedImage<'_>> = frames.iter().map(ObservedImage::from).collect();
            calibrate(
                &world(c),
                &AREA,
                &obs,
                &truth,
                &CalibrationConfig::default(),
            )
            .unwrap()
        })
        .collect()
}

fn models(classifier: bool) -> AgentModels {
    let decoders: Vec<Arc<dyn GenerativeModel>> = (0..3)
        .map(|c| Arc::new(world(c)) as Arc<dyn GenerativeModel>)
        .collect();
    AgentModels {
        decoders,
        classifier: classifier.then(|| {
            Arc::new(ChannelClassifier::new(3, 20.0).unwrap())
                as Arc<dyn aifnav_agent::ContextModel>
        }),
        area: AREA,
    }
}

fn config(rule: ContextRule) -> AgentConfig {
    AgentConfig::global()
        .with_global(GlobalConfig {
            hypotheses: 16,
            ..GlobalConfig::default()
        })
        .with_calibration(calibrations())
        .with_context(rule)
}

/// Runs the agent standing at `p` through frames of the worlds `worlds`.
fn run(agent: &mut Agent, worlds: &[usize], p: [f64; 2], seed: u64) -> Vec<StepRecord> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    agent.reset([0.0, 0.0]).unwrap();
    worlds
        .iter()
        .map(|&w| {
            agent
                .step_with_truth(&frame(w, p, &mut rng), None, p)
                .unwrap()
        })
        .collect()
}

#[test]
fn a_change_of_world_switches_the_context_within_the_step() {
    let p = [2.5, -3.0];
    // Localize in world 0, then one-step visits and longer stays.
    let mut worlds = vec![0; 8];
    worlds.extend([1, 0, 0, 2, 2, 2, 2, 0, 1, 1, 2, 0]);
    for classifier in [true, false] {
        let mut agent = Agent::new(models(classifier), config(ContextRule::Auto)).unwrap();
        assert!(agent.evidence_filter().is_some(), "auto is the filter here");
        let recs = run(&mut agent, &worlds, p, 1);
        for (t, (r, &w)) in recs.iter().zip(&worlds).enumerate() {
            let e = r.context.evidence.as_ref().expect("the filter's step");
            assert_eq!(e.posterior.len(), 4, "three contexts and unknown");
            assert!(!e.unknown, "step {t}: {e:?}");
            assert_eq!(
                r.context.active, w,
                "step {t}, classifier {classifier}: {e:?}"
            );
            if t >= 8 {
                assert!(e.posterior[w] > 0.99, "step {t}: {:?}", e.posterior);
            }
            assert_eq!(r.context.probabilities.is_some(), classifier);
        }
        // The handed-over belief is already right in every world.
        for r in &recs[8..] {
            assert!(r.pose_error_m.unwrap() < 0.05, "{:?}", r.belief_m);
        }
        let switches = recs.iter().filter(|r| r.context.switched).count();
        let changes = worlds.windows(2).filter(|w| w[0] != w[1]).count();
        assert_eq!(switches, changes);
    }
}

#[test]
fn an_unknown_world_is_named_moves_nothing_and_the_known_one_comes_back() {
    let p = [-4.0, 1.5];
    let mut worlds = vec![0; 8];
    worlds.extend([3, 3, 3, 3, 0, 0, 3, 0]);
    let mut agent = Agent::new(models(true), config(ContextRule::Auto)).unwrap();
    let recs = run(&mut agent, &worlds, p, 2);
    let localized = recs[7].belief_m;
    for (t, (r, &w)) in recs.iter().zip(&worlds).enumerate().skip(8) {
        assert_eq!(
            r.context.unknown(),
            w == 3,
            "step {t}: {:?}",
            r.context.evidence
        );
        if w == 3 {
            assert!(r.action.is_none());
        } else {
            assert_eq!(r.context.active, 0);
            assert!(r.pose_error_m.unwrap() < 0.05);
        }
    }
    assert!(!agent.context_unknown());
    let d = (agent.belief_m()[0] - localized[0]).hypot(agent.belief_m()[1] - localized[1]);
    assert!(d < 0.05, "{:?} vs {localized:?}", agent.belief_m());

    // Without the unknown state the least bad context is served.
    let rule = ContextRule::Evidence(EvidenceConfig {
        unknown: false,
        ..EvidenceConfig::default()
    });
    let mut agent = Agent::new(models(true), config(rule)).unwrap();
    let recs = run(&mut agent, &worlds, p, 2);
    assert!(recs.iter().all(|r| !r.context.unknown()));
    assert_eq!(
        recs[9].context.evidence.as_ref().unwrap().posterior.len(),
        3
    );
}

#[test]
fn the_vote_and_bad_settings() {
    // The thesis mode keeps the vote under `auto`.
    let thesis = AgentConfig::default().with_calibration(calibrations());
    let agent = Agent::new(models(true), thesis.clone()).unwrap();
    assert!(agent.evidence_filter().is_none());
    // So does the global mode without fit statistics.
    let plain = AgentConfig::global().with_calibration(vec![Calibration::default(); 3]);
    assert!(
        Agent::new(models(true), plain.clone())
            .unwrap()
            .evidence_filter()
            .is_none()
    );
    // Asked for, the filter needs them, by context.
    let e = Agent::new(
        models(true),
        plain.with_context(ContextRule::Evidence(EvidenceConfig::default())),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("context 0") && e.to_string().contains("fit_mse"),
        "{e}"
    );
    for hazard in [0.0, 1.0, 1.5] {
        let rule = ContextRule::Evidence(EvidenceConfig {
            hazard,
            ..EvidenceConfig::default()
        });
        let e = Agent::new(models(true), config(rule)).unwrap_err();
        assert!(e.to_string().contains("hazard"), "{e}");
    }
    let mut bad = config(ContextRule::Auto);
    bad.classifier_temperature = 0.0;
    assert!(Agent::new(models(true), bad).is_err());
    // The config's JSON names the rule.
    let json =
        serde_json::to_value(config(ContextRule::Evidence(EvidenceConfig::default()))).unwrap();
    assert_eq!(json["context"]["rule"], "evidence");
    assert_eq!(json["context"]["hazard"], 0.01);
}
