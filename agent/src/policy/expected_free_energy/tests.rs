//! The policy on analytic aliased worlds: what it chooses and why.

use aifnav_env::Area;
use aifnav_nn::models::GenerativeModel;
use candle_core::{Device, Tensor};

use super::*;
use crate::config::AgentConfig;
use crate::context::ContextNoise;
use crate::free_energy::FreeEnergy;
use crate::observation::Goal;
use crate::perception::{HypothesisPercept, Percept};
use crate::policy_rule::MAX_HORIZON;

/// Metres are normalised coordinates here.
const UNIT: Area = Area {
    x: [0.0, 1.0],
    y: [0.0, 1.0],
};

/// An aliased analytic world: a texture of period 0.25 in `x` (poses
/// 0.25 apart look the same) and, beyond `y > reveal_y`, four pixels
/// that show `x` itself (an end of the pattern, seen only from there).
struct Aliased {
    reveal_y: f64,
}

impl Aliased {
    fn image(&self, mu: [f64; 2]) -> Vec<f32> {
        let t = 2.0 * std::f64::consts::PI * 4.0 * mu[0];
        let end = if mu[1] > self.reveal_y { mu[0] } else { 0.0 };
        [t.sin(), t.cos(), end, end, end, end]
            .iter()
            .map(|&v| v as f32)
            .collect()
    }
}

impl GenerativeModel for Aliased {
    fn image_shape(&self) -> [usize; 3] {
        [1, 1, 6]
    }
    fn predict(&self, mu: &Tensor) -> aifnav_nn::error::Result<Tensor> {
        let rows = mu.to_dtype(DType::F64)?.to_vec2::<f64>()?;
        let data: Vec<f32> = rows.iter().flat_map(|r| self.image([r[0], r[1]])).collect();
        Ok(Tensor::from_vec(data, (rows.len(), 1, 1, 6), &Device::Cpu)?)
    }
    fn vjp(&self, _: &Tensor, _: &Tensor) -> aifnav_nn::error::Result<Tensor> {
        Err(AgentError::Invalid(
            "the policy never differentiates".into(),
        ))
    }
    fn jacobian(&self, _: &Tensor) -> aifnav_nn::error::Result<(Tensor, Tensor)> {
        Err(AgentError::Invalid(
            "the policy never differentiates".into(),
        ))
    }
}

fn noise() -> ContextNoise {
    ContextNoise {
        pixel_variance: 0.01,
        effective_pixels: 100.0,
        unknown_mse: f64::INFINITY,
    }
}

fn percept(beliefs: &[[f64; 2]]) -> Percept<2> {
    Percept {
        hypotheses: beliefs
            .iter()
            .map(|&b| HypothesisPercept {
                prior: b,
                belief: b,
                free_energy: FreeEnergy::from_squared_errors(0.0, None, 6, &Default::default()),
                mse: 0.01,
                discarded: false,
                resampled: false,
            })
            .collect(),
        best: 0,
        prediction: Tensor::zeros((1, 1, 1, 6), DType::F32, &Device::Cpu).unwrap(),
        goal_mse: None,
        sensory_gradient: None,
        linearisation: None,
        nonfinite: vec![],
        diverged: vec![],
    }
}

fn delta_space() -> ActionSpace<2> {
    ActionSpace::new(
        &AgentConfig::global().with_action_mode(ActionMode::Delta),
        UNIT,
    )
}

fn policy(config: EfeConfig) -> ExpectedFreeEnergy<2> {
    ExpectedFreeEnergy::new(delta_space(), config, GlobalConfig::default()).unwrap()
}

fn decide(
    p: &mut ExpectedFreeEnergy<2>,
    model: &dyn GenerativeModel,
    beliefs: &[[f64; 2]],
    goal: Option<&Goal>,
) -> (Decision<2>, EfeRecord) {
    let percept = percept(beliefs);
    let mse = vec![0.01; beliefs.len()];
    let w = HypothesisWeights::new(noise(), &mse, &vec![false; beliefs.len()]).unwrap();
    let d = p
        .act(PolicyInput {
            model,
            context: 0,
            goal,
            percept: &percept,
            steps: 0,
            weights: Some(&w),
        })
        .unwrap();
    let r = d.record.efe.clone().unwrap();
    (d, r)
}

#[test]
fn one_step_moves_to_where_the_aliased_modes_look_different() {
    let model = Aliased { reveal_y: 0.6 };
    let mut p = policy(EfeConfig::default());
    // Two modes 0.25 apart see the same frame at y = 0.3.
    let (d, r) = decide(&mut p, &model, &[[0.2, 0.3], [0.45, 0.3]], None);
    assert_eq!(r.candidates.len(), 17);
    assert_eq!((r.horizon, r.modes, r.reach), (1, 2, None));
    let chosen = &r.candidates[r.chosen];
    // The first move that reveals the end, straight towards it.
    assert_eq!(chosen.move_m, vec![0.0, 0.5]);
    // It resolves the two equal modes: an information gain of ln 2.
    assert!((chosen.ambiguity + 2f64.ln()).abs() < 1e-9, "{chosen:?}");
    // Standing still (and moving along the texture) learns nothing (up
    // to the f32 rounding of the poses the model is given).
    assert!(
        r.candidates[0].ambiguity.abs() < 1e-6,
        "{:?}",
        r.candidates[0]
    );
    assert!(
        r.candidates[1].ambiguity.abs() < 1e-6,
        "{:?}",
        r.candidates[1]
    );
    for c in &r.candidates {
        assert_eq!(c.risk, 0.0);
        assert_eq!(c.g, c.risk + c.ambiguity);
        assert!(
            c.ambiguity <= 1e-12 && c.ambiguity >= -2f64.ln() - 1e-12,
            "{c:?}"
        );
        assert_eq!(c.plan_g, None);
    }
    match d.action {
        Some(crate::record::AgentAction::Delta { offset_m, .. }) => {
            assert_eq!(offset_m, [0.0, 0.5]);
        }
        a => panic!("expected a relative move, got {a:?}"),
    }
    assert_eq!(d.motion, [0.0, 0.5]);
}

/// A decoder whose error differs between the copies (a constant offset
/// of one pixel, `bias` per period) predicts different frames for two
/// modes that see the same one: that disagreement is there already
/// and no move changes it, so standing still learns nothing and the
/// move that reveals the end is found as without the error.
#[test]
fn a_disagreement_the_modes_already_have_tells_nothing() {
    struct Biased(Aliased);
    impl GenerativeModel for Biased {
        fn image_shape(&self) -> [usize; 3] {
            self.0.image_shape()
        }
        fn predict(&self, mu: &Tensor) -> aifnav_nn::error::Result<Tensor> {
            let rows = mu.to_dtype(DType::F64)?.to_vec2::<f64>()?;
            let data: Vec<f32> = rows
                .iter()
                .flat_map(|r| {
                    let mut v = self.0.image([r[0], r[1]]);
                    v[0] += 0.3 * (4.0 * r[0]).floor() as f32;
                    v
                })
                .collect();
            Ok(Tensor::from_vec(data, (rows.len(), 1, 1, 6), &Device::Cpu)?)
        }
        fn vjp(&self, a: &Tensor, b: &Tensor) -> aifnav_nn::error::Result<Tensor> {
            self.0.vjp(a, b)
        }
        fn jacobian(&self, a: &Tensor) -> aifnav_nn::error::Result<(Tensor, Tensor)> {
            self.0.jacobian(a)
        }
    }
    let model = Biased(Aliased { reveal_y: 0.6 });
    let modes = [[0.2, 0.3], [0.45, 0.3]];
    let mut p = policy(EfeConfig::default());
    let (_, r) = decide(&mut p, &model, &modes, None);
    assert!(
        r.candidates[0].ambiguity.abs() < 1e-6,
        "{:?}",
        r.candidates[0]
    );
    assert_eq!(r.candidates[r.chosen].move_m, vec![0.0, 0.5]);
    assert!((r.candidates[r.chosen].ambiguity + 2f64.ln()).abs() < 1e-6);
}

#[test]
fn a_resolved_belief_without_a_goal_stays_and_with_one_seeks_it() {
    let model = Aliased { reveal_y: 0.6 };
    let mut p = policy(EfeConfig::default());
    let (_, r) = decide(&mut p, &model, &[[0.2, 0.3]], None);
    assert_eq!((r.chosen, r.modes), (0, 1));
    assert!(r.candidates.iter().all(|c| c.g == 0.0));
    // Hypotheses within merge_m join one mode.
    let (_, r) = decide(&mut p, &model, &[[0.2, 0.3], [0.22, 0.3]], None);
    assert_eq!((r.chosen, r.modes), (0, 1));
    // The goal's view is seen from (0.2, 0.8): the move there has no risk.
    let goal_image = Tensor::from_vec(model.image([0.2, 0.8]), (1, 1, 1, 6), &Device::Cpu).unwrap();
    let goal = Goal::new(&goal_image).unwrap();
    let (_, r) = decide(&mut p, &model, &[[0.2, 0.3]], Some(&goal));
    assert_eq!(r.candidates[r.chosen].move_m, vec![0.0, 0.5]);
    assert!(r.candidates[r.chosen].risk.abs() < 1e-9);
    assert!(r.candidates[0].risk > 1.0);
}

#[test]
fn a_deeper_search_finds_the_end_one_step_cannot_reach() {
    let model = Aliased { reveal_y: 0.6 };
    let candidates = Some(vec![
        vec![0.0, 0.0],
        vec![0.0, 0.2],
        vec![0.0, -0.2],
        vec![0.2, 0.0],
    ]);
    let modes = [[0.2, 0.3], [0.45, 0.3]];
    // One step of 0.2 m reaches y = 0.5: every move ties, so without a
    // look along straight lines it stays.
    let mut one = policy(EfeConfig {
        candidates: candidates.clone(),
        reach: 1,
        ..EfeConfig::default()
    });
    let (_, r) = decide(&mut one, &model, &modes, None);
    assert_eq!((r.chosen, r.reach), (0, None), "{r:?}");
    assert!(r.candidates.iter().all(|c| c.g.abs() < 1e-6), "{r:?}");
    // Two repeats of the move towards the end reach y = 0.7.
    let mut line = policy(EfeConfig {
        candidates: candidates.clone(),
        ..EfeConfig::default()
    });
    let (d, r) = decide(&mut line, &model, &modes, None);
    assert_eq!((r.chosen, r.reach), (1, Some(2)), "{r:?}");
    assert_eq!(d.motion, [0.0, 0.2]);
    // Two steps reach y = 0.7, where the modes differ.
    let mut two = policy(EfeConfig {
        candidates,
        horizon: 2,
        beam: 3,
        ..EfeConfig::default()
    });
    let (d, r) = decide(&mut two, &model, &modes, None);
    assert_eq!(r.horizon, 2);
    assert_eq!(r.chosen, 1, "{r:?}");
    assert!(
        (r.candidates[1].plan_g.unwrap() + 2f64.ln()).abs() < 1e-6,
        "{r:?}"
    );
    // The beam of 3 expanded three of the four first moves, the one
    // towards the end among them; the fourth was pruned.
    assert_eq!(
        r.candidates.iter().filter(|c| c.plan_g.is_some()).count(),
        3
    );
    assert_eq!(d.motion, [0.0, 0.2]);
}

#[test]
fn bad_settings_are_errors() {
    let d = EfeConfig::default;
    let cases = [
        (
            EfeConfig {
                candidates: Some(vec![]),
                ..d()
            },
            "candidate set is empty",
        ),
        (
            EfeConfig {
                candidates: Some(vec![vec![0.0, 0.0], vec![f64::NAN, 0.1]]),
                ..d()
            },
            "candidate 1",
        ),
        (
            EfeConfig { horizon: 0, ..d() },
            "outside the supported depths",
        ),
        (
            EfeConfig {
                horizon: MAX_HORIZON + 1,
                ..d()
            },
            "outside the supported depths",
        ),
        (EfeConfig { beam: 0, ..d() }, "beam"),
        (EfeConfig { reach: 0, ..d() }, "reach must be in 1..=64"),
        (
            EfeConfig {
                min_weight: 1.0,
                ..d()
            },
            "min_weight",
        ),
    ];
    for (config, message) in cases {
        let e = config.validate().unwrap_err().to_string();
        assert!(e.contains(message), "{e}");
    }
    // A candidate of another dimension than the pose's.
    let three = EfeConfig {
        candidates: Some(vec![vec![0.0, 0.0, 0.1]]),
        ..EfeConfig::default()
    };
    let e =
        ExpectedFreeEnergy::<2>::new(delta_space(), three, GlobalConfig::default()).unwrap_err();
    assert!(e.to_string().contains("has 3 values"), "{e}");
    // Absolute targets are not moves.
    let abs = ActionSpace::new(
        &AgentConfig::global().with_action_mode(ActionMode::Absolute),
        UNIT,
    );
    let e = ExpectedFreeEnergy::<2>::new(abs, EfeConfig::default(), GlobalConfig::default())
        .unwrap_err();
    assert!(e.to_string().contains("action_mode = delta"), "{e}");
    // Without the global mode's weights there is nothing to weigh.
    let model = Aliased { reveal_y: 0.6 };
    let percept = percept(&[[0.2, 0.3]]);
    let e = policy(EfeConfig::default())
        .act(PolicyInput {
            model: &model,
            context: 0,
            goal: None,
            percept: &percept,
            steps: 0,
            weights: None,
        })
        .unwrap_err();
    assert!(e.to_string().contains("weighted hypotheses"), "{e}");
}
