//! The agent's unit tests.
use std::f64::consts::PI;

use super::*;
use crate::config::ActionMode;
use crate::pose::test_model::LinearInputModel;
use crate::record::AgentAction;

const SHAPE: [usize; 3] = [3, 8, 8];

fn area() -> Area {
    Area {
        x: [-8.0, 8.0],
        y: [-4.0, 4.0],
    }
}

/// The heading as a type parameter: the same agent code localizes a
/// 3-DoF pose from the cover, with a 3x3 covariance, and acts in
/// (x, y, heading).
#[test]
fn a_three_dof_agent_localizes_position_and_heading() {
    let m = LinearInputModel::random(SHAPE, 11);
    let space = PoseSpace::<3>::new(area());
    let truth_m = [3.0, -1.5, PI - 0.1];
    let goal_m = [1.0, -1.0, PI / 2.0];
    let obs = m.image_tensor(space.normalize(truth_m));
    let goal = Goal::new(&m.image_tensor(space.normalize(goal_m))).unwrap();
    let models = AgentModels::single(Arc::new(m), area());
    let config = AgentConfig::default();
    let records = global_localize::<3>(
        &models,
        ObservedImage::from(&obs),
        &config,
        12,
        Some(truth_m),
    )
    .unwrap();
    let last = records.last().unwrap();
    assert_eq!(last.hypotheses.len(), config.global.hypotheses);
    let d = PoseSpace::<3>::difference(last.belief_m, truth_m);
    assert!(
        d[0].abs() < 1e-3 && d[1].abs() < 1e-3,
        "{:?}",
        last.belief_m
    );
    assert!(
        d[2].abs() < 1e-3,
        "heading {} vs {}",
        last.belief_m[2],
        truth_m[2]
    );
    assert!((-PI..PI).contains(&last.belief_m[2]));
    assert!(last.pose_error_m.unwrap() < 1e-3);
    let cov = last.covariance_m.expect("a 3x3 covariance");
    assert!(cov.iter().flatten().all(|v| v.is_finite()));
    assert!((0..3).all(|i| cov[i][i] > 0.0), "{cov:?}");
    assert!(last.ellipse_95.is_some());
    // The record's JSON carries three coordinates per pose.
    let json = serde_json::to_value(last).unwrap();
    assert_eq!(json["belief_m"].as_array().unwrap().len(), 3);
    assert_eq!(json["covariance_m"][2].as_array().unwrap().len(), 3);
    let back: StepRecord<3> = serde_json::from_value(json).unwrap();
    assert_eq!(back.belief_m, last.belief_m);

    // Navigation in delta mode: the action turns as well as moves.
    let config = AgentConfig::default()
        .with_mode(InferenceMode::Global)
        .with_action_mode(ActionMode::Delta);
    let mut agent = Agent::<3>::for_poses(models, config.clone()).unwrap();
    agent.reset(truth_m).unwrap();
    let mut last = None;
    for _ in 0..(config.global.settle_steps + 1).max(12) {
        last = Some(agent.step(&obs, Some(&goal)).unwrap());
    }
    let r = last.unwrap();
    let g = r.policy.goal_belief_m.expect("the goal's own localization");
    assert!(
        PoseSpace::<3>::difference(g, goal_m)
            .iter()
            .all(|v| v.abs() < 1e-3),
        "{g:?}"
    );
    match r.action.expect("an action") {
        AgentAction::Delta { offset_m, .. } => {
            // Towards the goal's heading (pi - 0.1 -> pi/2: a right turn).
            assert!(offset_m[2] < 0.0, "{offset_m:?}");
            let aifnav_env::Action::Delta { dyaw, .. } = r.action.unwrap().to_env() else {
                panic!("a delta action");
            };
            assert_eq!(dyaw, offset_m[2]);
        }
        other => panic!("expected a relative move, got {other:?}"),
    }
    // Bad input keeps its errors in any dimension.
    assert!(agent.reset([0.0, 0.0, f64::NAN]).is_err());
    assert!(
        agent
            .step_with_truth(&obs, None, [0.0, f64::INFINITY, 0.0])
            .is_err()
    );
}

#[test]
fn a_three_dof_agent_drives_to_the_goal_pose() {
    let m = Arc::new(LinearInputModel::random(SHAPE, 11));
    let space = PoseSpace::<3>::new(area());
    let goal_m = [1.0, -1.0, PI / 2.0];
    let goal = Goal::new(&m.image_tensor(space.normalize(goal_m))).unwrap();
    let models = AgentModels::single(m.clone(), area());
    let config = AgentConfig::default()
        .with_mode(InferenceMode::Global)
        .with_action_mode(ActionMode::Drive);
    let mut agent = Agent::<3>::for_poses(models.clone(), config.clone()).unwrap();
    // Start 4 m away facing away from the goal; drive with the env's
    // default limits (0.5 m, pi/4 per step), observing every pose.
    let mut pose = aifnav_env::Pose::new(3.0, 2.0, -2.5);
    agent.reset([pose.x, pose.y, pose.yaw]).unwrap();
    let mut turned = false;
    for _ in 0..60 {
        let obs = m.image_tensor(space.normalize([pose.x, pose.y, pose.yaw]));
        let r = agent.step(&obs, Some(&goal)).unwrap();
        let Some(action) = r.action else { continue };
        let env_action = action.to_env();
        assert!(
            matches!(env_action, aifnav_env::Action::Drive { .. }),
            "{env_action:?}"
        );
        if let aifnav_env::Action::Drive { turn, .. } = env_action {
            turned |= turn != 0.0;
        }
        pose = env_action
            .target(pose, 0.5, std::f64::consts::FRAC_PI_4)
            .wrapped();
    }
    assert!(turned);
    let d = (pose.x - goal_m[0]).hypot(pose.y - goal_m[1]);
    let h = crate::pose::wrap_angle(pose.yaw - goal_m[2]).abs();
    assert!(d < 0.25 && h < 10f64.to_radians(), "ended at {pose:?}");
}
