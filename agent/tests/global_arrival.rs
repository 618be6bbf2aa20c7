//! Global-mode navigation stops on arrival ([`GlobalConfig::arrive_m`]): on
//! a multi-modal analytic world the robot reaches the goal image's pose and
//! then commands no move at all (an unchanged frame costs no
//! relinearisation), and the parameter is validated.

use std::sync::Arc;

use aifnav_agent::{Agent, AgentConfig, AgentError, AgentModels, GlobalConfig, Goal};
use aifnav_env::Area;
use aifnav_testkit::analytic::PeriodicBlobModel;
use candle_core::{Device, Tensor};

const AREA: Area = Area {
    x: [-8.0, 8.0],
    y: [-8.0, 8.0],
};
const SHAPE: [usize; 3] = [3, 16, 16];

fn view(m: &PeriodicBlobModel, p: [f64; 2]) -> Tensor {
    let u = AREA.normalize(p[0], p[1]);
    let v: Vec<f32> = m.image(u).iter().map(|&x| x as f32).collect();
    Tensor::from_vec(v, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The commanded move of every step of a 40-step run from `start` to
/// `goal_p`, and the final robot position.
fn moves(arrive_m: f64, start: [f64; 2], goal_p: [f64; 2]) -> (Vec<f64>, [f64; 2]) {
    let m = Arc::new(PeriodicBlobModel::new(SHAPE, 3.0, 0.3, 0.08, 0.6).unwrap());
    let cfg = AgentConfig::global().with_global(GlobalConfig {
        hypotheses: 16,
        arrive_m,
        ..GlobalConfig::default()
    });
    let mut agent = Agent::new(AgentModels::single(m.clone(), AREA), cfg).unwrap();
    let goal = Goal::new(&view(&m, goal_p)).unwrap();
    let mut robot = start;
    agent.reset(robot).unwrap();
    let mut out = Vec::new();
    for _ in 0..40 {
        let r = agent.step(&view(&m, robot), Some(&goal)).unwrap();
        let target = r.action.expect("an action with a goal").target_m(robot);
        out.push(dist(target, robot));
        robot = target;
    }
    (out, robot)
}

#[test]
fn the_robot_stops_once_its_belief_is_within_arrive_m_of_the_goal() {
    let (start, goal) = ([-6.5, 6.0], [5.5, -6.0]);
    let (m, robot) = moves(0.01, start, goal);
    assert!(dist(robot, goal) < 0.01 + 1e-3, "robot {robot:?}");
    // 10 settle steps, then at most 2 m per step over the 17 m: arrived
    // (and stopped for good) well before the end.
    let first_zero_tail = m.iter().rposition(|&d| d > 0.0).map_or(0, |i| i + 1);
    assert!(first_zero_tail < 30, "moves {m:?}");
    assert!(m[first_zero_tail..].iter().all(|&d| d == 0.0));
    // The same run without the dead band ends as close to the goal.
    let (_, robot0) = moves(0.0, start, goal);
    assert!(dist(robot0, goal) < 0.01, "robot {robot0:?}");
}

#[test]
fn arrive_m_must_be_finite_and_non_negative() {
    for bad in [-0.1, f64::NAN, f64::INFINITY] {
        let cfg = AgentConfig::global().with_global(GlobalConfig {
            arrive_m: bad,
            ..GlobalConfig::default()
        });
        assert!(
            matches!(cfg.validate(), Err(AgentError::Invalid(_))),
            "{bad}"
        );
    }
}
