//! The `global` mode through the Agent API on a multi-modal analytic world
//! (periodic texture plus blob): localization from anywhere with a
//! covariance every step, navigation from anywhere via the goal image's own
//! localization, config selection and validation; the thesis mode is
//! unchanged.

use std::sync::Arc;

use aifnav_agent::uncertainty::{Calibration, NoiseModel};
use aifnav_agent::{
    ActionMode, Agent, AgentConfig, AgentError, AgentModels, GlobalConfig, Goal, StepRecord,
};
use aifnav_agent::{InferenceMode, global_localize};
use aifnav_env::Area;
use aifnav_testkit::analytic::PeriodicBlobModel;
use candle_core::{Device, Tensor};

const AREA: Area = Area {
    x: [-8.0, 8.0],
    y: [-8.0, 8.0],
};
const SHAPE: [usize; 3] = [3, 16, 16];

fn world() -> Arc<PeriodicBlobModel> {
    Arc::new(PeriodicBlobModel::new(SHAPE, 3.0, 0.3, 0.08, 0.6).unwrap())
}

/// What the analytic world shows at a metric position.
fn view(m: &PeriodicBlobModel, p: [f64; 2]) -> Tensor {
    let u = AREA.normalize(p[0], p[1]);
    let v: Vec<f32> = m.image(u).iter().map(|&x| x as f32).collect();
    Tensor::from_vec(v, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn global_config() -> AgentConfig {
    AgentConfig::global().with_global(GlobalConfig {
        hypotheses: 16,
        ..GlobalConfig::default()
    })
}

#[test]
fn global_mode_localizes_from_anywhere_and_reports_a_covariance() {
    let m = world();
    let truth = [3.9, -5.1];
    let obs = view(&m, truth);
    let mut agent = Agent::new(AgentModels::single(m.clone(), AREA), global_config()).unwrap();
    agent.reset([-6.0, 6.0]).unwrap();
    assert_eq!(agent.hypotheses().len(), 16);
    let recs: Vec<StepRecord> = (0..20)
        .map(|_| agent.step_with_truth(&obs, None, truth).unwrap())
        .collect();
    let last = recs.last().unwrap();
    assert!(last.pose_error_m.unwrap() < 1e-3, "{:?}", last.belief_m);
    assert!(last.health.is_ok() && last.action.is_none());
    assert_eq!(last.hypotheses.len(), 16);
    // The best is the lowest free energy at the updated beliefs.
    let min = last
        .hypotheses
        .iter()
        .map(|h| h.free_energy.total)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(last.free_energy.total, min);
    assert_eq!(last.hypotheses[last.best].belief_m, last.belief_m);
    // Resampling every 4 steps shows in the records.
    assert!(recs[3].hypotheses.iter().any(|h| h.resampled));
    assert!(!recs[4].hypotheses.iter().any(|h| h.resampled));
    // A covariance and ellipse every step; the exact image has ~0 residual,
    // so the (residual-noise) ellipse shrinks to almost nothing.
    for r in &recs {
        let c = r.covariance_m.expect("covariance every step");
        assert!(c[0][0] > 0.0 && c[1][1] > 0.0 && (c[0][1] - c[1][0]).abs() < 1e-12);
        let e = r.ellipse_95.unwrap();
        assert_eq!(e.center_m, r.belief_m);
        assert!(e.semi_major_m >= e.semi_minor_m);
    }
    assert!(last.ellipse_95.unwrap().semi_major_m < 1e-2);
    // The function API gives the same records (thesis config in, global out).
    let api = global_localize(
        &AgentModels::single(m.clone(), AREA),
        (&obs).into(),
        &AgentConfig::thesis().with_global(global_config().global),
        20,
        Some(truth),
    )
    .unwrap();
    assert_eq!(api, recs);
    // The thesis mode from the same start ends in a wrong cell.
    let mut thesis = Agent::new(
        AgentModels::single(m.clone(), AREA),
        AgentConfig::thesis().with_sigma_o(100.0),
    )
    .unwrap();
    thesis.reset([-6.0, 6.0]).unwrap();
    let mut r = None;
    for _ in 0..100 {
        r = Some(thesis.step_with_truth(&obs, None, truth).unwrap());
    }
    assert!(r.unwrap().pose_error_m.unwrap() > 1.0);
    assert!(r_is_thesis_shaped(&thesis));
}

/// The thesis agent keeps one hypothesis and reports no covariance.
fn r_is_thesis_shaped(a: &Agent) -> bool {
    a.hypotheses().len() == 1 && a.config().mode == InferenceMode::Thesis
}

#[test]
fn a_calibration_inflates_the_covariance() {
    let m = world();
    let obs = view(&m, [1.0, 2.0]);
    let run = |cal: Vec<Calibration>| {
        let mut a = Agent::new(
            AgentModels::single(m.clone(), AREA),
            global_config().with_calibration(cal),
        )
        .unwrap();
        a.reset([0.0, 0.0]).unwrap();
        let mut r = None;
        for _ in 0..12 {
            r = Some(a.step(&obs, None).unwrap());
        }
        r.unwrap()
    };
    let fixed = NoiseModel::Fixed { variance: 1e-4 };
    let one = run(vec![Calibration {
        noise: fixed,
        ..Calibration::default()
    }]);
    let nine = run(vec![Calibration {
        noise: fixed,
        inflation: 9.0,
        ..Calibration::default()
    }]);
    assert_eq!(one.belief_m, nine.belief_m);
    let (c1, c9) = (one.covariance_m.unwrap(), nine.covariance_m.unwrap());
    assert!((c9[0][0] / c1[0][0] - 9.0).abs() < 1e-9);
    let (e1, e9) = (one.ellipse_95.unwrap(), nine.ellipse_95.unwrap());
    assert!((e9.semi_major_m / e1.semi_major_m - 3.0).abs() < 1e-9);
}

#[test]
fn global_mode_navigates_from_anywhere_to_the_goal_image() {
    let m = world();
    for mode in [ActionMode::Absolute, ActionMode::Delta] {
        for (start, goal_p) in [([-6.5, 6.0], [5.5, -6.0]), ([6.0, 6.5], [-2.0, -7.0])] {
            let cfg = global_config().with_action_mode(mode);
            let mut agent = Agent::new(AgentModels::single(m.clone(), AREA), cfg).unwrap();
            let goal = Goal::new(&view(&m, goal_p)).unwrap();
            let mut robot = start;
            agent.reset(robot).unwrap();
            let mut last = None;
            for step in 0..40 {
                let r = agent.step(&view(&m, robot), Some(&goal)).unwrap();
                let a = r.action.expect("an action every step with a goal");
                let target = a.target_m(robot);
                // Perception first: no move during the settle steps.
                if step < 10 {
                    assert_eq!(target, robot, "{mode:?} step {step}");
                }
                // Moves are capped at max_move_m (2 m).
                assert!(dist(target, robot) <= 2.0 + 1e-9);
                robot = target;
                last = Some(r);
            }
            let last = last.unwrap();
            let g = last.policy.goal_belief_m.unwrap();
            assert!(dist(g, goal_p) < 1e-3, "goal localized at {g:?}");
            assert!(
                dist(robot, goal_p) < 0.01,
                "{mode:?}: robot {robot:?} goal {goal_p:?}"
            );
            assert!(dist(last.belief_m, robot) < 0.01);
        }
    }
}

#[test]
fn the_mode_is_selected_by_config_and_validated() {
    let d = AgentConfig::default();
    assert_eq!(d.mode, InferenceMode::Thesis);
    assert!(d.calibration.is_empty() && !d.uncertainty);
    let json = r#"{"mode": "global", "global": {"hypotheses": 24, "lm": {"max_step": 0.1}}}"#;
    let c: AgentConfig = serde_json::from_str(json).unwrap();
    assert_eq!(c.mode, InferenceMode::Global);
    assert_eq!(c.global.hypotheses, 24);
    assert_eq!(c.global.lm.max_step, 0.1);
    assert_eq!(
        c.global.lm.lambda_init,
        GlobalConfig::default().lm.lambda_init
    );
    let back: AgentConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
    for bad in [
        r#"{"mode": "globl"}"#,
        r#"{"global": {"hypothesis": 3}}"#,
        r#"{"global": {"lm": {"step": 3}}}"#,
        r#"{"calibration": [{"inflation": 2.0, "extra": 1}]}"#,
    ] {
        assert!(serde_json::from_str::<AgentConfig>(bad).is_err(), "{bad}");
    }
    let g = GlobalConfig::default();
    let bad = [
        GlobalConfig { hypotheses: 0, ..g },
        GlobalConfig {
            max_move_m: 0.0,
            ..g
        },
        GlobalConfig {
            lm: aifnav_agent::gauss_newton::LmParams {
                max_step: f64::NAN,
                ..g.lm
            },
            ..g
        },
        GlobalConfig {
            lm: aifnav_agent::gauss_newton::LmParams {
                bounds: [1.0, 0.0],
                ..g.lm
            },
            ..g
        },
        GlobalConfig {
            resample: aifnav_agent::hypotheses::ResampleParams {
                fraction: 1.0,
                ..g.resample
            },
            ..g
        },
    ];
    for b in bad {
        let cfg = AgentConfig::global().with_global(b);
        assert!(
            matches!(cfg.validate(), Err(AgentError::Invalid(_))),
            "{b:?}"
        );
        assert!(Agent::new(AgentModels::single(world(), AREA), cfg).is_err());
    }
    for cal in [
        Calibration {
            inflation: 0.0,
            ..Calibration::default()
        },
        Calibration {
            noise: NoiseModel::Fixed { variance: -1.0 },
            ..Calibration::default()
        },
        Calibration {
            confidence: 1.0,
            ..Calibration::default()
        },
    ] {
        let cfg = AgentConfig::global().with_calibration(vec![cal]);
        assert!(matches!(cfg.validate(), Err(AgentError::Invalid(_))));
    }
    // Two calibrations for one decoder.
    let two = AgentConfig::global().with_calibration(vec![Calibration::default(); 2]);
    assert!(matches!(
        Agent::new(AgentModels::single(world(), AREA), two),
        Err(AgentError::Invalid(_))
    ));
}

#[test]
fn thesis_mode_with_uncertainty_keeps_the_thesis_update() {
    let m = world();
    let obs = view(&m, [0.5, 0.3]);
    let mut plain = Agent::new(
        AgentModels::single(m.clone(), AREA),
        AgentConfig::thesis().with_sigma_o(100.0),
    )
    .unwrap();
    let mut with = Agent::new(
        AgentModels::single(m.clone(), AREA),
        AgentConfig::thesis()
            .with_sigma_o(100.0)
            .with_uncertainty(true),
    )
    .unwrap();
    plain.reset([0.2, 0.1]).unwrap();
    with.reset([0.2, 0.1]).unwrap();
    for _ in 0..10 {
        let a = plain.step(&obs, None).unwrap();
        let b = with.step(&obs, None).unwrap();
        assert_eq!(a.belief, b.belief);
        assert_eq!(a.free_energy, b.free_energy);
        assert!(a.covariance_m.is_none() && a.ellipse_95.is_none());
        assert!(b.covariance_m.is_some() && b.ellipse_95.is_some());
    }
}
