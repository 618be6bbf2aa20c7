//! The agent API on analytic generative models (exact Jacobians, known
//! optima): perception, active inference, actions, hypotheses, context
//! switching, validation and the non-finite guard.

use std::sync::Arc;

use aifnav_agent::free_energy::{self, FreeEnergyParams};
use aifnav_agent::{
    ActionMode, Agent, AgentAction, AgentConfig, AgentError, AgentModels, ContextModel,
    GenerativeModel, Goal, Result,
};
use aifnav_env::{Area, Frame};
use aifnav_testkit::analytic::{ChannelClassifier, GaussianBlobModel};
use candle_core::{DType, Device, Tensor};

const AREA: Area = Area {
    x: [-8.0, 8.0],
    y: [-8.0, 8.0],
};
const SHAPE: [usize; 3] = [3, 12, 12];

fn blob() -> Arc<GaussianBlobModel> {
    Arc::new(GaussianBlobModel::new(SHAPE, 0.2, vec![0.8, 0.5, 0.3], vec![0.1; 3]).unwrap())
}

/// The image the analytic world shows at a metric position.
fn view(m: &GaussianBlobModel, p: [f64; 2]) -> Tensor {
    m.frame(AREA.normalize(p[0], p[1])).unwrap()
}

/// Thesis dt with variances scaled to this 432-pixel blob so that
/// `dt * lambda_max / Sigma` (about 0.2) is a stable step: the thesis values
/// are tuned to 19,200-pixel decoder images.
fn config() -> AgentConfig {
    AgentConfig::default()
        .with_sigma_o(20.0)
        .with_sigma_mu(20.0)
}

fn agent(config: AgentConfig) -> Agent {
    Agent::new(AgentModels::single(blob(), AREA), config).unwrap()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn perception_converges_to_the_true_pose() {
    let m = blob();
    let mut agent = agent(config());
    let truth = [1.0, -1.0];
    agent.reset([-2.0, 3.0]).unwrap();
    let obs = view(&m, truth);
    let records: Vec<_> = (0..100)
        .map(|_| agent.step_with_truth(&obs, None, truth).unwrap())
        .collect();
    let (first, last) = (&records[0], &records[99]);
    assert!(first.pose_error_m.unwrap() > 4.0);
    assert!(last.pose_error_m.unwrap() < 1e-3, "{last:?}");
    assert!(last.free_energy.energy() < 1e-3 * first.free_energy.energy());
    assert!(last.mse < 1e-6 && last.action.is_none() && last.health.is_ok());
    assert_eq!(last.step, 100);
    assert_eq!(agent.steps(), 100);
    assert!(dist(agent.belief_m(), truth) < 1e-3);
    assert_eq!(last.pose_error_m, Some(dist(last.belief_m, truth)));
}

#[test]
fn active_inference_moves_the_robot_to_the_goal() {
    let m = blob();
    let mut agent = agent(config());
    let (mut robot, goal_p) = ([-3.0, -2.0], [2.0, 3.0]);
    let goal = Goal::new(&view(&m, goal_p)).unwrap();
    agent.reset(robot).unwrap();
    let mut last = dist(robot, goal_p);
    for _ in 0..150 {
        let r = agent.step(&view(&m, robot), Some(&goal)).unwrap();
        let action = r.action.expect("a goal gives an action");
        robot = action.target_m(robot);
        let d = dist(robot, goal_p);
        assert!(d <= last + 1e-9, "moved away from the goal: {d} > {last}");
        last = d;
        assert!(r.goal_mse.is_some() && r.free_energy.goal >= 0.0);
    }
    assert!(last < 0.01, "ended {last} m from the goal");
}

#[test]
fn an_agent_step_is_the_free_energy_update() {
    let m = blob();
    let cfg = config();
    let p: FreeEnergyParams = cfg.params();
    let mut agent = agent(cfg);
    let (start, robot, goal_p) = ([0.5, -1.0], [1.5, 0.5], [-2.0, 2.0]);
    agent.reset(start).unwrap();
    let goal = Goal::new(&view(&m, goal_p)).unwrap();
    let obs = view(&m, robot);
    let r = agent.step(&obs, Some(&goal)).unwrap();
    let mu0 = AREA.normalize(start[0], start[1]);
    let eval = free_energy::evaluate(m.as_ref(), &[mu0], &obs, Some(goal.image()), &p).unwrap();
    let want_mu = free_energy::euler(mu0, free_energy::belief_rate(&eval, &p)[0], p.dt);
    let want_a = free_energy::euler(mu0, free_energy::action_rate(&eval, &p)[0], p.dt);
    assert_eq!(r.belief, want_mu);
    assert_eq!(r.hypotheses[0].prior, mu0);
    assert_eq!(r.free_energy, eval.free_energy[0]);
    assert_eq!(r.mse, eval.mse[0]);
    let Some(AgentAction::Absolute {
        normalised,
        target_m,
    }) = r.action
    else {
        panic!("absolute action expected, got {:?}", r.action)
    };
    assert_eq!(normalised, want_a);
    let (x, y) = AREA.denormalize(want_a[0], want_a[1]);
    assert_eq!(target_m, [x, y]);
    // The belief moved: towards the observation and the goal.
    assert!(dist(r.belief_m, start) > 1e-3);
    assert!(dist(r.belief_m, robot) < dist(start, robot));
}

#[test]
fn delta_offsets_equal_the_absolute_moves() {
    let m = blob();
    let mut abs = agent(config());
    let mut del = agent(config().with_action_mode(ActionMode::Delta));
    let (mut robot, goal_p) = ([-3.0, -2.0], [2.0, 3.0]);
    let goal = Goal::new(&view(&m, goal_p)).unwrap();
    abs.reset(robot).unwrap();
    del.reset(robot).unwrap();
    let mut moved = 0.0;
    for _ in 0..60 {
        let obs = view(&m, robot);
        let ra = abs.step(&obs, Some(&goal)).unwrap();
        let rd = del.step(&obs, Some(&goal)).unwrap();
        assert_eq!(ra.belief, rd.belief);
        let next = ra.action.unwrap().target_m(robot);
        let Some(AgentAction::Delta { offset_m, .. }) = rd.action else {
            panic!("delta action expected")
        };
        for d in 0..2 {
            assert!((robot[d] + offset_m[d] - next[d]).abs() < 1e-9);
        }
        let env = rd.action.unwrap().to_env();
        assert_eq!(
            env,
            aifnav_env::Action::Delta {
                dx: offset_m[0],
                dy: offset_m[1],
                dyaw: 0.0
            }
        );
        moved += dist(robot, next);
        robot = next;
    }
    assert!(
        moved > 1.0,
        "the test must exercise real moves, moved {moved} m"
    );
    // The increment cap.
    let mut capped = agent(
        config()
            .with_action_mode(ActionMode::Delta)
            .with_max_delta(1e-3),
    );
    capped.reset([-3.0, -2.0]).unwrap();
    for _ in 0..10 {
        let r = capped.step(&view(&m, [1.0, 1.0]), Some(&goal)).unwrap();
        let Some(AgentAction::Delta {
            normalised,
            offset_m,
        }) = r.action
        else {
            panic!()
        };
        assert!(normalised.iter().all(|v| v.abs() <= 1e-3));
        assert!(offset_m.iter().all(|v| v.abs() <= 16e-3 + 1e-15));
    }
}

#[test]
fn absolute_actions_stay_within_the_bounds() {
    let m = blob();
    let mut agent = agent(config().with_action_bounds(0.45, 0.55));
    let goal = Goal::new(&view(&m, [7.0, 7.0])).unwrap();
    let mut robot = [0.0, 0.0];
    agent.reset(robot).unwrap();
    let mut reached = false;
    for _ in 0..100 {
        let r = agent.step(&view(&m, robot), Some(&goal)).unwrap();
        robot = r.action.unwrap().target_m(robot);
        assert!(
            robot
                .iter()
                .all(|v| (-0.8 - 1e-12..=0.8 + 1e-12).contains(v)),
            "{robot:?}"
        );
        reached |= (robot[0] - 0.8).abs() < 1e-12;
    }
    assert!(reached, "the bound must be hit");
}

#[test]
fn hypotheses_run_as_one_batch_and_the_best_is_reported() {
    let m = blob();
    let truth = [2.0, 1.0];
    let starts = [[-6.0, 6.0], [2.5, 1.5], [-1.0, -2.0]];
    let obs = view(&m, truth);
    let mut batch = agent(config());
    batch.reset_hypotheses(&starts, truth).unwrap();
    let mut singles: Vec<Agent> = starts
        .iter()
        .map(|&s| {
            let mut a = agent(config());
            a.reset(s).unwrap();
            a
        })
        .collect();
    for _ in 0..30 {
        let r = batch.step_with_truth(&obs, None, truth).unwrap();
        assert_eq!(r.hypotheses.len(), 3);
        for (k, single) in singles.iter_mut().enumerate() {
            let s = single.step_with_truth(&obs, None, truth).unwrap();
            assert_eq!(r.hypotheses[k].belief, s.belief);
            assert_eq!(r.hypotheses[k].free_energy, s.free_energy);
        }
        let best = r
            .hypotheses
            .iter()
            .map(|h| h.free_energy.total)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(r.free_energy.total, best);
        assert_eq!(r.belief, r.hypotheses[r.best].belief);
    }
    // The start nearest the truth has the lowest free energy.
    assert_eq!(batch.hypotheses().len(), 3);
    assert_eq!(batch.belief(), batch.hypotheses()[1]);
}

#[test]
fn the_classifier_switches_decoders_as_in_fig14() {
    let worlds = [
        Arc::new(GaussianBlobModel::coloured(SHAPE, 0.2, 0).unwrap()),
        Arc::new(GaussianBlobModel::coloured(SHAPE, 0.2, 1).unwrap()),
    ];
    let models = AgentModels {
        decoders: worlds
            .iter()
            .map(|w| Arc::clone(w) as Arc<dyn GenerativeModel>)
            .collect(),
        classifier: Some(Arc::new(ChannelClassifier::new(2, 50.0).unwrap())),
        area: AREA,
    };
    let mut agent = Agent::new(models, config()).unwrap();
    let pose = [1.0, 2.0];
    agent.reset(pose).unwrap();
    // 30 steps; the camera turns to world 1 at step 14 (0-based).
    let mut switches = vec![];
    for t in 0..30usize {
        let world = usize::from(t >= 14);
        let r = agent.step(&view(&worlds[world], pose), None).unwrap();
        assert_eq!(r.context.label, Some(world));
        let p = r.context.probabilities.as_ref().unwrap();
        assert!(p[world] > 0.5 && (p[0] + p[1] - 1.0).abs() < 1e-12);
        let want = usize::from(t >= 19);
        assert_eq!(r.context.active, want, "step {t}");
        assert_eq!(agent.context(), want);
        let ones = (t + 1).saturating_sub(14).min(10) as f64;
        let len = (t + 1).min(10) as f64;
        assert!((r.context.ratios[1] - ones / len).abs() < 1e-12, "step {t}");
        // The record's error is that of the active decoder, not the other.
        let obs = view(&worlds[world], pose);
        let prior = [r.hypotheses[0].prior];
        let mse = |w: usize| {
            free_energy::evaluate(worlds[w].as_ref(), &prior, &obs, None, &config().params())
                .unwrap()
                .mse[0]
        };
        assert_eq!(r.mse, mse(want), "step {t}");
        assert_ne!(r.mse, mse(1 - want), "step {t}");
        if r.context.switched {
            switches.push(t);
        }
    }
    assert_eq!(switches, vec![19]);
    assert_eq!(agent.memory().unwrap().counts(), &[0, 10]);
}

#[test]
fn frames_and_tensors_are_the_same_observation() {
    let m = blob();
    let chw: Vec<f32> = m.image([0.3, 0.6]).iter().map(|&v| v as f32).collect();
    let frame = Frame::from_chw_f32(SHAPE[2], SHAPE[1], &chw).unwrap();
    let t = Tensor::from_vec(frame.to_chw_f32(), (3, 12, 12), &Device::Cpu).unwrap();
    let goal_frame = Frame::from_chw_f32(SHAPE[2], SHAPE[1], &chw).unwrap();
    let (mut a, mut b) = (agent(config()), agent(config()));
    a.reset([0.0, 0.0]).unwrap();
    b.reset([0.0, 0.0]).unwrap();
    let ga = Goal::new(&goal_frame).unwrap();
    let gb = Goal::new(&t).unwrap();
    for _ in 0..3 {
        assert_eq!(
            a.step(&frame, Some(&ga)).unwrap(),
            b.step(&t, Some(&gb)).unwrap()
        );
    }
    let prediction = a.last_prediction().unwrap();
    assert_eq!(prediction.dims(), &[1, 3, 12, 12]);
}

#[test]
fn config_defaults_are_the_thesis_and_invalid_values_are_rejected() {
    let d = AgentConfig::default();
    assert_eq!(
        (d.sigma_o, d.sigma_mu, d.beta, d.dt, d.memory),
        (5000.0, 1000.0, 1.0, 0.02, 10)
    );
    assert_eq!(d, AgentConfig::thesis());
    assert_eq!(d.action_mode, ActionMode::Absolute);
    assert!(d.validate().is_ok());
    let bad = [
        d.clone().with_sigma_o(0.0),
        d.clone().with_sigma_o(f64::NAN),
        d.clone().with_sigma_mu(-5.0),
        d.clone().with_sigma_mu(f64::INFINITY),
        d.clone().with_dt(0.0),
        d.clone().with_beta(-1.0),
        d.clone().with_beta(f64::NAN),
        d.clone().with_memory(0),
        d.clone().with_memory(usize::MAX),
        d.clone().with_action_bounds(1.0, 0.0),
        d.clone().with_action_bounds(0.0, f64::INFINITY),
        d.clone().with_max_delta(0.0),
    ];
    for c in bad {
        assert!(matches!(c.validate(), Err(AgentError::Invalid(_))), "{c:?}");
        let e = Agent::new(AgentModels::single(blob(), AREA), c);
        assert!(matches!(e, Err(AgentError::Invalid(_))));
    }
    // Serde: round trip, partial files take defaults, unknown keys fail.
    let json = serde_json::to_string(&d.clone().with_action_mode(ActionMode::Delta)).unwrap();
    let back: AgentConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back.action_mode, ActionMode::Delta);
    let partial: AgentConfig =
        serde_json::from_str(r#"{"sigma_o": 1000.0, "action_mode": "delta"}"#).unwrap();
    assert_eq!(
        partial,
        d.clone()
            .with_sigma_o(1000.0)
            .with_action_mode(ActionMode::Delta)
    );
    assert!(serde_json::from_str::<AgentConfig>(r#"{"sigma": 1.0}"#).is_err());
}

#[test]
fn agent_new_rejects_inconsistent_models() {
    let cfg = config();
    let empty = AgentModels {
        decoders: vec![],
        classifier: None,
        area: AREA,
    };
    assert!(matches!(
        Agent::new(empty, cfg.clone()),
        Err(AgentError::Invalid(_))
    ));
    let other =
        Arc::new(GaussianBlobModel::new([3, 8, 8], 0.2, vec![0.5; 3], vec![0.1; 3]).unwrap());
    let mixed = AgentModels {
        decoders: vec![blob(), other],
        classifier: None,
        area: AREA,
    };
    assert!(Agent::new(mixed, cfg.clone()).is_err());
    let one = AgentModels::single(blob(), AREA);
    assert!(Agent::new(one.clone(), cfg.clone().with_initial_context(1)).is_err());
    let three_classes = AgentModels {
        classifier: Some(Arc::new(ChannelClassifier::new(3, 1.0).unwrap())),
        ..one.clone()
    };
    assert!(Agent::new(three_classes, cfg.clone()).is_err());
    let flat = AgentModels {
        area: Area {
            x: [1.0, 1.0],
            y: [0.0, 1.0],
        },
        ..one
    };
    assert!(Agent::new(flat, cfg).is_err());
}

#[test]
fn bad_inputs_are_errors_and_leave_the_state_alone() {
    let m = blob();
    let mut agent = agent(config());
    agent.reset([1.0, 1.0]).unwrap();
    let before = agent.belief();
    let nan = Tensor::full(f32::NAN, (1, 3, 12, 12), &Device::Cpu).unwrap();
    assert!(matches!(
        agent.step(&nan, None),
        Err(AgentError::Invalid(_))
    ));
    let bytes = Tensor::zeros((1, 3, 12, 12), DType::U8, &Device::Cpu).unwrap();
    assert!(matches!(
        agent.step(&bytes, None),
        Err(AgentError::Invalid(_))
    ));
    let small = Tensor::zeros((1, 3, 8, 8), DType::F32, &Device::Cpu).unwrap();
    assert!(agent.step(&small, None).is_err());
    let batch = Tensor::zeros((2, 3, 12, 12), DType::F32, &Device::Cpu).unwrap();
    assert!(agent.step(&batch, None).is_err());
    let small_goal = Goal::new(&small).unwrap();
    assert!(
        agent
            .step(&view(&m, [0.0, 0.0]), Some(&small_goal))
            .is_err()
    );
    assert!(
        agent
            .step_with_truth(&view(&m, [0.0, 0.0]), None, [f64::NAN, 0.0])
            .is_err()
    );
    assert!(agent.reset_hypotheses(&[], [0.0, 0.0]).is_err());
    assert!(agent.reset([f64::INFINITY, 0.0]).is_err());
    assert_eq!((agent.belief(), agent.steps()), (before, 0));
}

/// The blob, but with a NaN `J^T e` component for beliefs right of `x`
/// (normalised).
struct NanBeyond {
    inner: GaussianBlobModel,
    x: f32,
}

impl GenerativeModel for NanBeyond {
    fn image_shape(&self) -> [usize; 3] {
        self.inner.image_shape()
    }
    fn predict(&self, mu: &Tensor) -> Result<Tensor> {
        self.inner.predict(mu)
    }
    fn vjp(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor> {
        let v = self.inner.vjp(mu, e)?.to_vec2::<f32>()?;
        let m = mu.to_vec2::<f32>()?;
        let out: Vec<f32> = v
            .iter()
            .zip(&m)
            .flat_map(|(g, b)| {
                if b[0] > self.x {
                    [f32::NAN, g[1]]
                } else {
                    [g[0], g[1]]
                }
            })
            .collect();
        Ok(Tensor::from_vec(out, (m.len(), 2), &Device::Cpu)?)
    }
    fn jacobian(&self, mu: &Tensor) -> Result<(Tensor, Tensor)> {
        self.inner.jacobian(mu)
    }
}

/// A classifier whose logits are always NaN.
struct NanClassifier;

impl ContextModel for NanClassifier {
    fn num_classes(&self) -> usize {
        1
    }
    fn logits(&self, images: &Tensor) -> Result<Tensor> {
        Ok(Tensor::full(f32::NAN, (images.dim(0)?, 1), &Device::Cpu)?)
    }
}

#[test]
fn nonfinite_updates_are_discarded_and_reported() {
    let m = blob();
    let faulty = Arc::new(NanBeyond {
        inner: (*m).clone(),
        x: 0.7,
    });
    let mut agent = Agent::new(AgentModels::single(faulty.clone(), AREA), config()).unwrap();
    // Hypothesis 1 (x = 5 m -> 0.8125 normalised) is in the NaN region.
    agent
        .reset_hypotheses(&[[1.0, 0.0], [5.0, 0.0]], [1.0, 0.0])
        .unwrap();
    let stuck = agent.hypotheses()[1];
    let obs = view(&m, [0.0, 0.0]);
    for _ in 0..5 {
        let r = agent.step(&obs, None).unwrap();
        assert_eq!(r.health.nonfinite_hypotheses, vec![1]);
        assert!(!r.health.is_ok() && !r.hypotheses[1].finite && r.hypotheses[0].finite);
        assert_eq!(r.hypotheses[1].belief, stuck);
        assert_eq!(r.best, 0);
        assert!(r.belief.iter().all(|v| v.is_finite()));
    }
    assert!(
        dist(agent.belief_m(), [1.0, 0.0]) > 1e-3,
        "the finite hypothesis moved"
    );
    // A single faulted hypothesis: no action, the action state is kept.
    let goal = Goal::new(&view(&m, [0.0, 0.0])).unwrap();
    agent.reset([5.0, 0.0]).unwrap();
    let (a0, mu0) = (agent.action(), agent.belief());
    let r = agent.step(&obs, Some(&goal)).unwrap();
    assert!(r.health.nonfinite_action && r.action.is_none());
    assert_eq!((agent.action(), agent.belief()), (a0, mu0));
    // The agent recovers once the belief is somewhere finite.
    agent.reset([0.5, 0.0]).unwrap();
    let r = agent.step(&obs, Some(&goal)).unwrap();
    assert!(r.health.is_ok() && r.action.is_some());
    // Non-finite classifier logits leave the memory untouched.
    let models = AgentModels {
        classifier: Some(Arc::new(NanClassifier)),
        ..AgentModels::single(m.clone(), AREA)
    };
    let mut agent = Agent::new(models, config()).unwrap();
    agent.reset([0.0, 0.0]).unwrap();
    let r = agent.step(&obs, None).unwrap();
    assert!(r.health.nonfinite_classifier && r.context.label.is_none());
    assert!(agent.memory().unwrap().is_empty());
    assert_eq!(r.context.active, 0);
}

/// A generative model whose every call fails.
struct Failing;

impl GenerativeModel for Failing {
    fn image_shape(&self) -> [usize; 3] {
        SHAPE
    }
    fn predict(&self, _mu: &Tensor) -> Result<Tensor> {
        Err(AgentError::Invalid("broken model".into()))
    }
    fn vjp(&self, _mu: &Tensor, _e: &Tensor) -> Result<Tensor> {
        Err(AgentError::Invalid("broken model".into()))
    }
    fn jacobian(&self, _mu: &Tensor) -> Result<(Tensor, Tensor)> {
        Err(AgentError::Invalid("broken model".into()))
    }
}

#[test]
fn a_failing_step_changes_nothing() {
    let models = AgentModels {
        decoders: vec![Arc::new(Failing)],
        classifier: Some(Arc::new(ChannelClassifier::new(1, 1.0).unwrap())),
        area: AREA,
    };
    let mut agent = Agent::new(models, config()).unwrap();
    agent.reset([1.0, 2.0]).unwrap();
    let obs = view(&blob(), [0.0, 0.0]);
    let e = agent.step(&obs, None);
    assert!(matches!(e, Err(AgentError::Invalid(m)) if m == "broken model"));
    assert!(agent.memory().unwrap().is_empty());
    assert_eq!((agent.steps(), agent.belief_m()), (0, [1.0, 2.0]));
    assert!(agent.last_prediction().is_none());
}
